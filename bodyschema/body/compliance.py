"""Compliance under gravity: a body that bends with the weight it carries (docs/compliance.md).

A compliant joint ``i`` sags by ``δθ_i = c_i τ_i(θ)``, where ``τ_i`` is the gravity torque about its
axis from the lumped masses beyond it in the tree (a torso joint carries every branch above it):

    τ_i = w_i · Σ_{k beyond i} (r_k − q_i) × m_k g = g · b_i,   b_i = w_i × Σ_k m_k (r_k − q_i)

A laterally compliant joint also turns, at its centre, about the two axes ``u_i, v_i`` perpendicular to
it (fixed to the link it moves) by ``κ_u,i M_u,i`` and ``κ_v,i M_v,i``, ``M`` the gravity moments about
them (``M = g · (u × a)``); to first order ``dy = δφ_i × (y − q_i)``. The model predicts
``y(x, θ + δθ)`` with the lateral turns added.

The torques are computed at the *commanded* configuration from a frozen reference geometry (the
prior's, or a refreshed estimate's), so the prediction is linear in the coefficients:
``∂y/∂c_i = ∂y/∂θ_i · τ_i``. Gravity is ``g₀`` (default −9.81 m/s² along the base's z) turned by a
tilt ``(α, β)`` — ``g = R_x(α) R_y(β) g₀`` — learned when the base frame is not level (a motion-capture
frame). Masses: the URDF's link masses at their centres of mass (``c`` in rad/(N·m)), or a unit mass
(1 kg) at each joint centre and each marker (``c`` absorbs the unknown masses).

Parameter blocks (:mod:`bodyschema.body.layout`): ``JOINT.compliance`` (1: c, rad/(N·m)),
``JOINT.lateral`` (2: κ_u, κ_v, rad/(N·m)), ``gravity`` (2: the tilt α, β, radians).

The deflection kernels here are compiled once and used both by :class:`~bodyschema.body.tree.Body`
(configuration by configuration) and by the compiled measurement (:mod:`bodyschema.sensors.tree`).
Pure functions and immutable types; no I/O, no configuration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numba
import numpy as np

from bodyschema.body.compiled import _frames
from bodyschema.body.layout import normal_plane_basis

__all__ = ["Compliance", "Mass", "STANDARD_GRAVITY", "gravity_vector", "joint_centres", "unit_masses_of"]

#: m/s²
STANDARD_GRAVITY = 9.80665

#: the deflection directions of one joint: its own axis, then the two lateral axes
AXIS, LATERAL_U, LATERAL_V = 0, 1, 2


@dataclass(frozen=True)
class Mass:
    """A lumped mass ``kg`` at ``position`` (3,) metres (base frame at q = 0) on the link moved by joint
    ``joint`` (−1: the base, which loads no joint)."""

    joint: int
    position: tuple[float, float, float]
    kg: float = 1.0


#: two axes closer than this to parallel (sine of the angle between them) have no common perpendicular
PARALLEL_SINE = math.sin(math.radians(10.0))


def joint_centres(axes: np.ndarray, points: np.ndarray, parents) -> np.ndarray:
    """A centre (n, 3) on each joint's axis that only the axis lines determine (so it does not drift with
    the free point along an axis): the foot of the common perpendicular with the first child's axis that
    is not near parallel to it, else the axis point nearest the parent's centre (the origin for a root)."""
    axes = np.asarray(axes, dtype=float)
    unit = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    points = np.asarray(points, dtype=float)
    n = len(unit)
    children = [[k for k in range(n) if parents[k] == j] for j in range(n)]
    centres = np.empty((n, 3))
    for j in range(n):  # parents first
        foot = None
        for k in children[j]:
            cross = np.cross(unit[j], unit[k])
            if np.linalg.norm(cross) > PARALLEL_SINE:  # closest points of two lines
                d = points[k] - points[j]
                b = unit[j] @ unit[k]
                t = (d @ unit[j] - b * (d @ unit[k])) / (1.0 - b * b)
                foot = points[j] + t * unit[j]
                break
        if foot is None:
            anchor = centres[parents[j]] if parents[j] >= 0 else np.zeros(3)
            foot = points[j] + unit[j] * ((anchor - points[j]) @ unit[j])
        centres[j] = foot
    return centres


