"""The parameter layout: which numbers of the flat parameter vector ``x`` mean what (docs/body.md).

Every learned quantity of a body is a named **block** of ``x``:

- ``twist`` (6): a revolute joint's axis direction ``w`` (3, any length) and one point ``v`` (3, metres)
  of its axis line, in the base frame at θ = 0. Scaling ``w`` and sliding ``v`` along it change no
  prediction, so only 4 of the 6 numbers are identifiable: the block's *gauge* is removed by
  canonicalising (unit ``w``, ``v`` nearest a reference point) and its *reduced* coordinates are the
  axis and point moved within the plane normal to the axis (2 + 2).
- ``marker`` (3): a marker's position at θ = 0, metres, base frame.
- ``marker_rotation`` (3): a marker frame's orientation at θ = 0, rotation vector, radians.
- ``mount`` (6): a camera's mount on its link, a left increment (ω, t) of SE(3) (radians, metres).

- ``joint_compliance`` (1): a joint's sag per unit gravity torque, rad/(N·m) (:mod:`~bodyschema.body.compliance`).
- ``lateral_compliance`` (2): a joint's turn about its two lateral axes per unit gravity moment, rad/(N·m).
- ``gravity`` (2): the tilt of gravity from the base's −z (radians), when the base frame is not level.
 The layout is the one place that knows offsets; every other module asks it
(:meth:`Layout.block`, :meth:`Layout.of_kind`, :meth:`Layout.twist_offsets`) and never does ``6 * i``
arithmetic. A block can be **fixed** (known): it keeps its prior value, its prior variance is the
floor, and it has no reduced coordinates, so criteria and diagnostics ignore it.

Pure functions and immutable types; no I/O, no configuration.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "Block",
    "Layout",
    "chain_layout",
    "normal_plane_basis",
    "numerical_rank",
    "identifiable_rank",
    "BLOCK_SIZES",
    "RANK_RTOL",
    "VARIANCE_FLOOR",
]

#: numbers in x and identifiable (reduced) numbers of each kind of block
BLOCK_SIZES: dict[str, tuple[int, int]] = {
    "twist": (6, 4),
    "marker": (3, 3),
    "marker_rotation": (3, 3),
    "mount": (6, 6),
    "joint_compliance": (1, 1),
    "lateral_compliance": (2, 2),
    "gravity": (2, 2),
}

#: singular values below this × the largest count as null (the identifiable rank)
RANK_RTOL = 1e-9

#: the prior variance of a fixed block, and the floor of every prior variance (keeps P definite)
VARIANCE_FLOOR = 1e-12


@dataclass(frozen=True)
class Block:
    """One named block of the flat parameter vector.

    Parameters
    ----------
    name : str — unique, e.g. ``"joint3"``, ``"marker"``, ``"r_hand.rotation"``, ``"left_eye.mount"``
    kind : str — one of :data:`BLOCK_SIZES`
    offset : int — index of its first number in x
    size : int — numbers in x
    reduced : int — identifiable coordinates (0 when fixed)
    fixed : bool — known, not learned
    """

    name: str
    kind: str
    offset: int
    size: int
    reduced: int
    fixed: bool = False

    @property
    def slice(self) -> slice:
        return slice(self.offset, self.offset + self.size)

    @property
    def axis(self) -> slice:
        """The axis direction's numbers of a twist block."""
        self._need("twist")
        return slice(self.offset, self.offset + 3)

    @property
    def point(self) -> slice:
        """The axis point's numbers of a twist block."""
        self._need("twist")
        return slice(self.offset + 3, self.offset + 6)

    def _need(self, kind: str) -> None:
        if self.kind != kind:
            raise ValueError(f"block '{self.name}' is a {self.kind} block, not a {kind} block")


