# @package _global_
# Two arms on a shared torso that sag under their own weight (docs/compliance.md): every loaded joint of
# the truth sags by up to about 0.5° at its largest torque (about 5 mm at the hands), a fixed 3-D tracker
# (1 mm), a CAD-like prior (init=nominal). Part of experiment=compliance; add compliance=joint to learn it.
defaults:
  - override /robot: dual_arm
  - override /sensor: point
  - override /init: nominal
noise: {measurement_var_m2: 1.0e-6}
world:
  compliance: {joint_deg: 0.5, lateral_deg: 0.0}
steps: 300
n_heldout: 300
