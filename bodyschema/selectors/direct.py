"""DIRECT-L global search of the criterion over the joint box (the paper's selector).

nlopt runs on the box mapped to the unit cube with an exact evaluation budget.
The map is ``linear`` by default (the paper's), θ = lower + span·u, or ``cosine``,
θ = lower + span·(1 − cos πu)/2. The configurations of largest one-step gain sit
near the joint limits, while DIRECT samples rectangle centres (its first
trisection tries 1/6, 1/2 and 5/6 of each side); the cosine map puts those at 7 %,
50 % and 93 % of the range, so the search reaches the faces sooner and finds
better one-step gains. It is not the default because it learns worse where the
linearisation is poor: see the README (box maps).
Two nlopt pitfalls are handled here: its objective argument is a view of an
internal buffer (never kept: each box map computes θ into a new array), and a
non-finite objective aborts nlopt 2.11 (mapped to the worst value, zero gain).
"""

from __future__ import annotations

import math

import nlopt
import numpy as np

from bodyschema.config import check_positive_int
from bodyschema.estimators import Estimator
from bodyschema.motion import trapezoid_reach_rad, trapezoid_time_s
from bodyschema.robots import Robot
from bodyschema.selectors import ActiveSelector

__all__ = ["DirectSelector", "maximise_in_box", "ALGORITHMS", "BOX_MAPS"]

ALGORITHMS = (
    "GN_DIRECT", "GN_DIRECT_L", "GN_DIRECT_L_RAND", "GN_DIRECT_NOSCAL", "GN_DIRECT_L_NOSCAL",
    "GN_DIRECT_L_RAND_NOSCAL", "GN_ORIG_DIRECT", "GN_ORIG_DIRECT_L",
)  # fmt: skip


BOX_MAPS = ("cosine", "linear")


def maximise_in_box(objective, lower: np.ndarray, upper: np.ndarray, max_evals: int, algorithm: str, seed: int,
                    box_map: str = "linear"):  # fmt: skip
    """Maximise ``objective(theta) -> float`` over the box with an nlopt DIRECT variant.

    ``box_map`` maps nlopt's unit cube to the box (``linear`` or ``cosine``, see the module).
    Exactly ``max_evals`` evaluations are spent (nlopt is stopped at the budget).
    Returns the best configuration (n,), its value and the evaluations spent.
    """
    n = lower.size
    span = upper - lower
    best_theta, best_value, evals = None, -np.inf, 0  # the first evaluation always replaces it (values are finite)
    cosine = box_map == "cosine"
    middle, half = lower + 0.5 * span, 0.5 * span

    def f(u, grad):  # called once per evaluation (about 5 µs of Python around the compiled criterion): kept lean
        nonlocal best_theta, best_value, evals
        if evals >= max_evals:
            raise nlopt.ForcedStop
        evals += 1
        theta = middle - half * np.cos(np.pi * u) if cosine else lower + u * span
        value = objective(theta)
        if not math.isfinite(value):
            value = 0.0
        if value > best_value:
            best_theta, best_value = theta, value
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
    return best_theta, best_value, evals