def unit_masses_of(axes: np.ndarray, points: np.ndarray, parents, markers) -> tuple[Mass, ...]:
    """A 1 kg mass at each joint's centre (:func:`joint_centres`, on the link the joint moves) and at each
    marker (a :class:`~bodyschema.body.tree.Marker`)."""
    out = [Mass(j, tuple(map(float, p))) for j, p in enumerate(joint_centres(axes, points, parents))]
    out += [Mass(m.joint, tuple(map(float, m.position))) for m in markers]
    return tuple(out)


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _ry(b: float) -> np.ndarray:
    c, s = math.cos(b), math.sin(b)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def gravity_vector(g0: np.ndarray, tilt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """g = R_x(α) R_y(β) g₀ (3,) m/s², and its derivatives (2, 3) in (α, β)."""
    a, b = float(tilt[0]), float(tilt[1])
    d_rx = np.array([[0.0, 0.0, 0.0], [0.0, -math.sin(a), -math.cos(a)], [0.0, math.cos(a), -math.sin(a)]])
    d_ry = np.array([[-math.sin(b), 0.0, math.cos(b)], [0.0, 0.0, 0.0], [-math.cos(b), 0.0, -math.sin(b)]])
    g = _rx(a) @ _ry(b) @ g0
    return g, np.array([d_rx @ _ry(b) @ g0, _rx(a) @ d_ry @ g0])


#: the kinds of layout block a compliance adds (its coefficients and the gravity tilt)
BLOCK_KINDS = ("joint_compliance", "lateral_compliance", "gravity")


@dataclass(frozen=True, eq=False)
class Compliance:
    """Which joints of a body bend, the torque model, and the coefficients' current values.

    Parameters
    ----------
    joints : names of the joints with joint compliance (block ``NAME.compliance``)
    lateral : names of the joints with lateral compliance (block ``NAME.lateral``)
    masses : the lumped masses (:class:`Mass`; empty: :func:`unit_masses_of` the body)
    ref_axes, ref_points : (n, 3) — the geometry the torques are computed from (base frame at q = 0);
        None: the body's own when it is built (then frozen: a new estimate does not move the torques)
    gravity : (3,) m/s² — g₀ in the base frame
    learn_gravity : whether the tilt of g is learned (block ``gravity``)
    unit : whether the masses are :func:`unit_masses_of` the reference geometry (they move with it when
        the torques are refreshed); set when ``masses`` is left empty
    joint_coeffs : (len(joints),) rad/(N·m); lateral_coeffs : (len(lateral), 2) rad/(N·m); tilt : (2,) rad
    """

    joints: tuple[str, ...]
    lateral: tuple[str, ...] = ()
    masses: tuple[Mass, ...] = ()
    ref_axes: np.ndarray | None = None
    ref_points: np.ndarray | None = None
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -STANDARD_GRAVITY]))
    learn_gravity: bool = False
    joint_coeffs: np.ndarray | None = None
    lateral_coeffs: np.ndarray | None = None
    tilt: np.ndarray | None = None
    unit: bool = False

    def __post_init__(self) -> None:
        def frozen(value, shape, name):
            if isinstance(value, np.ndarray) and value.dtype == float and not value.flags.writeable and \
                    value.ndim == len(shape) and all(d < 0 or d == v for d, v in zip(shape, value.shape)):
                return  # frozen by an earlier instance (this one is its replace): kept, so caches keyed on it hold
            arr = np.zeros(shape) if value is None else np.array(value, dtype=float, copy=True).reshape(shape)
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"compliance {name} must be finite, got {arr.tolist()}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

        object.__setattr__(self, "joints", tuple(self.joints))
        object.__setattr__(self, "lateral", tuple(self.lateral))
        object.__setattr__(self, "masses", tuple(Mass(int(m.joint), tuple(map(float, m.position)), float(m.kg))
                                                 for m in self.masses))  # fmt: skip
        for name in ("joints", "lateral"):
            names = getattr(self, name)
            if len(set(names)) != len(names):
                raise ValueError(f"compliance {name}: joint '{next(n for n in names if names.count(n) > 1)}' twice")
        frozen(self.gravity, (3,), "gravity")
        frozen(self.joint_coeffs, (len(self.joints),), "joint_coeffs")
        frozen(self.lateral_coeffs, (len(self.lateral), 2), "lateral_coeffs")
        frozen(self.tilt, (2,), "tilt")
        if self.ref_axes is not None:
            frozen(self.ref_axes, (-1, 3), "ref_axes")
            frozen(self.ref_points, (-1, 3), "ref_points")
        if any(m.kg < 0 for m in self.masses):
            raise ValueError("compliance masses must be >= 0 kg")

    # --- the blocks it adds to a body's layout ---------------------------------------------------

    def block_specs(self) -> list[tuple[str, str]]:
        specs = [(f"{n}.compliance", "joint_compliance") for n in self.joints]
        specs += [(f"{n}.lateral", "lateral_compliance") for n in self.lateral]
        if self.learn_gravity:
            specs.append(("gravity", "gravity"))
        return specs

    def coefficient_blocks(self, joint_names) -> list[tuple[str, int, list[int]]]:
        """(block name, joint index, its moments' directions — 0 the axis, 1 and 2 the lateral axes) of every
        coefficient block, joint by joint (the sag before the lateral turns)."""
        out = []
        for j, name in enumerate(joint_names):
            if name in self.joints:
                out.append((f"{name}.compliance", j, [AXIS]))
            if name in self.lateral:
                out.append((f"{name}.lateral", j, [LATERAL_U, LATERAL_V]))
        return out

    def write(self, layout, x: np.ndarray) -> None:
        """Its values into the flat parameter vector ``x`` (p,) of ``layout``."""
        for name, c in zip(self.joints, self.joint_coeffs):
            x[layout.block(f"{name}.compliance").offset] = c
        for name, k in zip(self.lateral, self.lateral_coeffs):
            x[layout.block(f"{name}.lateral").slice] = k
        if self.learn_gravity:
            x[layout.block("gravity").slice] = self.tilt

    def read(self, layout, x: np.ndarray) -> Compliance:
        """The same compliance with the values of ``x`` (p,)."""
        return replace(self, joint_coeffs=[x[layout.block(f"{n}.compliance").offset] for n in self.joints],
                       lateral_coeffs=[x[layout.block(f"{n}.lateral").slice] for n in self.lateral],
                       tilt=x[layout.block("gravity").slice] if self.learn_gravity else self.tilt)  # fmt: skip

    # --- packed for the kernels ------------------------------------------------------------------

    def pack(self, body, layout) -> tuple:
        """The arrays :func:`_deflect` reads: reference axes and points, masses, lateral bases, each
        joint's (n, 3) coefficient values and columns (−1: none), g, dg (2, 3) and the tilt's column
        (computed once per compliance and layout)."""
        cached = self.__dict__.get("_packed")
        if cached is not None and cached[0] is layout:
            return cached[1]
        packed = self._pack(body, layout)
        object.__setattr__(self, "_packed", (layout, packed))
        return packed

    def _pack(self, body, layout) -> tuple:
        n = body.n_joints
        names = body.joint_names
        ref_axes = body.axes if self.ref_axes is None else self.ref_axes
        ref_points = body.points if self.ref_points is None else self.ref_points
        if ref_axes.shape != (n, 3):
            raise ValueError(f"compliance reference geometry has {ref_axes.shape[0]} joints, the body {n}")
        k_val = np.zeros((n, 3))
        k_col = np.full((n, 3), -1, dtype=np.int64)
        for name, c in zip(self.joints, self.joint_coeffs):
            j = names.index(name)
            k_val[j, AXIS], k_col[j, AXIS] = c, layout.block(f"{name}.compliance").offset
        for name, k in zip(self.lateral, self.lateral_coeffs):
            j = names.index(name)
            off = layout.block(f"{name}.lateral").offset
            k_val[j, LATERAL_U:], k_col[j, LATERAL_U:] = k, (off, off + 1)
        g, dg = gravity_vector(self.gravity, self.tilt)
        g_col = layout.block("gravity").offset if self.learn_gravity else -1
        masses = self.masses
        return (np.ascontiguousarray(ref_axes, dtype=float), np.ascontiguousarray(ref_points, dtype=float),
                np.array([m.joint for m in masses], dtype=np.int64),
                np.ascontiguousarray(np.reshape([m.position for m in masses], (-1, 3)), dtype=float),
                np.array([m.kg for m in masses], dtype=float), _lateral_basis(ref_axes), k_val, k_col,
                np.ascontiguousarray(g), np.ascontiguousarray(dg), g_col)  # fmt: skip

    # --- what it says -----------------------------------------------------------------------------

    def torques(self, body, thetas: np.ndarray) -> np.ndarray:
        """Gravity moments (m, n, 3) at joint angles ``thetas`` (m, n): about each joint's axis (N·m with
        the masses in kg) and about its two lateral axes, from the reference geometry."""
        pack = self.pack(body, body.layout)
        thetas = np.ascontiguousarray(np.atleast_2d(thetas), dtype=float)
        out = np.empty((thetas.shape[0], body.n_joints, 3))
        parents = np.array(body.parents, dtype=np.int64)
        for i, theta in enumerate(thetas):
            _moments(theta, parents, *pack[:6], pack[8], out[i])
        return out

    def to_dict(self) -> dict:
        return {"joints": list(self.joints), "lateral": list(self.lateral),
                "masses": [{"joint": m.joint, "position": list(m.position), "kg": m.kg} for m in self.masses],
                "ref_axes": None if self.ref_axes is None else self.ref_axes.tolist(),
                "ref_points": None if self.ref_points is None else self.ref_points.tolist(),
                "gravity": self.gravity.tolist(), "learn_gravity": self.learn_gravity,
                "joint_coeffs": self.joint_coeffs.tolist(), "lateral_coeffs": self.lateral_coeffs.tolist(),
                "tilt": self.tilt.tolist(), "unit": self.unit}  # fmt: skip

    @classmethod
    def from_dict(cls, data: dict) -> Compliance:
        data = dict(data)
        data["masses"] = tuple(Mass(**m) for m in data.get("masses", ()))
        return cls(**data)


