"""Product-of-exponentials kinematics in point-on-axis form (docs/model.md).

Every quantity is expressed in the measurement frame (camera/base). Revolute
joint ``i`` rotates points about the line through ``points[i]`` along
``axes[i]``; ``marker`` is the marker position at ``theta = 0``::

    g_i(p) = R(w_i, theta_i) (p - v_i) + v_i
    y(theta) = g_1 ∘ g_2 ∘ … ∘ g_n (marker)

The flat parameter vector is ``x = [w_1, v_1, …, w_n, v_n, marker]``
(``6 n + 3`` numbers; :func:`bodyschema.body.layout.chain_layout` names its blocks and is where every
offset comes from). Axes are normalised inside the rotation, so the
Jacobian with respect to ``w_i`` carries the projection ``(I - ŵŵᵀ)/‖w‖``.

A chain may also carry the marker frame's orientation at ``theta = 0`` as a
rotation vector ``ρ`` (``x`` gains 3 numbers: ``6 n + 6``), for sensors that
measure the marker's full pose::

    R(theta) = R(w_1, theta_1) … R(w_n, theta_n) exp([ρ]×)

This module holds pure functions and the immutable :class:`Chain`; no I/O and
no configuration. The single-configuration kernel is compiled with numba and
the batch path loops over it, so there is one implementation for both the
optimiser's single calls and vectorised batches.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from bodyschema.body.layout import Layout, chain_layout

__all__ = [
    "Chain",
    "params_from_chain",
    "canonicalize",
    "forward",
    "param_jacobian",
    "forward_and_jacobian",
    "forward_many",
    "joint_frames",
    "rotation_matrix",
    "marker_orientation",
    "orientation_jacobian",
    "orientation_and_jacobian",
    "rotvec_to_matrix",
    "matrix_to_rotvec",
    "left_jacobian",
    "path_rotation",
    "transform_chain",
]



@dataclass(frozen=True, eq=False)
class Chain:
    """Immutable serial chain of revolute joints in the measurement frame.

    Parameters
    ----------
    axes : array, shape (n, 3)
        Joint axis directions (not necessarily unit length).
    points : array, shape (n, 3), metres
        One point on each joint axis.
    marker : array, shape (3,), metres
        Marker (end-effector) position at ``theta = 0``.
    marker_rotation : array, shape (3,), radians, optional
        Rotation vector of the marker frame's orientation at ``theta = 0`` (None: the chain
        models the marker's position only).
    """

    axes: np.ndarray
    points: np.ndarray
    marker: np.ndarray
    marker_rotation: np.ndarray | None = None

    def __reduce__(self):
        """Pickled and copied through the constructor, so that a copy's arrays are read-only too (numpy
        unpickles writable arrays: a resumed run's chain would otherwise differ from the run's own in its flags)."""
        return type(self), (self.axes, self.points, self.marker, self.marker_rotation)

    def __post_init__(self) -> None:
        axes = np.array(self.axes, dtype=float, copy=True).reshape(-1, 3)
        points = np.array(self.points, dtype=float, copy=True)
        marker = np.array(self.marker, dtype=float, copy=True)
        if points.shape != axes.shape:
            raise ValueError(f"points has shape {points.shape}, expected {axes.shape} to match axes")
        if marker.shape != (3,):
            raise ValueError(f"marker has shape {marker.shape}, expected (3,)")
        if axes.shape[0] == 0:
            raise ValueError("a chain needs at least one joint")
        if np.any(np.linalg.norm(axes, axis=1) == 0.0):
            bad = int(np.flatnonzero(np.linalg.norm(axes, axis=1) == 0.0)[0])
            raise ValueError(f"axis of joint {bad + 1} has zero length")
        rotation = None
        if self.marker_rotation is not None:
            rotation = np.array(self.marker_rotation, dtype=float, copy=True)
            if rotation.shape != (3,):
                raise ValueError(f"marker_rotation has shape {rotation.shape}, expected (3,)")
            rotation.setflags(write=False)
        for arr in (axes, points, marker):
            arr.setflags(write=False)
        object.__setattr__(self, "axes", axes)
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "marker", marker)
        object.__setattr__(self, "marker_rotation", rotation)

    @property
    def n_joints(self) -> int:
        return self.axes.shape[0]

    @property
    def oriented(self) -> bool:
        """Whether the chain carries the marker frame's orientation (3 more parameters)."""
        return self.marker_rotation is not None

    @property
    def n_actuated(self) -> int:
        """Entries of a configuration: every joint is actuated in a chain."""
        return self.n_joints

    #: the chain's one marker (the name of its layout block)
    marker_names = ("marker",)
    #: a chain is rigid (a body that bends is a tree: :mod:`bodyschema.body.compliance`)
    compliance = None

    def with_torques_from(self, other: Chain) -> Chain:
        """A rigid chain has no gravity torques to refresh: itself."""
        return self

    def marker_points(self, theta: np.ndarray, want_jac: bool = False):
        """Every marker's position, (…, 1, 3) metres, and with ``want_jac`` the Jacobian (…, 1, 3, p): the
        model interface a :class:`~bodyschema.body.tree.Body` shares (one marker here)."""
        if not want_jac:
            return forward(self, theta)[..., None, :]
        y, jac = forward_and_jacobian(self, theta)
        return y[..., None, :], jac[..., None, :, :]

    def marker_rotations(self, theta: np.ndarray, want_jac: bool = False):
        """Every marker frame's orientation (…, 1, 3, 3), and with ``want_jac`` its Jacobian as a spatial
        rotation vector (…, 1, 3, p) (the chain must carry the marker orientation)."""
        R, jac = _orientation(self, theta, want_jac)
        return (R[..., None, :, :], jac[..., None, :, :]) if want_jac else R[..., None, :, :]

    def canonical(self, reference: np.ndarray | None = None) -> Chain:
        """:func:`canonicalize` (unit axes, axis points nearest ``reference``)."""
        return canonicalize(self, reference)

    @property
    def layout(self) -> Layout:
        """The parameter layout: ``joint1 … jointN`` twists, ``marker`` (and ``marker.rotation``)."""
        return chain_layout(self.n_joints, self.oriented)

    @property
    def n_params(self) -> int:
        return self.layout.size

    def observable_basis(self, basis: np.ndarray | None = None) -> np.ndarray:
        """U (p, r) of :meth:`Layout.observable_basis` at this chain's axes (``basis``: their normal planes)."""
        return self.layout.observable_basis(self.axes, basis)

    def with_params(self, x: np.ndarray) -> Chain:
        """The chain of the same shape (joints, orientation or not) with the parameters ``x`` (p,)."""
        x = np.asarray(x, dtype=float)
        layout = self.layout
        if x.shape != (layout.size,):
            raise ValueError(f"parameter vector has shape {x.shape}, expected ({layout.size},) for a "
                             f"{self.n_joints}-joint chain{' with the marker orientation' if self.oriented else ''}")
        twists = layout.of_kind("twist")
        axes = np.array([x[b.axis] for b in twists])
        points = np.array([x[b.point] for b in twists])
        rotation = x[layout.block("marker.rotation").slice] if self.oriented else None
        return Chain(axes, points, x[layout.block("marker").slice], rotation)

    def with_marker_rotation(self, rotation: np.ndarray | None) -> Chain:
        """The same chain with the marker orientation ``rotation`` (3,) rotation vector (None: none)."""
        return Chain(self.axes, self.points, self.marker, rotation)

    def forward(self, theta: np.ndarray) -> np.ndarray:
        """Marker position, see :func:`forward`."""
        return forward(self, theta)

    def param_jacobian(self, theta: np.ndarray) -> np.ndarray:
        """Jacobian in the parameters, see :func:`param_jacobian`."""
        return param_jacobian(self, theta)

    def params(self) -> np.ndarray:
        """Flat parameter vector (p,) in the order of :attr:`layout`."""
        return params_from_chain(self)

    def allclose(self, other: Chain, atol: float = 1e-12) -> bool:
        return bool(np.allclose(self.params(), other.params(), rtol=0.0, atol=atol))


