# Unscented Kalman filter on the canonicalised parameters (same R and Q as RLS).
name: ukf
_target_: bodyschema.estimators.ukf.UKF
alpha: 1.0e-3             # scaled unscented transform: small alpha keeps the sigma points near the mean
beta: 2.0                 # (alpha=1 puts them sqrt(p) = 5 sd out, where the axes mean nothing: 32 deg in fig5_real)
kappa: 0.0
sigma_space: full         # full: sigma points in all 6n+3 coordinates; observable: in the 4n+3 observable ones
innovation_at: estimate   # y - h(x_hat), as the EKF (measured best in the real-noise presets); sigma_mean: y - E[h(x)]