_BASES: dict = {}


def _lateral_basis(ref_axes: np.ndarray) -> np.ndarray:
    """The lateral axes (n, 3, 2) of a torque reference, computed once per reference (an estimate's
    parameters change far more often than the reference, which moves only at re-solves)."""
    cached = _BASES.get(id(ref_axes))
    if cached is None or cached[0] is not ref_axes:
        if len(_BASES) > 64:
            _BASES.clear()
        cached = _BASES[id(ref_axes)] = (ref_axes, normal_plane_basis(ref_axes))
    return cached[1]


# --- compiled kernels ---------------------------------------------------------------------------


@numba.njit(cache=True)
def _moments(theta, parents, ref_axes, ref_points, mass_joint, mass_pos, mass_kg, basis, g, out):
    """Gravity moments (n, 3) of one configuration θ (n,): about each joint's axis and its two lateral
    axes, ``g · (d × Σ_k m_k (r_k − q))``, from the reference frames (see :func:`_levers`)."""
    n = ref_axes.shape[0]
    lev = np.empty((n, 3, 3))
    _levers(theta, parents, ref_axes, ref_points, mass_joint, mass_pos, mass_kg, basis, lev)
    for i in range(n):
        for d in range(3):
            out[i, d] = g[0] * lev[i, d, 0] + g[1] * lev[i, d, 1] + g[2] * lev[i, d, 2]


