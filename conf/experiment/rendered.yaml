# @package _global_
# Learning from rendered images (docs/images.md): baltazar in PyBullet, a stereo pair of fixed cameras,
# an ArUco marker on the hand found by OpenCV in every image; against the same runs with the exact
# projected pixels and 1 px noise (world=sim), active (DIRECT-L) and random, 300 observations, 20 seeds.
# Run: bodyschema-run -m experiment=rendered
defaults:
  - override /robot: baltazar
  - override /sensor: stereo
  - override /world: pybullet

steps: 300
eval_every: 10

hydra:
  sweep:
    dir: multirun/rendered
  sweeper:
    params:
      world: pybullet,sim
      method: robust_direct,robust_random
      seed: range(0,20)
