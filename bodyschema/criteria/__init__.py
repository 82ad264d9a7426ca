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
import math
import pkgutil
from abc import ABC, abstractmethod

import numba
import numpy as np

from bodyschema.camera import Camera
from bodyschema.kinematics import Chain, _fk_jac_one
from bodyschema.robots import Robot
from bodyschema.sensors import POINT, CameraSensor, Sensor, _project_one

__all__ = ["Criterion", "Prepared", "get", "available", "TRACE", "LOGDET"]

TRACE, LOGDET = 0, 1
_FASTMATH = {"contract", "reassoc", "nsz", "arcp"}  # not nnan/ninf: non-finite gains must stay visible


@numba.njit(cache=True, fastmath=_FASTMATH, inline="always")
def _products(jr, Q, R, kind, hq, S, T):
    """S = jr Qᵣ jrᵀ + R and (trace criteria) T = jr Q_G jrᵀ for a reduced 3-row Jacobian jr (3, r);
    hq (3, k) is scratch for jr Q."""
    p = Q.shape[0]
    k = Q.shape[1]
    for c in range(k):
        hq[0, c] = 0.0
        hq[1, c] = 0.0
        hq[2, c] = 0.0
    for j in range(p):
        h0, h1, h2 = jr[0, j], jr[1, j], jr[2, j]
        for c in range(k):  # one pass over row j of Q feeds all three rows of H Q
            q = Q[j, c]
            hq[0, c] += h0 * q
            hq[1, c] += h1 * q
            hq[2, c] += h2 * q
    for r in range(3):
        for s in range(3):
            acc_s = R[r, s]
            acc_t = 0.0
            for j in range(p):
                acc_s += hq[r, j] * jr[s, j]
            if kind == 0:
                for j in range(p):
                    acc_t += hq[r, p + j] * jr[s, j]
            S[r, s] = acc_s
            T[r, s] = acc_t


@numba.njit(cache=True, fastmath=_FASTMATH)
def _gain_one(axes, points, marker, theta, basis, Q, R, logdet_R, kind, cam, y, jac, jr, hq):
    """Gain of one configuration.

    basis : (n, 3, 2) orthonormal basis of each axis's normal plane; the Jacobian is
    reduced to the 4 n + 3 observable coordinates ``jr = H U`` (exact: H has no
    component along ŵ_i in either the axis or the point block).
    Q : (r, k) reduced [Uᵀ P U | Uᵀ P G P U] (k = 2 r) or Uᵀ P U (k = r).
    cam packs [enabled, position(3), direction(3), cos half-angle, near, far].
    """
    _fk_jac_one(axes, points, marker, theta, y, jac, True)
    if not _cone_sees(cam, y):
        return 0.0
    _reduce(jac, basis, jr)
    S = np.empty((3, 3))
    T = np.empty((3, 3))
    _products(jr, Q, R, kind, hq, S, T)
    det = (
        S[0, 0] * (S[1, 1] * S[2, 2] - S[1, 2] * S[2, 1])
        - S[0, 1] * (S[1, 0] * S[2, 2] - S[1, 2] * S[2, 0])
        + S[0, 2] * (S[1, 0] * S[2, 1] - S[1, 1] * S[2, 0])
    )
    if not det > 0.0:
        return np.nan
    if kind == 1:
        return np.log(det) - logdet_R
    # tr(S^-1 T) with S^-1 = adj(S) / det
    adj = np.empty((3, 3))
    adj[0, 0] = S[1, 1] * S[2, 2] - S[1, 2] * S[2, 1]
    adj[0, 1] = S[0, 2] * S[2, 1] - S[0, 1] * S[2, 2]
    adj[0, 2] = S[0, 1] * S[1, 2] - S[0, 2] * S[1, 1]
    adj[1, 0] = S[1, 2] * S[2, 0] - S[1, 0] * S[2, 2]
    adj[1, 1] = S[0, 0] * S[2, 2] - S[0, 2] * S[2, 0]
    adj[1, 2] = S[0, 2] * S[1, 0] - S[0, 0] * S[1, 2]
    adj[2, 0] = S[1, 0] * S[2, 1] - S[1, 1] * S[2, 0]
    adj[2, 1] = S[0, 1] * S[2, 0] - S[0, 0] * S[2, 1]
    adj[2, 2] = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
    acc = 0.0
    for r in range(3):
        for s in range(3):
            acc += adj[r, s] * T[s, r]
    return acc / det


