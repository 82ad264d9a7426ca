"""Plain stochastic gradient on the twist parameters: x ← x + η Hᵀ e, axes renormalised.

The textbook baseline beside Hersch's fixed-length steps; no covariance.
"""

from __future__ import annotations

import numpy as np

from bodyschema.body.kinematics import Chain, forward_and_jacobian
from bodyschema.estimators import Estimator
from bodyschema.observations import NoiseModel

__all__ = ["SGD"]


class SGD(Estimator):
    """Parameters: ``learning_rate`` η (1/m² scale: x changes by η Hᵀ e per sample); ``outlier_m``."""

    has_covariance = False
    any_sensor = False  # its steps are defined on 3-D position errors (metres)

    def __init__(self, learning_rate: float = 0.5, outlier_m: float = 0.5):
        if not learning_rate > 0:
            raise ValueError(f"estimator.learning_rate must be > 0, got {learning_rate}")
        self.learning_rate = learning_rate
        self.outlier_m = outlier_m

    def start(self, prior: Chain, prior_var: np.ndarray, noise: NoiseModel, sensor=None,
              rank_configurations=None) -> SGD:
        self.check_sensor(sensor, prior)
        self.noise_ = noise
        self.reference_ = np.array(prior.points)
        self.chain_ = prior.canonical(self.reference_)
        return self

    def update(self, theta: np.ndarray, y: np.ndarray) -> SGD:
        y_pred, H = forward_and_jacobian(self.chain_, theta)
        if not self._finite_observation(y, y_pred, H):
            return self
        e = y - y_pred
        if np.linalg.norm(e) <= self.outlier_m:
            x = self.chain_.params() + self.learning_rate * (H.T @ e)
            self._check_estimate(x)
            self.chain_ = self.chain_.with_params(x).canonical(self.reference_)
        return self

    @property
    def chain(self) -> Chain:
        return self.chain_
