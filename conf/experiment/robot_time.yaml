# @package _global_
# Robot time: DIRECT-L per observation, DIRECT-L per second of robot time, and random, on baltazar and
# arm12 (sim noise and prior), 20 seeds, each run for 15 minutes of robot time (at least 300 observations:
# DIRECT-L's 300 take 12 min); each run's simulated clock in metrics.csv (robot_time_s: trapezoidal moves
# at 1 rad/s and 2 rad/s^2, 0.5 s settle). Run:
#   bodyschema-run -m experiment=robot_time
defaults:
  - override /noise: sim
  - override /init: sim

steps: 3000               # the cap; the clock ends the runs
max_robot_time_s: 900.0
eval_every: 10

hydra:
  sweep:
    dir: multirun/robot_time
  sweeper:
    params:
      robot: baltazar,arm12
      method: robust_direct,robust_direct_travel,robust_random
      seed: range(0,20)
