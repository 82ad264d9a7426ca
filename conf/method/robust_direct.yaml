# @package _global_
# The robust learner with A-optimal DIRECT-L selection (fastest early with this learner; docs/estimators.md).
defaults:
  - override /estimator: robust
  - override /selector: direct
selector:
  criterion: a_opt
