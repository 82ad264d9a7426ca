"""Recursive least squares / EKF parameter filter (docs/estimators.md; the paper's Eqs. 2-4, fixed).

The state is the flat parameter vector of the chain; there are no dynamics
beyond the stabilising noise ``Q = σ_Q² I`` added after every update.
"""

from __future__ import annotations

import numpy as np

from bodyschema.estimators import ParameterFilter, restrict

__all__ = ["RLS", "rls_update"]


def rls_update(
    x: np.ndarray, P: np.ndarray, y: np.ndarray, y_pred: np.ndarray, H: np.ndarray, R: np.ndarray,
    innovation: np.ndarray | None = None,
):
    """One measurement update with the nonlinear innovation.

    Parameters
    ----------
    x : (p,) prior mean; P : (p, p) prior covariance
    y : (d,) measurement; y_pred : (d,) h(x, θ); H : (d, p) Jacobian of h at x
    R : (d, d) measurement covariance
    innovation : (d,), optional — the residual in H's coordinates when it is not y − y_pred
        (a rotation's residual, see :meth:`bodyschema.sensors.Sensor.residual`)

    Returns
    -------
    x_post (p,), P_post (p, p), innovation (d,), S (d, d), K (p, d)
    """
    innovation = y - y_pred if innovation is None else innovation
    PHt = P @ H.T
    S = H @ PHt + R
    K = np.linalg.solve(S, PHt.T).T  # S is symmetric: K = P Hᵀ S⁻¹
    x_post = x + K @ innovation
    # Joseph form: stays symmetric positive semi-definite under round-off, unlike (I - KH) P.
    IKH = np.eye(x.size) - K @ H
    P_post = IKH @ P @ IKH.T + K @ R @ K.T
    P_post = 0.5 * (P_post + P_post.T)
    return x_post, P_post, innovation, S, K


class RLS(ParameterFilter):
    """Extended-Kalman-style recursive least squares on the twist parameters.

    Parameters
    ----------
    canonical : bool
        Canonicalise the chain after every update (unit axes, axis points nearest
        the prior's), so that the unobservable directions never drift.

    Attributes (after :meth:`start`, filterpy names)
    ------------------------------------------------
    x : (p,) mean; P : (p, p) covariance; R : (d, d); Q : scalar σ_Q²;
    K : (p, d) last gain; y : (d,) last innovation; S : (d, d) last innovation covariance
    (d: the sensor's dimension, 3 for the point sensor).
    """

    def __init__(self, canonical: bool = True):
        self.canonical = canonical

    def measurement_update(self, theta: np.ndarray, y: np.ndarray):
        y_pred, H = self.sensor.measure(self.chain_, theta)
        rows = self._observed(y, y_pred, H)
        if rows is None:
            return None
        innovation = None if self.sensor.linear else self.sensor.residual(y, y_pred)
        return rls_update(self.x, self.P, *restrict(rows, y, y_pred, H, self.R, innovation))
