# Bayesian optimisation of the criterion: GP (Matern 5/2 ARD) surrogate, EI maximised with DIRECT-L.
name: bayesopt
_target_: bodyschema.selectors.bayesopt.BayesOptSelector
criterion: a_opt          # a_opt (the paper's; fastest early with estimator=robust) | a_opt_weighted | v_opt | d_opt
criterion_params:         # the chosen criterion's own parameters; null = the criterion's default
  length_scale_m: null    # a_opt_weighted: metres per radian of axis error (default 0.3)
  n_reference: null       # v_opt: reference configurations averaged over (default 100)
max_evals: 60             # criterion evaluations per selection, the Latin-hypercube points included
n_initial: 30             # Latin-hypercube initial points
ei_max_evals: 300         # DIRECT-L evaluations of EI per BO iteration
refit_every: 10           # refit kernel hyperparameters every this many points (warm-started)
posterior_samples: 0      # 0: the criterion at the estimate (the paper's); k (even): its mean over the estimate and k posterior samples while the posterior is wide
handover_sd: 0.05         # wide: the predicted measurement sd above this, in the sensor's units (m; px for cameras)
batch_size: 1             # configurations planned at once, each as if the ones before were observed; observed one per step
