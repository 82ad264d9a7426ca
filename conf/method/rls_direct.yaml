# @package _global_
# RLS with A-optimal DIRECT-L selection (paper: 'active').
defaults:
  - override /estimator: rls
  - override /selector: direct
selector:
  criterion: a_opt         # the paper's A-optimality