class DirectSelector(ActiveSelector):
    """Parameters: criterion, criterion_params (see ActiveSelector); ``max_evals`` criterion
    evaluations per selection; ``algorithm`` an nlopt DIRECT variant (default ``GN_DIRECT_L``);
    ``box_map`` how the unit cube maps to the joint box (``linear``, default, or ``cosine``);
    ``per_second``: maximise the information per second of robot time, gain(θ) / (move from where the
    robot is + settle + measure) (:mod:`bodyschema.motion`), instead of per observation; ``travel_scales``:
    with ``per_second``, the search is split over this many boxes of what the robot reaches in a move of
    T, T/2, T/4, ... (T: the move to the box's farthest corner), ``max_evals`` shared among them, so that
    DIRECT-L resolves the short moves near where the robot is (1: the whole box only)."""

    def __init__(
        self,
        criterion: str = "a_opt",
        criterion_params: dict | None = None,
        max_evals: int = 1000,
        algorithm: str = "GN_DIRECT_L",
        box_map: str = "linear",
        per_second: bool = False,
        travel_scales: int = 1,
        posterior_samples: int = 0,
        handover_sd: float = 0.05,
    ):
        super().__init__(criterion, criterion_params, posterior_samples, handover_sd)
        self.per_second = bool(per_second)
        self.travel_scales = check_positive_int(travel_scales, "selector.travel_scales")
        if self.travel_scales > 1 and not self.per_second:
            raise ValueError(f"selector.travel_scales={travel_scales} splits the search of the gain per second of "
                             "robot time: it needs selector.per_second=true")  # fmt: skip
        if algorithm not in ALGORITHMS:
            raise ValueError(f"selector.algorithm '{algorithm}' is not one of {', '.join(ALGORITHMS)}")
        if box_map not in BOX_MAPS:
            raise ValueError(f"selector.box_map '{box_map}' is not one of {', '.join(BOX_MAPS)}")
        self.box_map = box_map
        self.max_evals = check_positive_int(max_evals, "selector.max_evals")
        self.algorithm = algorithm

    def _where(self, robot: Robot) -> np.ndarray:
        """Where the robot is when the next move starts: ``at_``, or its home before the first move."""
        return robot.home if self.at_ is None else self.at_

    def objective(self, prepared, robot: Robot):
        """What the search maximises over configurations θ (n,): the gain, or with ``per_second`` the gain
        per second of robot time from where the robot is (``at_``; its home before the first move)."""
        if not self.per_second:
            return prepared.gain
        if robot.motion is None:
            raise ValueError("selector.per_second needs the robot's motion limits (robot.max_velocity, ...)")
        start = self._where(robot)
        step_time_s = robot.motion.step_time_s
        return lambda theta: prepared.gain(theta) / step_time_s(start, theta)

    def search(self, objective, robot: Robot, entries, seed: int):
        """Maximise ``objective`` over the joint box's ``entries`` (an index into θ): the whole box, or with
        ``per_second`` and ``travel_scales`` > 1 the boxes reachable from where the robot is in shorter and
        shorter moves. Returns the best point and the evaluations spent."""
        lower, upper = robot.lower[entries], robot.upper[entries]
        if self.travel_scales == 1:  # (above 1 only with per_second: refused otherwise)
            best, _, evals = maximise_in_box(objective, lower, upper, self.max_evals, self.algorithm, seed, self.box_map)
            return best, evals
        start = np.clip(self._where(robot)[entries], lower, upper)
        v, a = robot.motion.max_velocity[entries], robot.motion.max_acceleration[entries]
        longest = trapezoid_time_s(np.maximum(upper - start, start - lower), v, a).max()
        shares = np.full(self.travel_scales, self.max_evals // self.travel_scales)
        shares[: self.max_evals % self.travel_scales] += 1
        best, best_value, spent = None, -np.inf, 0
        for k, share in enumerate(shares):
            reach = trapezoid_reach_rad(longest * 0.5**k, v, a)
            lo, hi = np.maximum(lower, start - reach), np.minimum(upper, start + reach)
            theta, value, evals = maximise_in_box(objective, lo, hi, int(share), self.algorithm, seed, self.box_map)
            spent += evals
            if value > best_value:
                best, best_value = theta, value
        return best, spent

    def propose(self, estimator: Estimator, robot: Robot, rng: np.random.Generator) -> np.ndarray:
        prepared = self.prepared(estimator, robot, rng)
        objective = self.objective(prepared, robot)
        seed = int(rng.integers(2**31 - 1))
        if robot.servo is None:
            theta, self.last_evals_ = self.search(objective, robot, slice(None), seed)
            return self.ensure_visible(theta, estimator, robot, rng)
        # a servoing head: search the other coordinates, each candidate's head where the servo would take it
        free, model = robot.free_joints, estimator.chain
        tree = robot.servo_tree(model)

        def gain(values):
            return objective(robot.complete(model, robot.embed(values), tree))

        best, self.last_evals_ = self.search(gain, robot, free, seed)
        return self.ensure_visible(robot.complete(model, robot.embed(best), tree), estimator, robot, rng)
