# @package _global_
# A seconds-long version of the presets: baltazar4 in the real setting, five methods (the random, DIRECT-L
# and pool selectors; RLS, Hersch and the robust learner), 2 seeds,
# 20 observations. For tests and `make run`. Run: bodyschema-run -m experiment=smoke
defaults:
  - override /robot: baltazar4
  - override /noise: real
  - override /init: real

steps: 20
eval_every: 5
n_heldout: 50
converged: {orient_err_deg: 5.0, loc_err_m: 0.05, pred_err_m: 0.05}

hydra:
  sweep:
    dir: multirun/smoke
  sweeper:
    params:
      method: rls_random,rls_direct,hersch_random,rls_pool,robust_direct
      seed: range(0,2)
