# @package _global_
# The robust learner with V-optimal DIRECT-L selection (the best measured criterion).
defaults:
  - override /estimator: robust
  - override /selector: direct
selector:
  criterion: v_opt