def params_from_chain(chain: Chain) -> np.ndarray:
    """Flat parameter vector in the order of :attr:`Chain.layout`: ``[w_1, v_1, …, w_n, v_n, marker(, ρ)]``."""
    layout = chain.layout
    x = np.empty(layout.size)
    for b, axis, point in zip(layout.of_kind("twist"), chain.axes, chain.points):
        x[b.axis], x[b.point] = axis, point
    x[layout.block("marker").slice] = chain.marker
    if chain.oriented:
        x[layout.block("marker.rotation").slice] = chain.marker_rotation
    return x


def canonicalize(chain: Chain, reference: np.ndarray | None = None) -> Chain:
    """Remove the unobservable directions: unit axes, axis points nearest a reference.

    Sliding ``v_i`` along ``w_i`` and scaling ``w_i`` leave every prediction
    unchanged; this picks one representative so that those directions never drift.

    Parameters
    ----------
    chain : Chain
    reference : array, shape (n, 3) or (3,), metres, optional
        Each axis point is moved to the point of its axis line closest to its
        reference point. Defaults to the measurement-frame origin.
    """
    axes = chain.axes / np.linalg.norm(chain.axes, axis=1, keepdims=True)
    ref = np.zeros(3) if reference is None else np.asarray(reference, dtype=float)
    offset = chain.points - ref
    points = ref + offset - axes * np.sum(offset * axes, axis=1, keepdims=True)
    rotation = chain.marker_rotation
    if rotation is not None:  # the same rotation with |ρ| <= π, so the chart never wraps
        angle = float(np.linalg.norm(rotation))
        if angle > math.pi:
            rotation = rotation * (1.0 - 2.0 * math.pi / angle)
    return Chain(axes, points, chain.marker, rotation)


