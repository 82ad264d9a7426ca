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

__all__ = ["UKF", "sigma_weights", "ukf_update", "INNOVATION_AT"]

#: where the innovation is taken: the sigma points' weighted mean, or the prediction at the estimate
INNOVATION_AT = ("sigma_mean", "estimate")


def sigma_weights(p: int, alpha: float, beta: float, kappa: float) -> tuple[float, np.ndarray, np.ndarray]:
    """Scaled unscented transform: λ and the mean and covariance weights (2 p + 1,)."""
    lam = alpha**2 * (p + kappa) - p
    wm = np.full(2 * p + 1, 1.0 / (2.0 * (p + lam)))
    wc = wm.copy()
    wm[0] = lam / (p + lam)
    wc[0] = wm[0] + 1.0 - alpha**2 + beta
    return lam, wm, wc


def ukf_update(x, P, y, h, R, lam, wm, wc, U=None, innovation_at="sigma_mean"):
    """One unscented measurement update; ``h(X) -> Y`` maps sigma points (2k+1, p) to (2k+1, d).

    ``U`` (p, k), orthonormal columns, places the sigma points in that subspace only (k directions,
    the weights are those of k); None means all p coordinates. ``innovation_at``: ``sigma_mean``
    (the transform's mean, E[h(x)] under N(x, P), which includes ½ tr(∇²h P)) or ``estimate``
    (y − h(x), as the EKF; S and C are the transform's either way).
    Returns x_post (p,), P_post (p, p), innovation (d,), S (d, d), K (p, d).
    """
    if U is None:
        L = np.linalg.cholesky((x.size + lam) * P)
    else:  # the covariance's square root within span(U): spread sqrt(k + λ) instead of sqrt(p + λ)
        L = U @ np.linalg.cholesky((U.shape[1] + lam) * (U.T @ P @ U))
    X = np.vstack([x, x + L.T, x - L.T])
    Y = h(X)
    y_mean = wm @ Y
    dY = Y - y_mean
    dX = X - x
    S = (wc[:, None] * dY).T @ dY + R
    C = (wc[:, None] * dX).T @ dY
    K = np.linalg.solve(S, C.T).T
    innovation = y - (Y[0] if innovation_at == "estimate" else y_mean)  # Y[0] = h(x): X[0] is the mean
    x_post = x + K @ innovation
    P_post = P - K @ S @ K.T
    return x_post, 0.5 * (P_post + P_post.T), innovation, S, K


class UKF(ParameterFilter):
    """Parameters: ``alpha``, ``beta``, ``kappa`` of the scaled unscented transform, and
    ``sigma_space``: ``full`` (2p sigma points in all 6n+3 coordinates) or ``observable`` (in the
    4n+3 observable ones only: the kinematics does not change along the others, and the spread
    √(k+λ) is smaller).

    The default α = 1e-3, β = 2 keeps the sigma points within α√k standard deviations of the mean;
    α = 1, β = 0, κ = 0 (λ = 0: equal positive weights 1/(2k)) puts them √k ≈ 5 sd out, where the
    axes mean nothing: measured 32° final error in fig5_real, against 3.5° with the default.
    """

    def __init__(self, alpha: float = 1e-3, beta: float = 2.0, kappa: float = 0.0, sigma_space: str = "full",
                 innovation_at: str = "estimate"):
        if sigma_space not in ("full", "observable"):
            raise ValueError(f"estimator.sigma_space must be 'full' or 'observable', got {sigma_space!r}")
        if innovation_at not in INNOVATION_AT:
            raise ValueError(f"estimator.innovation_at must be one of {', '.join(INNOVATION_AT)}, got {innovation_at!r}")
        self.innovation_at = innovation_at
        self.alpha = alpha
        self.beta = beta
        self.kappa = kappa
        self.sigma_space = sigma_space

    def start(self, prior, prior_var, noise, sensor=None, rank_configurations=None) -> UKF:
        super().start(prior, prior_var, noise, sensor)
        k = self.x.size if self.sigma_space == "full" else self.chain_.layout.reduced_size
        self.lam_, self.wm_, self.wc_ = sigma_weights(k, self.alpha, self.beta, self.kappa)
        if not k + self.lam_ > 0:
            raise ValueError(f"estimator: k + lambda must be > 0, got {k + self.lam_}")
        return self

    def measurement_update(self, theta: np.ndarray, y: np.ndarray):
        rows = self._observed(y)
        if rows is None:
            return None
        U = self.chain_.observable_basis() if self.sigma_space == "observable" else None
        sensor, model = self.sensor, self.chain_
        # only the entries of the markers seen; every entry (the usual case) untouched: with α = 1e-3 the
        # weights are ~1e6 and even a copy's memory order moves the result in its tenth digit
        seen = slice(None) if rows.all() else rows
        R = self.R if rows.all() else self.R[np.ix_(rows, rows)]
        if sensor.linear:
            return ukf_update(self.x, self.P, y[seen], lambda X: sensor.predict_params(model, X, theta)[:, seen], R,
                              self.lam_, self.wm_, self.wc_, U, self.innovation_at)  # fmt: skip
        # a rotation is averaged in the chart centred at the mean's prediction: residuals from it
        z0 = sensor.predict(model, theta)
        return ukf_update(self.x, self.P, sensor.residual(y, z0)[seen],
                          lambda X: sensor.residual(sensor.predict_params(model, X, theta), z0)[:, seen], R, self.lam_,
                          self.wm_, self.wc_, U, self.innovation_at)  # fmt: skip
