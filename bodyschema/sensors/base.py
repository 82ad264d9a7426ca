"""The sensor interface: what is measured of each marker, its Jacobian, noise, visibility and columns.

A sensor measures every marker of the body model (a serial :class:`~bodyschema.body.kinematics.Chain`
has one, a :class:`~bodyschema.body.tree.Body` any number): one observation is the concatenation
of the markers' measurements, ``marker_dim`` numbers each, in the order of :attr:`Sensor.markers`.
A marker the sensor does not see is absent from the observation — its entries are NaN, never zero —
and the learners use only the entries that are there.

Every method takes one configuration (k,) or many (m, k) of the model's actuated coordinates and
returns arrays with the same leading shape; ``measure`` returns the prediction z (…, d) and the
Jacobian H (…, d, p) in the layout's parameters.
"""

from __future__ import annotations

import copy
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from bodyschema.body.kinematics import Chain, forward_and_jacobian
from bodyschema.body.layout import identifiable_rank

__all__ = ["Sensor", "KnownDistance"]


@dataclass(frozen=True)
class KnownDistance:
    """A length the user knows: the marker moves ``distance_m`` between configurations ``theta_a`` and
    ``theta_b`` (n,) radians, to within ``sd_m``. It fixes the global scale a single camera cannot see."""

    theta_a: np.ndarray
    theta_b: np.ndarray
    distance_m: float
    sd_m: float = 1e-3

    def residual_and_jacobian(self, chain) -> tuple[float, np.ndarray]:
        """(distance_m − ‖y(θ_a) − y(θ_b)‖, its Jacobian (p,) in the model's parameters; a chain, or a
        one-marker tree such as a bending chain)."""
        if isinstance(chain, Chain):
            ya, Ha = forward_and_jacobian(chain, np.asarray(self.theta_a, dtype=float))
            yb, Hb = forward_and_jacobian(chain, np.asarray(self.theta_b, dtype=float))
        else:
            (ya,), (Ha,) = chain.marker_points(np.asarray(self.theta_a, dtype=float), want_jac=True)
            (yb,), (Hb,) = chain.marker_points(np.asarray(self.theta_b, dtype=float), want_jac=True)
        diff = ya - yb
        length = float(np.linalg.norm(diff))
        return self.distance_m - length, diff @ (Ha - Hb) / max(length, 1e-12)


