# The robust learner (docs/estimators.md): EKF update, decaying stabilising noise on the observable
# directions, a windowed NIS consistency test, multi-start MAP re-solves, R estimated from the data.
name: robust
_target_: bodyschema.estimators.robust.RobustFilter
decay_obs: 20.0           # t0 of the noise decay sigma_Q^2 (t0 / (t0 + t))^2, observations
nis_window_obs: 20        # observations in the windowed consistency test
nis_alpha: 1.0e-3         # false-alarm probability of one test
resolve_at: [2.0, 4.0, 8.0]  # multi-start re-solves after these multiples of (4n+3)/3 observations
resolve_again_move: null  # after an early re-solve that moved the filter by more than this (mean squared move per observable direction, in posterior sd), re-solve again (4n+3)/3 observations later, up to the last resolve_at (null: only at resolve_at)
n_starts: 24              # starts of a multi-start re-solve (estimate, prior, random over the prior's box)
start_max_nfev: 12        # Levenberg-Marquardt evaluations per start
polish_max_nfev: 60       # ... and for the best start
polish_until_obs: 2000    # re-solve from the estimate at every doubling of the observations up to this
polish_spacing_obs: null  # the longest gap between polishes: doublings up to twice this, then every multiple (null: doublings only)
resolve_noise_fraction: null  # after a multi-start re-solve: restart the noise at this fraction of the posterior variance per observation (null: the decay clock goes on; docs/estimators.md)
polish_noise_fraction: null   # ... after a polishing re-solve (the doublings)
posterior_track: true     # report a second EKF restarted at each re-solve's MAP and fed without stabilising noise (docs/estimators.md)
polish_restarts_filter: true  # a polish restarts the filter and the track at the MAP; false: the track only (the filter and its R go on)
adapt_noise: true         # estimate R by covariance matching (starts at noise.measurement_var_m2)
noise_window_obs: 50.0    # forgetting window of the R estimate, observations
min_noise_sd_m: 1.0e-6    # floor of the estimated noise (1 µm): noise-free data cannot make R zero
runaway_ratio: 10.0        # an R estimate whose sd passes this x the configured one is an alarm: re-align, re-solve
outlier_alpha: 1.0e-9     # gross outliers (a tracker glitch): skipped by the filter and left out of the re-solves when past this false-alarm quantile (null: off; docs/estimators.md)
iterations: 1             # measurement-update iterations (1: EKF; more: iterated EKF)
seed: ${seed}              # the random starts' stream: the run's seed
canonical: true
