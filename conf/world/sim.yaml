# @package _global_
# Simulation: the robot config is the truth; the learner starts from it perturbed by init.
world:
  name: sim
  path: null
  test_fraction: 0.2
  skip_bad_rows: false
  align: auto
  units: m
