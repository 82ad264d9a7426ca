"""Product-of-exponentials kinematics in point-on-axis form (docs/model.md).

Every quantity is expressed in the measurement frame (camera/base). Revolute
joint ``i`` rotates points about the line through ``points[i]`` along
``axes[i]``; ``marker`` is the marker position at ``theta = 0``::

    g_i(p) = R(w_i, theta_i) (p - v_i) + v_i
    y(theta) = g_1 ∘ g_2 ∘ … ∘ g_n (marker)

The flat parameter vector is ``x = [w_1, v_1, …, w_n, v_n, marker]``
(``6 n + 3`` numbers). Axes are normalised inside the rotation, so the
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

__all__ = [
    "Chain",
    "chain_from_params",
    "params_from_chain",
    "canonicalize",
    "forward",
    "param_jacobian",
    "forward_and_jacobian",
    "forward_many",
    "joint_frames",
    "rotation_matrix",
    "n_params",
    "marker_orientation",
    "orientation_jacobian",
    "orientation_and_jacobian",
    "rotvec_to_matrix",
    "matrix_to_rotvec",
    "left_jacobian",
    "transform_chain",
]


def n_params(n_joints: int) -> int:
    """Number of parameters ``6 n + 3`` of an ``n``-joint chain."""
    return 6 * n_joints + 3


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
    def n_params(self) -> int:
        return n_params(self.n_joints) + (3 if self.oriented else 0)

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
        """Flat parameter vector, shape (6 n + 3,) or (6 n + 6,) when oriented."""
        return params_from_chain(self)

    def allclose(self, other: Chain, atol: float = 1e-12) -> bool:
        return bool(np.allclose(self.params(), other.params(), rtol=0.0, atol=atol))


def params_from_chain(chain: Chain) -> np.ndarray:
    """Flat parameter vector ``[w_1, v_1, …, w_n, v_n, marker(, ρ)]``, shape (6 n + 3,) or (6 n + 6,)."""
    per_joint = np.concatenate([chain.axes, chain.points], axis=1).ravel()
    if chain.oriented:
        return np.concatenate([per_joint, chain.marker, chain.marker_rotation])
    return np.concatenate([per_joint, chain.marker])


def chain_from_params(x: np.ndarray) -> Chain:
    """Chain from a flat parameter vector of shape (6 n + 3,), or (6 n + 6,) with the marker orientation.

    The two lengths never collide: 6 n + 3 is an odd multiple of 3, 6 n + 6 a multiple of 6.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size % 3 != 0 or x.size < 9:
        raise ValueError(f"parameter vector of length {x.size} is not 6 n + 3 (or 6 n + 6) for any n >= 1")
    if x.size % 6 == 0:
        per_joint = x[:-6].reshape(-1, 6)
        return Chain(per_joint[:, :3], per_joint[:, 3:], x[-6:-3], x[-3:])
    per_joint = x[:-3].reshape(-1, 6)
    return Chain(per_joint[:, :3], per_joint[:, 3:], x[-3:])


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
def _fk_jac_one(axes, points, marker, theta, y_out, jac_out, want_jac):
    """Forward kinematics (and parameter Jacobian) for one configuration.

    axes, points : (n, 3); marker : (3,); theta : (n,)
    y_out : (3,) written; jac_out : (3, 6 n + 3) written when ``want_jac``.
    """
    n = axes.shape[0]
    unit = np.empty((n, 3))
    norms = np.empty(n)
    rots = np.empty((n, 3, 3))
    for i in range(n):
        nrm = np.sqrt(axes[i, 0] ** 2 + axes[i, 1] ** 2 + axes[i, 2] ** 2)
        norms[i] = nrm
        for k in range(3):
            unit[i, k] = axes[i, k] / nrm
        _rotation(unit[i], theta[i], rots[i])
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
        col = 6 * i
        for r in range(3):
            for c in range(3):
                jac_out[r, col + c] = cum[r, 0] * blk[0, c] + cum[r, 1] * blk[1, c] + cum[r, 2] * blk[2, c]
                # dy/dv_i = R_<i (I - R_i) = R_<i - R_<(i+1)
                jac_out[r, col + 3 + c] = cum[r, c] - nxt[r, c]
        for r in range(3):
            for c in range(3):
                cum[r, c] = nxt[r, c]
    col = 6 * n
    for r in range(3):
        for c in range(3):
            jac_out[r, col + c] = cum[r, c]


