"""Bayesian optimisation of the criterion: GP surrogate, expected improvement maximised by DIRECT-L.

The paper tried this selector and judged it not worth its cost; it is here to
measure that. ``max_evals`` criterion evaluations per selection: ``n_initial``
Latin-hypercube points, then one EI-chosen point per iteration. Hyperparameters
are refitted every ``refit_every`` points and warm-started between selections.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import qmc

from bodyschema.config import check_positive_int
from bodyschema.estimators import Estimator
from bodyschema.robots import Robot
from bodyschema.selectors import ActiveSelector
from bodyschema.selectors.direct import maximise_in_box
from bodyschema.surrogate import GaussianProcess

__all__ = ["BayesOptSelector"]


class BayesOptSelector(ActiveSelector):
    def __init__(
        self,
        criterion: str = "a_opt",
        criterion_params: dict | None = None,
        max_evals: int = 60,
        n_initial: int = 30,
        ei_max_evals: int = 300,
        refit_every: int = 10,
        posterior_samples: int = 0,
        handover_sd: float = 0.05,
    ):
        super().__init__(criterion, criterion_params, posterior_samples, handover_sd)
        self.max_evals = check_positive_int(max_evals, "selector.max_evals")
        self.n_initial = check_positive_int(n_initial, "selector.n_initial")
        self.ei_max_evals = check_positive_int(ei_max_evals, "selector.ei_max_evals")
        self.refit_every = check_positive_int(refit_every, "selector.refit_every")
        if n_initial > max_evals:
            raise ValueError(f"selector.n_initial ({n_initial}) must not exceed selector.max_evals ({max_evals})")
        self.gp_ = GaussianProcess()

    def propose(self, estimator: Estimator, robot: Robot, rng: np.random.Generator) -> np.ndarray:
        prepared = self.prepared(estimator, robot, rng)
        # the coordinates it chooses: all, or with a servoing head the others (the head where the servo
        # would take it, as the estimate predicts)
        free, model = robot.free_joints, estimator.chain
        n = free.size
        lower, span = robot.lower[free], robot.upper[free] - robot.lower[free]
        tree = robot.servo_tree(model) if robot.servo is not None else None

        def configuration(u):
            return robot.complete(model, robot.embed(lower + u * span), tree)

        def gain(u):
            value = prepared.gain(configuration(u))
            return value if np.isfinite(value) else 0.0

        U = qmc.LatinHypercube(d=n, seed=rng).random(self.n_initial)
        values = [gain(u) for u in U]
        U = list(U)
        for k in range(self.max_evals - self.n_initial):
            self.gp_.fit(np.array(U), np.array(values), optimise=(k % self.refit_every == 0))
            best = max(values)
            u_next, _, _ = maximise_in_box(
                lambda u: self.gp_.expected_improvement(u, best), np.zeros(n), np.ones(n),
                self.ei_max_evals, "GN_DIRECT_L", 0,
            )  # fmt: skip
            U.append(u_next)
            values.append(gain(u_next))
        return self.ensure_visible(configuration(U[int(np.argmax(values))]), estimator, robot, rng)
