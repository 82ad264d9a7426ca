"""The measurement frame: where the tracker sits relative to the prior's base frame.

A motion-capture system, a laser tracker or a fiducial camera measures the marker in its own
frame, rotated and shifted from the robot's base frame in which a URDF or a nominal model is
written. The learner could absorb that rigid transform into the chain, but only when it is
small: a 30° turn or a 1.5 m offset puts the prior outside the basin of every online learner.
This module finds the transform in closed form before learning — the rotation and translation
that carry the prior's predicted marker positions onto the measured ones (Kabsch 1976; Horn 1987)
— so that learning starts from the prior expressed in the measurement frame.

Where the prior is poor, a plain least-squares fit is pulled by the rows it predicts worst;
:func:`robust_rigid_fit` draws minimal subsets (least median of squares, Rousseeuw 1984), keeps the
one with the lowest median residual and refines it by iteratively reweighted least squares with
Cauchy weights. Pure functions over arrays; no I/O and no configuration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from bodyschema.body.kinematics import Chain, matrix_to_rotvec, transform_chain

__all__ = ["rigid_fit", "robust_rigid_fit", "FrameAlignment", "align_prior", "spread_ratio", "check_units",
           "ALIGN_MODES", "MIN_ALIGN_ROWS", "UNIT_RATIO_LIMIT"]

#: world.align: ``auto`` applies the transform when it halves the median residual; ``true`` always; ``false`` never
ALIGN_MODES = ("auto", "true", "false")
#: fewest rows a rigid transform is fitted from (three non-collinear points determine it; a few more average noise)
MIN_ALIGN_ROWS = 6
#: ``auto`` applies the transform when the median residual after it is below this fraction of the one before
AUTO_GAIN = 0.5


def rigid_fit(source: np.ndarray, target: np.ndarray, weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The proper rigid transform (R, t) minimising Σ w_k ‖R s_k + t − y_k‖² (Kabsch; Umeyama's sign fix).

    Parameters
    ----------
    source, target : array (m, 3), the same points in two frames (metres); m ≥ 3, not all collinear
    weights : array (m,), optional, non-negative

    Returns R (3, 3) with det R = +1 and t (3,), so that ``target ≈ source @ R.T + t``.
    """
    source, target = np.asarray(source, dtype=float), np.asarray(target, dtype=float)
    w = np.ones(len(source)) if weights is None else np.asarray(weights, dtype=float)
    w = w / w.sum()
    mu_s, mu_t = w @ source, w @ target
    cross = (target - mu_t).T @ ((source - mu_s) * w[:, None])  # Σ w (y − ȳ)(s − s̄)ᵀ
    U, _, Vt = np.linalg.svd(cross)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt)) or 1.0])  # a reflection is not a frame
    R = U @ D @ Vt
    return R, mu_t - R @ mu_s


def _residuals(R: np.ndarray, t: np.ndarray, source: np.ndarray, target: np.ndarray) -> np.ndarray:
    return np.linalg.norm(source @ R.T + t - target, axis=1)


def robust_rigid_fit(source: np.ndarray, target: np.ndarray, n_subsets: int = 64, iterations: int = 20,
                     seed: int = 0) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """:func:`rigid_fit` that rows the prior predicts badly cannot pull away.

    Least median of squares over ``n_subsets`` random 4-row subsets (and the plain fit of every row),
    then ``iterations`` of reweighting with Cauchy weights 1 / (1 + (r / c)²), c = 2.4 × the residuals'
    median absolute deviation scale. Seeded by ``seed`` alone, so the same rows give the same frame.
    """
    source, target = np.asarray(source, dtype=float), np.asarray(target, dtype=float)
    m = len(source)
    rng = np.random.default_rng(seed)
    candidates = [rigid_fit(source, target)]
    if m > 4:
        for _ in range(n_subsets):
            rows = rng.choice(m, 4, replace=False)
            if np.linalg.matrix_rank(source[rows] - source[rows].mean(axis=0), tol=1e-9) < 2:
                continue  # collinear: the rotation about their line is free
            candidates.append(rigid_fit(source[rows], target[rows]))
    R, t = min(candidates, key=lambda c: float(np.median(_residuals(*c, source, target))))
    for _ in range(iterations):
        r = _residuals(R, t, source, target)
        scale = 2.4 * 1.4826 * float(np.median(r)) + 1e-12
        R_new, t_new = rigid_fit(source, target, 1.0 / (1.0 + (r / scale) ** 2))
        done = np.allclose(R_new, R, atol=1e-12) and np.allclose(t_new, t, atol=1e-12)
        R, t = R_new, t_new
        if done:
            break
    return R, t


