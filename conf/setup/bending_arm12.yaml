# @package _global_
# The 12-joint arm bending at its joints (up to about 0.35°: about 5 mm at the hand) and laterally (up to
# about 0.1° about each joint's two perpendicular axes), a fixed 3-D tracker (1 mm), a CAD-like prior.
# Part of experiment=compliance; compliance=joint or compliance=lateral learns it.
defaults:
  - override /robot: arm12
  - override /sensor: point
  - override /init: nominal
noise: {measurement_var_m2: 1.0e-6}
world:
  compliance: {joint_deg: 0.35, lateral_deg: 0.1}
steps: 300
n_heldout: 300
