# @package _global_
# Beyond the paper: the design criteria and search methods side by side on baltazar and arm12,
# RLS with DIRECT-L under a_opt, a_opt_weighted, v_opt and d_opt, and a_opt over a 10,000 pool;
# 20 seeds x 300 observations (the criteria differ early; 300 keeps the sweep in minutes).
# Bayesian optimisation costs 0.1-0.3 s a step, so it has its own preset with 5 seeds:
# criteria_bayesopt. Run: bodyschema-run -m experiment=criteria
defaults:
  - override /noise: sim
  - override /init: sim

steps: 300
eval_every: 10
converged: {orient_err_deg: 1.0, loc_err_m: 0.005, pred_err_m: 0.005}

hydra:
  sweep:
    dir: multirun/criteria
  sweeper:
    params:
      robot: baltazar,arm12
      method: rls_direct,rls_direct_weighted,rls_direct_v_opt,rls_direct_d_opt,rls_pool,robust_direct,robust_direct_v_opt
      seed: range(0,20)
