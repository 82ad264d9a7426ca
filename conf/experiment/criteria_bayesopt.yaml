# @package _global_
# The criteria comparison's Bayesian-optimisation arm, 5 seeds (0.1-0.3 s a selection).
# Collect it with the criteria sweep: bodyschema-collect multirun/criteria multirun/criteria_bayesopt
defaults:
  - override /noise: sim
  - override /init: sim

steps: 300
eval_every: 10
converged: {orient_err_deg: 1.0, loc_err_m: 0.005, pred_err_m: 0.005}

hydra:
  sweep:
    dir: multirun/criteria_bayesopt
  sweeper:
    params:
      robot: baltazar,arm12
      method: rls_bayesopt
      seed: range(0,5)
