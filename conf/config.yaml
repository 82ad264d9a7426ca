# One learning run. Override any key on the command line, e.g.
#   bodyschema-run robot=baltazar4 noise=real init=real selector=random steps=2000 seed=3
defaults:
  - robot: baltazar
  - estimator: rls
  - selector: random
  - noise: sim
  - init: sim
  - camera: none
  - _self_

seed: 0          # one seed fixes the initial error, held-out set, noise and selector draws
steps: 200       # observations to learn from
eval_every: 10   # evaluate metrics every this many steps (step 0 and the last are always evaluated)
n_heldout: 500   # noise-free held-out configurations for the prediction error

converged:       # thresholds of converged-at in summary.csv (first step after which an error stays below)
  orient_err_deg: 2.0
  loc_err_m: 0.01
  pred_err_m: 0.01

hydra:
  job:
    chdir: false
