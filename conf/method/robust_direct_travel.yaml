# @package _global_
# The robust learner with travel-aware DIRECT-L: the A-optimal gain per second of robot time (move from
# where the robot is, settle, measure; docs/selection.md "Robot time").
defaults:
  - override /estimator: robust
  - override /selector: direct
selector:
  criterion: a_opt
  per_second: true
