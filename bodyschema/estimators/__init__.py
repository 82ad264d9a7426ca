"""Online estimators of the body schema, sharing one small interface.

An estimator is built from its hyperparameters (stored unchanged), then::

    est.start(prior_chain, prior_var, noise, sensor)   # -> self (sensor: default the 3-D point)
    est.update(theta, y)                               # -> self, one observation (d,) of the sensor
    est.chain                                          # current estimate (Chain)
    est.covariance                                     # (p, p) or None if it keeps none
    est.predict(theta)                                 # marker position(s)
    est.planning                                       # what selectors plan with (itself, by default)

A new estimator is one module here plus one file in ``conf/estimator/`` whose
``_target_`` names its class.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from bodyschema.body.kinematics import Chain
from bodyschema.body.tree import Body
from bodyschema.observations import NoiseModel
from bodyschema.sensors import POINT, Sensor

__all__ = ["Estimator", "ParameterFilter", "NumericalError", "repair_covariance", "restrict", "EIGEN_FLOOR"]

#: relative floor of the covariance eigenvalues after a repair (times the largest eigenvalue)
EIGEN_FLOOR = 1e-12


class NumericalError(RuntimeError):
    """The estimate cannot be repaired (it became non-finite); the run must stop."""


def repair_covariance(P: np.ndarray) -> tuple[np.ndarray, bool]:
    """(P, repaired): P itself if symmetric positive definite, else symmetrised with its
    eigenvalues floored at ``EIGEN_FLOOR`` × the largest (at least 1e-300).

    The Cholesky factorisation is the cheap definiteness test on every update; the eigen-
    decomposition only runs when it fails.
    """
    if not np.all(np.isfinite(P)):
        raise NumericalError("the covariance has non-finite entries")
    sym = 0.5 * (P + P.T)
    try:
        np.linalg.cholesky(sym)
        return sym, False
    except np.linalg.LinAlgError:
        values, vectors = np.linalg.eigh(sym)
        floor = max(EIGEN_FLOOR * float(values.max()), 1e-300)
        fixed = (vectors * np.maximum(values, floor)) @ vectors.T
        return 0.5 * (fixed + fixed.T), True


def restrict(rows: np.ndarray, y: np.ndarray, y_pred: np.ndarray, H: np.ndarray, R: np.ndarray,
             innovation: np.ndarray | None = None):  # fmt: skip
    """(y, y_pred, H, R, innovation) on the observed entries ``rows`` (d,) only: a marker not seen
    contributes no row (the arrays themselves when every entry is there)."""
    if rows.all():
        return y, y_pred, H, R, innovation
    return (y[rows], y_pred[rows], H[rows], R[np.ix_(rows, rows)],
            None if innovation is None else innovation[rows])  # fmt: skip


class Estimator(ABC):
    """Base class: learned state ends in ``_`` and exists after :meth:`start`.

    Health counters (reported in metrics.csv): ``n_repairs_`` covariance repairs and
    ``n_rejected_`` observations skipped because they (or the prediction) were not finite.
    """

    #: whether :attr:`covariance` is available (active selectors need it)
    has_covariance: bool = False
    #: whether it estimates the measurement noise itself (accepts noise.measurement_var_m2=auto)
    estimates_noise: bool = False
    #: whether it learns from any sensor (False: 3-D points only, see :meth:`check_sensor`)
    any_sensor: bool = True
    #: whether it estimates the measurement noise from the data it learns (the robust learner, by default)
    adapt_noise: bool = False
    sensor: Sensor = POINT
    n_repairs_: int = 0
    n_rejected_: int = 0

    @property
    def n_learned(self) -> int:
        """Observations learned from so far, where an update may leave the estimate unchanged (a batch
        between its refits); 0 for estimators whose every update moves it."""
        return 0

    def _finite_observation(self, y: np.ndarray, *predicted: np.ndarray) -> bool:
        """Count and refuse an observation with nothing in it (every entry NaN: no marker seen), or whose
        innovation would not be finite on the entries that are there."""
        return self._observed(y, *predicted) is not None

    def _observed(self, y: np.ndarray, *predicted: np.ndarray) -> np.ndarray | None:
        """The entries (d,) of ``y`` that are there (:meth:`Sensor.seen_entries`: the markers whose every entry
        is finite), or None — counted as rejected — when none is, or the prediction (``predicted``: arrays
        whose first axis is d) is not finite there."""
        rows = self.sensor.seen_entries(y)
        if rows.any() and all(np.all(np.isfinite(a[rows])) for a in predicted):
            return rows
        self.n_rejected_ += 1
        return None

    def _check_estimate(self, x: np.ndarray) -> None:
        # the norm, not each entry: an estimate of 1e300 m is finite but its axes cannot be normalised
        with np.errstate(over="ignore"):
            if not np.isfinite(np.linalg.norm(x)):
                raise NumericalError(f"estimator {type(self).__name__}: the estimate became non-finite")

    def check_sensor(self, sensor: Sensor | None, prior: Chain) -> Sensor:
        """The sensor to learn from (None: the 3-D point); a one-line error if this estimator cannot."""
        sensor = POINT if sensor is None else sensor
        if not self.any_sensor and not isinstance(prior, Chain):  # its steps are a serial chain's
            raise ValueError(f"estimator {type(self).__name__} learns a rigid serial chain, not a tree or a body that "
                             "bends (compliance, world.compliance); use estimator=rls, robust, ukf or batch")  # fmt: skip
        if not self.any_sensor and not (sensor.dim == 3 and sensor.linear and sensor.unit == "m"):
            what = f"{sensor.n_markers} markers" if sensor.n_markers > 1 else f"sensor '{sensor.name}'"
            raise ValueError(f"estimator {type(self).__name__} learns from 3-D marker positions only, not from "
                             f"{what}; use estimator=rls, robust, ukf or batch")  # fmt: skip
        if tuple(sensor.markers) != tuple(prior.marker_names):
            raise ValueError(f"sensor '{sensor.name}' measures markers {', '.join(sensor.markers)}, the model has "
                             f"{', '.join(prior.marker_names)}")  # fmt: skip
        if sensor.oriented != prior.oriented:
            need = "needs" if sensor.oriented else "does not use"
            raise ValueError(f"sensor '{sensor.name}' {need} the marker orientation in the prior chain")
        return sensor

    @abstractmethod
    def start(self, prior: Chain, prior_var: np.ndarray, noise: NoiseModel, sensor: Sensor | None = None,
              rank_configurations: np.ndarray | None = None) -> Estimator:
        """Reset to the prior estimate ``prior`` with diagonal variance ``prior_var`` (p,), learning from
        ``sensor`` (None: the 3-D point sensor); ``rank_configurations`` (m, n) are where the robot can
        observe, for an estimator that needs the identifiable rank (None: the sensor's generic ones;
        :meth:`bodyschema.robots.Robot.rank_configurations`)."""

    @abstractmethod
    def update(self, theta: np.ndarray, y: np.ndarray) -> Estimator:
        """Learn from one observation: configuration (n,) radians, the sensor's measurement (d,)."""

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
        """Measurement covariance R (d, d) the estimator assumes, from the noise given to :meth:`start`."""
        return np.diag(self.sensor.sd(self.noise_) ** 2)

    @property
    def planning(self):
        """What a selector plans with — ``chain``, ``covariance``, ``measurement_cov`` and ``n_learned``: the
        estimator itself, unless it reports another estimate than the one it searches with."""
        return self

    #: whether :meth:`recover` re-solves (the runner asks it to when its fit is far worse than a batch fit)
    recovers: bool = False

    def recover(self) -> Estimator:
        """Re-solve from scratch over what it has seen (estimators that can; see :attr:`recovers`)."""
        return self

    def report(self) -> tuple[dict, list[str]]:
        """(what diagnostics.json says about this learner's own health, its warnings): none by default."""
        return {}, []

    def predict(self, theta: np.ndarray) -> np.ndarray:
        """Predicted marker position, shape (3,) or (m, 3)."""
        return self.chain.forward(theta)

    # Saving and restoring the learned state: every attribute learned from data (trailing ``_``,
    # and the filter symbols x, P, R, Q) as plain YAML-able data, so a Learner can continue exactly.
    _STATE_SYMBOLS = ("x", "P", "R", "Q")

    def state(self) -> dict:
        """The learned state as plain lists and numbers (see :meth:`restore`)."""
        return {k: _to_plain(v) for k, v in vars(self).items() if k.endswith("_") or k in self._STATE_SYMBOLS}

    def restore(self, state: dict) -> Estimator:
        """Set the learned state saved by :meth:`state` (after :meth:`start` with the same prior)."""
        for key, value in state.items():
            setattr(self, key, _from_plain(value))
        return self