@numba.njit(cache=True)
def _rotation(w: np.ndarray, theta: float, out: np.ndarray) -> None:
    """Rodrigues rotation about unit axis ``w`` by ``theta`` into ``out`` (3, 3)."""
    s = np.sin(theta)
    c1 = 1.0 - np.cos(theta)
    x, y, z = w[0], w[1], w[2]
    out[0, 0] = 1.0 - c1 * (y * y + z * z)
    out[0, 1] = -s * z + c1 * x * y
    out[0, 2] = s * y + c1 * x * z
    out[1, 0] = s * z + c1 * x * y
    out[1, 1] = 1.0 - c1 * (x * x + z * z)
    out[1, 2] = -s * x + c1 * y * z
    out[2, 0] = -s * y + c1 * x * z
    out[2, 1] = s * x + c1 * y * z
    out[2, 2] = 1.0 - c1 * (x * x + y * y)


@numba.njit(cache=True)
def _unit_rotation(axis, theta, unit, norms, i, rot):
    """unit = axis / ‖axis‖ (its norm into norms[i]) and rot its rotation by theta (the start of every kernel)."""
    nrm = np.sqrt(axis[0] ** 2 + axis[1] ** 2 + axis[2] ** 2)
    norms[i] = nrm
    for k in range(3):
        unit[k] = axis[k] / nrm
    _rotation(unit, theta, rot)


