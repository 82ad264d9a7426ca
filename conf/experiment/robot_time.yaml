# @package _global_
# Robot time: DIRECT-L per observation, DIRECT-L per second of robot time, and random, on baltazar and
# arm12 (sim noise and prior), 300 observations, 20 seeds; each run's simulated clock in metrics.csv
# (robot_time_s: trapezoidal moves at 1 rad/s and 2 rad/s^2, 0.5 s settle). Run:
#   bodyschema-run -m experiment=robot_time
defaults:
  - override /noise: sim
  - override /init: sim

steps: 300
eval_every: 10

hydra:
  sweep:
    dir: multirun/robot_time
  sweeper:
    params:
      robot: baltazar,arm12
      method: robust_direct,robust_direct_travel,robust_random
      seed: range(0,20)