class Sensor(ABC):
    """What is measured of each marker: ``marker_dim`` numbers, recorded as ``marker_columns``, the noise
    the learners assume, and the visibility rule. See the module docstring."""

    name: str = ""
    #: numbers measured of one marker
    marker_dim: int = 3
    #: the recorded data set's columns of one marker's measurement
    marker_columns: tuple[str, ...] = ("x", "y", "z")
    #: ... of those, the marker's position in the measurement frame (metres; scaled by world.units, and
    #: what aligns the prior to the tracker's frame); none for pixels
    marker_position_columns: tuple[str, ...] = ()
    #: the markers measured, in order (a chain's one marker by default; :meth:`for_markers` sets them)
    markers: tuple[str, ...] = ("marker",)
    #: the model must carry the marker orientation
    oriented: bool = False
    #: the residual is y − z (vector space); False for the pose's rotation part
    linear: bool = True
    #: the unit of the measurement, for messages and diagnostics
    unit: str = "m"
    #: a known length that fixes what this sensor cannot see (single camera: the scale), or None
    known_distance: KnownDistance | None = None
    #: whether some configurations are out of its view (a camera's image)
    view_limited: bool = False

    # --- shape ---------------------------------------------------------------------------------

    def for_markers(self, names) -> Sensor:
        """The same sensor measuring the markers ``names`` (the model's, in its order)."""
        names = tuple(names)
        if not names:
            raise ValueError(f"sensor '{self.name}': no marker to measure")
        if len(names) > 1 and self.known_distance is not None:
            raise ValueError(f"sensor '{self.name}': a known distance needs a model with one marker, not "
                             f"{len(names)}")  # fmt: skip
        out = copy.copy(self)
        out.markers = names
        return out

    @property
    def n_markers(self) -> int:
        return len(self.markers)

    @property
    def dim(self) -> int:
        """Numbers in one observation: ``marker_dim`` × the markers."""
        return self.marker_dim * self.n_markers

    def _per_marker(self, names: tuple[str, ...]) -> tuple[str, ...]:
        if self.n_markers == 1:
            return names
        return tuple(f"{m}.{c}" for m in self.markers for c in names)

    @property
    def columns(self) -> tuple[str, ...]:
        """The recorded columns of one observation (``MARKER.COLUMN`` when there are several markers)."""
        return self._per_marker(self.marker_columns)

    @property
    def position_columns(self) -> tuple[str, ...]:
        return self._per_marker(self.marker_position_columns)

    def seen_entries(self, y: np.ndarray) -> np.ndarray:
        """Bool (…, d): the entries of observations (…, d) of the markers that are there — every one of
        their entries finite (NaN: not seen; a marker with any non-finite entry counts as not seen)."""
        y = np.asarray(y, dtype=float)
        whole = np.all(np.isfinite(y.reshape(y.shape[:-1] + (self.n_markers, self.marker_dim))), axis=-1)
        return np.repeat(whole, self.marker_dim, axis=-1)

    def marker_slice(self, k: int) -> slice:
        """The entries of marker ``k`` in an observation."""
        return slice(k * self.marker_dim, (k + 1) * self.marker_dim)

    # --- the measurement model -----------------------------------------------------------------

    @abstractmethod
    def measure_markers(self, model, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each marker's prediction z (…, K, marker_dim) and Jacobian H (…, K, marker_dim, p)."""

    def predict_markers(self, model, theta: np.ndarray) -> np.ndarray:
        """Each marker's prediction (…, K, marker_dim)."""
        return self.measure_markers(model, theta)[0]

    def measure(self, model, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Prediction z (d,) or (m, d) and its Jacobian H (d, p) or (m, d, p) in the model's parameters."""
        z, H = self.measure_markers(model, theta)
        return z.reshape(z.shape[:-2] + (-1,)), H.reshape(H.shape[:-3] + (-1, H.shape[-1]))

    def predict(self, model, theta: np.ndarray) -> np.ndarray:
        """Prediction z (d,) or (m, d)."""
        z = self.predict_markers(model, theta)
        return z.reshape(z.shape[:-2] + (-1,))

    def predict_params(self, model, params: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """Predictions (k, d) of k flat parameter vectors (k, p) of ``model``'s layout at one
        configuration (the UKF's sigma points)."""
        return np.array([self.predict(model.with_params(x), theta) for x in params])

    def residual(self, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Measurement minus prediction in the coordinates H linearises, (…, d) (NaN where not seen)."""
        return np.asarray(y, dtype=float) - z

    @abstractmethod
    def marker_sd(self, noise) -> np.ndarray:
        """Standard deviation (marker_dim,) of each coordinate of one marker that the learners assume."""

    def sd(self, noise) -> np.ndarray:
        """Standard deviation (d,) of each measured coordinate that the learners assume."""
        return np.tile(self.marker_sd(noise), self.n_markers)

    def sd_shape(self) -> np.ndarray:
        """Each coordinate's standard deviation relative to the first's (d,) (ones: isotropic)."""
        return np.ones(self.dim)

    def first_sd(self) -> float:
        """The first coordinate's standard deviation where the sensor fixes it (1.0 where the noise
        config does: the point sensor)."""
        return 1.0

    def simulated_sd(self, noise) -> np.ndarray:
        """Standard deviation (d,) of the simulated sensor noise."""
        return self.sd(noise)

    def sees_markers(self, model, theta: np.ndarray) -> np.ndarray:
        """Whether the sensor sees each marker at each configuration: bool (K,) or (m, K)."""
        theta = np.asarray(theta, dtype=float)
        return np.ones(theta.shape[:-1] + (self.n_markers,), dtype=bool)

    def sees(self, model, theta: np.ndarray) -> np.ndarray:
        """Whether the sensor sees at least one marker at each configuration: bool, shape () or (m,)."""
        return np.any(self.sees_markers(model, theta), axis=-1)

    def hide_unseen(self, y: np.ndarray, seen: np.ndarray) -> np.ndarray:
        """Observations (…, d) with the entries of markers not seen (``seen`` (…, K) False) set to NaN."""
        y = np.array(y, dtype=float, copy=True)
        mask = np.repeat(np.asarray(seen, dtype=bool), self.marker_dim, axis=-1)
        y[~mask] = np.nan
        return y

    def simulate(self, model, theta: np.ndarray, rng: np.random.Generator, noise) -> np.ndarray | None:
        """One noisy measurement of the true ``model`` at ``theta`` (k,): the markers not seen are NaN,
        None if none is seen. The noise is drawn either way, so the stream stays aligned whatever is seen."""
        z = self.predict(model, theta)
        y = z + self.simulated_sd(noise) * rng.standard_normal(self.dim)
        seen = self.sees_markers(model, theta)
        return self.hide_unseen(y, seen) if bool(np.any(seen)) else None

    # --- what the data can determine -------------------------------------------------------------

    def stacked_jacobian(self, model, thetas: np.ndarray, seen: np.ndarray | None = None) -> np.ndarray:
        """The Jacobian (rows, p) at every configuration (m, k), each row divided by its coordinate's standard
        deviation relative to the first's (the point sensor's rows are unscaled); ``seen`` (m, K) keeps only
        the rows of the markers seen (None: all); a known distance adds its row."""
        _, H = self.measure(model, thetas)
        H = H / self.sd_shape()[:, None]
        if seen is None:
            J = H.reshape(-1, H.shape[-1])
        else:
            J = H[np.repeat(np.asarray(seen, dtype=bool), self.marker_dim, axis=-1).reshape(H.shape[:-1])]
        known = self.known_distance
        if known is not None:
            _, row = known.residual_and_jacobian(model)
            J = np.vstack([J, row[None, :] / (known.sd_m / self.first_sd())])
        return J

    def identifiable_rank(self, model, thetas: np.ndarray | None = None) -> int:
        """How many of the layout's reduced coordinates this sensor determines, numerically: the rank of
        the stacked Jacobian at configurations ``thetas`` (m, k) — of those, the ones where the sensor sees a
        marker — (None: seeded generic ones, uniform in ±π, kept where the sensor sees a marker). For a chain: 4 n + 3 (point, stereo), 4 n + 2 (one
        camera: no scale), 4 n + 6 (pose)."""
        U = model.observable_basis()
        need = 3 * U.shape[1] // self.marker_dim + 3
        thetas = self.seen_configurations(model, thetas, need)
        return identifiable_rank(lambda t: self.stacked_jacobian(model, t, self.sees_markers(model, t)), U, thetas,
                                 self.marker_dim)  # fmt: skip

    def seen_configurations(self, model, thetas: np.ndarray | None, need: int) -> np.ndarray:
        """Configurations for a rank: of ``thetas`` (m, k) those where a marker is seen, at most 4 ``need``
        (all of them if fewer than ``need`` are seen); None: seeded generic ones (uniform in ±π, seen)."""
        if thetas is None:
            return _generic_configurations(self, model, need)
        thetas = np.asarray(thetas, dtype=float)  # a camera's rows where it sees nothing say nothing
        seen = np.atleast_1d(self.sees(model, thetas))
        return thetas[seen][: 4 * need] if seen.sum() >= need else thetas

    # --- recorded data ---------------------------------------------------------------------------

    def parse_marker(self, values: np.ndarray) -> np.ndarray:
        """One marker's internal measurements (m, marker_dim) from its recorded columns (m, len(marker_columns))."""
        return np.asarray(values, dtype=float)

    def marker_to_columns(self, y: np.ndarray) -> np.ndarray:
        """One marker's recorded column values (m, len(marker_columns)) of internal measurements (m, marker_dim)."""
        return np.asarray(y, dtype=float)

    def parse(self, values: np.ndarray) -> np.ndarray:
        """Internal measurements (m, d) from recorded ``columns`` values (m, len(columns)); a marker whose
        cells are empty (NaN) stays NaN."""
        values = np.atleast_2d(np.asarray(values, dtype=float))
        width = len(self.marker_columns)
        out = np.full((values.shape[0], self.dim), np.nan)
        for k in range(self.n_markers):
            block = values[:, k * width : (k + 1) * width]
            there = np.all(np.isfinite(block), axis=1)
            if there.any():
                out[there, self.marker_slice(k)] = self.parse_marker(block[there])
        return out

    def to_columns(self, y: np.ndarray) -> np.ndarray:
        """Recorded ``columns`` values (m, len(columns)) of internal measurements (m, d) (NaN: not seen)."""
        y = np.atleast_2d(np.asarray(y, dtype=float))
        width = len(self.marker_columns)
        out = np.full((y.shape[0], width * self.n_markers), np.nan)
        for k in range(self.n_markers):
            block = y[:, self.marker_slice(k)]
            there = np.all(np.isfinite(block), axis=1)
            if there.any():
                out[there, k * width : (k + 1) * width] = self.marker_to_columns(block[there])
        return out

    def calibrated(self, prior, home: np.ndarray) -> Sensor:
        """The sensor a learner starting from ``prior`` uses (the triangulated stereo sets its R here)."""
        return self

    def describe(self) -> dict:
        """What diagnostics.json says about the sensor."""
        out = {"name": self.name, "dim": self.dim, "unit": self.unit}
        if self.n_markers > 1:
            out["markers"] = list(self.markers)
        return out


#: how many rounds of generic configurations :meth:`Sensor.identifiable_rank` draws to find enough seen ones
_GENERIC_ROUNDS = 20


def _generic_configurations(sensor: Sensor, model, need: int) -> np.ndarray:
    """``need`` configurations (need, k) uniform in ±π (seeded: the same every call) where ``sensor``
    sees a marker of ``model``; all drawn ones if too few are seen (a sensor that sees nothing)."""
    rng = np.random.default_rng(0)
    kept, drawn = [], []
    for _ in range(_GENERIC_ROUNDS):
        thetas = rng.uniform(-math.pi, math.pi, (4 * need, model.n_actuated))
        drawn.append(thetas)
        kept.extend(thetas[np.atleast_1d(sensor.sees(model, thetas))])
        if len(kept) >= need:
            return np.array(kept[:need])
    return np.vstack(drawn)[:need]
