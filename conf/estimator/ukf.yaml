# Unscented Kalman filter on the canonicalised parameters (same R and Q as RLS).
name: ukf
_target_: bodyschema.estimators.ukf.UKF
alpha: 1.0                # scaled unscented transform; alpha=1, beta=0, kappa=0 -> equal positive weights
beta: 0.0
kappa: 0.0
