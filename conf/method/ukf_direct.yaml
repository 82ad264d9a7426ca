# @package _global_
# Unscented filter with A-optimal DIRECT-L selection.
defaults:
  - override /estimator: ukf
  - override /selector: direct
selector:
  criterion: a_opt         # the paper's A-optimality
