"""Unscented Kalman filter on the chain parameters (no dynamics), the paper's proposed next step.

Sigma points are spread around the canonicalised mean along the columns of a
Cholesky factor of (p + λ) P, pushed through the nonlinear kinematics (one
compiled call for all of them), and the mean, innovation covariance and
cross-covariance are taken from them instead of a linearisation. Same R and
stabilising noise Q as the RLS filter.
"""

from __future__ import annotations

import numpy as np

from bodyschema.estimators import ParameterFilter
from bodyschema.kinematics import forward_many

__all__ = ["UKF", "sigma_weights", "ukf_update"]


def sigma_weights(p: int, alpha: float, beta: float, kappa: float) -> tuple[float, np.ndarray, np.ndarray]:
    """Scaled unscented transform: λ and the mean and covariance weights (2 p + 1,)."""
    lam = alpha**2 * (p + kappa) - p
    wm = np.full(2 * p + 1, 1.0 / (2.0 * (p + lam)))
    wc = wm.copy()
    wm[0] = lam / (p + lam)
    wc[0] = wm[0] + 1.0 - alpha**2 + beta
    return lam, wm, wc


def ukf_update(x, P, y, h, R, lam, wm, wc):
    """One unscented measurement update; ``h(X) -> Y`` maps sigma points (2p+1, p) to (2p+1, d).

    Returns x_post (p,), P_post (p, p), innovation (d,), S (d, d), K (p, d).
    """
    p = x.size
    L = np.linalg.cholesky((p + lam) * P)
    X = np.vstack([x, x + L.T, x - L.T])
    Y = h(X)
    y_mean = wm @ Y
    dY = Y - y_mean
    dX = X - x
    S = (wc[:, None] * dY).T @ dY + R
    C = (wc[:, None] * dX).T @ dY
    K = np.linalg.solve(S, C.T).T
    innovation = y - y_mean
    x_post = x + K @ innovation
    P_post = P - K @ S @ K.T
    return x_post, 0.5 * (P_post + P_post.T), innovation, S, K


class UKF(ParameterFilter):
    """Parameters: ``alpha``, ``beta``, ``kappa`` of the scaled unscented transform.

    The defaults (α = 1, β = 0, κ = 0) give λ = 0: equal positive weights 1/(2p)
    and no central point, which keeps P⁺ positive semi-definite.
    """

    def __init__(self, alpha: float = 1.0, beta: float = 0.0, kappa: float = 0.0):
        self.alpha = alpha
        self.beta = beta
        self.kappa = kappa

    def start(self, prior, prior_var, noise) -> UKF:
        super().start(prior, prior_var, noise)
        self.lam_, self.wm_, self.wc_ = sigma_weights(self.x.size, self.alpha, self.beta, self.kappa)
        if not self.x.size + self.lam_ > 0:
            raise ValueError(f"estimator: p + lambda must be > 0, got {self.x.size + self.lam_}")
        return self

    def measurement_update(self, theta: np.ndarray, y: np.ndarray):
        if not self._finite_observation(y):
            return None
        return ukf_update(self.x, self.P, y, lambda X: forward_many(X, theta), self.R, self.lam_, self.wm_, self.wc_)
