# @package _global_
# RLS with A-optimal selection by Bayesian optimisation.
defaults:
  - override /estimator: rls
  - override /selector: bayesopt
selector:
  criterion: a_opt         # the paper's A-optimality
