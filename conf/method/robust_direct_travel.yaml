# @package _global_
# The robust learner with travel-aware DIRECT-L: the D-optimal gain (the information, in nats) per second of
# robot time (move from where the robot is, settle, measure), searched over the whole joint box and the box
# the robot reaches in half the longest move (docs/selection.md "Robot time").
defaults:
  - override /estimator: robust
  - override /selector: direct
selector:
  criterion: d_opt
  per_second: true
  travel_scales: 2