@numba.njit(cache=True)
def _cone_sees(cam, y):
    """Whether the field-of-view cone ``cam`` (10,) sees the marker at ``y`` (3,) (cam[0] == 0: no cone)."""
    if cam[0] == 0.0:
        return True
    r0, r1, r2 = y[0] - cam[1], y[1] - cam[2], y[2] - cam[3]
    dist = np.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    along = r0 * cam[4] + r1 * cam[5] + r2 * cam[6]
    return not (along < cam[7] * dist or dist < cam[8] or dist > cam[9])


@numba.njit(cache=True)
def _reduce(jac, basis, jr):
    """jr = jac U (d, 4 n + 3): each axis and point block onto its normal plane, the marker block kept."""
    n = basis.shape[0]
    d = jac.shape[0]
    for i in range(n):
        for blk in range(2):
            src = 6 * i + 3 * blk
            dst = 4 * i + 2 * blk
            for r in range(d):
                for c in range(2):
                    jr[r, dst + c] = (jac[r, src] * basis[i, 0, c] + jac[r, src + 1] * basis[i, 1, c]
                                      + jac[r, src + 2] * basis[i, 2, c])  # fmt: skip
    for r in range(d):
        for c in range(3):
            jr[r, 4 * n + c] = jac[r, 6 * n + c]


@numba.njit(cache=True)
def _gain_pixels(axes, points, marker, theta, basis, Q, R, logdet_R, kind, cam, cams, y, jac, jr, hq, z, A, S, T, M3,
                 T3, zero3):  # fmt: skip
    """Gain of one configuration seen by pinhole cameras ``cams`` (k, 26): d = 2 k pixel rows.

    H = A J (the projection's Jacobian A (d, 3) times the kinematic one); 0 if a camera cannot see
    the marker (behind it, or outside the image margin) or the cone ``cam`` rules it out.
    """
    _fk_jac_one(axes, points, marker, theta, y, jac, True)
    if not _cone_sees(cam, y):
        return 0.0
    d = 2 * cams.shape[0]
    for k in range(cams.shape[0]):
        if not _project_one(cams[k], y, z[2 * k : 2 * k + 2], A[2 * k : 2 * k + 2]):
            return 0.0
    # H = A J: the 3 × 3 products of the point's reduced Jacobian carry over, S = A M Aᵀ + R, T = A T₃ Aᵀ
    _reduce(jac, basis, jr)
    _products(jr, Q, zero3, kind, hq, M3, T3)
    for r in range(d):
        for s in range(d):
            acc_s = R[r, s]
            acc_t = 0.0
            for a in range(3):
                for b in range(3):
                    acc_s += A[r, a] * M3[a, b] * A[s, b]
                    acc_t += A[r, a] * T3[a, b] * A[s, b]
            S[r, s] = acc_s
            T[r, s] = acc_t
    gain = _gain_from(S, T, logdet_R, kind)
    # Weighted by the chance that the marker lands in every image: per image axis the smallest over the
    # cameras of Φ((hi − z)/σ) − Φ((lo − z)/σ), σ² = (H P Hᵀ)ᵢᵢ, so that a configuration the estimate sees
    # only at the image border, where the truth may not be, is worth less (without it an active search
    # keeps proposing a corner the true marker falls outside of, and learns nothing).
    chance = 1.0
    for axis in range(2):
        worst = 1.0
        for k in range(cams.shape[0]):
            r = 2 * k + axis
            sd = np.sqrt(max(S[r, r] - R[r, r], 1e-300)) * math.sqrt(2.0)
            lo, hi = cams[k, 11], cams[k, 9 + axis] - cams[k, 11]
            worst = min(worst, 0.5 * (math.erf((hi - z[r]) / sd) - math.erf((lo - z[r]) / sd)))
        chance *= worst
    return gain * chance


