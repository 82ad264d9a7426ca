"""Drive body-schema learning from your own robot loop (ask/tell), save it and continue later.

A simulated arm and tracker stand in for the real ones: replace ``world.observe(theta)`` by
"move the arm to theta, measure the marker". Run: ``python examples/learner_loop.py``.
"""

import tempfile
from pathlib import Path

import bodyschema  # noqa: F401  first, before numpy: the numeric kernels every run pins (bodyschema.numerics)

# isort: split
import numpy as np

from bodyschema import Learner, metrics, robots
from bodyschema.observations import NoiseModel, SimulatedWorld

truth = robots.load("baltazar")  # stands in for the real arm
prior = truth.with_chain(robots.perturb(truth.chain, np.random.default_rng(0), np.radians(10), 0.03))
world = SimulatedWorld(truth, NoiseModel(1e-4), np.random.default_rng(1))  # tracker noise sigma = 1 cm

learner = Learner(prior, estimator="rls", selector="direct", noise_var_m2=1e-4, seed=0)
before = metrics.relative_orientation_error_deg(truth.chain, learner.robot.chain)
for _ in range(60):
    theta = learner.suggest()  # the next configuration, within the joint limits
    y = world.observe(theta)  # move the arm there and measure the marker: (3,) metres
    learner.observe(theta, y)

with tempfile.TemporaryDirectory() as tmp:
    path = Path(tmp) / "model.yaml"
    learner.save(path)  # the learned robot (a robot file) plus the learner's state
    learner = Learner.load(path)  # ... later: continue exactly where it stopped
for _ in range(40):
    theta = learner.suggest()
    learner.observe(theta, world.observe(theta))

after = metrics.relative_orientation_error_deg(truth.chain, learner.robot.chain)
print(f"relative orientation error: {before:.2f} deg before, {after:.2f} deg after "
      f"{learner.n_observations_} observations")
print("marker at theta = 0:", np.round(learner.predict(np.zeros(truth.n_joints)), 4), "m")
