"""Random exploration: the next configuration uniform in the joint box (the paper's baseline).

With a camera (cone or camera sensor), configurations whose predicted marker it cannot see are rejected.
"""

from __future__ import annotations

import numpy as np

from bodyschema.config import check_positive_int
from bodyschema.estimators import Estimator
from bodyschema.robots import Robot
from bodyschema.selectors import NoVisibleConfiguration, Selector

__all__ = ["RandomSelector"]


class RandomSelector(Selector):
    can_choose = True

    """Uniform in the box; ``max_tries`` batches of 256 draws before giving up under a camera."""

    def __init__(self, max_tries: int = 100):
        self.max_tries = check_positive_int(max_tries, "selector.max_tries")

    def choose(self, estimator: Estimator, robot: Robot, candidates: np.ndarray, rng: np.random.Generator) -> int:
        """A uniformly random candidate: recorded rows are then used in a random order."""
        return int(rng.integers(len(candidates)))

    def propose(self, estimator: Estimator, robot: Robot, rng: np.random.Generator) -> np.ndarray:
        if not robot.view_limited:
            return robot.sample_completed(rng, estimator.chain)
        # under a camera sensor (not a cone: that is a fixed rule of the setup), an estimate whose view
        # has failed LOST_AFTER times in a row, or that sees the marker nowhere, is lost, not the camera
        lost_allowed = robot.camera is None
        if lost_allowed and self.unseen_streak(estimator) >= self.LOST_AFTER:
            return self.lost_proposal(robot, rng)
        for _ in range(self.max_tries):
            thetas = robot.sample_completed(rng, estimator.chain, 256)
            seen = np.flatnonzero(robot.sees(estimator.chain, thetas))
            if seen.size:
                return thetas[seen[0]]
        if lost_allowed:
            return self.lost_proposal(robot, rng)
        raise NoVisibleConfiguration(
            f"random selector: no visible configuration in {256 * self.max_tries} draws; check the camera"
        )
