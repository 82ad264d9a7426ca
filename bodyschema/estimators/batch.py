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

from bodyschema.body.kinematics import Chain
from bodyschema.config import check_positive_int
from bodyschema.estimators import Estimator, repair_covariance
from bodyschema.observations import NoiseModel
from bodyschema.sensors import POINT, Sensor

__all__ = ["BatchMAP", "map_fit", "MapFit"]


class MapFit:
    """Result of :func:`map_fit`: ``x`` (p,), Gauss–Newton covariance ``P`` (p, p), ``cost`` (½ Σ of the
    squared whitened residuals, prior rows included), ``residual_ss_m2`` (Σ ‖y − h(x)‖², data only)."""

    __slots__ = ("x", "P", "cost", "residual_ss_m2", "nfev")

    def __init__(self, x, P, cost, residual_ss_m2, nfev):
        self.x, self.P, self.cost, self.residual_ss_m2, self.nfev = x, P, cost, residual_ss_m2, nfev


def _whitened(x, thetas, ys, sigma, prior, prior_sd, sensor=POINT):
    chain = prior.with_params(x)
    x_prior = prior.params()
    y_pred, H = sensor.measure(chain, thetas)
    residual = ys - y_pred if sensor.linear else sensor.residual(ys, y_pred)
    # sigma is one number or one per measured coordinate (d,): as a column it divides H's rows either way
    r = (residual / sigma).ravel()
    J = -(H / np.reshape(sigma, (-1, 1))).reshape(-1, x.size)
    seen = sensor.seen_entries(ys).ravel()
    if not seen.all():  # a marker not seen has no residual
        r, J = r[seen], J[seen]
    r = np.concatenate([r, (x - x_prior) / prior_sd])
    J = np.vstack([J, np.diag(1.0 / prior_sd)])
    known = sensor.known_distance
    if known is not None:  # the known length as one more whitened residual
        value, jac = known.residual_and_jacobian(chain)
        r = np.r_[r, value / known.sd_m]
        J = np.vstack([J, -jac[None, :] / known.sd_m])
    return r, J


def map_fit(x0: np.ndarray, thetas: np.ndarray, ys: np.ndarray, sigma_m, prior: Chain, prior_sd: np.ndarray,
            max_nfev: int, tol: float = 1e-10, covariance: bool = True, sensor: Sensor = POINT,
            free: np.ndarray | None = None) -> MapFit:  # fmt: skip
    """MAP estimate by Levenberg–Marquardt from ``x0``: minimise ½ Σ ‖(y_k − h(x, θ_k))/σ‖² + ½ ‖(x − x_prior)/sd‖²,
    ``x_prior = prior.params()``.

    Parameters
    ----------
    x0 : (p,) start; thetas : (m, n) radians; ys : (m, d) the sensor's measurements
    sigma_m : measurement standard deviation, one number or one per coordinate (d,), in the sensor's
        units (metres for the point sensor); prior : the prior model (its layout and values x_prior);
        prior_sd : (p,)
    sensor : the measurement model (default the 3-D point); its known distance, if any, is one more row
    free : bool (p,) or None — the numbers LM moves (None: all); the others stay at ``x0``

    The prior rows keep the problem well posed along the unobservable directions and when
    d m < p. ``P`` is the Gauss–Newton covariance (P0⁻¹ + Σ Hᵀ R⁻¹ H)⁻¹ at the solution.
    ``residual_ss_m2`` sums the squared residuals divided by (σ / σ_1)², σ_1 the first coordinate's:
    in the first coordinate's units, so that it estimates σ_1² for any sensor.
    """
    cache: dict = {}
    moved = None if free is None else np.flatnonzero(free)

    def both(z):
        key = z.tobytes()
        if key not in cache:
            cache.clear()
            if moved is None:
                cache[key] = _whitened(z, thetas, ys, sigma_m, prior, prior_sd, sensor)
            else:  # the held numbers at x0: their columns leave the problem (their prior rows are constant)
                x = x0.copy()
                x[moved] = z
                r, J = _whitened(x, thetas, ys, sigma_m, prior, prior_sd, sensor)
                cache[key] = (r, np.ascontiguousarray(J[:, moved]))
        return cache[key]

    from scipy.optimize import least_squares  # here: scipy.optimize is 0.8 s of every command's start

    start = x0 if moved is None else x0[moved]
    res = least_squares(lambda z: both(z)[0], start, jac=lambda z: both(z)[1], method="lm", xtol=tol, ftol=tol,
                        gtol=tol, max_nfev=max_nfev)  # fmt: skip
    x_end = res.x
    if moved is not None:
        x_end = x0.copy()
        x_end[moved] = res.x
    n_data = int(sensor.seen_entries(ys).sum())  # m d when every marker is seen
    scale = float(np.ravel(sigma_m)[0])  # the first coordinate's σ, whether one number or one per coordinate
    residual_ss = float(np.sum((res.fun[:n_data] * scale) ** 2))
    # Predictions depend only on each axis's direction, and LM is free to shrink an axis, where the
    # Jacobian's 1/‖w‖ swamps the prior rows in floating point: normalise the axes, then take the
    # Gauss–Newton covariance there.
    x = prior.layout.unit_axes(x_end)
    P = None
    if covariance:
        _, J = _whitened(x, thetas, ys, sigma_m, prior, prior_sd, sensor)
        P = np.linalg.inv(J.T @ J)
    return MapFit(x, P, float(res.cost), residual_ss, int(res.nfev))


