"""A tree's measurement compiled: every marker's points or pixels, their Jacobian and what is seen.

:class:`CompiledTree` packs a body and its cameras into arrays once; one numba call
(:func:`_measure`) then returns every marker's measurement at one configuration — base-frame points,
or pixels of cameras fixed or carried by the body — its Jacobian in the layout's parameters, and
which markers every camera sees. The criteria's gains (:mod:`bodyschema.criteria.kernel`) and the
learner's prediction of a servoing head run on it; :class:`~bodyschema.body.tree.Body`'s numpy
methods are the reference it is tested against.

Every camera is a frame on a joint's link (``joint`` −1: the base) with its pose at q = 0 and, when it
is learned, its mount block's offset (−1: fixed); a camera fixed in the measurement frame is one on
the base.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from bodyschema.body.compiled import _frames, _map, _point_jacobian, _rotation_jacobian
from bodyschema.body.compliance import _bend_frames, _bend_point, _bend_rotation, _deflect
from bodyschema.body.kinematics import _rotation, left_jacobian, rotvec_to_matrix
from bodyschema.sensors.camera import PACK_SIZE, _project_one

__all__ = ["CompiledTree"]


@numba.njit(cache=True)
def _turn(rotvec, R):
    """R (3, 3) ← exp([rotvec]×) R in place."""
    angle = math.sqrt(rotvec[0] ** 2 + rotvec[1] ** 2 + rotvec[2] ** 2)
    if angle == 0.0:
        return
    E = np.empty((3, 3))
    _rotation(rotvec / angle, angle, E)
    out = E @ R
    for r in range(3):
        for c in range(3):
            R[r, c] = out[r, c]


@numba.njit(cache=True)
def _measure(q, coupling, offset, axes, points, parents, cols, m_joint, m_pos, m_col, c_joint, c_rot, c_trans,
             c_col, c_jl, cams, bend, want_jac, z, H, seen):  # fmt: skip
    """Every marker's measurement of one configuration q (k,).

    No cameras (``cams`` with 0 rows): base-frame points, z (3 K,), H (3 K, p). Cameras: z (2 c K,) — marker
    by marker, camera by camera — and H (2 c K, p); ``seen`` (K,) whether every camera sees the marker.
    H must be zero on entry (only the columns of the blocks on the paths are written).
    ``bend``: the body's compliance (:meth:`CompiledTree._pack_bend`; entry 11 False: rigid) — the
    measurement is then at the deflected configuration, with the deflection's columns — and scratch.
    """
    n = axes.shape[0]
    theta = coupling @ q + offset
    bends = bend[11]
    angles, dcols, dvals, dirs, centres = bend[12], bend[13], bend[14], bend[15], bend[16]  # scratch
    if bends:
        _deflect(theta, parents, bend[0], bend[1], bend[2], bend[3], bend[4], bend[5], bend[6], bend[7], bend[8],
                 bend[9], bend[10], angles, dcols, dvals)  # fmt: skip
        for j in range(n):
            theta[j] += angles[j, 0]
    unit, norms = np.empty((n, 3)), np.empty(n)
    rots, cum, shift = np.empty((n, 3, 3)), np.empty((n, 3, 3)), np.empty((n, 3))
    _frames(axes, points, parents, theta, unit, norms, rots, cum, shift)
    if bends:
        _bend_frames(points, parents, unit, cum, shift, bend[5], dirs, centres)
    n_cams = cams.shape[0]
    K = m_joint.shape[0]
    p = H.shape[1]
    y = np.empty(3)
    Jy = np.zeros((3, p))
    if n_cams == 0:
        for k in range(K):
            _map(m_joint[k], cum, shift, m_pos[k], y)
            for r in range(3):
                z[3 * k + r] = y[r]
            seen[k] = True
            if want_jac:
                _point_jacobian(m_joint[k], y, m_col[k], parents, points, unit, norms, rots, theta, cum, shift,
                                cols, H[3 * k : 3 * k + 3])  # fmt: skip
            if bends:
                _bend_point(m_joint[k], y, parents, dirs, centres, angles, dcols, dvals, want_jac, H[3 * k : 3 * k + 3])
                for r in range(3):
                    z[3 * k + r] = y[r]
        return
    # each camera's pose: R_c = map rotation · R_M, t_c = map (t_M)
    Rc = np.empty((n_cams, 3, 3))
    tc = np.empty((n_cams, 3))
    Jt = np.zeros((n_cams, 3, p))
    Jw = np.zeros((n_cams, 3, p))
    turn = np.empty(3)
    for c in range(n_cams):
        j = c_joint[c]
        for r in range(3):
            for s in range(3):
                acc = 0.0
                for k2 in range(3):
                    acc += (cum[j, r, k2] if j >= 0 else (1.0 if r == k2 else 0.0)) * c_rot[c, k2, s]
                Rc[c, r, s] = acc
        _map(j, cum, shift, c_trans[c], tc[c])
        if want_jac:
            _point_jacobian(j, tc[c], c_col[c] + 3 if c_col[c] >= 0 else -1, parents, points, unit, norms, rots, theta,
                            cum, shift, cols, Jt[c])  # fmt: skip
            _rotation_jacobian(j, parents, unit, norms, theta, cum, cols, c_col[c], c_jl[c], Jw[c])
        if bends:  # the camera turns and moves with the lateral deflection of its path
            _bend_point(j, tc[c], parents, dirs, centres, angles, dcols, dvals, want_jac, Jt[c])
            _bend_rotation(j, parents, dirs, angles, dcols, dvals, want_jac, turn, Jw[c])
            _turn(turn, Rc[c])
    pc = np.empty(3)
    rel = np.empty(3)
    A = np.empty((2, 3))
    world = np.empty((3, p))
    for k in range(K):
        _map(m_joint[k], cum, shift, m_pos[k], y)
        if want_jac:
            for r in range(3):
                for s in range(p):
                    Jy[r, s] = 0.0
            _point_jacobian(m_joint[k], y, m_col[k], parents, points, unit, norms, rots, theta, cum, shift, cols, Jy)
        if bends:
            _bend_point(m_joint[k], y, parents, dirs, centres, angles, dcols, dvals, want_jac, Jy)
        ok = True
        for c in range(n_cams):
            for r in range(3):
                rel[r] = y[r] - tc[c, r]
            for r in range(3):
                pc[r] = Rc[c, 0, r] * rel[0] + Rc[c, 1, r] * rel[1] + Rc[c, 2, r] * rel[2]
            row = 2 * n_cams * k + 2 * c
            ok &= _project_one(cams[c], pc, z[row : row + 2], A)
            if not want_jac:
                continue
            # ∂p^c = R_cᵀ (∂y − ∂t_c + [y − t_c]× ∂ω_c)
            for s in range(p):
                w0, w1, w2 = Jw[c, 0, s], Jw[c, 1, s], Jw[c, 2, s]
                world[0, s] = Jy[0, s] - Jt[c, 0, s] + (rel[1] * w2 - rel[2] * w1)
                world[1, s] = Jy[1, s] - Jt[c, 1, s] + (rel[2] * w0 - rel[0] * w2)
                world[2, s] = Jy[2, s] - Jt[c, 2, s] + (rel[0] * w1 - rel[1] * w0)
            for a in range(2):
                g0 = A[a, 0] * Rc[c, 0, 0] + A[a, 1] * Rc[c, 0, 1] + A[a, 2] * Rc[c, 0, 2]
                g1 = A[a, 0] * Rc[c, 1, 0] + A[a, 1] * Rc[c, 1, 1] + A[a, 2] * Rc[c, 1, 2]
                g2 = A[a, 0] * Rc[c, 2, 0] + A[a, 1] * Rc[c, 2, 1] + A[a, 2] * Rc[c, 2, 2]
                for s in range(p):
                    H[row + a, s] = g0 * world[0, s] + g1 * world[1, s] + g2 * world[2, s]
        seen[k] = ok


@numba.njit(cache=True)
def _predict_many(Q, coupling, offset, axes, points, parents, cols, m_joint, m_pos, m_col, c_joint, c_rot, c_trans,
                  c_col, c_jl, cams, bend, Z, seen):  # fmt: skip
    """:func:`_measure` without Jacobians at configurations Q (m, k): Z (m, d), seen (m, K)."""
    H = np.zeros((Z.shape[1], 0))
    for i in range(Q.shape[0]):
        _measure(Q[i], coupling, offset, axes, points, parents, cols, m_joint, m_pos, m_col, c_joint, c_rot, c_trans,
                 c_col, c_jl, cams, bend, False, Z[i], H, seen[i])  # fmt: skip


@numba.njit(cache=True)
def _servo(q, joints, lower, upper, target, iterations, fd_step, damping, k, marker_dim, coupling, offset, axes, points,
           parents, cols, m_joint, m_pos, m_col, c_joint, c_rot, c_trans, c_col, c_jl, cams, bend):  # fmt: skip
    """:meth:`bodyschema.servo.Servo.run` of one configuration q (n,), compiled: Gauss–Newton on marker k's
    pixels minus ``target`` over the head coordinates ``joints``, the image Jacobian by forward differences."""
    h, d = joints.shape[0], target.shape[0]
    dim = m_joint.shape[0] * marker_dim
    z, z2 = np.empty(dim), np.empty(dim)
    H = np.zeros((dim, 0))
    seen = np.empty(m_joint.shape[0], dtype=np.bool_)
    J = np.empty((d, h))
    r = np.empty(d)
    q = q.copy()
    for _ in range(iterations):
        _measure(q, coupling, offset, axes, points, parents, cols, m_joint, m_pos, m_col, c_joint, c_rot, c_trans,
                 c_col, c_jl, cams, bend, False, z, H, seen)  # fmt: skip
        for a in range(d):
            r[a] = z[k * marker_dim + a] - target[a]
        for b in range(h):
            moved = q.copy()
            moved[joints[b]] += fd_step
            _measure(moved, coupling, offset, axes, points, parents, cols, m_joint, m_pos, m_col, c_joint, c_rot,
                     c_trans, c_col, c_jl, cams, bend, False, z2, H, seen)  # fmt: skip
            for a in range(d):
                J[a, b] = (z2[k * marker_dim + a] - z[k * marker_dim + a]) / fd_step
        JtJ = J.T @ J
        biggest = 1e-300
        for b in range(h):
            biggest = max(biggest, JtJ[b, b])
        for b in range(h):
            JtJ[b, b] += damping * biggest
        delta = -np.linalg.solve(JtJ, J.T @ r)
        if np.all(np.isfinite(delta)):
            for b in range(h):
                q[joints[b]] = min(max(q[joints[b]] + delta[b], lower[b]), upper[b])
    return q


class CompiledTree:
    """A body (and its cameras) packed for :func:`_measure`.

    Parameters
    ----------
    body : Body — the model (its current parameter values)
    cameras : list of (Pinhole, Mount or None) — None: the camera fixed in the base frame at the pinhole's
        own pose (camera 1 at the origin); empty: the base-frame point sensor
    """

    def __init__(self, body, cameras=()):
        layout = body.layout
        self.p = layout.size
        self.n_markers = len(body.markers)
        self.n_cams = len(cameras)
        self.args = self._pack(body, list(cameras), layout)
        self.dim = (2 * self.n_cams if self.n_cams else 3) * self.n_markers

    @classmethod
    def for_sensor(cls, body, sensor) -> CompiledTree:
        """The tree as ``sensor`` sees it: its cameras (mounted on the body or fixed), or none (3-D points)."""
        cameras = getattr(sensor, "cameras", ())
        return cls(body, [(c, None if c.mount is None else body.mount(c.mount)) for c in cameras])

    @staticmethod
    def _pack(body, cameras, layout):
        cols = np.array([layout.block(n).offset for n in body.joint_names], dtype=np.int64)
        m_joint = np.array([m.joint for m in body.markers], dtype=np.int64)
        m_pos = np.ascontiguousarray([m.position for m in body.markers], dtype=float)
        m_col = np.array([layout.block(m.name).offset for m in body.markers], dtype=np.int64)
        c_joint, c_rot, c_trans, c_col, c_jl, cams = [], [], [], [], [], []
        for pinhole, mount in cameras:
            if mount is None:  # fixed: its frame from the pinhole's pose (base → camera: R p + t)
                R = np.eye(3) if pinhole.rotation is None else np.asarray(pinhole.rotation, dtype=float)
                t = np.zeros(3) if pinhole.translation is None else np.asarray(pinhole.translation, dtype=float)
                c_joint.append(-1), c_rot.append(R.T), c_trans.append(-R.T @ t), c_col.append(-1)
                c_jl.append(np.eye(3))
            else:
                c_joint.append(mount.joint), c_rot.append(rotvec_to_matrix(mount.rotation))
                c_trans.append(mount.translation), c_col.append(layout.block(f"{mount.name}.mount").offset)
                c_jl.append(left_jacobian(mount.rotation))
            cams.append(pinhole.packed(extrinsics=False))
        k = len(cameras)
        return (np.ascontiguousarray(body.coupling), np.ascontiguousarray(body.coupling_offset),
                np.ascontiguousarray(body.axes), np.ascontiguousarray(body.points),
                np.array(body.parents, dtype=np.int64), cols, m_joint, m_pos, m_col,
                np.array(c_joint, dtype=np.int64), np.ascontiguousarray(np.reshape(c_rot, (k, 3, 3)), dtype=float),
                np.ascontiguousarray(np.reshape(c_trans, (k, 3)), dtype=float), np.array(c_col, dtype=np.int64),
                np.ascontiguousarray(np.reshape(c_jl, (k, 3, 3)), dtype=float),
                np.ascontiguousarray(np.reshape(cams, (k, PACK_SIZE)), dtype=float),
                CompiledTree._pack_bend(body, layout))  # fmt: skip

    @staticmethod
    def _pack_bend(body, layout) -> tuple:
        """The compliance's arrays (:meth:`~bodyschema.body.compliance.Compliance.pack`) and True, or empty
        arrays of the same types and False for a rigid body (one compiled kernel for both)."""
        n = body.n_joints
        scratch = (np.zeros((n, 3)), np.full((n, 3, 3), -1, dtype=np.int64), np.zeros((n, 3, 3)), np.zeros((n, 3, 3)),
                   np.zeros((n, 3)))  # fmt: skip
        if body.compliance is not None:
            return (*body.compliance.pack(body, layout), True, *scratch)
        return (np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros(0),
                np.zeros((n, 3, 2)), np.zeros((n, 3)), np.full((n, 3), -1, dtype=np.int64), np.zeros(3),
                np.zeros((2, 3)), -1, False, *scratch)  # fmt: skip

    def predict_many(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Measurements (m, d) and which markers are seen (m, K) at configurations Q (m, k)."""
        Q = np.ascontiguousarray(np.atleast_2d(Q), dtype=float)
        Z = np.empty((Q.shape[0], self.dim))
        seen = np.empty((Q.shape[0], self.n_markers), dtype=np.bool_)
        _predict_many(Q, *self.args, Z, seen)
        return Z, seen

    def servo(self, servo, q: np.ndarray, marker: int) -> np.ndarray:
        """``servo.run`` (:class:`~bodyschema.servo.Servo`) on this tree's pixels of ``marker``, compiled:
        configurations (n,) or (m, n)."""
        q = np.asarray(q, dtype=float)
        rows = np.atleast_2d(q)
        out = np.array([_servo(np.ascontiguousarray(row), servo.joints.astype(np.int64), servo.lower, servo.upper,
                               servo.target_px, servo.iterations, servo.fd_step_rad, servo.damping, marker,
                               self.dim // self.n_markers, *self.args) for row in rows])  # fmt: skip
        return out[0] if q.ndim == 1 else out

    def measure(self, q: np.ndarray, want_jac: bool = True):
        """(z (d,), H (d, p) or None, seen (K,)) at one configuration q (k,)."""
        z = np.empty(self.dim)
        H = np.zeros((self.dim, self.p) if want_jac else (self.dim, 0))
        seen = np.empty(self.n_markers, dtype=np.bool_)
        _measure(np.ascontiguousarray(q, dtype=float), *self.args, want_jac, z, H, seen)
        return z, (H if want_jac else None), seen
