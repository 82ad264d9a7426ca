"""Recursive least squares / EKF parameter filter (SPEC §2; the paper's Eqs. 2-4, fixed).

The state is the flat parameter vector of the chain; there are no dynamics
beyond the stabilising noise ``Q = σ_Q² I`` added after every update.
"""

from __future__ import annotations

import numpy as np

from bodyschema.estimators import Estimator, repair_covariance
from bodyschema.kinematics import Chain, canonicalize, chain_from_params, forward_and_jacobian
from bodyschema.observations import NoiseModel

__all__ = ["RLS", "rls_update"]


def rls_update(
    x: np.ndarray, P: np.ndarray, y: np.ndarray, y_pred: np.ndarray, H: np.ndarray, R: np.ndarray
):
    """One measurement update with the nonlinear innovation.

    Parameters
    ----------
    x : (p,) prior mean; P : (p, p) prior covariance
    y : (d,) measurement; y_pred : (d,) h(x, θ); H : (d, p) Jacobian of h at x
    R : (d, d) measurement covariance

    Returns
    -------
    x_post (p,), P_post (p, p), innovation (d,), S (d, d), K (p, d)
    """
    innovation = y - y_pred
    PHt = P @ H.T
    S = H @ PHt + R
    K = np.linalg.solve(S, PHt.T).T  # S is symmetric: K = P Hᵀ S⁻¹
    x_post = x + K @ innovation
    # Joseph form: stays symmetric positive semi-definite under round-off, unlike (I - KH) P.
    IKH = np.eye(x.size) - K @ H
    P_post = IKH @ P @ IKH.T + K @ R @ K.T
    P_post = 0.5 * (P_post + P_post.T)
    return x_post, P_post, innovation, S, K


class RLS(Estimator):
    """Extended-Kalman-style recursive least squares on the twist parameters.

    Parameters
    ----------
    canonical : bool
        Canonicalise the chain after every update (unit axes, axis points nearest
        the prior's), so that the unobservable directions never drift.

    Attributes (after :meth:`start`, filterpy names)
    ------------------------------------------------
    x : (p,) mean; P : (p, p) covariance; R : (3, 3); Q : scalar σ_Q²;
    K : (p, 3) last gain; y : (3,) last innovation; S : (3, 3) last innovation covariance.
    """

    has_covariance = True

    def __init__(self, canonical: bool = True):
        self.canonical = canonical

    def start(self, prior: Chain, prior_var: np.ndarray, noise: NoiseModel) -> "RLS":
        prior_var = np.asarray(prior_var, dtype=float)
        if prior_var.shape != (prior.n_params,):
            raise ValueError(f"prior_var has shape {prior_var.shape}, expected ({prior.n_params},)")
        self.noise_ = noise
        self.reference_ = np.array(prior.points)
        self.chain_ = canonicalize(prior, self.reference_) if self.canonical else prior
        self.x = self.chain_.params()
        self.P = np.diag(prior_var)
        self.R = noise.measurement_var_m2 * np.eye(3)
        self.Q = noise.state_noise_var
        self.K = self.y = self.S = None
        self.n_updates_ = 0
        return self

    def update(self, theta: np.ndarray, y: np.ndarray) -> "RLS":
        y_pred, H = forward_and_jacobian(self.chain_, theta)
        if not self._finite_observation(y, y_pred, H):
            return self
        x, P, self.y, self.S, self.K = rls_update(self.x, self.P, y, y_pred, H, self.R)
        self._check_estimate(x)
        if self.Q:
            P[np.diag_indices_from(P)] += self.Q
        self.P, repaired = repair_covariance(P)
        self.n_repairs_ += repaired
        self.x = x
        chain = chain_from_params(self.x)
        self.chain_ = canonicalize(chain, self.reference_) if self.canonical else chain
        self.x = self.chain_.params()
        self.n_updates_ += 1
        return self

    @property
    def chain(self) -> Chain:
        return self.chain_

    @property
    def covariance(self) -> np.ndarray:
        return self.P
