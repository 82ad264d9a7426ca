# @package _global_
# Unscented filter with random exploration.
defaults:
  - override /estimator: ukf
  - override /selector: random
