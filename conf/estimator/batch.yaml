# Batch MAP / Levenberg-Marquardt over all observations so far (the offline reference).
name: batch
_target_: bodyschema.estimators.batch.BatchMAP
refit_every: 10           # observations between refits (warm-started)
max_nfev: 50              # function evaluations per refit
tol: 1.0e-10              # xtol = ftol = gtol of scipy least_squares