@numba.njit(cache=True)
def _levers(theta, parents, ref_axes, ref_points, mass_joint, mass_pos, mass_kg, basis, lev):
    """lev (n, 3, 3): for joint i and direction d (its axis, then the lateral u, v) the vector whose dot
    with g is the gravity moment about that direction: ``d × Σ_{k beyond i} m_k (r_k − q_i)``, in the
    reference geometry at θ (the axis before joint i turns, the lateral axes fixed to its link)."""
    n = ref_axes.shape[0]
    unit, norms = np.empty((n, 3)), np.empty(n)
    rots, cum, shift = np.empty((n, 3, 3)), np.empty((n, 3, 3)), np.empty((n, 3))
    _frames(ref_axes, ref_points, parents, theta, unit, norms, rots, cum, shift)
    first = np.zeros((n, 3))  # Σ m_k r_k beyond each joint
    total = np.zeros(n)
    r = np.empty(3)
    for k in range(mass_joint.shape[0]):
        j = mass_joint[k]
        if j < 0:
            continue
        for a in range(3):
            r[a] = cum[j, a, 0] * mass_pos[k, 0] + cum[j, a, 1] * mass_pos[k, 1] + cum[j, a, 2] * mass_pos[k, 2] \
                + shift[j, a]
        i = j
        while i >= 0:
            for a in range(3):
                first[i, a] += mass_kg[k] * r[a]
            total[i] += mass_kg[k]
            i = parents[i]
    dirs = np.empty((3, 3))
    arm = np.empty(3)
    for i in range(n):
        par = parents[i]
        for a in range(3):
            if par >= 0:
                q = cum[par, a, 0] * ref_points[i, 0] + cum[par, a, 1] * ref_points[i, 1] \
                    + cum[par, a, 2] * ref_points[i, 2] + shift[par, a]
                dirs[0, a] = cum[par, a, 0] * unit[i, 0] + cum[par, a, 1] * unit[i, 1] + cum[par, a, 2] * unit[i, 2]
            else:
                q = ref_points[i, a]
                dirs[0, a] = unit[i, a]
            arm[a] = first[i, a] - total[i] * q
            for e in range(2):
                dirs[1 + e, a] = cum[i, a, 0] * basis[i, 0, e] + cum[i, a, 1] * basis[i, 1, e] \
                    + cum[i, a, 2] * basis[i, 2, e]
        for d in range(3):
            lev[i, d, 0] = dirs[d, 1] * arm[2] - dirs[d, 2] * arm[1]
            lev[i, d, 1] = dirs[d, 2] * arm[0] - dirs[d, 0] * arm[2]
            lev[i, d, 2] = dirs[d, 0] * arm[1] - dirs[d, 1] * arm[0]