@numba.njit(cache=True)
def _fk_jac_batch(axes, points, marker, thetas, y_out, jac_out, want_jac):
    """Batch driver over :func:`_fk_jac_one`; thetas (m, n), y_out (m, 3), jac_out (m, 3, p)."""
    for k in range(thetas.shape[0]):
        _fk_jac_one(axes, points, marker, thetas[k], y_out[k], jac_out[k], want_jac)


@numba.njit(cache=True)
def _forward_params_batch(params, theta, y_out):
    """Marker position (k, 3) of k flat parameter vectors (k, 6 n + 3) at one configuration (n,)."""
    n = theta.shape[0]
    dummy = np.empty((1, 1))
    for k in range(params.shape[0]):
        per_joint = params[k, : 6 * n].reshape(n, 6)
        _fk_jac_one(per_joint[:, :3], per_joint[:, 3:], params[k, 6 * n :], theta, y_out[k], dummy, False)


def forward_many(params: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Marker positions of many parameter vectors at one configuration.

    Parameters
    ----------
    params : array, shape (k, 6 n + 3) — flat parameter vectors (see :func:`params_from_chain`)
    theta : array, shape (n,), radians

    Returns
    -------
    y : array, shape (k, 3), metres
    """
    params = np.ascontiguousarray(params, dtype=float)
    theta = np.ascontiguousarray(theta, dtype=float)
    if params.ndim != 2 or params.shape[1] != n_params(theta.size):
        raise ValueError(f"params has shape {params.shape}, expected (k, {n_params(theta.size)})")
    y = np.empty((params.shape[0], 3))
    _forward_params_batch(params, theta, y)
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
    p = n_params(chain.n_joints)
    jac = np.empty((m, 3, p) if want_jac else (m, 1, 1))
    _fk_jac_batch(chain.axes, chain.points, chain.marker, theta2, y, jac, want_jac)
    if want_jac and chain.oriented:  # the position does not depend on the marker orientation
        jac = np.concatenate([jac, np.zeros((m, 3, 3))], axis=2)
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
    jac : array, shape (3, 6 n + 3) or (m, 3, 6 n + 3)
        Columns ordered as :func:`params_from_chain`.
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


def _joint_rotations(chain: Chain, theta2: np.ndarray) -> np.ndarray:
    """Joint rotations (m, n, 3, 3) at configurations (m, n)."""
    unit = chain.axes / np.linalg.norm(chain.axes, axis=1, keepdims=True)
    return rotvec_to_matrix(unit[None, :, :] * theta2[:, :, None])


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
    jac : array, shape (3, 6 n + 6) or (m, 3, 6 n + 6)
    """
    return _orientation(chain, theta, True)[1]


def orientation_and_jacobian(chain: Chain, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both :func:`marker_orientation` and :func:`orientation_jacobian` in one pass."""
    return _orientation(chain, theta, True)


def _orientation(chain: Chain, theta: np.ndarray, want_jac: bool):
    if not chain.oriented:
        raise ValueError("the chain has no marker orientation (marker_rotation is None)")
    theta2, single = _as_theta(chain, theta)
    m, n = theta2.shape
    unit = chain.axes / np.linalg.norm(chain.axes, axis=1, keepdims=True)
    norms = np.linalg.norm(chain.axes, axis=1)
    rots = _joint_rotations(chain, theta2)
    jac = np.zeros((m, 3, 6 * n + 6)) if want_jac else None
    cum = np.broadcast_to(np.eye(3), (m, 3, 3)).copy()  # R_<i
    for i in range(n):
        if want_jac:
            K = _skew(unit[i])
            t = theta2[:, i][:, None, None]
            # θ J_l(ŵθ) = θ I + (1 − cos θ)[ŵ]× + (θ − sin θ)[ŵ]×², regular at θ = 0
            theta_jl = t * np.eye(3) + (1.0 - np.cos(t)) * K + (t - np.sin(t)) * (K @ K)
            proj = (np.eye(3) - np.outer(unit[i], unit[i])) / norms[i]
            jac[:, :, 6 * i : 6 * i + 3] = cum @ theta_jl @ proj
        cum = cum @ rots[:, i]
    R = cum @ rotvec_to_matrix(chain.marker_rotation)
    if want_jac:
        jac[:, :, 6 * n + 3 :] = cum @ left_jacobian(chain.marker_rotation)
    if single:
        return R[0], None if jac is None else jac[0]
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
