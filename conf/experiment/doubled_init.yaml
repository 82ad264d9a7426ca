# @package _global_
# The paper's doubled initial error: as fig5_real with 90 deg per axis and 0.8 m per coordinate
# (paper: active 250 observations, RLS 1400). Run: bodyschema-run -m experiment=doubled_init
defaults:
  - override /robot: baltazar4
  - override /noise: real
  - override /init: doubled

steps: 2000
eval_every: 10
converged: {orient_err_deg: 5.0, loc_err_m: 0.05, pred_err_m: 0.05}

hydra:
  sweep:
    dir: multirun/doubled_init
  sweeper:
    params:
      method: rls_random,rls_direct,robust_random,robust_direct
      seed: range(0,20)
