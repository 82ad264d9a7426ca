"""Convergence metrics of an estimated chain against the truth (docs/model.md).

Every metric is invariant to the unobservable directions (axis scale, sliding
an axis point along its axis): axes are normalised first and locations are
measured perpendicular to the estimated axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bodyschema.body.kinematics import Chain, marker_orientation, rotvec_to_matrix

__all__ = [
    "JointErrors",
    "relative_orientation_error_deg",
    "axis_error_deg",
    "location_error_m",
    "marker_error_m",
    "prediction_error_m",
    "joint_errors",
    "converged_at",
    "evaluate",
]


def _unit(axes: np.ndarray) -> np.ndarray:
    return axes / np.linalg.norm(axes, axis=1, keepdims=True)


def _angle(cos: np.ndarray) -> np.ndarray:
    return np.arccos(np.clip(cos, -1.0, 1.0))


def relative_orientation_error_deg(true: Chain, est: Chain) -> float:
    """Mean over joint pairs i<j of |∠(ŵ_i, ŵ_j) − ∠(w_i, w_j)|, degrees (0 for one joint)."""
    if true.n_joints < 2:
        return 0.0
    wt, we = _unit(true.axes), _unit(est.axes)
    i, j = np.triu_indices(true.n_joints, k=1)
    diff = _angle(np.sum(we[i] * we[j], axis=1)) - _angle(np.sum(wt[i] * wt[j], axis=1))
    return float(np.degrees(np.mean(np.abs(diff))))


def _axis_errors_deg(true: Chain, est: Chain) -> np.ndarray:
    return np.degrees(_angle(np.sum(_unit(true.axes) * _unit(est.axes), axis=1)))


def _location_errors_m(true: Chain, est: Chain) -> np.ndarray:
    """Distance of each true axis point from the estimated axis line, shape (n,)."""
    we = _unit(est.axes)
    d = true.points - est.points
    perp = d - we * np.sum(d * we, axis=1, keepdims=True)
    return np.linalg.norm(perp, axis=1)


def axis_error_deg(true: Chain, est: Chain) -> float:
    """Mean absolute axis error mean_i acos(ŵ_i · w_i), degrees."""
    return float(np.mean(_axis_errors_deg(true, est)))


def location_error_m(true: Chain, est: Chain) -> float:
    """Mean distance of the true joint centres from the estimated axis lines, metres."""
    return float(np.mean(_location_errors_m(true, est)))


def marker_error_m(true: Chain, est: Chain) -> float:
    """‖p̂0 − p0‖, metres (a tree: the mean over its markers)."""
    if isinstance(true, Chain):
        return float(np.linalg.norm(est.marker - true.marker))
    return float(np.mean(np.linalg.norm(est.marker_points(np.zeros(est.n_actuated)) -
                                        true.marker_points(np.zeros(true.n_actuated)), axis=-1)))  # fmt: skip


def prediction_error_m(est: Chain, theta: np.ndarray, y_true: np.ndarray) -> np.ndarray:
    """Distances ‖h(x̂, θ_k) − y_k‖ (m,), metres, for held-out configurations (m, n); a tree's markers
    (y_true (m, K, 3)): (m, K), NaN where a marker is not measured."""
    if isinstance(est, Chain):
        return np.linalg.norm(est.forward(theta) - y_true, axis=1)
    return np.linalg.norm(est.marker_points(theta) - np.asarray(y_true).reshape(len(theta), -1, 3), axis=-1)


@dataclass(frozen=True)
class JointErrors:
    """Per-joint errors, each shape (n,): axis error (deg) and location error (m)."""

    axis_err_deg: np.ndarray
    loc_err_m: np.ndarray


def joint_errors(true: Chain, est: Chain) -> JointErrors:
    return JointErrors(_axis_errors_deg(true, est), _location_errors_m(true, est))


def orientation_error_deg(R_true: np.ndarray, R_est: np.ndarray) -> np.ndarray:
    """Angles (…,) in degrees of the rotations R_est R_trueᵀ between orientations (…, 3, 3)."""
    turn = R_est @ np.swapaxes(R_true, -1, -2)
    cos = (np.trace(turn, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.degrees(_angle(cos))


#: metric columns of a sensor that measures the marker's orientation (docs/model.md)
POSE_METRICS = ("pred_orient_err_deg", "marker_orient_err_deg")


def pose_errors(true: Chain | None, est: Chain, theta: np.ndarray, R_heldout: np.ndarray) -> dict[str, float | None]:
    """Held-out orientation error of an oriented ``est`` against orientations ``R_heldout`` (m, 3, 3), and
    the marker orientation's error at θ = 0 against ``true`` (None without a truth)."""
    if not isinstance(est, Chain):  # a tree: every marker's orientation, (m, K, 3, 3)
        pred = orientation_error_deg(R_heldout, est.marker_rotations(theta))
        marker = None if true is None else float(np.mean([
            orientation_error_deg(rotvec_to_matrix(t.rotation), rotvec_to_matrix(e.rotation))
            for t, e in zip(true.markers, est.markers)]))  # fmt: skip
        return {"pred_orient_err_deg": float(np.nanmean(pred)), "marker_orient_err_deg": marker}
    pred = orientation_error_deg(R_heldout, marker_orientation(est, theta))
    marker = None
    if true is not None:
        marker = float(orientation_error_deg(rotvec_to_matrix(true.marker_rotation), rotvec_to_matrix(est.marker_rotation)))
    return {"pred_orient_err_deg": float(np.mean(pred)), "marker_orient_err_deg": marker}