@numba.njit(cache=True)
def _fk_jac_one(axes, points, marker, theta, cols, marker_col, y_out, jac_out, want_jac):
    """Forward kinematics (and parameter Jacobian) for one configuration of a serial path.

    axes, points : (n, 3); marker : (3,); theta : (n,)
    cols : (n,) int — the layout's offset of each joint's twist block; marker_col : the marker block's
    y_out : (3,) written; jac_out : (3, p) — those columns written when ``want_jac`` (others untouched,
    so one path of a tree fills its own blocks of the tree's Jacobian).
    """
    n = axes.shape[0]
    unit = np.empty((n, 3))
    norms = np.empty(n)
    rots = np.empty((n, 3, 3))
    for i in range(n):
        _unit_rotation(axes[i], theta[i], unit[i], norms, i, rots[i])
    # Backward pass: inner[i] = g_(i+1) ∘ … ∘ g_n (marker), inner[n] = marker.
    inner = np.empty((n + 1, 3))
    for k in range(3):
        inner[n, k] = marker[k]
    for i in range(n - 1, -1, -1):
        d0 = inner[i + 1, 0] - points[i, 0]
        d1 = inner[i + 1, 1] - points[i, 1]
        d2 = inner[i + 1, 2] - points[i, 2]
        for r in range(3):
            inner[i, r] = rots[i, r, 0] * d0 + rots[i, r, 1] * d1 + rots[i, r, 2] * d2 + points[i, r]
    for k in range(3):
        y_out[k] = inner[0, k]
    if not want_jac:
        return
    # Forward pass with the cumulative rotation R_<i.
    cum = np.eye(3)
    nxt = np.empty((3, 3))
    local = np.empty((3, 3))
    proj = np.empty((3, 3))
    blk = np.empty((3, 3))
    for i in range(n):
        s = np.sin(theta[i])
        c1 = 1.0 - np.cos(theta[i])
        w = unit[i]
        u0 = inner[i + 1, 0] - points[i, 0]
        u1 = inner[i + 1, 1] - points[i, 1]
        u2 = inner[i + 1, 2] - points[i, 2]
        wu = w[0] * u0 + w[1] * u1 + w[2] * u2
        # local = -s [u]x + c1 (w u^T + (w.u) I)
        local[0, 0] = c1 * (w[0] * u0 + wu)
        local[0, 1] = s * u2 + c1 * w[0] * u1
        local[0, 2] = -s * u1 + c1 * w[0] * u2
        local[1, 0] = -s * u2 + c1 * w[1] * u0
        local[1, 1] = c1 * (w[1] * u1 + wu)
        local[1, 2] = s * u0 + c1 * w[1] * u2
        local[2, 0] = s * u1 + c1 * w[2] * u0
        local[2, 1] = -s * u0 + c1 * w[2] * u1
        local[2, 2] = c1 * (w[2] * u2 + wu)
        inv = 1.0 / norms[i]
        for r in range(3):
            for c in range(3):
                proj[r, c] = ((1.0 if r == c else 0.0) - w[r] * w[c]) * inv
        # blk = local @ proj
        for r in range(3):
            for c in range(3):
                blk[r, c] = local[r, 0] * proj[0, c] + local[r, 1] * proj[1, c] + local[r, 2] * proj[2, c]
        # nxt = cum @ R_i
        for r in range(3):
            for c in range(3):
                nxt[r, c] = cum[r, 0] * rots[i, 0, c] + cum[r, 1] * rots[i, 1, c] + cum[r, 2] * rots[i, 2, c]
        col = cols[i]
        for r in range(3):
            for c in range(3):
                jac_out[r, col + c] = cum[r, 0] * blk[0, c] + cum[r, 1] * blk[1, c] + cum[r, 2] * blk[2, c]
                # dy/dv_i = R_<i (I - R_i) = R_<i - R_<(i+1)
                jac_out[r, col + 3 + c] = cum[r, c] - nxt[r, c]
        for r in range(3):
            for c in range(3):
                cum[r, c] = nxt[r, c]
    for r in range(3):
        for c in range(3):
            jac_out[r, marker_col + c] = cum[r, c]


@numba.njit(cache=True)
def _fk_jac_batch(axes, points, marker, thetas, cols, marker_col, y_out, jac_out, want_jac):
    """Batch driver over :func:`_fk_jac_one`; thetas (m, n), y_out (m, 3), jac_out (m, 3, p)."""
    for k in range(thetas.shape[0]):
        _fk_jac_one(axes, points, marker, thetas[k], cols, marker_col, y_out[k], jac_out[k], want_jac)


