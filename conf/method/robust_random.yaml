# @package _global_
# The robust learner with random exploration.
defaults:
  - override /estimator: robust
  - override /selector: random
