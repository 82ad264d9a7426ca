# @package _global_
# The paper's humanoid learns its head and eyes from what its eyes see: baltazar_humanoid, stereo pixels
# (1 px) from the moving head, the head servoing on the hand; the head's twists and both camera mounts
# unknown (2 deg / 2 cm each), the arm from init=sim; 500 observations. Part of experiment=whole_body
# (docs/body.md).
defaults:
  - override /robot: baltazar_humanoid
  - override /sensor: head_stereo
  - override /head: servo
  - override /init: sim
init:
  blocks: {"neck_*": [2.0, 0.02], "*_eye": [2.0, 0.02], "*.mount": [2.0, 0.02]}
steps: 500
