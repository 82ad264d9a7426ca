# @package _global_
# RLS with V-optimal DIRECT-L selection (prediction variance over the workspace).
defaults:
  - override /estimator: rls
  - override /selector: direct
selector:
  criterion: v_opt