class ParameterFilter(Estimator):
    """A Gaussian filter on the flat chain parameters with no dynamics (RLS/EKF, UKF).

    Subclasses provide only the measurement update; this class keeps the filterpy-named state
    (``x``, ``P``, ``R``, ``Q``, last ``y``, ``S``, ``K``), adds the stabilising noise Q = σ_Q² I
    after every update, checks and repairs the covariance, and canonicalises the estimate
    (unit axes, axis points nearest the prior's) so the unobservable directions never drift.
    """

    has_covariance = True
    canonical: bool = True

    @property
    def n_learned(self) -> int:
        return self.n_updates_

    def start(self, prior: Chain, prior_var: np.ndarray, noise: NoiseModel, sensor: Sensor | None = None,
              rank_configurations: np.ndarray | None = None):
        self.sensor = self.check_sensor(sensor, prior)
        prior_var = np.asarray(prior_var, dtype=float)
        if prior_var.shape != (prior.n_params,):
            raise ValueError(f"prior_var has shape {prior_var.shape}, expected ({prior.n_params},)")
        self.noise_ = noise
        self.reference_ = np.array(prior.points)
        self.chain_ = prior.canonical(self.reference_) if self.canonical else prior
        self.x = self.chain_.params()
        self.P = np.diag(prior_var)
        self.R = np.diag(self.sensor.sd(noise) ** 2)
        self.Q = noise.state_noise_var
        self.K = self.y = self.S = None
        self.n_updates_ = 0
        if self.sensor.known_distance is not None:
            self.apply_known_distance()
        return self

    def apply_known_distance(self) -> None:
        """One update with the known length as a scalar pseudo-observation (sd ``known_distance.sd_m``)."""
        from bodyschema.estimators.rls import rls_update

        known = self.sensor.known_distance
        residual, jac = known.residual_and_jacobian(self.chain_)
        # the residual is the innovation: y = residual against a prediction of 0
        x, P, *_ = rls_update(self.x, self.P, np.array([residual]), np.zeros(1), jac[None, :],
                              np.array([[known.sd_m**2]]))  # fmt: skip
        self.set_estimate(x, P)

    @abstractmethod
    def measurement_update(self, theta: np.ndarray, y: np.ndarray):
        """(x_post, P_post, innovation, S, K) for one observation, or None to reject it."""

    def update(self, theta: np.ndarray, y: np.ndarray) -> ParameterFilter:
        theta, y = np.asarray(theta, dtype=float), np.asarray(y, dtype=float)
        result = self.measurement_update(theta, y)
        if result is None:
            return self
        x, P, self.y, self.S, self.K = result
        self._check_estimate(x)
        self.set_estimate(x, self.add_state_noise(P))
        self.n_updates_ += 1
        self.after_update(theta, y)
        return self

    def set_estimate(self, x: np.ndarray, P: np.ndarray) -> None:
        """Take ``x`` (p,) and ``P`` (p, p) as the estimate (:meth:`settled`)."""
        self.chain_, self.P = self.settled(x, P)
        self.x = self.chain_.params()

    def settled(self, x: np.ndarray, P: np.ndarray) -> tuple[Chain, np.ndarray]:
        """(chain, P) of ``x`` (p,) and ``P`` (p, p): x checked finite, P repaired if it is not positive
        definite (counted), the chain canonicalised so the unobservable directions never drift."""
        self._check_estimate(x)
        P, repaired = repair_covariance(P)
        self.n_repairs_ += repaired
        chain = self.chain_.with_params(x)
        return (chain.canonical(self.reference_) if self.canonical else chain), P

    def add_state_noise(self, P: np.ndarray) -> np.ndarray:
        """P after the stabilising noise of this step (here σ_Q² on every variance; called before the
        estimate moves, so ``self.chain_`` is still the one the update linearised at)."""
        if self.Q:
            P[np.diag_indices_from(P)] += self.Q
        return P

    def after_update(self, theta: np.ndarray, y: np.ndarray) -> None:
        """Called after every accepted update (a learner that keeps its data or tests itself hooks in here)."""

    @property
    def chain(self) -> Chain:
        return self.chain_

    @property
    def covariance(self) -> np.ndarray:
        return self.P


