# @package _global_
# The textbook unscented filter (its innovation from the sigma points' mean, E[h(x)]) with random
# exploration: the comparison in docs/estimators.md, "Where the innovation is taken".
defaults:
  - override /estimator: ukf
  - override /selector: random
estimator:
  innovation_at: sigma_mean
