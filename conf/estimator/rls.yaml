# Recursive least squares / EKF with Joseph-form covariance update (docs/estimators.md).
name: rls
_target_: bodyschema.estimators.rls.RLS
canonical: true   # keep unit axes and axis points nearest the prior's after each update
