# @package _global_
# RLS with A-optimal selection from a pool of 10,000 random candidates.
defaults:
  - override /estimator: rls
  - override /selector: pool
selector:
  criterion: a_opt         # the paper's A-optimality