@dataclass(frozen=True)
class Layout:
    """The ordered blocks of a body's flat parameter vector; build with :meth:`of`.

    ``reduced_offsets[k]`` is where block k's identifiable coordinates start in the reduced space of
    :meth:`observable_basis` (fixed blocks have none).
    """

    blocks: tuple[Block, ...]
    _index: dict = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        names = [b.name for b in self.blocks]
        if len(set(names)) != len(names):
            dup = next(n for n in names if names.count(n) > 1)
            raise ValueError(f"parameter layout: block name '{dup}' is used twice")
        offset = 0
        for b in self.blocks:
            if b.offset != offset:
                raise ValueError(f"parameter layout: block '{b.name}' starts at {b.offset}, expected {offset}")
            offset += b.size
        object.__setattr__(self, "_index", {b.name: k for k, b in enumerate(self.blocks)})

    @classmethod
    def of(cls, specs: Iterable[tuple[str, str]], fixed: Iterable[str] = ()) -> Layout:
        """A layout from ``(name, kind)`` pairs in order; the blocks named in ``fixed`` are known."""
        fixed = set(fixed)
        blocks, offset = [], 0
        for name, kind in specs:
            if kind not in BLOCK_SIZES:
                raise ValueError(f"parameter layout: block '{name}' has unknown kind '{kind}'; "
                                 f"choose one of {', '.join(BLOCK_SIZES)}")  # fmt: skip
            size, reduced = BLOCK_SIZES[kind]
            is_fixed = name in fixed
            blocks.append(Block(name, kind, offset, size, 0 if is_fixed else reduced, is_fixed))
            offset += size
        unknown = sorted(fixed - {b.name for b in blocks})
        if unknown:
            raise ValueError(f"parameter layout: no block named '{unknown[0]}' to fix; blocks are "
                             f"{', '.join(b.name for b in blocks)}")  # fmt: skip
        return cls(tuple(blocks))

    # --- lookup -------------------------------------------------------------------------------

    @property
    def size(self) -> int:
        """Numbers in x (p)."""
        return sum(b.size for b in self.blocks)

    @property
    def reduced_size(self) -> int:
        """Identifiable coordinates at most (r): the columns of :meth:`observable_basis`."""
        return sum(b.reduced for b in self.blocks)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(b.name for b in self.blocks)

    def block(self, name: str) -> Block:
        try:
            return self.blocks[self._index[name]]
        except KeyError:
            raise KeyError(f"parameter layout has no block '{name}'; blocks are {', '.join(self.names)}") from None

    def __contains__(self, name: str) -> bool:
        return name in self._index

    def of_kind(self, kind: str) -> tuple[Block, ...]:
        return tuple(b for b in self.blocks if b.kind == kind)

    def twist_offsets(self) -> np.ndarray:
        """Offsets (n,) int64 of the twist blocks, in order (what compiled kernels index by)."""
        return np.array([b.offset for b in self.of_kind("twist")], dtype=np.int64)

    def reduced_offsets(self) -> np.ndarray:
        """Offsets (k,) of each block's reduced coordinates, in block order."""
        return np.cumsum([0] + [b.reduced for b in self.blocks[:-1]]).astype(np.int64)

    def reduction_plan(self) -> np.ndarray:
        """How ``H U`` is formed without U, for compiled kernels: rows (source column, reduced column,
        twist index) int64 (k, 3). A row with twist index i ≥ 0 projects the 3 columns from the source
        onto twist i's normal-plane basis (2 reduced columns; one row for the axis, one for the point);
        a row with −1 copies one column. Fixed blocks have no rows."""
        rows, col, twist = [], 0, 0
        for b in self.blocks:
            if b.kind == "twist":
                if not b.fixed:
                    rows += [(b.offset, col, twist), (b.offset + 3, col + 2, twist)]
                twist += 1
            elif not b.fixed:
                rows += [(b.offset + c, col + c, -1) for c in range(b.size)]
            col += b.reduced
        return np.array(rows, dtype=np.int64).reshape(-1, 3)

    def with_fixed(self, names: Iterable[str]) -> Layout:
        """The same blocks with ``names`` fixed as well."""
        keep = {b.name for b in self.blocks if b.fixed} | set(names)
        return Layout.of(((b.name, b.kind) for b in self.blocks), keep)

    def free_mask(self, kinds: Iterable[str]) -> np.ndarray:
        """Bool (p,): the numbers of the free blocks whose kind is one of ``kinds``."""
        kinds = set(kinds)
        mask = np.zeros(self.size, dtype=bool)
        for b in self.blocks:
            mask[b.slice] = b.kind in kinds and not b.fixed
        return mask

    def fixed_mask(self) -> np.ndarray:
        """Bool (p,): the numbers of fixed blocks."""
        mask = np.zeros(self.size, dtype=bool)
        for b in self.blocks:
            mask[b.slice] = b.fixed
        return mask

    # --- what the layout says about a body ----------------------------------------------------

    def observable_basis(self, axes: np.ndarray, basis: np.ndarray | None = None) -> np.ndarray:
        """Block-diagonal U (p, r): for each free twist block its axis and its point moved within the
        plane normal to the axis (``basis`` (n, 3, 2), :func:`normal_plane_basis` of ``axes`` (n, 3),
        in twist order), the identity for every other free block, no columns for fixed blocks.

        ``x + U δ`` moves only the identifiable coordinates; the prediction's Jacobian in them is
        ``H U``, exactly (H has no component along ŵ in a twist's axis or point numbers).
        """
        basis = normal_plane_basis(axes) if basis is None else basis
        U = np.zeros((self.size, self.reduced_size))
        col, twist = 0, 0
        for b in self.blocks:
            if b.kind == "twist":
                if not b.fixed:
                    U[b.axis, col : col + 2] = basis[twist]
                    U[b.point, col + 2 : col + 4] = basis[twist]
                twist += 1
            elif not b.fixed:
                U[b.slice, col : col + b.size] = np.eye(b.size)
            col += b.reduced
        return U

    def fill(self, value_by_kind: dict[str, float | np.ndarray]) -> np.ndarray:
        """An array (p,) with each block's numbers set to ``value_by_kind[kind]`` (a number, or an array
        of the block's size); a ``twist`` entry may also be ``(axis value, point value)``."""
        out = np.empty(self.size)
        for b in self.blocks:
            if b.kind not in value_by_kind:
                raise ValueError(f"no value for the {b.kind} block '{b.name}'")
            value = value_by_kind[b.kind]
            if b.kind == "twist" and np.size(value) == 2:
                value = np.repeat(np.asarray(value, dtype=float), 3)
            out[b.slice] = value
        return out

    def prior_variance(self, variance_by_kind: dict[str, float | np.ndarray]) -> np.ndarray:
        """Diagonal prior variance (p,) by :meth:`fill`; fixed blocks get :data:`VARIANCE_FLOOR`, and every
        variance is at least that floor (keeps P positive definite when a setting asks for zero error)."""
        var = self.fill(variance_by_kind)
        var[self.fixed_mask()] = VARIANCE_FLOOR
        return np.maximum(var, VARIANCE_FLOOR)

    def unit_axes(self, x: np.ndarray) -> np.ndarray:
        """Parameter vectors (p,) or (k, p) with every twist's axis scaled to unit length (a copy)."""
        x = np.array(x, dtype=float, copy=True)
        for b in self.of_kind("twist"):
            axes = x[..., b.axis]
            x[..., b.axis] = axes / np.maximum(np.linalg.norm(axes, axis=-1, keepdims=True), 1e-12)
        return x

    def describe(self) -> list[dict]:
        """The blocks as JSON-ready dicts (name, kind, offset, size, reduced, fixed)."""
        return [{"name": b.name, "kind": b.kind, "offset": b.offset, "size": b.size, "reduced": b.reduced,
                 "fixed": b.fixed} for b in self.blocks]  # fmt: skip


