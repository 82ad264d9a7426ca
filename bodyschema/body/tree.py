"""A robot's body as a kinematic tree: joints with parents, coupled joints, markers and camera mounts
on any link (docs/body.md).

Everything is expressed in the base frame at the zero configuration, in the point-on-axis form of a
serial chain (:mod:`bodyschema.body.kinematics`): joint ``j`` turns everything below it about the line
through ``points[j]`` along ``axes[j]``. The joints are in topological order (a parent before its
children), so ``path(j)`` — the joints from the base down to ``j`` — is increasing, and a marker on
the link moved by joint ``j`` is at::

    y_m(θ) = g_a ∘ … ∘ g_j (p_m),   path(j) = (a, …, j)

A camera mounted on that link has the pose ``T_c(θ) = ∏_path exp(ξ θ) · M_c``, ``M_c = (exp([ρ_c]×), t_c)``
(its frame's axes and origin in the base frame at θ = 0; x right, y down, z along the view), and sees a
marker at ``p^c = R_cᵀ (y_m − t_c)``. Joints on both paths move camera and marker together and drop
out of ``p^c``.

Coupled joints: the joint angles are ``θ = C q + d`` of the actuated ``q`` (URDF ``mimic`` is one row
``θ_k = a q_j + b``; a parallelogram whose third joint is −(q₂ + q₃) another). A serial chain is the
tree whose every parent is the joint before.

Pure functions and immutable types; the parameter layout (:class:`~bodyschema.body.layout.Layout`)
names every block: each joint's twist by the joint's name, each marker by its name (and
``NAME.rotation`` when it carries an orientation), each camera mount as ``NAME.mount``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from bodyschema.body.compliance import Bent, Compliance, gravity_vector, unit_masses_of
from bodyschema.body.kinematics import (
    _fk_jac_batch,
    _skew,
    matrix_to_rotvec,
    path_rotation,
    rotation_matrix,
    rotvec_to_matrix,
)
from bodyschema.body.layout import Layout, normal_plane_basis

__all__ = ["Body", "Marker", "Mount", "BASE"]

#: the parent index of a joint (or the link index of a marker or mount) fixed to the base
BASE = -1


def _vector(value, name: str) -> np.ndarray:
    out = np.array(value, dtype=float, copy=True).reshape(-1)
    if out.shape != (3,) or not np.all(np.isfinite(out)):
        raise ValueError(f"{name} must be 3 finite numbers, got {np.asarray(value).tolist()}")
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class Marker:
    """A marker on the link moved by joint ``joint`` (:data:`BASE`: fixed to the base).

    position : (3,) metres — at q = 0, base frame; rotation : (3,) rotation vector of the marker frame at
    q = 0, or None (a point)."""

    name: str
    joint: int
    position: np.ndarray
    rotation: np.ndarray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _vector(self.position, f"marker '{self.name}' position"))
        if self.rotation is not None:
            object.__setattr__(self, "rotation", _vector(self.rotation, f"marker '{self.name}' rotation"))

    @property
    def oriented(self) -> bool:
        return self.rotation is not None


@dataclass(frozen=True)
class Mount:
    """A camera frame on the link moved by joint ``joint`` (:data:`BASE`: fixed to the base).

    rotation : (3,) rotation vector — the camera frame's axes in the base frame at q = 0;
    translation : (3,) metres — its origin. A point p of the camera frame is ``R p + t`` in the base frame."""

    name: str
    joint: int
    rotation: np.ndarray
    translation: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "rotation", _vector(self.rotation, f"camera '{self.name}' mount rotation"))
        object.__setattr__(self, "translation", _vector(self.translation, f"camera '{self.name}' mount translation"))


@dataclass(frozen=True, eq=False)
class Body:
    """Immutable kinematic tree of revolute joints, with markers and camera mounts.

    Parameters
    ----------
    joint_names : (n,) names, unique
    parents : (n,) int — each joint's parent joint, :data:`BASE` for a joint on the base; parents first
    axes : (n, 3) joint axis directions (any length), base frame at q = 0
    points : (n, 3) metres — one point on each axis
    markers : Marker, at least one
    mounts : Mount — cameras carried by the body (none: the sensors are fixed in the base frame)
    coupling : (n, k) or None — θ = coupling q + coupling_offset (None: θ = q, every joint actuated)
    coupling_offset : (n,) radians or None
    actuated : (k,) names of q's entries (default: the joints whose coupling column is a unit vector)
    fixed : names of parameter blocks that are known (not learned), see :class:`Layout`
    compliance : Compliance or None — joints that bend under gravity (:mod:`bodyschema.body.compliance`);
        the prediction is then at the deflected configuration
    """

    joint_names: tuple[str, ...]
    parents: tuple[int, ...]
    axes: np.ndarray
    points: np.ndarray
    markers: tuple[Marker, ...]
    mounts: tuple[Mount, ...] = ()
    coupling: np.ndarray | None = None
    coupling_offset: np.ndarray | None = None
    actuated: tuple[str, ...] | None = None
    fixed: tuple[str, ...] = ()
    compliance: Compliance | None = None
    layout: Layout = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        names = tuple(str(n) for n in self.joint_names)
        parents = tuple(int(p) for p in self.parents)
        n = len(names)
        axes = np.array(self.axes, dtype=float, copy=True).reshape(-1, 3)
        points = np.array(self.points, dtype=float, copy=True).reshape(-1, 3)
        if n == 0:
            raise ValueError("a body needs at least one joint")
        if axes.shape != (n, 3) or points.shape != (n, 3) or len(parents) != n:
            raise ValueError(f"a body of {n} joints needs {n} parents, axes (n, 3) and points (n, 3); got "
                             f"{len(parents)}, {axes.shape} and {points.shape}")  # fmt: skip
        if len(set(names)) != n:
            raise ValueError(f"joint name '{next(x for x in names if names.count(x) > 1)}' is used twice")
        for j, parent in enumerate(parents):
            if not BASE <= parent < j:
                raise ValueError(f"joint '{names[j]}': parent {parent} must be a joint before it (0..{j - 1}) or "
                                 f"{BASE} (the base): joints are listed parents first")  # fmt: skip
        zero = np.linalg.norm(axes, axis=1) == 0.0
        if zero.any():
            raise ValueError(f"the axis of joint '{names[int(np.flatnonzero(zero)[0])]}' has zero length")
        markers, mounts = tuple(self.markers), tuple(self.mounts)
        if not markers:
            raise ValueError("a body needs at least one marker")
        for kind, items in (("marker", markers), ("camera", mounts)):
            for item in items:
                if not BASE <= item.joint < n:
                    raise ValueError(f"{kind} '{item.name}': joint {item.joint} is not a joint of the body "
                                     f"(0..{n - 1}) or {BASE} (the base)")  # fmt: skip
        coupling, offset, actuated = self._coupling(names)
        for arr in (axes, points, coupling, offset):
            arr.setflags(write=False)
        for key, value in (("joint_names", names), ("parents", parents), ("axes", axes), ("points", points),
                           ("markers", markers), ("mounts", mounts), ("coupling", coupling),
                           ("coupling_offset", offset), ("actuated", actuated), ("fixed", tuple(self.fixed))):
            object.__setattr__(self, key, value)  # fmt: skip
        specs = [(name, "twist") for name in names]
        for marker in markers:
            specs.append((marker.name, "marker"))
            if marker.oriented:
                specs.append((f"{marker.name}.rotation", "marker_rotation"))
        specs += [(f"{mount.name}.mount", "mount") for mount in mounts]
        if self.compliance is not None:
            for kind, joints in (("compliance", self.compliance.joints), ("lateral", self.compliance.lateral)):
                unknown = [j for j in joints if j not in names]
                if unknown:
                    raise ValueError(f"{kind} joint '{unknown[0]}' is not a joint of the body; joints are "
                                     f"{', '.join(names)}")  # fmt: skip
            for mass in self.compliance.masses:
                if not BASE <= mass.joint < n:
                    raise ValueError(f"compliance mass on joint {mass.joint}: not a joint of the body (0..{n - 1}) "
                                     f"or {BASE} (the base)")  # fmt: skip
            specs += self.compliance.block_specs()
            if self.compliance.ref_axes is None or not self.compliance.masses:  # frozen at this geometry
                unit = not self.compliance.masses
                object.__setattr__(self, "compliance", replace(
                    self.compliance, masses=unit_masses_of(axes, points, parents, markers) if unit else self.compliance.masses,
                    unit=self.compliance.unit or unit,
                    ref_axes=axes if self.compliance.ref_axes is None else self.compliance.ref_axes,
                    ref_points=points if self.compliance.ref_points is None else self.compliance.ref_points))
        object.__setattr__(self, "layout", Layout.of(specs, self.fixed))

    def _coupling(self, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
        n = len(names)
        if self.coupling is None:
            C = np.eye(n)
        else:
            C = np.array(self.coupling, dtype=float, copy=True)
            if C.ndim != 2 or C.shape[0] != n or C.shape[1] == 0 or not np.all(np.isfinite(C)):
                raise ValueError(f"coupling must be a finite ({n}, k) matrix, got shape {C.shape}")
        offset = np.zeros(n) if self.coupling_offset is None else np.array(self.coupling_offset, dtype=float, copy=True)
        if offset.shape != (n,):
            raise ValueError(f"coupling_offset must hold {n} numbers, got shape {offset.shape}")
        if self.actuated is not None:
            actuated = tuple(self.actuated)
        else:  # each actuated coordinate is the joint it moves alone with gain 1
            actuated = []
            for col in C.T:
                hits = np.flatnonzero(col == 1.0)
                own = [h for h in hits if np.count_nonzero(C[h]) == 1]
                if not own:
                    raise ValueError("coupling: name the actuated coordinates (actuated=...); column "
                                     f"{len(actuated)} is no joint's own angle")  # fmt: skip
                actuated.append(names[own[0]])
            actuated = tuple(actuated)
        if len(actuated) != C.shape[1]:
            raise ValueError(f"actuated names {len(actuated)} coordinates, the coupling has {C.shape[1]}")
        return C, offset, actuated

    # --- structure ----------------------------------------------------------------------------

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def n_actuated(self) -> int:
        return self.coupling.shape[1]

    @property
    def n_params(self) -> int:
        return self.layout.size

    @property
    def marker_names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.markers)

    @property
    def oriented(self) -> bool:
        """Whether every marker carries its frame's orientation (what a pose sensor needs)."""
        return all(m.oriented for m in self.markers)

    def path(self, joint: int) -> tuple[int, ...]:
        """The joints from the base down to ``joint`` (inclusive), in order; () for :data:`BASE`."""
        out = []
        while joint != BASE:
            out.append(joint)
            joint = self.parents[joint]
        return tuple(out[::-1])

    def marker(self, name: str) -> Marker:
        for m in self.markers:
            if m.name == name:
                return m
        raise KeyError(f"no marker '{name}'; markers are {', '.join(m.name for m in self.markers)}")

    def mount(self, name: str) -> Mount:
        for c in self.mounts:
            if c.name == name:
                return c
        raise KeyError(f"no camera '{name}'; cameras are {', '.join(c.name for c in self.mounts)}")

    def joint_angles(self, q: np.ndarray) -> np.ndarray:
        """θ = C q + d: joint angles (…, n) of actuated coordinates (…, k), radians."""
        q = np.asarray(q, dtype=float)
        if q.shape[-1] != self.n_actuated:
            raise ValueError(f"q has shape {q.shape}, expected (..., {self.n_actuated}) actuated coordinates "
                             f"({', '.join(self.actuated)})")  # fmt: skip
        return q @ self.coupling.T + self.coupling_offset

    # --- parameters -----------------------------------------------------------------------------

    def params(self) -> np.ndarray:
        """Flat parameter vector (p,) in the order of :attr:`layout`."""
        layout = self.layout
        x = np.empty(layout.size)
        for name, axis, point in zip(self.joint_names, self.axes, self.points):
            b = layout.block(name)
            x[b.axis], x[b.point] = axis, point
        for m in self.markers:
            x[layout.block(m.name).slice] = m.position
            if m.oriented:
                x[layout.block(f"{m.name}.rotation").slice] = m.rotation
        for c in self.mounts:
            b = layout.block(f"{c.name}.mount")
            x[b.offset : b.offset + 3], x[b.offset + 3 : b.offset + 6] = c.rotation, c.translation
        if self.compliance is not None:
            self.compliance.write(layout, x)
        return x

    def with_params(self, x: np.ndarray) -> Body:
        """The same tree with the parameter values ``x`` (p,)."""
        x = np.asarray(x, dtype=float)
        layout = self.layout
        if x.shape != (layout.size,):
            raise ValueError(f"parameter vector has shape {x.shape}, expected ({layout.size},) for this body")
        twists = [layout.block(name) for name in self.joint_names]
        markers = tuple(Marker(m.name, m.joint, x[layout.block(m.name).slice],
                               x[layout.block(f"{m.name}.rotation").slice] if m.oriented else None)
                        for m in self.markers)  # fmt: skip
        mounts = []
        for c in self.mounts:
            b = layout.block(f"{c.name}.mount")
            mounts.append(Mount(c.name, c.joint, x[b.offset : b.offset + 3], x[b.offset + 3 : b.offset + 6]))
        compliance = None if self.compliance is None else self.compliance.read(layout, x)
        return self._replace(axes=np.array([x[b.axis] for b in twists]), points=np.array([x[b.point] for b in twists]),
                             markers=markers, mounts=tuple(mounts), compliance=compliance)  # fmt: skip

    def _replace(self, **changes) -> Body:
        fields = {"joint_names": self.joint_names, "parents": self.parents, "axes": self.axes, "points": self.points,
                  "markers": self.markers, "mounts": self.mounts, "coupling": self.coupling,
                  "coupling_offset": self.coupling_offset, "actuated": self.actuated, "fixed": self.fixed,
                  "compliance": self.compliance}
        fields.update(changes)  # fmt: skip
        return Body(**fields)

    def with_torques_from(self, other: Body) -> Body:
        """The same body whose gravity torques come from ``other``'s geometry (an estimate of it): its axes
        and points, and its joint centres and markers as the unit masses when the masses are unit."""
        if self.compliance is None:
            return self
        c = self.compliance
        if all(self.layout.block(name).fixed for name, _ in c.block_specs()):
            return self  # a known compliance keeps its own torque model
        masses = unit_masses_of(other.axes, other.points, other.parents, other.markers) if c.unit else c.masses
        return self._replace(compliance=replace(c, ref_axes=other.axes, ref_points=other.points, masses=masses))

    def with_fixed(self, names) -> Body:
        """The same tree with the parameter blocks ``names`` known (kept at their values, not learned)."""
        return self._replace(fixed=tuple(dict.fromkeys((*self.fixed, *names))))

    def transformed(self, rotation: np.ndarray, translation: np.ndarray) -> Body:
        """The same body in another frame, where a point p becomes ``rotation @ p + translation``: axes
        turn, points, markers and mounts move, orientations are pre-rotated; every prediction in the
        base frame transforms the same way (a camera-frame prediction does not change)."""
        R, t = np.asarray(rotation, dtype=float), np.asarray(translation, dtype=float)

        def turned(rotvec):
            return None if rotvec is None else matrix_to_rotvec(R @ rotvec_to_matrix(rotvec))

        markers = tuple(Marker(m.name, m.joint, R @ m.position + t, turned(m.rotation)) for m in self.markers)
        mounts = tuple(Mount(c.name, c.joint, turned(c.rotation), R @ c.translation + t) for c in self.mounts)
        compliance = self.compliance
        if compliance is not None:  # the same gravity and masses in the new frame (the tilt folded into g₀)
            g = gravity_vector(compliance.gravity, compliance.tilt)[0]
            ref_axes = self.axes if compliance.ref_axes is None else compliance.ref_axes
            ref_points = self.points if compliance.ref_points is None else compliance.ref_points
            compliance = replace(compliance, gravity=R @ g, tilt=np.zeros(2), ref_axes=ref_axes @ R.T,
                                 ref_points=ref_points @ R.T + t,
                                 masses=tuple(replace(ms, position=tuple(R @ ms.position + t))
                                              for ms in compliance.masses))  # fmt: skip
        return self._replace(axes=self.axes @ R.T, points=self.points @ R.T + t, markers=markers, mounts=mounts,
                             compliance=compliance)  # fmt: skip

    def with_marker_rotations(self, rotvec: np.ndarray | None) -> Body:
        """Every marker with its frame's orientation ``rotvec`` (3,) where it has none (None: no marker
        carries one): what a pose sensor needs, or does not."""
        markers = tuple(Marker(m.name, m.joint, m.position,
                               None if rotvec is None else (m.rotation if m.oriented else rotvec))
                        for m in self.markers)  # fmt: skip
        return self._replace(markers=markers)

    def canonical(self, reference: np.ndarray | None = None) -> Body:
        """Unit axes, axis points nearest ``reference`` ((n, 3) or (3,), default the origin), rotation
        vectors of at most π: one representative of the directions no prediction depends on."""
        axes = self.axes / np.linalg.norm(self.axes, axis=1, keepdims=True)
        ref = np.zeros(3) if reference is None else np.asarray(reference, dtype=float)
        offset = self.points - ref
        points = ref + offset - axes * np.sum(offset * axes, axis=1, keepdims=True)
        markers = tuple(Marker(m.name, m.joint, m.position, None if m.rotation is None else _short(m.rotation))
                        for m in self.markers)  # fmt: skip
        mounts = tuple(Mount(c.name, c.joint, _short(c.rotation), c.translation) for c in self.mounts)
        return self._replace(axes=axes, points=points, markers=markers, mounts=mounts)

    def observable_basis(self, basis: np.ndarray | None = None) -> np.ndarray:
        """U (p, r) of :meth:`Layout.observable_basis` at this body's axes."""
        return self.layout.observable_basis(self.axes, normal_plane_basis(self.axes) if basis is None else basis)

    # --- kinematics ---------------------------------------------------------------------------

    def _thetas(self, q: np.ndarray):
        """(joint angles (m, n) — a :class:`~bodyschema.body.compliance.Bent` when the body bends —, whether
        q was one configuration)."""
        q = np.asarray(q, dtype=float)
        single = q.ndim == 1
        q2 = q.reshape(1, -1) if single else q
        if q2.ndim != 2:
            raise ValueError(f"q has shape {q.shape}, expected ({self.n_actuated},) or (m, {self.n_actuated})")
        thetas = np.ascontiguousarray(self.joint_angles(q2))
        return (thetas if self.compliance is None else Bent.of(self, thetas)), single

    def _point(self, joint: int, position: np.ndarray, position_col: int, thetas, want_jac: bool):
        """A point fixed to joint ``joint``'s link (base frame at q = 0, its block at ``position_col``):
        positions (m, 3) and Jacobian (m, 3, p) in the parameters."""
        bent = thetas if isinstance(thetas, Bent) else None
        thetas = thetas if bent is None else bent.theta
        path = np.array(self.path(joint), dtype=np.int64)
        layout = self.layout
        cols = np.array([layout.block(self.joint_names[j]).offset for j in path], dtype=np.int64)
        m = thetas.shape[0]
        y = np.empty((m, 3))
        jac = np.zeros((m, 3, layout.size)) if want_jac else np.empty((m, 1, 1))
        _fk_jac_batch(np.ascontiguousarray(self.axes[path]), np.ascontiguousarray(self.points[path]),
                      np.ascontiguousarray(position), np.ascontiguousarray(thetas[:, path]), cols, position_col, y,
                      jac, want_jac)  # fmt: skip
        if bent is not None:
            bent.point(joint, y, jac, want_jac)
        return y, (jac if want_jac else None)

    def _rotation(self, joint: int, rotvec: np.ndarray, rotvec_col: int, thetas, want_jac: bool):
        bent = thetas if isinstance(thetas, Bent) else None
        thetas = thetas if bent is None else bent.theta
        path = list(self.path(joint))
        layout = self.layout
        cols = np.array([layout.block(self.joint_names[j]).offset for j in path], dtype=np.int64)
        R, jac = path_rotation(self.axes[path], thetas[:, path], cols, rotvec, rotvec_col, layout.size, want_jac)
        if bent is not None:
            R = rotvec_to_matrix(bent.rotation(joint, jac)) @ R
        return R, jac

    def marker_position(self, q: np.ndarray, name: str | None = None, want_jac: bool = False):
        """Position of marker ``name`` (default the first) in the base frame, (3,) or (m, 3) metres, and
        with ``want_jac`` its Jacobian (3, p) or (m, 3, p) in the parameters."""
        marker = self.markers[0] if name is None else self.marker(name)
        thetas, single = self._thetas(q)
        y, jac = self._point(marker.joint, marker.position, self.layout.block(marker.name).offset, thetas, want_jac)
        return _shaped(single, y, jac, want_jac)

    def marker_points(self, q: np.ndarray, want_jac: bool = False):
        """Every marker's position, (…, K, 3) metres in the base frame, and with ``want_jac`` the Jacobian
        (…, K, 3, p) in the parameters (each marker's rows touch only its own path's blocks)."""
        thetas, single = self._thetas(q)
        layout = self.layout
        found = [self._point(m.joint, m.position, layout.block(m.name).offset, thetas, want_jac) for m in self.markers]
        y = np.stack([f[0] for f in found], axis=1)
        jac = np.stack([f[1] for f in found], axis=1) if want_jac else None
        return _shaped(single, y, jac, want_jac)

    def marker_rotations(self, q: np.ndarray, want_jac: bool = False):
        """Every marker frame's orientation (…, K, 3, 3), and with ``want_jac`` its Jacobian as a spatial
        rotation vector (…, K, 3, p) (every marker must carry its orientation)."""
        found = [self.marker_rotation(q, m.name, want_jac) for m in self.markers]
        axis = np.asarray(q).ndim - 1
        if not want_jac:
            return np.stack(found, axis=axis)
        return np.stack([f[0] for f in found], axis=axis), np.stack([f[1] for f in found], axis=axis)

    def markers_in_camera(self, q: np.ndarray, camera: str, want_jac: bool = False):
        """Every marker in camera ``camera``'s frame (…, K, 3), and with ``want_jac`` the Jacobian (…, K, 3, p)
        (see :meth:`marker_in_camera`; the camera's pose is computed once)."""
        q = np.asarray(q, dtype=float)
        single = q.ndim == 1
        q2 = q.reshape(1, -1) if single else q
        found = self.marker_points(q2, want_jac)
        y, J = found if want_jac else (found, None)
        pose = self.camera_pose(q2, camera, want_jac)
        R, t = pose[0], pose[1]
        rel = y - t[:, None, :]
        p_c = np.einsum("mji,mkj->mki", R, rel)
        jac = None
        if want_jac:
            d_omega, d_t = pose[2], pose[3]
            world = J - d_t[:, None] + _skew(rel) @ d_omega[:, None]
            jac = np.swapaxes(R, 1, 2)[:, None] @ world
        return _shaped(single, p_c, jac, want_jac)

    def forward(self, q: np.ndarray) -> np.ndarray:
        """Every marker's position (…, K, 3), metres, base frame."""
        return self.marker_points(q)

    def marker_rotation(self, q: np.ndarray, name: str | None = None, want_jac: bool = False):
        """Orientation (3, 3) or (m, 3, 3) of an oriented marker's frame, and with ``want_jac`` its Jacobian
        as a spatial rotation vector (3, p) or (m, 3, p)."""
        marker = self.markers[0] if name is None else self.marker(name)
        if not marker.oriented:
            raise ValueError(f"marker '{marker.name}' has no orientation")
        thetas, single = self._thetas(q)
        R, jac = self._rotation(marker.joint, marker.rotation, self.layout.block(f"{marker.name}.rotation").offset,
                                thetas, want_jac)  # fmt: skip
        return _shaped(single, R, jac, want_jac)

    def camera_pose(self, q: np.ndarray, name: str, want_jac: bool = False):
        """Pose of camera ``name``: R (…, 3, 3) and t (…, 3) (camera frame to base frame), and with
        ``want_jac`` the world-frame twist a parameter change gives it: dω (…, 3, p), dt (…, 3, p)."""
        mount = self.mount(name)
        block = self.layout.block(f"{name}.mount")
        thetas, single = self._thetas(q)
        R, d_omega = self._rotation(mount.joint, mount.rotation, block.offset, thetas, want_jac)
        t, d_t = self._point(mount.joint, mount.translation, block.offset + 3, thetas, want_jac)
        if single:
            R, t = R[0], t[0]
            d_omega, d_t = (d_omega[0], d_t[0]) if want_jac else (None, None)
        return (R, t, d_omega, d_t) if want_jac else (R, t)

    def marker_in_camera(self, q: np.ndarray, camera: str, marker: str | None = None, want_jac: bool = False):
        """Marker ``marker`` (default the first) in camera ``camera``'s frame, ``p^c = R_cᵀ (y − t_c)``,
        (…, 3) metres, and with ``want_jac`` its Jacobian (…, 3, p):
        ``R_cᵀ (∂y − ∂t_c + [y − t_c]× ∂ω_c)``."""
        q = np.asarray(q, dtype=float)
        single = q.ndim == 1
        q2 = q.reshape(1, -1) if single else q
        y, J = self.marker_position(q2, marker, True) if want_jac else (self.marker_position(q2, marker), None)
        pose = self.camera_pose(q2, camera, want_jac)
        R, t = pose[0], pose[1]
        rel = y - t
        p_c = np.einsum("mji,mj->mi", R, rel)
        jac = None
        if want_jac:
            d_omega, d_t = pose[2], pose[3]
            world = J - d_t + _skew(rel) @ d_omega
            jac = np.swapaxes(R, 1, 2) @ world
        return _shaped(single, p_c, jac, want_jac)

    def joint_frames(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every joint's axis (n, 3), unit, and axis point (n, 3), moved to configuration ``q`` (k,) by the
        joints above it."""
        theta = self.joint_angles(np.asarray(q, dtype=float).reshape(-1))
        unit = self.axes / np.linalg.norm(self.axes, axis=1, keepdims=True)
        cum = np.empty((self.n_joints, 3, 3))  # the map after joint j: p -> cum[j] p + shift[j]
        shift = np.empty((self.n_joints, 3))
        axes, points = np.empty_like(unit), np.empty_like(unit)
        for j, parent in enumerate(self.parents):
            R0, s0 = (np.eye(3), np.zeros(3)) if parent == BASE else (cum[parent], shift[parent])
            axes[j] = R0 @ unit[j]
            points[j] = R0 @ self.points[j] + s0
            rot = rotation_matrix(unit[j], theta[j])
            shift[j] = R0 @ (self.points[j] - rot @ self.points[j]) + s0
            cum[j] = R0 @ rot
        return axes, points

    def to_dict(self) -> dict:
        """Plain data (lists and numbers) that :meth:`from_dict` reads back exactly."""
        return {"joint_names": list(self.joint_names), "parents": list(self.parents), "axes": self.axes.tolist(),
                "points": self.points.tolist(),
                "markers": [{"name": m.name, "joint": m.joint, "position": m.position.tolist(),
                             "rotation": None if m.rotation is None else m.rotation.tolist()} for m in self.markers],
                "mounts": [{"name": c.name, "joint": c.joint, "rotation": c.rotation.tolist(),
                            "translation": c.translation.tolist()} for c in self.mounts],
                "coupling": self.coupling.tolist(), "coupling_offset": self.coupling_offset.tolist(),
                "actuated": list(self.actuated), "fixed": list(self.fixed),
                **({} if self.compliance is None else {"compliance": self.compliance.to_dict()})}  # fmt: skip

    @classmethod
    def from_dict(cls, data: dict) -> Body:
        data = dict(data)
        data["markers"] = tuple(Marker(**m) for m in data["markers"])
        data["mounts"] = tuple(Mount(**c) for c in data.get("mounts", ()))
        if data.get("compliance") is not None:
            data["compliance"] = Compliance.from_dict(data["compliance"])
        return cls(**data)

    @classmethod
    def serial(cls, axes, points, marker, marker_rotation=None, joint_names=None, marker_name: str = "marker") -> Body:
        """The serial chain ``joint1 … jointN`` (each the parent of the next) with one marker on the last link."""
        n = np.asarray(axes).reshape(-1, 3).shape[0]
        names = tuple(joint_names) if joint_names is not None else tuple(f"joint{i + 1}" for i in range(n))
        return cls(names, tuple(range(-1, n - 1)), axes, points, (Marker(marker_name, n - 1, marker, marker_rotation),))


def _short(rotvec: np.ndarray) -> np.ndarray:
    """The same rotation with angle at most π (the chart never wraps)."""
    angle = float(np.linalg.norm(rotvec))
    return rotvec * (1.0 - 2.0 * math.pi / angle) if angle > math.pi else rotvec


def _shaped(single: bool, value: np.ndarray, jac: np.ndarray | None, want_jac: bool):
    if single:
        value = value[0]
        jac = None if jac is None else jac[0]
    return (value, jac) if want_jac else value


def pose_matrix(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """The 4 × 4 homogeneous matrix of a rotation vector (3,) and a translation (3,)."""
    T = np.eye(4)
    T[:3, :3] = rotvec_to_matrix(rotation)
    T[:3, 3] = translation
    return T


def mount_from_matrix(name: str, joint: int, T: np.ndarray) -> Mount:
    """A :class:`Mount` from a 4 × 4 pose (camera frame to base frame at q = 0)."""
    return Mount(name, joint, matrix_to_rotvec(T[:3, :3]), T[:3, 3])
