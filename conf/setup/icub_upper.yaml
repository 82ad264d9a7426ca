# @package _global_
# iCub's upper body (20 joints) from its URDF, learned from its eyes: stereo pixels (1 px, f = 500 px)
# of both hands from the head cameras, whose calibration is known; every twist and both markers from a
# CAD-like prior (init=nominal). Part of experiment=whole_body (docs/body.md).
defaults:
  - override /robot: icub_upper
  - override /sensor: head_stereo
  - override /init: nominal
steps: 100
eval_every: 5