@numba.njit(cache=True)
def _deflect(theta, parents, ref_axes, ref_points, mass_joint, mass_pos, mass_kg, basis, k_val, k_col, g, dg, g_col,
             angles, dcols, dvals):  # fmt: skip
    """The deflection of one configuration θ (n,): angles (n, 3) — each joint's sag about its axis and its
    lateral turns — and their derivatives in the parameters, sparse: dcols (n, 3, 3) columns (−1: none)
    and dvals (n, 3, 3) values (the coefficient's own column, then the gravity tilt's two)."""
    n = ref_axes.shape[0]
    lev = np.empty((n, 3, 3))
    _levers(theta, parents, ref_axes, ref_points, mass_joint, mass_pos, mass_kg, basis, lev)
    for i in range(n):
        for d in range(3):
            moment = g[0] * lev[i, d, 0] + g[1] * lev[i, d, 1] + g[2] * lev[i, d, 2]
            angles[i, d] = k_val[i, d] * moment
            dcols[i, d, 0] = k_col[i, d]
            dvals[i, d, 0] = moment
            for e in range(2):
                dcols[i, d, 1 + e] = g_col + e if (g_col >= 0 and k_col[i, d] >= 0) else -1
                dvals[i, d, 1 + e] = k_val[i, d] * (dg[e, 0] * lev[i, d, 0] + dg[e, 1] * lev[i, d, 1]
                                                    + dg[e, 2] * lev[i, d, 2])  # fmt: skip