@functools.lru_cache(maxsize=64)
def chain_layout(n_joints: int, oriented: bool = False) -> Layout:
    """The layout of a serial chain: ``joint1 … jointN`` twists, the ``marker``, and (oriented) the
    ``marker.rotation``: ``x = [w_1, v_1, …, w_n, v_n, marker(, ρ)]``, 6 n + 3 (+ 3) numbers."""
    specs = [(f"joint{i + 1}", "twist") for i in range(n_joints)] + [("marker", "marker")]
    if oriented:
        specs.append(("marker.rotation", "marker_rotation"))
    return Layout.of(specs)


def normal_plane_basis(axes: np.ndarray) -> np.ndarray:
    """Orthonormal bases (n, 3, 2) of the planes normal to each axis (n, 3)."""
    axes = np.asarray(axes, dtype=float).reshape(-1, 3)
    unit = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    helper = np.where(np.abs(unit[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    e1 = np.cross(unit, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(unit, e1)
    return np.ascontiguousarray(np.stack([e1, e2], axis=2))


def numerical_rank(J: np.ndarray, rtol: float = RANK_RTOL) -> int:
    """Singular values of ``J`` (rows, p) above ``rtol`` × the largest."""
    if J.size == 0:
        return 0
    sv = np.linalg.svd(J, compute_uv=False)
    return int(np.sum(sv > rtol * sv[0])) if sv[0] > 0 else 0


def identifiable_rank(stacked_jacobian: Callable[[np.ndarray], np.ndarray], U: np.ndarray, thetas: np.ndarray,
                      dim: int) -> int:  # fmt: skip
    """How many of the layout's reduced coordinates the sensor determines: the numerical rank of the
    stacked Jacobian ``stacked_jacobian(thetas)`` (rows, p) times ``U`` (p, r), at generic configurations
    ``thetas`` (m, n); ``m`` must give at least 3 r / ``dim`` rows' worth (a one-line error otherwise).

    Directions no configuration can move — a global gauge, a joint shared by the camera's and the
    marker's paths, the scale a single camera cannot see — are the null space and are not counted.
    """
    r = U.shape[1]
    need = -(-3 * r // dim)
    if thetas.shape[0] < need:
        raise ValueError(f"identifiable rank: {thetas.shape[0]} configurations, need at least {need} "
                         f"(3 × {r} coordinates / {dim} rows each)")  # fmt: skip
    return numerical_rank(stacked_jacobian(thetas) @ U)
