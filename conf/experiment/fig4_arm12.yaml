# @package _global_
# Paper Fig. 4: simulated 12-joint humanoid arm, 20 runs x 1000 observations, sigma_R^2 = 1e-4,
# uniform initial error (30 deg, 0.15 m). Run: bodyschema-run -m experiment=fig4_arm12
defaults:
  - override /robot: arm12
  - override /noise: sim
  - override /init: sim

steps: 1000
eval_every: 10
converged: {orient_err_deg: 1.0, loc_err_m: 0.005, pred_err_m: 0.005}

hydra:
  sweep:
    dir: multirun/fig4_arm12
  sweeper:
    params:
      method: rls_random,rls_direct,hersch_random,robust_random,robust_direct
      seed: range(0,20)