#: measured positions spread more than this many times as far as the prior predicts (or less than its
#: inverse) are in another unit: a rigid frame keeps distances, and no prior is that wrong
UNIT_RATIO_LIMIT = 10.0


def spread_ratio(predicted: np.ndarray, measured: np.ndarray) -> float:
    """RMS distance of the ``measured`` points (m, 3) from their centroid over that of the ``predicted``
    ones: 1 for the same points in any frame, 1000 for millimetres read as metres."""
    spread = [float(np.sqrt(np.mean(np.sum((a - a.mean(axis=0)) ** 2, axis=1)))) for a in (predicted, measured)]
    return spread[1] / max(spread[0], 1e-300)


def check_units(predicted: np.ndarray, measured: np.ndarray, where: str, units: str = "m",
                setting: str = "world.units=") -> None:  # fmt: skip
    """A one-line ``ValueError`` (starting with ``where``) when the measured positions (m, 3) spread
    :data:`UNIT_RATIO_LIMIT` times further or closer than the prior's predictions (m, 3) of the same
    configurations: the data are in another unit than ``units`` says (``setting``: how to say it)."""
    if len(measured) < MIN_ALIGN_ROWS:
        return
    ratio = spread_ratio(predicted, measured)
    if ratio > UNIT_RATIO_LIMIT:
        hint = (f"did you mean millimetres? set {setting}mm" if units == "m" else
                "the positions are larger than millimetres, or the prior robot is far too small")  # fmt: skip
        raise ValueError(f"{where}: the measured positions spread {ratio:.0f}x as far as the prior robot "
                         f"predicts for the same configurations; {hint}")  # fmt: skip
    if ratio < 1.0 / UNIT_RATIO_LIMIT:
        hint = (f"are they metres? set {setting}m" if units == "mm" else
                "the positions look smaller than metres, or the prior robot is far too large")  # fmt: skip
        raise ValueError(f"{where}: the measured positions spread only 1/{1.0 / ratio:.0f} as far as the prior "
                         f"robot predicts for the same configurations; {hint}")  # fmt: skip