class BatchMAP(Estimator):
    """Parameters: ``refit_every`` observations between fits; ``max_nfev`` per fit; ``tol`` (x, f and g)."""

    has_covariance = True

    def __init__(self, refit_every: int = 10, max_nfev: int = 50, tol: float = 1e-10):
        self.refit_every = check_positive_int(refit_every, "estimator.refit_every")
        self.max_nfev = check_positive_int(max_nfev, "estimator.max_nfev")
        self.tol = tol

    def start(self, prior: Chain, prior_var: np.ndarray, noise: NoiseModel, sensor: Sensor | None = None,
              rank_configurations: np.ndarray | None = None) -> BatchMAP:
        self.sensor = self.check_sensor(sensor, prior)
        self.noise_ = noise
        self.prior_ = prior
        self.x_prior_ = prior.params()
        self.prior_sd_ = np.sqrt(np.asarray(prior_var, dtype=float))
        self.x_ = self.x_prior_.copy()
        self.thetas_: list[np.ndarray] = []
        self.ys_: list[np.ndarray] = []
        self.P_ = np.diag(np.asarray(prior_var, dtype=float))
        self.reference_ = np.array(prior.points)
        self.n_fits_ = 0
        return self

    def fit(self) -> BatchMAP:
        """Refit on every observation so far (warm-started from the last solution; a bending body's gravity
        torques from that solution)."""
        self.prior_ = self.prior_.with_torques_from(self.prior_.with_params(self.x_))
        fit = map_fit(self.x_, np.array(self.thetas_), np.array(self.ys_), self.sensor.sd(self.noise_), self.prior_,
                      self.prior_sd_, self.max_nfev, self.tol, sensor=self.sensor)  # fmt: skip
        self._check_estimate(fit.x)
        self.x_ = fit.x
        # Gauss-Newton covariance of the whitened problem (the prior rows keep JᵀJ invertible)
        self.P_, repaired = repair_covariance(fit.P)
        self.n_repairs_ += repaired
        self.n_fits_ += 1
        return self

    @property
    def n_learned(self) -> int:
        return len(self.ys_)

    def update(self, theta: np.ndarray, y: np.ndarray) -> BatchMAP:
        if not self._finite_observation(np.asarray(y, dtype=float)):
            return self
        self.thetas_.append(np.asarray(theta, dtype=float))
        self.ys_.append(np.asarray(y, dtype=float))
        if len(self.ys_) % self.refit_every == 0:
            self.fit()
        return self

    @property
    def chain(self) -> Chain:
        return self.prior_.with_params(self.x_).canonical(self.reference_)

    @property
    def covariance(self) -> np.ndarray:
        return self.P_