def _to_plain(value):
    if isinstance(value, np.random.Generator):
        return {"__rng__": value.bit_generator.state}
    if isinstance(value, Chain):
        return {"__chain__": {"axes": value.axes.tolist(), "points": value.points.tolist(),
                              "marker": value.marker.tolist(),
                              "marker_rotation": None if value.marker_rotation is None else value.marker_rotation.tolist()}}
    if isinstance(value, Body):
        return {"__body__": value.to_dict()}
    if isinstance(value, NoiseModel):
        return {"__noise__": [value.measurement_var_m2, value.state_noise_var, value.sensor_var_m2,
                              value.estimate_measurement_var]}
    if isinstance(value, np.ndarray):
        return {"__array__": value.tolist()}
    if isinstance(value, list):
        return [_to_plain(v) for v in value]
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return value


def _from_plain(value):
    if isinstance(value, dict) and "__rng__" in value:
        rng = np.random.default_rng()
        rng.bit_generator.state = value["__rng__"]
        return rng
    if isinstance(value, dict) and "__chain__" in value:
        return Chain(**value["__chain__"])
    if isinstance(value, dict) and "__body__" in value:
        return Body.from_dict(value["__body__"])
    if isinstance(value, dict) and "__noise__" in value:
        return NoiseModel(*value["__noise__"])
    if isinstance(value, dict) and "__array__" in value:
        return np.array(value["__array__"], dtype=float)
    if isinstance(value, list):
        return [_from_plain(v) for v in value]
    return value
