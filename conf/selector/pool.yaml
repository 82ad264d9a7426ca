# Exhaustive search of a candidate pool with the criterion, one vectorised call per step.
name: pool
_target_: bodyschema.selectors.pool.PoolSelector
criterion: a_opt
criterion_params: {}
n_candidates: 10000       # configurations drawn afresh each step from the run's random stream
