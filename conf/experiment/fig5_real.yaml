# @package _global_
# Paper Figs. 5-6, the real-robot setting: baltazar4 (joints 1-4), 2000 observations from the
# +-40 deg box, filter sigma_R^2 = 0.01 and sigma_Q^2 = 0.005, sensor sigma ~ 3 cm, initial error
# exactly 45 deg per axis and 0.4 m per coordinate. Converged means within the sensor's +-5 cm
# and 5 deg. Run: bodyschema-run -m experiment=fig5_real
defaults:
  - override /robot: baltazar4
  - override /noise: real
  - override /init: real

steps: 2000
eval_every: 10
converged: {orient_err_deg: 5.0, loc_err_m: 0.05, pred_err_m: 0.05}

hydra:
  sweep:
    dir: multirun/fig5_real
  sweeper:
    params:
      method: rls_random,rls_direct,hersch_random,robust_random,robust_direct
      seed: range(0,20)