@numba.njit(cache=True)
def _gain_from(S, T, logdet_R, kind):
    """tr(S⁻¹ T) (trace criteria) or log det S − log det R for any d × d S, by Cholesky; NaN if S is
    not positive definite."""
    d = S.shape[0]
    # S = L Lᵀ
    L = np.zeros((d, d))
    logdet = 0.0
    for r in range(d):
        for s in range(r + 1):
            acc = S[r, s]
            for j in range(s):
                acc -= L[r, j] * L[s, j]
            if r == s:
                if not acc > 0.0:
                    return np.nan
                L[r, r] = np.sqrt(acc)
                logdet += 2.0 * np.log(L[r, r])
            else:
                L[r, s] = acc / L[s, s]
    if kind == 1:
        return logdet - logdet_R
    # tr(S⁻¹ T) = tr(L⁻ᵀ L⁻¹ T): solve L W = T, then L⁻ᵀ W column by column, summing the diagonal
    W = np.empty((d, d))
    for c in range(d):
        for r in range(d):
            acc = T[r, c]
            for j in range(r):
                acc -= L[r, j] * W[j, c]
            W[r, c] = acc / L[r, r]
    total = 0.0
    X = np.empty(d)
    for c in range(d):
        for r in range(d - 1, -1, -1):
            acc = W[r, c]
            for j in range(r + 1, d):
                acc -= L[j, r] * X[j]
            X[r] = acc / L[r, r]
        total += X[c]
    return total


@numba.njit(cache=True)
def _gain_pixels_batch(axes, points, marker, thetas, basis, Q, R, logdet_R, kind, cam, cams, out):
    n = axes.shape[0]
    d = 2 * cams.shape[0]
    y = np.empty(3)
    jac = np.empty((3, 6 * n + 3))
    jr = np.empty((3, Q.shape[0]))
    hq = np.empty((3, Q.shape[1]))
    z, A, S, T = np.empty(d), np.empty((d, 3)), np.empty((d, d)), np.empty((d, d))
    M3, T3, zero3 = np.empty((3, 3)), np.empty((3, 3)), np.zeros((3, 3))
    for m in range(thetas.shape[0]):
        out[m] = _gain_pixels(axes, points, marker, thetas[m], basis, Q, R, logdet_R, kind, cam, cams, y, jac, jr, hq,
                              z, A, S, T, M3, T3, zero3)  # fmt: skip


@numba.njit(cache=True)
def _gain_batch(axes, points, marker, thetas, basis, Q, R, logdet_R, kind, cam, out):
    n = axes.shape[0]
    y = np.empty(3)
    jac = np.empty((3, 6 * n + 3))
    jr = np.empty((3, Q.shape[0]))
    hq = np.empty((3, Q.shape[1]))
    for m in range(thetas.shape[0]):
        out[m] = _gain_one(axes, points, marker, thetas[m], basis, Q, R, logdet_R, kind, cam, y, jac, jr, hq)


