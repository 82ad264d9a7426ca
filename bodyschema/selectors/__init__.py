"""Selectors choose the next configuration to observe, sharing one interface::

    theta = selector.propose(estimator, robot, rng)   # (n,) radians, within robot limits

``robot`` is what the learner knows: names, limits, the camera (if any) and its
current guess of the chain. A new selector is one module here plus one file in
``conf/selector/`` whose ``_target_`` names its class.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from bodyschema import criteria
from bodyschema.estimators import Estimator
from bodyschema.robots import Robot

__all__ = ["Selector", "ActiveSelector", "NoVisibleConfiguration"]


class NoVisibleConfiguration(RuntimeError):
    """No candidate configuration puts the marker inside the camera's field of view."""


class Selector(ABC):
    #: whether the selector needs the estimator's covariance
    needs_covariance: bool = False
    #: whether the selector can choose among a finite set of recorded rows (:meth:`choose`)
    can_choose: bool = False

    @abstractmethod
    def propose(self, estimator: Estimator, robot: Robot, rng: np.random.Generator) -> np.ndarray:
        """Next configuration (n,) radians within ``robot.lower``/``robot.upper``."""

    def choose(self, estimator: Estimator, robot: Robot, candidates: np.ndarray, rng: np.random.Generator) -> int:
        """Index of the next of a finite set of ``candidates`` (m, n), e.g. the rows of a recorded data set."""
        raise ValueError(
            f"selector {type(self).__name__} searches the continuous joint box and cannot choose among "
            "recorded rows; use selector=pool or selector=random"
        )


class ActiveSelector(Selector):
    """A selector that maximises a design criterion of the estimator's covariance (docs/selection.md).

    Parameters
    ----------
    criterion : str
        Name of a module in :mod:`bodyschema.criteria` (``a_opt``, ``a_opt_weighted``, ``v_opt``, ``d_opt``).
    criterion_params : dict, optional
        Keyword arguments of that criterion (e.g. ``length_scale_m``, ``n_reference``).
    """

    needs_covariance = True

    def __init__(self, criterion: str = "a_opt", criterion_params: dict | None = None):
        self.criterion = criterion
        self.criterion_params = criterion_params
        self.criterion_ = criteria.get(criterion, **(criterion_params or {}))

    def prepared(self, estimator: Estimator, robot: Robot, rng: np.random.Generator) -> criteria.Prepared:
        """The criterion at the estimator's current estimate and covariance."""
        if estimator.covariance is None:
            raise ValueError(f"selector criterion '{self.criterion}' needs an estimator with a covariance")
        return self.criterion_.prepare(estimator.chain, estimator.covariance, estimator.measurement_cov, robot, rng)

    def ensure_visible(self, theta: np.ndarray, estimator: Estimator, robot: Robot, rng: np.random.Generator):
        """``theta`` if the camera or sensor sees its predicted marker, else a visible random configuration.

        A search whose every evaluation was out of view (all gains zero) must not propose
        an invisible configuration; the fallback is counted in ``n_fallbacks_``. So is a repeat: under a
        camera, the same proposal from an unchanged estimate means the last one was not seen (the
        truth's marker was outside the image where the estimate's was inside) and would not be again.
        """
        if not robot.view_limited:
            return theta
        key = estimator.chain.params().tobytes()
        repeat = key == getattr(self, "last_estimate_", None) and np.array_equal(theta, self.last_theta_)
        if repeat or not robot.sees(estimator.chain, theta):
            from bodyschema.selectors.random import RandomSelector

            self.n_fallbacks_ = getattr(self, "n_fallbacks_", 0) + 1
            theta = RandomSelector().propose(estimator, robot, rng)
        self.last_estimate_, self.last_theta_ = key, theta
        return theta
