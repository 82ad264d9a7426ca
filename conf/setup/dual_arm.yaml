# @package _global_
# Two arms on a shared torso seen by a fixed 3-D tracker (1 mm), from a CAD-like prior (init=nominal):
# the tree learns the torso from both hands. Part of experiment=whole_body (docs/body.md).
defaults:
  - override /robot: dual_arm
  - override /sensor: point
  - override /init: nominal
noise: {measurement_var_m2: 1.0e-6}
steps: 200
