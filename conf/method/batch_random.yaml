# @package _global_
# Batch MAP / Levenberg-Marquardt with random exploration (offline reference).
defaults:
  - override /estimator: batch
  - override /selector: random
