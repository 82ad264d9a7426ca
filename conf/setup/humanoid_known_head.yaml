# @package _global_
# setup=humanoid with the paper's assumption: the head's kinematics and both camera mounts known, only
# the arm learned (the reference the humanoid's own head-and-eye learning is measured against).
defaults:
  - humanoid
  - _self_
robot:
  known: ["neck_*", "*_eye", "*.mount"]
