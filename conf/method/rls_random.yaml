# @package _global_
# RLS with random exploration (paper: 'RLS').
defaults:
  - override /estimator: rls
  - override /selector: random
