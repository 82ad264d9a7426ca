# @package _global_
# RLS with D-optimal DIRECT-L selection (information gain).
defaults:
  - override /estimator: rls
  - override /selector: direct
selector:
  criterion: d_opt
