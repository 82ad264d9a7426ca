"""Batch MAP estimate by Levenberg–Marquardt over all observations so far: the offline reference.

What calibration toolboxes run: minimise the whitened residuals of every
observation plus the prior as a Gaussian penalty (which also pins the
unobservable directions), with scipy's ``least_squares`` and the analytic
Jacobian, refitted every ``refit_every`` observations from the last solution.
The covariance is the Gauss–Newton approximation at the solution,
(P0⁻¹ + Σ Hᵀ R⁻¹ H)⁻¹, so the active selectors can use it too.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from bodyschema.config import check_positive_int
from bodyschema.estimators import Estimator, repair_covariance
from bodyschema.kinematics import Chain, canonicalize, chain_from_params, forward_and_jacobian
from bodyschema.observations import NoiseModel

__all__ = ["BatchMAP"]


class BatchMAP(Estimator):
    """Parameters: ``refit_every`` observations between fits; ``max_nfev`` per fit; ``tol`` (x, f and g)."""

    has_covariance = True

    def __init__(self, refit_every: int = 10, max_nfev: int = 50, tol: float = 1e-10):
        self.refit_every = check_positive_int(refit_every, "estimator.refit_every")
        self.max_nfev = check_positive_int(max_nfev, "estimator.max_nfev")
        self.tol = tol

    def start(self, prior: Chain, prior_var: np.ndarray, noise: NoiseModel) -> BatchMAP:
        self.noise_ = noise
        self.x_prior_ = prior.params()
        self.prior_sd_ = np.sqrt(np.asarray(prior_var, dtype=float))
        self.x_ = self.x_prior_.copy()
        self.thetas_: list[np.ndarray] = []
        self.ys_: list[np.ndarray] = []
        self.P_ = np.diag(np.asarray(prior_var, dtype=float))
        self.reference_ = np.array(prior.points)
        self.n_fits_ = 0
        return self

    def _residuals(self, x, thetas, ys, sigma):
        y_pred, _ = forward_and_jacobian(chain_from_params(x), thetas)
        return np.concatenate([((ys - y_pred) / sigma).ravel(), (x - self.x_prior_) / self.prior_sd_])

    def _jacobian(self, x, thetas, ys, sigma):
        _, H = forward_and_jacobian(chain_from_params(x), thetas)
        return np.vstack([-H.reshape(-1, x.size) / sigma, np.diag(1.0 / self.prior_sd_)])

    def fit(self) -> BatchMAP:
        """Refit on every observation so far (warm-started from the last solution)."""
        thetas, ys = np.array(self.thetas_), np.array(self.ys_)
        sigma = np.sqrt(self.noise_.measurement_var_m2)
        res = least_squares(self._residuals, self.x_, jac=self._jacobian, args=(thetas, ys, sigma), method="lm",
                            xtol=self.tol, ftol=self.tol, gtol=self.tol, max_nfev=self.max_nfev)  # fmt: skip
        self._check_estimate(res.x)
        self.x_ = res.x
        J = res.jac
        # Gauss-Newton covariance of the whitened problem (the prior rows keep JᵀJ invertible)
        self.P_, repaired = repair_covariance(np.linalg.inv(J.T @ J))
        self.n_repairs_ += repaired
        self.n_fits_ += 1
        return self

    def update(self, theta: np.ndarray, y: np.ndarray) -> BatchMAP:
        if not self._finite_observation(np.asarray(y, dtype=float)):
            return self
        self.thetas_.append(np.asarray(theta, dtype=float))
        self.ys_.append(np.asarray(y, dtype=float))
        if len(self.ys_) % self.refit_every == 0:
            self.fit()
        return self

    def residual_m(self) -> np.ndarray:
        """Distances ‖y_k − h(x̂, θ_k)‖ (m,) on the observations so far."""
        return np.linalg.norm(np.array(self.ys_) - self.chain.forward(np.array(self.thetas_)), axis=1)

    @property
    def chain(self) -> Chain:
        return canonicalize(chain_from_params(self.x_), self.reference_)

    @property
    def covariance(self) -> np.ndarray:
        return self.P_
