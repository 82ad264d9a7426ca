# @package _global_
# Hersch et al. 2008 gradient learner with random exploration (paper: 'gradient').
defaults:
  - override /estimator: hersch
  - override /selector: random