@dataclass(frozen=True)
class FrameAlignment:
    """The rigid transform from the prior's base frame to the measurement frame, and what it changed.

    ``rotation`` (3, 3) and ``translation`` (3,) metres carry a base-frame point p to R p + t;
    ``median_before_m`` / ``median_after_m`` are the median distances between the prior's predictions
    and the measured positions of the ``n_rows`` rows without and with it; ``applied`` says whether
    learning starts from the transformed prior.
    """

    rotation: np.ndarray
    translation: np.ndarray
    median_before_m: float
    median_after_m: float
    n_rows: int
    applied: bool
    mode: str

    @property
    def angle_deg(self) -> float:
        return math.degrees(float(np.linalg.norm(matrix_to_rotvec(self.rotation))))

    @property
    def axis(self) -> np.ndarray:
        """Unit axis of the rotation (3,); +z for no rotation."""
        rotvec = matrix_to_rotvec(self.rotation)
        norm = float(np.linalg.norm(rotvec))
        return rotvec / norm if norm > 0 else np.array([0.0, 0.0, 1.0])

    def apply(self, chain: Chain) -> Chain:
        """``chain`` expressed in the measurement frame."""
        if not isinstance(chain, Chain):  # a tree moves its markers and cameras too
            moved = chain.transformed(self.rotation, self.translation)
            if chain.compliance is not None:  # gravity is the tracker's vertical, not the prior's turned with it
                moved = moved._replace(compliance=replace(moved.compliance, gravity=chain.compliance.gravity,
                                                          tilt=chain.compliance.tilt))  # fmt: skip
            return moved
        return transform_chain(chain, self.rotation, self.translation)

    def to_dict(self) -> dict:
        """JSON-ready: the transform (matrix, rotation vector, degrees) and the residuals."""
        return {
            "applied": self.applied, "mode": self.mode, "n_rows": self.n_rows,
            "rotation_matrix": self.rotation.tolist(), "rotation_vector_rad": matrix_to_rotvec(self.rotation).tolist(),
            "rotation_deg": self.angle_deg, "translation_m": self.translation.tolist(),
            "median_residual_before_m": self.median_before_m, "median_residual_after_m": self.median_after_m,
        }  # fmt: skip

    @classmethod
    def from_dict(cls, doc: dict) -> FrameAlignment:
        """The alignment :meth:`to_dict` wrote (diagnostics.json's ``frame_alignment``)."""
        return cls(np.array(doc["rotation_matrix"]), np.array(doc["translation_m"]), doc["median_residual_before_m"],
                   doc["median_residual_after_m"], doc["n_rows"], doc["applied"], doc["mode"])  # fmt: skip

    def describe(self) -> str:
        """One console line: what was found and whether learning starts from it."""
        axis = ", ".join(f"{a + 0.0:.3f}" for a in np.round(self.axis, 3))  # + 0.0: no "-0.000"
        shift = ", ".join(f"{s + 0.0:.3f}" for s in np.round(self.translation, 3))
        found = (f"rotated {self.angle_deg:.1f}° about ({axis}), shifted ({shift}) m; median residual "
                 f"{self.median_before_m * 1e3:.1f} mm -> {self.median_after_m * 1e3:.1f} mm over {self.n_rows} rows")  # fmt: skip
        if self.applied:
            return f"the measurement frame is the prior's base frame {found}: learning starts from the aligned prior"
        return (f"the measurement frame agrees with the prior's base frame (the best rigid transform, {found}, "
                "would not halve the residual: not applied; world.align=true applies it)")  # fmt: skip


def measures_positions(sensor, tree: bool) -> bool:
    """Whether ``sensor``'s measurements hold marker positions in the tracker's frame, so that the frame
    can be aligned on them: points, or a chain's pose (a tree's poses are not aligned)."""
    return bool(sensor.position_columns) and (not tree or sensor.marker_dim == 3)


def seen_points(predicted: np.ndarray, positions_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pairs (k, 3), (k, 3) of a tree's predicted (m, K, 3) and measured positions (m, K·3, NaN: not seen)
    where the marker was seen."""
    measured = np.asarray(positions_m, dtype=float).reshape(predicted.shape)
    seen = np.all(np.isfinite(measured), axis=-1)
    return predicted[seen], measured[seen]


def align_prior(chain: Chain, thetas: np.ndarray, positions_m: np.ndarray, mode: str = "auto",
                seed: int = 0) -> FrameAlignment:  # fmt: skip
    """The frame of measured marker ``positions_m`` (m, 3) at configurations ``thetas`` (m, n) relative to
    ``chain``'s base frame (:func:`robust_rigid_fit` of its predictions onto the measurements).

    ``mode``: ``auto`` applies it when it at least halves the median residual, ``true`` always,
    ``false`` never (it is still reported). Needs at least :data:`MIN_ALIGN_ROWS` rows.
    """
    if mode not in ALIGN_MODES:
        raise ValueError(f"world.align must be one of {', '.join(ALIGN_MODES)}, got {mode!r}")
    positions_m = np.asarray(positions_m, dtype=float)
    if len(positions_m) < MIN_ALIGN_ROWS:
        raise ValueError(f"aligning the measurement frame needs at least {MIN_ALIGN_ROWS} rows, got {len(positions_m)}")
    predicted = chain.forward(np.asarray(thetas, dtype=float))
    if predicted.ndim == 3:  # a tree: every marker seen, (m, K, 3) with NaN where not, as one point set
        predicted, positions_m = seen_points(predicted, positions_m)
    R, t = robust_rigid_fit(predicted, positions_m, seed=seed)
    before = float(np.median(np.linalg.norm(predicted - positions_m, axis=1)))
    after = float(np.median(_residuals(R, t, predicted, positions_m)))
    applied = mode == "true" or (mode == "auto" and after < AUTO_GAIN * before)
    return FrameAlignment(R, t, before, after, len(positions_m), applied, mode)
