"""Design criteria: the expected information an observation at θ would bring (docs/selection.md).

An observation simulated at its most likely value leaves the mean unchanged, so
the expected posterior covariance depends only on ``H = ∂h/∂x (x̂, θ)``. For a
weight matrix G the *gain* of a candidate is the expected reduction

    tr(G P) − tr(G P⁺) = tr(S⁻¹ H (P G P) Hᵀ),   S = H P Hᵀ + R   (d×d)

(``trace`` criteria: a_opt, a_opt_weighted, v_opt), or for D-optimality

    log det P − log det P⁺ = log det S − log det R                 (``logdet``: d_opt).

:meth:`Criterion.prepare` precomputes ``[P | P G P]`` once per step; each
candidate then costs one Jacobian and one (d × p)(p × 2p) product in a compiled
kernel, for single calls (what nlopt does) and for batches alike: d = 3 for the
point sensor (closed-form 3 × 3 inverse), 2 or 4 for camera sensors (the
projection's Jacobian composed in the kernel, a small Cholesky solve). The pose
sensor's gains are computed in numpy from its measurement Jacobian. A new
criterion is one module in this package that sets ``CRITERION`` to its class.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
from abc import ABC, abstractmethod

import numpy as np

from bodyschema import robots
from bodyschema.body.kinematics import Chain
from bodyschema.body.layout import normal_plane_basis
from bodyschema.camera import Camera
from bodyschema.criteria.kernel import (
    LOGDET,
    TRACE,
    _gain_batch,
    _gain_one,
    _gain_pixels,
    _gain_pixels_batch,
    _tree_gain,
)
from bodyschema.robots import Robot
from bodyschema.sensors import POINT, CameraSensor, Sensor

__all__ = ["Criterion", "Prepared", "get", "available", "number_scales", "TRACE", "LOGDET", "VIEW_CONFIDENCE_SD"]

#: A tree's marker under cameras counts as seen by a candidate only if its predicted pixels, widened by
#: this many predicted standard deviations (from the current covariance), stay inside the image band:
#: chosen configurations should give detections, not near misses (docs/body.md measures it).
VIEW_CONFIDENCE_SD = 2.0

def _camera_array(camera: Camera | None) -> np.ndarray:
    if camera is None:
        return np.zeros(10)
    return np.r_[1.0, camera.as_array()]


class Prepared:
    """A criterion evaluated at the current estimate: ``gain(theta)`` and ``gains(thetas)``.

    Parameters
    ----------
    chain : Chain — current estimate x̂
    P : array (p, p) — current covariance
    R : array (d, d) — measurement covariance of the sensor
    G : array (p, p) or None — weight matrix (None: log-det criterion)
    camera : Camera or None — invisible configurations have gain 0
    sensor : Sensor — what is measured (default the 3-D point); a camera sensor's unseen
        configurations (behind it, outside the image) have gain 0 too
    """

    def __init__(self, chain: Chain, P: np.ndarray, R: np.ndarray, G: np.ndarray | None, camera: Camera | None,
                 sensor: Sensor = POINT):  # fmt: skip
        self.chain, self.P, self.R, self.G, self.camera, self.sensor = chain, P, R, G, camera, sensor
        self.kind = LOGDET if G is None else TRACE
        layout = chain.layout
        self._basis = normal_plane_basis(chain.axes)
        U = chain.observable_basis(self._basis)
        self._U = U
        self.Q = np.ascontiguousarray(U.T @ P @ U if G is None else np.hstack([U.T @ P @ U, U.T @ P @ G @ P @ U]))
        self.logdet_R = float(np.linalg.slogdet(R)[1])
        self._cam = _camera_array(camera)
        r = U.shape[1]
        d = R.shape[0]
        # the compiled paths: the 3-D point (closed-form 3 × 3) and pixels of pinhole cameras
        serial = isinstance(chain, Chain)  # the compiled kernels follow a chain's one marker (trees: numpy)
        self._pixels = serial and isinstance(sensor, CameraSensor) and not sensor.triangulate
        self._compiled = serial and (self._pixels or (sensor.dim == 3 and sensor.linear and not chain.oriented))
        self._tree = None
        # a tree's markers under cameras count only where they are seen with confidence (docs/body.md)
        self._view_sd = VIEW_CONFIDENCE_SD if not serial and isinstance(sensor, CameraSensor) else 0.0
        if not serial and camera is None and (sensor.unit == "m" and sensor.linear and sensor.marker_dim == 3
                                              or isinstance(sensor, CameraSensor) and not sensor.triangulate):
            from bodyschema.sensors.tree import CompiledTree

            self._tree = CompiledTree.for_sensor(chain, sensor)  # a tree's points or pixels, compiled
            self._plan = layout.reduction_plan()
        if not self._compiled:
            return
        # the kernels' leading arguments: the chain, then (after θ) the layout's offsets and reduction
        self._chain_args = (chain.axes, chain.points, chain.marker)
        self._layout_args = (layout.twist_offsets(), layout.block("marker").offset, layout.reduction_plan(), self._basis)
        self._p = layout.size
        if self._pixels:
            self._cams = sensor.packed
            self._buffers = (np.empty(3), np.empty((3, layout.size)), np.empty((3, r)),
                             np.empty((3, self.Q.shape[1])), np.empty(d), np.empty((d, 3)), np.empty((d, d)),
                             np.empty((d, d)), np.empty((3, 3)), np.empty((3, 3)), np.zeros((3, 3)))  # fmt: skip
            self._kernel = _gain_pixels
            self._tail = (*self._layout_args, self.Q, self.R, self.logdet_R, self.kind, self._cam, self._cams,
                          *self._buffers)  # fmt: skip
        else:
            self._buffers = (np.empty(3), np.empty((3, chain.n_params)), np.empty((3, r)),
                             np.empty((3, self.Q.shape[1])))  # fmt: skip
            self._kernel = _gain_one
            self._tail = (*self._layout_args, self.Q, self.R, self.logdet_R, self.kind, self._cam, *self._buffers)
        self._head = self._chain_args

    def gain(self, theta: np.ndarray) -> float:
        """Gain of one configuration (n,) radians; 0 where the sensor or camera cannot see the marker."""
        if self._compiled:  # the hot path (nlopt's single calls): every argument but θ packed once
            return self._kernel(*self._head, theta, *self._tail)
        if self._tree is not None:
            return _tree_gain(np.ascontiguousarray(theta, dtype=float), *self._tree.args, self.sensor.marker_dim,
                              self._U, self._plan, self._basis, self.Q, self.R, self.kind, self._view_sd)  # fmt: skip
        return float(self._gains_numpy(np.asarray(theta, dtype=float)[None, :])[0])

    def gains(self, thetas: np.ndarray) -> np.ndarray:
        """Gains (m,) of configurations (m, n), one compiled call."""
        thetas = np.ascontiguousarray(thetas, dtype=float)
        out = np.empty(thetas.shape[0])
        if self._tree is not None:
            return np.array([self.gain(t) for t in thetas])
        if self._pixels:
            _gain_pixels_batch(*self._chain_args, thetas, *self._layout_args, self.Q, self.R, self.logdet_R,
                               self.kind, self._cam, self._cams, self._p, out)  # fmt: skip
        elif self._compiled:
            _gain_batch(*self._chain_args, thetas, *self._layout_args, self.Q, self.R, self.logdet_R, self.kind,
                        self._cam, self._p, out)  # fmt: skip
        else:
            out = self._gains_numpy(thetas)
        return out

    def _gains_numpy(self, thetas: np.ndarray) -> np.ndarray:
        """Gains (m,) from the sensor's measurement Jacobian in numpy (any sensor, e.g. the pose; any body):
        the information of every marker the configuration would show, and of no other. An unseen marker's
        rows of H are zero and its block of R the identity, so it adds nothing to S⁻¹T, nor to
        log det S − log det R; a configuration that shows none is worth 0."""
        sensor, model = self.sensor, self.chain
        z, H = sensor.measure(model, thetas)
        seen = sensor.sees_markers(model, thetas)  # (m, K)
        if self.camera is not None:
            seen = seen & self.camera.visible(model.marker_points(thetas))
        r = self._U.shape[1]
        if self._view_sd > 0.0:  # the kernel's _confidently_seen: the pixels ± view_sd predicted sd inside
            HU = H @ self._U
            sd = np.sqrt(np.maximum(np.einsum("mdi,ij,mdj->md", HU, self.Q[:, :r], HU), 0.0))
            lo, hi = sensor.pixel_band()
            inside = (z - self._view_sd * sd >= lo) & (z + self._view_sd * sd <= hi)
            seen = seen & inside.reshape(seen.shape + (-1,)).all(axis=-1)
        rows = np.repeat(seen, sensor.marker_dim, axis=-1)  # (m, d)
        jr = (H @ self._U) * rows[..., None]
        both = rows[:, :, None] & rows[:, None, :]
        R = np.where(both, self.R, 0.0) + np.eye(sensor.dim) * ~rows[:, :, None]
        S = jr @ self.Q[:, :r] @ np.swapaxes(jr, 1, 2) + R
        if self.kind == LOGDET:
            out = np.linalg.slogdet(S)[1] - np.linalg.slogdet(R)[1]
        else:
            T = jr @ self.Q[:, r:] @ np.swapaxes(jr, 1, 2)
            out = np.trace(np.linalg.solve(S, T), axis1=1, axis2=2)
        return np.where(seen.any(axis=-1), out, 0.0)

    @property
    def max_gain(self) -> float:
        """Upper bound of any gain for trace criteria: tr(G P) (no bound for log-det)."""
        return float(np.trace(self.G @ self.P)) if self.G is not None else np.inf


def number_scales(chain, robot: Robot) -> np.ndarray:
    """Each number's scale (p,) in a weight matrix G: 1, but a compliance coefficient's (rad/(N·m)) its
    joint's largest gravity moment in the joint box squared (N·m)², so that its variance reads as rad² of
    sag at that load, as an axis's does — in raw units tr(P) would not see compliance at all. Cached per
    torque reference (it moves only at re-solves)."""
    scale = np.ones(chain.n_params)
    compliance = chain.compliance
    if compliance is None:
        return scale
    key = (id(compliance.ref_axes), robot.name)
    cached = _PEAKS.get(key)
    if cached is None or cached[0] is not compliance.ref_axes:
        cached = (compliance.ref_axes, robots.peak_moments(robot.with_chain(chain)))
        _PEAKS.clear()  # one reference at a time: the current estimate's
        _PEAKS[key] = cached
    peak = cached[1]
    layout = chain.layout
    for block, j, dirs in compliance.coefficient_blocks(chain.joint_names):
        scale[layout.block(block).slice] = np.maximum(peak[j, dirs], robots.NO_MOMENT) ** 2
    return scale


_PEAKS: dict = {}


class Criterion(ABC):
    """A design criterion: chooses the weight matrix G (or None for log-det)."""

    @abstractmethod
    def weight(self, chain: Chain, robot: Robot, rng: np.random.Generator) -> np.ndarray | None:
        """G (p, p) at the current estimate, or None for a log-det criterion."""

    def prepare(
        self, chain: Chain, P: np.ndarray, R: np.ndarray, robot: Robot, rng: np.random.Generator
    ) -> Prepared:
        return Prepared(chain, P, R, self.weight(chain, robot, rng), robot.camera, robot.sensor)


#: modules of this package that are not criteria: the compiled kernels
_NOT_CRITERIA = ("kernel",)


def available() -> list[str]:
    """Names of the criteria in this package."""
    return sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_")
                  and m.name not in _NOT_CRITERIA)  # fmt: skip


def get(name: str, **params) -> Criterion:
    """A criterion by module name, built with its parameters.

    Parameters set to None are left at the criterion's default (the selector configs declare every
    documented parameter as null, so that none needs Hydra's ``+``); a parameter that is set but
    that the criterion does not take is an error naming it, never silently ignored.
    """
    if name not in available():
        raise ValueError(f"selector.criterion '{name}' is unknown; choose one of {', '.join(available())}")
    module = importlib.import_module(f"{__name__}.{name}")
    signature = inspect.signature(module.CRITERION)
    accepted = {p.name for p in signature.parameters.values() if p.kind is p.POSITIONAL_OR_KEYWORD}
    given = {k: v for k, v in params.items() if v is not None}
    unknown = sorted(set(given) - accepted)
    if unknown:
        takes = f"takes {', '.join(sorted(accepted))}" if accepted else "takes no parameters"
        raise ValueError(f"selector.criterion_params.{unknown[0]}={given[unknown[0]]!r}: criterion '{name}' {takes}")
    return module.CRITERION(**given)