@numba.njit(cache=True)
def _bend_frames(points, parents, unit, cum, shift, basis, dirs, centres):
    """The deflection directions (n, 3, 3) — each joint's axis, its lateral u, v — and centres (n, 3) in the
    base frame at the (deflected) configuration whose frames ``_frames`` wrote."""
    n = points.shape[0]
    for i in range(n):
        par = parents[i]
        for a in range(3):
            if par >= 0:
                centres[i, a] = cum[par, a, 0] * points[i, 0] + cum[par, a, 1] * points[i, 1] \
                    + cum[par, a, 2] * points[i, 2] + shift[par, a]
                dirs[i, 0, a] = cum[par, a, 0] * unit[i, 0] + cum[par, a, 1] * unit[i, 1] + cum[par, a, 2] * unit[i, 2]
            else:
                centres[i, a] = points[i, a]
                dirs[i, 0, a] = unit[i, a]
            for e in range(2):
                dirs[i, 1 + e, a] = cum[i, a, 0] * basis[i, 0, e] + cum[i, a, 1] * basis[i, 1, e] \
                    + cum[i, a, 2] * basis[i, 2, e]


@numba.njit(cache=True)
def _bend_point(j, y, parents, dirs, centres, angles, dcols, dvals, want_jac, J):
    """A point y (3,) fixed to joint j's link at the deflected configuration: add the lateral turns of the
    joints on its path to y (first order, ``δφ × (y − q)``), and (``want_jac``) the deflection's columns
    to J (3, p): ``Σ_d (d × (y − q)) ∂angle_d/∂x``."""
    base = y.copy()
    arm = np.empty(3)
    cr = np.empty(3)
    i = j
    while i >= 0:
        for a in range(3):
            arm[a] = base[a] - centres[i, a]
        for d in range(3):
            w = dirs[i, d]
            cr[0] = w[1] * arm[2] - w[2] * arm[1]
            cr[1] = w[2] * arm[0] - w[0] * arm[2]
            cr[2] = w[0] * arm[1] - w[1] * arm[0]
            if d > 0:
                for a in range(3):
                    y[a] += angles[i, d] * cr[a]
            if want_jac:
                for e in range(3):
                    col = dcols[i, d, e]
                    if col >= 0:
                        for a in range(3):
                            J[a, col] += dvals[i, d, e] * cr[a]
        i = parents[i]


@numba.njit(cache=True)
def _bend_rotation(j, parents, dirs, angles, dcols, dvals, want_jac, turn, Jw):
    """A frame on joint j's link: its lateral turn (3,) as a spatial rotation vector into ``turn`` (the
    sum over its path, first order), and (``want_jac``) the deflection's columns added to Jw (3, p)."""
    for a in range(3):
        turn[a] = 0.0
    i = j
    while i >= 0:
        for d in range(3):
            if d > 0:
                for a in range(3):
                    turn[a] += angles[i, d] * dirs[i, d, a]
            if want_jac:
                for e in range(3):
                    col = dcols[i, d, e]
                    if col >= 0:
                        for a in range(3):
                            Jw[a, col] += dvals[i, d, e] * dirs[i, d, a]
        i = parents[i]


