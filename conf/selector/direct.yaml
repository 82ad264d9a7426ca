# DIRECT-L (nlopt) on the joint box, maximising the expected information gain (the paper's selector).
name: direct
_target_: bodyschema.selectors.direct.DirectSelector
criterion: a_opt          # a_opt (the paper's; fastest early with estimator=robust) | a_opt_weighted | v_opt | d_opt
criterion_params:         # the chosen criterion's own parameters; null = the criterion's default
  length_scale_m: null    # a_opt_weighted: metres per radian of axis error (default 0.3)
  n_reference: null       # v_opt: reference configurations averaged over (default 100)
max_evals: 1000           # criterion evaluations per selection (see the README's quality benchmark)
algorithm: GN_DIRECT_L    # or another nlopt DIRECT variant (GN_DIRECT, GN_DIRECT_L_RAND, ...)
box_map: linear           # unit cube -> joint box: linear (the paper's) or cosine (reaches the limits sooner)
per_second: false         # true: information per second of robot time (move + settle + measure), not per observation
travel_scales: 1          # with per_second: the search split over boxes reachable in moves of T, T/2, T/4, ... (1: the whole box)
posterior_samples: 0      # 0: the criterion at the estimate (the paper's); k (even): its mean over the estimate and k posterior samples while the posterior is wide
handover_sd: 0.05         # wide: the predicted measurement sd above this, in the sensor's units (m; px for cameras)
batch_size: 1             # configurations planned at once, each as if the ones before were observed; observed one per step
