# @package _global_
# Recorded data: CSV with q1..qn (rad) and x, y, z (m); the robot config is the learner's prior.
#   bodyschema-run world=dataset world.path=data.csv robot=file robot.path=prior.yaml selector=pool steps=200
defaults:
  - override /init: nominal   # the prior covariance of a nominal model a few cm off
world:
  name: dataset
  path: ???
  test_fraction: 0.2          # rows held out (drawn once per seed) to judge predictions
  skip_bad_rows: false        # true: drop rows with bad values, with a warning saying how many
  align: auto                 # the tracker's frame: auto (when it halves the residual), true, false
  units: m                    # the unit of the position columns: m or mm