def evaluate(true: Chain, est: Chain, theta_heldout: np.ndarray, y_heldout: np.ndarray) -> dict[str, float]:
    """All scalar metrics of ``est`` against ``true``; prediction on a noise-free held-out set."""
    out = {
        "orient_err_deg": relative_orientation_error_deg(true, est),
        "axis_err_deg": axis_error_deg(true, est),
        "loc_err_m": location_error_m(true, est),
        "marker_err_m": marker_error_m(true, est),
    }
    errors = prediction_error_m(est, theta_heldout, y_heldout)
    out["pred_err_m"] = float(np.mean(errors))
    if errors.ndim == 2:  # a tree: each marker's too, and the relative orientation of its path's joints
        for k, m in enumerate(est.markers):
            out[f"pred_err_m_{m.name}"] = float(np.mean(errors[:, k]))
            path = list(est.path(m.joint))
            out[f"orient_err_deg_{m.name}"] = relative_orientation_error_deg(_sub(true, path), _sub(est, path))
    return out


def _sub(body, joints: list[int]) -> Chain:
    """The joints ``joints`` of a tree as a chain (for the metrics over them)."""
    return Chain(body.axes[joints], body.points[joints], np.zeros(3))


def reprojection_error_px(sensor, est, theta: np.ndarray, z_true: np.ndarray | None) -> float | None:
    """Mean pixel distance between ``est``'s predicted projections and ``z_true`` (m, d) (NaN where the
    truth's marker is not seen), over every camera and marker seen; None without a held-out set."""
    if z_true is None or len(theta) == 0:
        return None
    z = sensor.predict(est, theta).reshape(len(theta), -1, 2)
    distances = np.linalg.norm(z - np.asarray(z_true).reshape(len(theta), -1, 2), axis=-1)
    return float(np.nanmean(distances))


def camera_frame_error_m(est, theta: np.ndarray, camera: str, p_true: np.ndarray) -> float | None:
    """Mean distance (m) between every marker in camera ``camera``'s frame as ``est`` predicts it at
    ``theta`` (m, n) and ``p_true`` (m, K, 3): what a head camera's owner can check (the torso that carries
    head and hands alike drops out); None without a held-out set."""
    if len(theta) == 0:
        return None
    return float(np.mean(np.linalg.norm(est.markers_in_camera(theta, camera) - p_true, axis=-1)))


def converged_at(steps: np.ndarray, errors: np.ndarray, threshold: float) -> int | None:
    """First step after which ``errors`` stays below ``threshold`` to the end, or None.

    steps, errors : arrays of shape (k,), in increasing step order.
    """
    steps = np.asarray(steps)
    above = np.flatnonzero(~(np.asarray(errors, dtype=float) < threshold))
    if above.size == 0:
        return int(steps[0]) if steps.size else None
    last = int(above[-1])
    return None if last == steps.size - 1 else int(steps[last + 1])


def reached_at(steps: np.ndarray, errors: np.ndarray, threshold: float) -> int | None:
    """First evaluated step at which ``errors`` is below ``threshold`` (it may rise again later;
    :func:`converged_at` asks that it stays below to the end), or None if it never is."""
    below = np.flatnonzero(np.asarray(errors, dtype=float) < threshold)
    return int(np.asarray(steps)[below[0]]) if below.size else None