@numba.njit(cache=True)
def _forward_params_batch(params, theta, cols, marker_col, y_out):
    """Marker position (k, 3) of k flat parameter vectors (k, p) at one configuration (n,); ``cols``
    and ``marker_col`` are the layout's offsets of the twist blocks and the marker."""
    n = theta.shape[0]
    dummy = np.empty((1, 1))
    axes = np.empty((n, 3))
    points = np.empty((n, 3))
    for k in range(params.shape[0]):
        for i in range(n):
            for c in range(3):
                axes[i, c] = params[k, cols[i] + c]
                points[i, c] = params[k, cols[i] + 3 + c]
        _fk_jac_one(axes, points, params[k, marker_col : marker_col + 3], theta, cols, marker_col, y_out[k], dummy,
                    False)  # fmt: skip


def forward_many(chain: Chain, params: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Marker positions of many parameter vectors of ``chain``'s layout at one configuration.

    Parameters
    ----------
    chain : Chain — whose :attr:`Chain.layout` the vectors follow
    params : array, shape (k, p) — flat parameter vectors (see :func:`params_from_chain`)
    theta : array, shape (n,), radians

    Returns
    -------
    y : array, shape (k, 3), metres
    """
    params = np.ascontiguousarray(params, dtype=float)
    theta = np.ascontiguousarray(theta, dtype=float)
    layout = chain.layout
    if params.ndim != 2 or params.shape[1] != layout.size:
        raise ValueError(f"params has shape {params.shape}, expected (k, {layout.size})")
    if theta.shape != (chain.n_joints,):
        raise ValueError(f"theta has shape {theta.shape}, expected ({chain.n_joints},)")
    y = np.empty((params.shape[0], 3))
    _forward_params_batch(params, theta, layout.twist_offsets(), layout.block("marker").offset, y)
    return y


def _as_theta(chain: Chain, theta: np.ndarray) -> tuple[np.ndarray, bool]:
    theta = np.asarray(theta, dtype=float)
    single = theta.ndim == 1
    theta2 = np.ascontiguousarray(theta.reshape(1, -1) if single else theta)
    if theta2.ndim != 2 or theta2.shape[1] != chain.n_joints:
        raise ValueError(
            f"theta has shape {theta.shape}, expected ({chain.n_joints},) or (m, {chain.n_joints})"
        )
    return theta2, single


def _evaluate(chain: Chain, theta: np.ndarray, want_jac: bool):
    theta2, single = _as_theta(chain, theta)
    m = theta2.shape[0]
    y = np.empty((m, 3))
    layout = chain.layout
    # zeros: the kernel writes the twist and marker columns; the marker orientation's stay 0
    jac = (np.zeros if chain.oriented else np.empty)((m, 3, layout.size) if want_jac else (m, 1, 1))
    _fk_jac_batch(chain.axes, chain.points, chain.marker, theta2, layout.twist_offsets(),
                  layout.block("marker").offset, y, jac, want_jac)  # fmt: skip
    if single:
        return y[0], jac[0]
    return y, jac


def forward(chain: Chain, theta: np.ndarray) -> np.ndarray:
    """Marker position in the measurement frame.

    Parameters
    ----------
    chain : Chain
    theta : array, shape (n,) or (m, n), radians

    Returns
    -------
    y : array, shape (3,) or (m, 3), metres
    """
    return _evaluate(chain, theta, False)[0]


def param_jacobian(chain: Chain, theta: np.ndarray) -> np.ndarray:
    """Analytic Jacobian of the marker position in the parameters.

    Returns
    -------
    jac : array, shape (3, p) or (m, 3, p)
        Columns ordered as :attr:`Chain.layout`.
    """
    return _evaluate(chain, theta, True)[1]


def forward_and_jacobian(chain: Chain, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both :func:`forward` and :func:`param_jacobian` in one pass."""
    return _evaluate(chain, theta, True)


def rotation_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) about ``axis`` (normalised here) by ``angle`` radians."""
    axis = np.asarray(axis, dtype=float)
    out = np.empty((3, 3))
    _rotation(axis / np.linalg.norm(axis), float(angle), out)
    return out


def joint_frames(chain: Chain, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint axes and axis points moved to configuration ``theta``.

    Joint ``i`` is carried by the joints before it: its axis becomes
    ``R_<i ŵ_i`` and its point ``g_1 ∘ … ∘ g_(i-1)(v_i)``.

    Parameters
    ----------
    theta : array, shape (n,), radians

    Returns
    -------
    axes : array, shape (n, 3), unit, measurement frame
    points : array, shape (n, 3), metres, measurement frame
    """
    theta, single = _as_theta(chain, theta)
    if not single:
        raise ValueError("joint_frames takes one configuration of shape (n,)")
    theta = theta[0]
    unit = chain.axes / np.linalg.norm(chain.axes, axis=1, keepdims=True)
    cum = np.eye(3)
    shift = np.zeros(3)  # the composed map so far is p -> cum @ p + shift
    axes = np.empty_like(unit)
    points = np.empty_like(unit)
    for i in range(chain.n_joints):
        axes[i] = cum @ unit[i]
        points[i] = cum @ chain.points[i] + shift
        rot = rotation_matrix(unit[i], theta[i])
        # p -> cum (rot (p - v) + v) + shift
        shift = cum @ (chain.points[i] - rot @ chain.points[i]) + shift
        cum = cum @ rot
    return axes, points


