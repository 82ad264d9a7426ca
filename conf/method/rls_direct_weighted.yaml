# @package _global_
# RLS with weighted A-optimal DIRECT-L selection (axes weighted by a length scale).
defaults:
  - override /estimator: rls
  - override /selector: direct
selector:
  criterion: a_opt_weighted