@numba.njit(cache=True)
def _bend_many(thetas, parents, axes, points, ref_axes, ref_points, mass_joint, mass_pos, mass_kg, basis, k_val, k_col,
               g, dg, g_col, bent, angles, dcols, dvals, dirs, centres):  # fmt: skip
    """:func:`_deflect` and :func:`_bend_frames` of configurations (m, n): the deflected joint angles
    ``bent`` (m, n) and, per configuration, the deflection and its directions in the body's own frames."""
    n = axes.shape[0]
    unit, norms = np.empty((n, 3)), np.empty(n)
    rots, cum, shift = np.empty((n, 3, 3)), np.empty((n, 3, 3)), np.empty((n, 3))
    for i in range(thetas.shape[0]):
        _deflect(thetas[i], parents, ref_axes, ref_points, mass_joint, mass_pos, mass_kg, basis, k_val, k_col, g, dg,
                 g_col, angles[i], dcols[i], dvals[i])  # fmt: skip
        for j in range(n):
            bent[i, j] = thetas[i, j] + angles[i, j, 0]
        _frames(axes, points, parents, bent[i], unit, norms, rots, cum, shift)
        _bend_frames(points, parents, unit, cum, shift, basis, dirs[i], centres[i])


@numba.njit(cache=True)
def _bend_points(j, ys, parents, dirs, centres, angles, dcols, dvals, want_jac, Js):
    """:func:`_bend_point` of configurations: ys (m, 3), Js (m, 3, p)."""
    for i in range(ys.shape[0]):
        _bend_point(j, ys[i], parents, dirs[i], centres[i], angles[i], dcols[i], dvals[i], want_jac, Js[i])


@numba.njit(cache=True)
def _bend_rotations(j, parents, dirs, angles, dcols, dvals, want_jac, turns, Jws):
    """:func:`_bend_rotation` of configurations: turns (m, 3), Jws (m, 3, p)."""
    for i in range(turns.shape[0]):
        _bend_rotation(j, parents, dirs[i], angles[i], dcols[i], dvals[i], want_jac, turns[i], Jws[i])


@dataclass(frozen=True)
class Bent:
    """Configurations of a compliant body, deflected: ``theta`` (m, n) the joint angles reached; per
    configuration the deflection ``angles`` (m, n, 3), its sparse derivatives ``dcols``/``dvals``
    (m, n, 3, 3), its directions ``dirs`` (m, n, 3, 3) and centres (m, n, 3) in the base frame."""

    theta: np.ndarray
    angles: np.ndarray
    dcols: np.ndarray
    dvals: np.ndarray
    dirs: np.ndarray
    centres: np.ndarray
    parents: np.ndarray

    @classmethod
    def of(cls, body, thetas: np.ndarray) -> Bent:
        """The deflection of ``body`` (which carries a :class:`Compliance`) at joint angles (m, n)."""
        thetas = np.ascontiguousarray(thetas, dtype=float)
        m, n = thetas.shape
        parents = np.array(body.parents, dtype=np.int64)
        out = cls(np.empty((m, n)), np.empty((m, n, 3)), np.empty((m, n, 3, 3), dtype=np.int64),
                  np.empty((m, n, 3, 3)), np.empty((m, n, 3, 3)), np.empty((m, n, 3)), parents)  # fmt: skip
        _bend_many(thetas, parents, np.ascontiguousarray(body.axes), np.ascontiguousarray(body.points),
                   *body.compliance.pack(body, body.layout), out.theta, out.angles, out.dcols, out.dvals, out.dirs,
                   out.centres)  # fmt: skip
        return out

    def point(self, joint: int, y: np.ndarray, J: np.ndarray, want_jac: bool) -> None:
        """Bend points y (m, 3) fixed to joint ``joint``'s link in place, and add the deflection's columns
        to their Jacobian J (m, 3, p) (``want_jac``)."""
        _bend_points(joint, y, self.parents, self.dirs, self.centres, self.angles, self.dcols, self.dvals, want_jac, J)

    def rotation(self, joint: int, jac: np.ndarray | None) -> np.ndarray:
        """The lateral turns (m, 3) of a frame on joint ``joint``'s link (spatial rotation vectors), the
        deflection's columns added to its Jacobian ``jac`` (m, 3, p) in place when given."""
        turns = np.empty((self.theta.shape[0], 3))
        want = jac is not None
        _bend_rotations(joint, self.parents, self.dirs, self.angles, self.dcols, self.dvals, want, turns,
                        jac if want else np.empty((turns.shape[0], 1, 1)))  # fmt: skip
        return turns
