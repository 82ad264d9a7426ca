"""Online estimators of the body schema, sharing one small interface.

An estimator is built from its hyperparameters (stored unchanged), then::

    est.start(prior_chain, prior_var, noise)   # -> self
    est.update(theta, y)                       # -> self, one observation
    est.chain                                  # current estimate (Chain)
    est.covariance                             # (p, p) or None if it keeps none
    est.predict(theta)                         # marker position(s)

A new estimator is one module here plus one file in ``conf/estimator/`` whose
``_target_`` names its class.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from bodyschema.kinematics import Chain
from bodyschema.observations import NoiseModel

__all__ = ["Estimator"]


class Estimator(ABC):
    """Base class: learned state ends in ``_`` and exists after :meth:`start`."""

    #: whether :attr:`covariance` is available (active selectors need it)
    has_covariance: bool = False

    @abstractmethod
    def start(self, prior: Chain, prior_var: np.ndarray, noise: NoiseModel) -> "Estimator":
        """Reset to the prior estimate ``prior`` with diagonal variance ``prior_var`` (p,)."""

    @abstractmethod
    def update(self, theta: np.ndarray, y: np.ndarray) -> "Estimator":
        """Learn from one observation: configuration (n,) radians, marker position (3,) metres."""

    @property
    @abstractmethod
    def chain(self) -> Chain:
        """Current estimate of the kinematic chain."""

    @property
    def covariance(self) -> np.ndarray | None:
        """Posterior covariance (p, p) of the flat parameters, or None."""
        return None

    @property
    def measurement_cov(self) -> np.ndarray:
        """Measurement covariance R (3, 3) the estimator assumes, from the noise given to :meth:`start`."""
        return self.noise_.measurement_var_m2 * np.eye(3)

    def predict(self, theta: np.ndarray) -> np.ndarray:
        """Predicted marker position, shape (3,) or (m, 3)."""
        return self.chain.forward(theta)
