"""Random exploration: the next configuration uniform in the joint box (the paper's baseline)."""

from __future__ import annotations

import numpy as np

from bodyschema.estimators import Estimator
from bodyschema.robots import Robot
from bodyschema.selectors import Selector

__all__ = ["RandomSelector"]


class RandomSelector(Selector):
    def propose(self, estimator: Estimator, robot: Robot, rng: np.random.Generator) -> np.ndarray:
        return robot.sample(rng)