def normal_plane_basis(axes: np.ndarray) -> np.ndarray:
    """Orthonormal bases (n, 3, 2) of the planes normal to each axis (n, 3)."""
    unit = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    helper = np.where(np.abs(unit[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    e1 = np.cross(unit, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(unit, e1)
    return np.ascontiguousarray(np.stack([e1, e2], axis=2))


def observable_basis(chain: Chain, basis: np.ndarray | None = None) -> np.ndarray:
    """Block-diagonal U (6 n + 3, 4 n + 3): normal-plane bases for each axis and point, I for the marker
    (and for an oriented chain I for the marker orientation too: (6 n + 6, 4 n + 6)).

    ``basis`` (n, 3, 2) is :func:`normal_plane_basis` of the chain's axes, computed here if not given.
    """
    n = chain.n_joints
    basis = normal_plane_basis(chain.axes) if basis is None else basis
    extra = 3 if chain.oriented else 0
    U = np.zeros((6 * n + 3 + extra, 4 * n + 3 + extra))
    for i in range(n):
        U[6 * i : 6 * i + 3, 4 * i : 4 * i + 2] = basis[i]
        U[6 * i + 3 : 6 * i + 6, 4 * i + 2 : 4 * i + 4] = basis[i]
    U[6 * n :, 4 * n :] = np.eye(3 + extra)
    return U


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
        self._basis = normal_plane_basis(chain.axes)
        U = observable_basis(chain, self._basis)
        self._U = U
        self.Q = np.ascontiguousarray(U.T @ P @ U if G is None else np.hstack([U.T @ P @ U, U.T @ P @ G @ P @ U]))
        self.logdet_R = float(np.linalg.slogdet(R)[1])
        self._cam = _camera_array(camera)
        r = U.shape[1]
        d = R.shape[0]
        self._args = (chain.axes, chain.points, chain.marker)
        # the compiled paths: the 3-D point (closed-form 3 × 3) and pixels of pinhole cameras
        self._pixels = isinstance(sensor, CameraSensor) and not sensor.triangulate
        self._compiled = self._pixels or (sensor.dim == 3 and sensor.linear and not chain.oriented)
        if self._pixels:
            self._cams = sensor.packed
            self._buffers = (np.empty(3), np.empty((3, 6 * chain.n_joints + 3)), np.empty((3, r)),
                             np.empty((3, self.Q.shape[1])), np.empty(d), np.empty((d, 3)), np.empty((d, d)),
                             np.empty((d, d)), np.empty((3, 3)), np.empty((3, 3)), np.zeros((3, 3)))  # fmt: skip
        else:
            self._buffers = (np.empty(3), np.empty((3, chain.n_params)), np.empty((3, r)),
                             np.empty((3, self.Q.shape[1])))  # fmt: skip

    def gain(self, theta: np.ndarray) -> float:
        """Gain of one configuration (n,) radians; 0 where the sensor or camera cannot see the marker."""
        if self._pixels:
            return _gain_pixels(*self._args, theta, self._basis, self.Q, self.R, self.logdet_R, self.kind, self._cam,
                                self._cams, *self._buffers)  # fmt: skip
        if not self._compiled:
            return float(self._gains_numpy(np.asarray(theta, dtype=float)[None, :])[0])
        return _gain_one(*self._args, theta, self._basis, self.Q, self.R, self.logdet_R, self.kind, self._cam,
                         *self._buffers)  # fmt: skip

    def gains(self, thetas: np.ndarray) -> np.ndarray:
        """Gains (m,) of configurations (m, n), one compiled call."""
        thetas = np.ascontiguousarray(thetas, dtype=float)
        out = np.empty(thetas.shape[0])
        if self._pixels:
            _gain_pixels_batch(*self._args, thetas, self._basis, self.Q, self.R, self.logdet_R, self.kind, self._cam,
                               self._cams, out)  # fmt: skip
        elif self._compiled:
            _gain_batch(*self._args, thetas, self._basis, self.Q, self.R, self.logdet_R, self.kind, self._cam, out)
        else:
            out = self._gains_numpy(thetas)
        return out

    def _gains_numpy(self, thetas: np.ndarray) -> np.ndarray:
        """Gains (m,) from the sensor's measurement Jacobian in numpy (any sensor, e.g. the pose)."""
        _, H = self.sensor.measure(self.chain, thetas)
        jr = H @ self._U  # (m, d, r)
        r = jr.shape[2]
        Qr = self.Q[:, :r]
        S = jr @ Qr @ np.swapaxes(jr, 1, 2) + self.R
        if self.kind == LOGDET:
            out = np.linalg.slogdet(S)[1] - self.logdet_R
        else:
            T = jr @ self.Q[:, r:] @ np.swapaxes(jr, 1, 2)
            out = np.trace(np.linalg.solve(S, T), axis1=1, axis2=2)
        seen = self.sensor.sees(self.chain, thetas)
        if self.camera is not None:
            seen = seen & self.camera.visible(self.chain.forward(thetas))
        return np.where(seen, out, 0.0)

    @property
    def max_gain(self) -> float:
        """Upper bound of any gain for trace criteria: tr(G P) (no bound for log-det)."""
        return float(np.trace(self.G @ self.P)) if self.G is not None else np.inf


class Criterion(ABC):
    """A design criterion: chooses the weight matrix G (or None for log-det)."""

    @abstractmethod
    def weight(self, chain: Chain, robot: Robot, rng: np.random.Generator) -> np.ndarray | None:
        """G (p, p) at the current estimate, or None for a log-det criterion."""

    def prepare(
        self, chain: Chain, P: np.ndarray, R: np.ndarray, robot: Robot, rng: np.random.Generator
    ) -> Prepared:
        return Prepared(chain, P, R, self.weight(chain, robot, rng), robot.camera, robot.sensor)


def available() -> list[str]:
    """Names of the criteria in this package."""
    return sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_") and m.name != "reference")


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
