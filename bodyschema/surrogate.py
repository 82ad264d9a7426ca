"""Gaussian-process surrogate for Bayesian optimisation: Matérn-5/2 ARD kernel, constant mean.

Inputs live in the unit cube, outputs are standardised inside. Hyperparameters
(length scale per input, signal variance) maximise the log marginal likelihood
(L-BFGS-B, warm-started from the previous fit). Expected improvement of a
single point is compiled, since DIRECT-L calls it thousands of times per step.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from scipy.linalg import cho_factor, cho_solve
from scipy.optimize import minimize

__all__ = ["GaussianProcess", "expected_improvement"]

_SQRT5 = math.sqrt(5.0)
_JITTER = 1e-6  # nugget on the standardised outputs; the criterion is deterministic


def _matern52(XA: np.ndarray, XB: np.ndarray, length_scales: np.ndarray, signal_var: float) -> np.ndarray:
    diff = (XA[:, None, :] - XB[None, :, :]) / length_scales
    r = np.sqrt(np.sum(diff * diff, axis=2))
    return signal_var * (1.0 + _SQRT5 * r + 5.0 / 3.0 * r * r) * np.exp(-_SQRT5 * r)


@numba.njit(cache=True)
def _ei_one(u, X, alpha, K_inv, length_scales, signal_var, y_best):
    """Expected improvement (maximisation, standardised units) of the GP at u (d,)."""
    m = X.shape[0]
    k = np.empty(m)
    for i in range(m):
        acc = 0.0
        for d in range(u.shape[0]):
            t = (u[d] - X[i, d]) / length_scales[d]
            acc += t * t
        r = np.sqrt(acc)
        k[i] = signal_var * (1.0 + _SQRT5 * r + 5.0 / 3.0 * r * r) * np.exp(-_SQRT5 * r)
    mu = 0.0
    for i in range(m):
        mu += k[i] * alpha[i]
    var = signal_var
    for i in range(m):
        acc = 0.0
        for j in range(m):
            acc += K_inv[i, j] * k[j]
        var -= k[i] * acc
    if var <= 1e-18:
        return max(mu - y_best, 0.0)
    sigma = np.sqrt(var)
    z = (mu - y_best) / sigma
    cdf = 0.5 * math.erfc(-z / math.sqrt(2.0))
    pdf = math.exp(-0.5 * z * z) / math.sqrt(2.0 * math.pi)
    return (mu - y_best) * cdf + sigma * pdf


class GaussianProcess:
    """GP regression on inputs (m, d) in the unit cube.

    Parameters
    ----------
    length_scales : array (d,), optional — initial (or fixed) length scales
    signal_var : float — initial signal variance of the standardised outputs
    """

    def __init__(self, length_scales: np.ndarray | None = None, signal_var: float = 1.0):
        self.length_scales = length_scales
        self.signal_var = signal_var

    def _nll(self, log_params: np.ndarray, X: np.ndarray, y: np.ndarray) -> float:
        ls, sv = np.exp(log_params[:-1]), np.exp(log_params[-1])
        K = _matern52(X, X, ls, sv) + _JITTER * np.eye(len(X))
        try:
            c = cho_factor(K, lower=True)
        except np.linalg.LinAlgError:
            return 1e10
        alpha = cho_solve(c, y)
        return float(0.5 * y @ alpha + np.sum(np.log(np.diag(c[0]))))

    def fit(self, X: np.ndarray, y: np.ndarray, optimise: bool = True) -> GaussianProcess:
        """Condition on data; with ``optimise`` refit the hyperparameters by marginal likelihood."""
        X = np.asarray(X, dtype=float)
        y = np.asarray(y, dtype=float)
        self.y_mean_, self.y_std_ = float(y.mean()), float(y.std()) or 1.0
        ys = (y - self.y_mean_) / self.y_std_
        d = X.shape[1]
        ls = np.full(d, 0.3) if getattr(self, "length_scales_", None) is None else self.length_scales_
        if self.length_scales is not None and getattr(self, "length_scales_", None) is None:
            ls = np.asarray(self.length_scales, dtype=float)
        sv = getattr(self, "signal_var_", self.signal_var)
        if optimise:
            start = np.log(np.r_[ls, sv])
            bounds = [(math.log(0.02), math.log(10.0))] * d + [(math.log(0.05), math.log(20.0))]
            res = minimize(self._nll, start, args=(X, ys), method="L-BFGS-B", bounds=bounds,
                           options={"maxiter": 50})  # fmt: skip
            ls, sv = np.exp(res.x[:-1]), float(np.exp(res.x[-1]))
        self.length_scales_, self.signal_var_ = np.ascontiguousarray(ls), sv
        K = _matern52(X, X, ls, sv) + _JITTER * np.eye(len(X))
        self.X_ = np.ascontiguousarray(X)
        self.K_inv_ = np.ascontiguousarray(np.linalg.inv(K))
        self.alpha_ = self.K_inv_ @ ys
        return self

    def predict(self, Xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and standard deviation (m,) in the original output units."""
        k = _matern52(np.atleast_2d(Xs), self.X_, self.length_scales_, self.signal_var_)
        mu = k @ self.alpha_
        var = np.maximum(self.signal_var_ - np.einsum("ij,jk,ik->i", k, self.K_inv_, k), 0.0)
        return self.y_mean_ + self.y_std_ * mu, self.y_std_ * np.sqrt(var)

    def expected_improvement(self, u: np.ndarray, y_best: float) -> float:
        """EI of a maximisation at u (d,) over the best value ``y_best`` (original units)."""
        return self.y_std_ * _ei_one(u, self.X_, self.alpha_, self.K_inv_, self.length_scales_, self.signal_var_,
                                     (y_best - self.y_mean_) / self.y_std_)  # fmt: skip


def expected_improvement(mu: np.ndarray, sigma: np.ndarray, y_best: float) -> np.ndarray:
    """Closed form EI = (μ − f*) Φ(z) + σ φ(z), z = (μ − f*)/σ (maximisation), vectorised."""
    from scipy.stats import norm

    mu, sigma = np.asarray(mu, dtype=float), np.asarray(sigma, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = (mu - y_best) / sigma
        ei = (mu - y_best) * norm.cdf(z) + sigma * norm.pdf(z)
    return np.where(sigma > 0, ei, np.maximum(mu - y_best, 0.0))
