"""Exhaustive search of a finite candidate pool with a design criterion, in one compiled call.

In simulation the pool is ``n_candidates`` configurations drawn afresh each step
from the run's random stream; on recorded data it is the rows not yet used
(:meth:`PoolSelector.choose`).
"""

from __future__ import annotations

import numpy as np

from bodyschema.config import check_positive_int
from bodyschema.estimators import Estimator
from bodyschema.robots import Robot
from bodyschema.selectors import ActiveSelector, NoVisibleConfiguration

__all__ = ["PoolSelector"]


class PoolSelector(ActiveSelector):
    can_choose = True

    def __init__(self, criterion: str = "a_opt", criterion_params: dict | None = None, n_candidates: int = 10_000,
                 posterior_samples: int = 0, handover_sd: float = 0.05):  # fmt: skip
        super().__init__(criterion, criterion_params, posterior_samples, handover_sd)
        self.n_candidates = check_positive_int(n_candidates, "selector.n_candidates")

    def choose(self, estimator: Estimator, robot: Robot, candidates: np.ndarray, rng: np.random.Generator) -> int:
        """Index of the best of ``candidates`` (m, n); invisible candidates are never chosen."""
        gains = self.prepared(estimator, robot, rng).gains(candidates)
        usable = np.isfinite(gains)  # a failed evaluation is never chosen, not even over no gain at all
        if robot.view_limited:
            visible = robot.sees(estimator.chain, candidates)
            if not visible.any():
                raise NoVisibleConfiguration("pool selector: no candidate is visible to the camera")
            usable &= visible
        return int(np.argmax(np.where(usable, gains, -np.inf)))

    def propose(self, estimator: Estimator, robot: Robot, rng: np.random.Generator) -> np.ndarray:
        candidates = robot.sample_completed(rng, estimator.chain, self.n_candidates)
        return candidates[self.choose(estimator, robot, candidates, rng)]
