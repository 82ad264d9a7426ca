# @package _global_
# The robust learner with V-optimal DIRECT-L selection (more precise late in simulation, slower early).
defaults:
  - override /estimator: robust
  - override /selector: direct
selector:
  criterion: v_opt
