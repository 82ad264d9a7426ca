# Exhaustive search of a candidate pool with the criterion, one vectorised call per step.
name: pool
_target_: bodyschema.selectors.pool.PoolSelector
criterion: a_opt          # a_opt (the paper's; fastest early with estimator=robust) | a_opt_weighted | v_opt | d_opt
criterion_params:         # the chosen criterion's own parameters; null = the criterion's default
  length_scale_m: null    # a_opt_weighted: metres per radian of axis error (default 0.3)
  n_reference: null       # v_opt: reference configurations averaged over (default 100)
n_candidates: 10000       # configurations drawn afresh each step from the run's random stream
posterior_samples: 0      # 0: the criterion at the estimate (the paper's); k (even): its mean over the estimate and k posterior samples while the posterior is wide
handover_sd: 0.05         # wide: the predicted measurement sd above this, in the sensor's units (m; px for cameras)
batch_size: 1             # configurations planned at once, each as if the ones before were observed; observed one per step
