"""DIRECT-L global search of the criterion over the joint box (the paper's selector).

nlopt runs on the box mapped to the unit cube with an exact evaluation budget.
Two nlopt pitfalls are handled here: its objective argument is a view of an
internal buffer (copied before use), and a non-finite objective aborts nlopt 2.11
(mapped to the worst value, zero gain).
"""

from __future__ import annotations

from bodyschema.config import check_positive_int

import nlopt
import numpy as np

from bodyschema.estimators import Estimator
from bodyschema.robots import Robot
from bodyschema.selectors import ActiveSelector

__all__ = ["DirectSelector", "ALGORITHMS"]

ALGORITHMS = (
    "GN_DIRECT", "GN_DIRECT_L", "GN_DIRECT_L_RAND", "GN_DIRECT_NOSCAL", "GN_DIRECT_L_NOSCAL",
    "GN_DIRECT_L_RAND_NOSCAL", "GN_ORIG_DIRECT", "GN_ORIG_DIRECT_L",
)  # fmt: skip


def maximise_in_box(objective, lower: np.ndarray, upper: np.ndarray, max_evals: int, algorithm: str, seed: int):
    """Maximise ``objective(theta) -> float`` over the box with an nlopt DIRECT variant.

    Exactly ``max_evals`` evaluations are spent (nlopt is stopped at the budget).
    Returns the best configuration (n,) and its value.
    """
    n = lower.size
    span = upper - lower
    best = {"theta": lower + 0.5 * span, "value": -np.inf, "evals": 0}

    def f(u, grad):
        if best["evals"] >= max_evals:
            raise nlopt.ForcedStop
        best["evals"] += 1
        theta = lower + np.array(u) * span  # np.array copies nlopt's buffer
        value = objective(theta)
        if not np.isfinite(value):
            value = 0.0
        if value > best["value"]:
            best["theta"], best["value"] = theta, value
        return -value

    if "RAND" in algorithm:
        nlopt.srand(seed)
    opt = nlopt.opt(getattr(nlopt, algorithm), n)
    opt.set_lower_bounds(np.zeros(n))
    opt.set_upper_bounds(np.ones(n))
    opt.set_min_objective(f)
    opt.set_maxeval(max_evals)
    try:
        opt.optimize(np.full(n, 0.5))
    except (nlopt.ForcedStop, nlopt.RoundoffLimited):
        pass  # the tracked best is the answer
    return best["theta"], best["value"], best["evals"]


class DirectSelector(ActiveSelector):
    """Parameters: criterion, criterion_params (see ActiveSelector); ``max_evals`` criterion
    evaluations per selection; ``algorithm`` an nlopt DIRECT variant (default ``GN_DIRECT_L``)."""

    def __init__(
        self,
        criterion: str = "a_opt",
        criterion_params: dict | None = None,
        max_evals: int = 1000,
        algorithm: str = "GN_DIRECT_L",
    ):
        super().__init__(criterion, criterion_params)
        if algorithm not in ALGORITHMS:
            raise ValueError(f"selector.algorithm '{algorithm}' is not one of {', '.join(ALGORITHMS)}")
        self.max_evals = check_positive_int(max_evals, "selector.max_evals")
        self.algorithm = algorithm

    def propose(self, estimator: Estimator, robot: Robot, rng: np.random.Generator) -> np.ndarray:
        prepared = self.prepared(estimator, robot, rng)
        seed = int(rng.integers(2**31 - 1))
        theta, _, self.last_evals_ = maximise_in_box(
            prepared.gain, robot.lower, robot.upper, self.max_evals, self.algorithm, seed
        )
        return self.ensure_visible(theta, estimator, robot, rng)