# --- the marker frame's orientation (chains with ``marker_rotation``) -----------------------------


def _skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices (..., 3, 3) of vectors (..., 3)."""
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2], out[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    out[..., 1, 0], out[..., 2, 0], out[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    return out


def rotvec_to_matrix(rotvec: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of rotation vectors (..., 3), radians (Rodrigues)."""
    rotvec = np.asarray(rotvec, dtype=float)
    angle = np.linalg.norm(rotvec, axis=-1)[..., None, None]
    K = _skew(rotvec)
    small = angle < 1e-8
    safe = np.where(small, 1.0, angle)
    a = np.where(small, 1.0 - angle**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - angle**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    return np.eye(3) + a * K + b * (K @ K)


def matrix_to_rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) of rotation matrices (..., 3, 3), angle in [0, π] (scipy's log map)."""
    from scipy.spatial.transform import Rotation

    R = np.array(R, dtype=float)  # a writable copy: scipy refuses read-only buffers
    return Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec().reshape(R.shape[:-2] + (3,))


def left_jacobian(rotvec: np.ndarray) -> np.ndarray:
    """Left Jacobian (3, 3) of SO(3) at ``rotvec``: d exp(ω) = [J_l(ω) dω]× exp(ω)."""
    rotvec = np.asarray(rotvec, dtype=float)
    angle = float(np.linalg.norm(rotvec))
    K = _skew(rotvec)
    if angle < 1e-6:
        return np.eye(3) + 0.5 * K + (K @ K) / 6.0
    return (np.eye(3) + (1.0 - math.cos(angle)) / angle**2 * K
            + (angle - math.sin(angle)) / angle**3 * (K @ K))  # fmt: skip


def marker_orientation(chain: Chain, theta: np.ndarray) -> np.ndarray:
    """Orientation of the marker frame in the measurement frame.

    Parameters
    ----------
    chain : Chain with ``marker_rotation``
    theta : array, shape (n,) or (m, n), radians

    Returns
    -------
    R : array, shape (3, 3) or (m, 3, 3)
    """
    return _orientation(chain, theta, False)[0]


def orientation_jacobian(chain: Chain, theta: np.ndarray) -> np.ndarray:
    """Jacobian of the marker orientation in the parameters, as a spatial rotation vector.

    A change dx of the parameters turns the orientation by ``[φ]× R`` with ``φ = J dx``:
    joint ``i`` contributes ``R_<i θ_i J_l(ŵ_i θ_i) (I − ŵŵᵀ)/‖w_i‖`` in its axis columns,
    the marker orientation ``R_joints J_l(ρ)`` in the last three; points and marker position
    contribute nothing.

    Returns
    -------
    jac : array, shape (3, p) or (m, 3, p), columns ordered as :attr:`Chain.layout`
    """
    return _orientation(chain, theta, True)[1]


def orientation_and_jacobian(chain: Chain, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both :func:`marker_orientation` and :func:`orientation_jacobian` in one pass."""
    return _orientation(chain, theta, True)


def _orientation(chain: Chain, theta: np.ndarray, want_jac: bool):
    if not chain.oriented:
        raise ValueError("the chain has no marker orientation (marker_rotation is None)")
    theta2, single = _as_theta(chain, theta)
    layout = chain.layout
    R, jac = path_rotation(chain.axes, theta2, layout.twist_offsets(), chain.marker_rotation,
                           layout.block("marker.rotation").offset, layout.size, want_jac)  # fmt: skip
    if single:
        return R[0], None if jac is None else jac[0]
    return R, jac


def path_rotation(axes: np.ndarray, thetas: np.ndarray, cols: np.ndarray, rotvec: np.ndarray, rotvec_col: int,
                  p: int, want_jac: bool = True) -> tuple[np.ndarray, np.ndarray | None]:  # fmt: skip
    """Orientation ``R = R(w_1, θ_1) … R(w_k, θ_k) exp([ρ]×)`` of a frame carried by a serial path of joints,
    and its Jacobian as a spatial rotation vector (a change dx turns R by ``[J dx]× R``).

    Parameters
    ----------
    axes : (k, 3) the path's joint axes (any length); thetas : (m, k) radians
    cols : (k,) int — the layout offsets of the path's twist blocks (the axis numbers are the first 3)
    rotvec : (3,) the frame's orientation at θ = 0 (rotation vector); rotvec_col : its block's offset
        (−1: fixed, no columns)
    p : the layout's size

    Returns
    -------
    R : (m, 3, 3); jac : (m, 3, p) or None — joint i contributes ``R_<i θ_i J_l(ŵ_i θ_i) (I − ŵŵᵀ)/‖w_i‖``
    in its axis columns, the rotation ``R_path J_l(ρ)`` in its own; axis points contribute nothing.
    """
    axes = np.asarray(axes, dtype=float).reshape(-1, 3)
    m, k = thetas.shape
    norms = np.linalg.norm(axes, axis=1)
    unit = axes / norms[:, None]
    rots = rotvec_to_matrix(unit[None, :, :] * thetas[:, :, None])  # (m, k, 3, 3)
    jac = np.zeros((m, 3, p)) if want_jac else None
    cum = np.broadcast_to(np.eye(3), (m, 3, 3)).copy()  # R_<i
    for i in range(k):
        if want_jac:
            K = _skew(unit[i])
            t = thetas[:, i][:, None, None]
            # θ J_l(ŵθ) = θ I + (1 − cos θ)[ŵ]× + (θ − sin θ)[ŵ]×², regular at θ = 0
            theta_jl = t * np.eye(3) + (1.0 - np.cos(t)) * K + (t - np.sin(t)) * (K @ K)
            proj = (np.eye(3) - np.outer(unit[i], unit[i])) / norms[i]
            jac[:, :, cols[i] : cols[i] + 3] = cum @ theta_jl @ proj
        cum = cum @ rots[:, i]
    R = cum @ rotvec_to_matrix(rotvec)
    if want_jac and rotvec_col >= 0:
        jac[:, :, rotvec_col : rotvec_col + 3] = cum @ left_jacobian(rotvec)
    return R, jac


def transform_chain(chain: Chain, rotation: np.ndarray, translation: np.ndarray) -> Chain:
    """The same chain expressed in another frame, where a point p becomes ``rotation @ p + translation``.

    Axes rotate, axis points and the marker move, the marker orientation (if any) is pre-rotated;
    every prediction transforms the same way.
    """
    R, t = np.asarray(rotation, dtype=float), np.asarray(translation, dtype=float)
    rotation_vec = None
    if chain.oriented:
        rotation_vec = matrix_to_rotvec(R @ rotvec_to_matrix(chain.marker_rotation))
    return Chain(chain.axes @ R.T, chain.points @ R.T + t, R @ chain.marker + t, rotation_vec)
