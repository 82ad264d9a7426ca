# @package _global_
# Simulation: the robot config is the truth; the learner starts from it perturbed by init.
world:
  name: sim
  path: null
  test_fraction: 0.2
  skip_bad_rows: false
  align: auto
  units: m
  compliance:          # the truth bends under gravity (docs/compliance.md)
    joint_deg: 0.0     # every loaded joint sags by up to this at its largest torque in the joint box
    lateral_deg: 0.0   # ... and turns by up to this about each of its two lateral axes
    spread: 0.5        # each joint's peak drawn in [1 - spread, 1 + spread] x the above (seeded)
    tilt_deg: [0.0, 0.0]  # the base frame is not level: gravity turned about x, then y (degrees)
