"""Identifiability diagnostics of a learned chain from the data it was learned from.

The stacked Jacobian of every configuration used is taken at the final estimate
and reduced to the 4 n + 3 observable coordinates (each axis and axis point
only moves across its axis; see :meth:`bodyschema.body.layout.Layout.observable_basis`),
so a full rank means every observable parameter is determined by the data.
Observability indices follow Sun & Hollerbach (2008) on the unscaled reduced
Jacobian with singular values σ_1 ≥ … ≥ σ_r over m measurements:
O1 = (σ_1⋯σ_r)^(1/r)/√m, O2 = σ_r/σ_1 (inverse condition number), O3 = σ_r,
O4 = σ_r²/σ_1 (noise amplification index).
Posterior standard deviations per joint are the largest across-axis deviations
of its axis (degrees) and its axis point (metres), from the estimator's
covariance or, without one, from the data's Fisher information.
"""

from __future__ import annotations

import math

import numpy as np

from bodyschema.body.kinematics import Chain
from bodyschema.body.layout import normal_plane_basis, numerical_rank
from bodyschema.estimators.batch import map_fit
from bodyschema.sensors import POINT, Sensor

__all__ = ["diagnose", "batch_comparison", "AXIS_SD_WARN_DEG", "POINT_SD_WARN_M", "MARKER_ON_AXIS_M",
           "FAR_WORSE_RATIO", "FAILED_RATIO"]

AXIS_SD_WARN_DEG = 5.0
POINT_SD_WARN_M = 0.05
#: a compliance coefficient whose gravity moment in the data is below this fraction of the largest
#: joint's is not determined (a vertical axis carries none)
NO_LOAD_FRACTION = 1e-2
#: a marker closer than this to the last joint's axis hardly moves when that joint turns
MARKER_ON_AXIS_M = 0.005
#: an estimate whose RMS whitened training residual is more than this × a batch fit's is far worse
FAR_WORSE_RATIO = 1.5
#: ... and one still this much worse after re-solving is a failed run (exit code 3), never a result
FAILED_RATIO = 10.0


def _normal_plane_sd(block: np.ndarray, basis: np.ndarray) -> float:
    projected = basis.T @ block @ basis
    return float(math.sqrt(max(np.linalg.eigvalsh(projected).max(), 0.0)))


def _unseen_blocks(chain, sensor: Sensor, U: np.ndarray, generic: np.ndarray | None) -> list[str]:
    """The free blocks of a tree no measurement depends on: rank(J U_b) below the block's reduced size at
    generic configurations (a torso under head cameras). Directions spread over several blocks (the
    world frame's gauge with every sensor on the body, a single camera's scale) are not blocks' own."""
    layout = chain.layout
    need = 3 * U.shape[1] // sensor.marker_dim + 3
    thetas = sensor.seen_configurations(chain, generic, need)
    J = sensor.stacked_jacobian(chain, thetas, sensor.sees_markers(chain, thetas)) @ U
    offsets = layout.reduced_offsets()
    scale = np.abs(J).max() if J.size else 1.0
    out = []
    for b, start in zip(layout.blocks, offsets):
        if b.reduced and numerical_rank(J[:, start : start + b.reduced] / scale) < b.reduced:
            out.append(b.name)
    return out


def diagnose(chain: Chain, joint_names: tuple[str, ...], thetas: np.ndarray, covariance: np.ndarray | None,
             measurement_var_m2: float, sensor: Sensor = POINT, seen: np.ndarray | None = None,
             generic: np.ndarray | None = None) -> dict:  # fmt: skip
    """Diagnostics of ``chain`` learned from configurations ``thetas`` (m, n) measured by ``sensor``, as a
    JSON-ready dict. ``measurement_var_m2`` is the variance of the sensor's first coordinate; ``seen``
    (m, K) says which markers each observation had (None: all); ``generic`` (k, n) are configurations
    for the identifiable rank (None: the sensor's own). A tree's joints are its twists (``chain.joint_names``)."""
    tree = not isinstance(chain, Chain)
    n = chain.n_actuated
    if tree:
        joint_names = chain.joint_names
    warnings: list[str] = []
    layout = chain.layout
    basis = normal_plane_basis(chain.axes)
    U = chain.observable_basis(basis)
    thetas = np.asarray(thetas, dtype=float).reshape(-1, n)
    identifiable = sensor.identifiable_rank(chain, generic)
    out: dict = {"n_measurements": int(thetas.shape[0]), "n_observable_parameters": U.shape[1],
                 "sensor": sensor.describe(), "identifiable_rank": identifiable}  # fmt: skip
    if identifiable < U.shape[1] and not tree:
        out["unobservable"] = ["global scale"]
        warnings.append(f"sensor '{sensor.name}' cannot identify the global scale (rank {identifiable} of "
                        f"{U.shape[1]}): one camera sees directions only; set sensor.known_distance_m")  # fmt: skip
    elif identifiable < U.shape[1]:
        unseen = _unseen_blocks(chain, sensor, U, generic)
        lost = U.shape[1] - identifiable
        spread = lost - sum(layout.block(b).reduced for b in unseen)
        out["unobservable"] = {"blocks": unseen, "other_directions": spread}
        if unseen:
            warnings.append(f"sensor '{sensor.name}' cannot see {', '.join(unseen)}: no measurement depends on "
                            "them (a camera carried by the body cannot see the joints that carry both it and the "
                            "markers); they keep their prior")  # fmt: skip
        if spread:
            warnings.append(f"sensor '{sensor.name}' cannot determine {spread} more direction(s) of the body "
                            f"(rank {identifiable} of {U.shape[1]}): with every camera on the body the base frame "
                            "is free (6), and the global scale when no length seen is known (1); the prior "
                            "keeps them")  # fmt: skip
    if not sensor.oriented and not tree:  # a pose sees the last joint turn the marker frame, wherever it sits
        w = chain.axes[-1] / np.linalg.norm(chain.axes[-1])
        arm = chain.marker - chain.points[-1]
        off_axis = float(np.linalg.norm(arm - w * (arm @ w)))
        out["marker_off_last_axis_m"] = off_axis
        if off_axis < MARKER_ON_AXIS_M:
            warnings.append(f"the marker is {off_axis * 1e3:.1f} mm from the axis of the last joint "
                            f"'{joint_names[-1]}': turning that joint hardly moves it, so its axis cannot be "
                            "learned; move the marker off the axis (robot.marker)")  # fmt: skip
    elif not sensor.oriented:
        out["marker_off_last_axis_m"] = {}
        for m in chain.markers:
            if m.joint < 0:
                continue
            w = chain.axes[m.joint] / np.linalg.norm(chain.axes[m.joint])
            arm = m.position - chain.points[m.joint]
            off_axis = float(np.linalg.norm(arm - w * (arm @ w)))
            out["marker_off_last_axis_m"][m.name] = off_axis
            if off_axis < MARKER_ON_AXIS_M:
                warnings.append(f"marker '{m.name}' is {off_axis * 1e3:.1f} mm from the axis of its joint "
                                f"'{chain.joint_names[m.joint]}': turning that joint hardly moves it, so its axis "
                                "cannot be learned; move the marker off the axis")  # fmt: skip
    if thetas.shape[0] == 0:
        out.update(rank=0, condition_number=None, observability={"O1": 0.0, "O2": 0.0, "O3": 0.0, "O4": 0.0})
        warnings.append("no measurements: nothing is identified beyond the prior")
    else:
        J = sensor.stacked_jacobian(chain, thetas, seen) @ U
        sv = np.linalg.svd(J, compute_uv=False)
        rank = numerical_rank(J)
        s_max = float(sv[0])
        s_min = float(sv[U.shape[1] - 1]) if sv.size >= U.shape[1] else 0.0
        out["rank"] = rank
        out["condition_number"] = s_max / s_min if s_min > 0 else None
        o1 = float(np.exp(np.mean(np.log(sv[: U.shape[1]]))) / math.sqrt(thetas.shape[0])) if s_min > 0 else 0.0
        out["observability"] = {"O1": o1, "O2": s_min / s_max, "O3": s_min, "O4": s_min**2 / s_max}
        if rank < identifiable:
            warnings.append(f"the data determine {rank} of {identifiable} parameters (rank-deficient "
                            "Jacobian): collect more, and more varied, configurations")  # fmt: skip
    if covariance is not None:
        P = np.asarray(covariance)
    elif out["rank"] == U.shape[1]:  # the data's Fisher information determines every observable parameter
        P = U @ np.linalg.pinv(J.T @ J / measurement_var_m2) @ U.T
    else:
        P = None
    joints = []
    # A block no sensor sees already has its warning; more data would not help it.
    unseen = set(out["unobservable"]["blocks"]) if isinstance(out.get("unobservable"), dict) else set()
    for i, (name, block) in enumerate(zip(joint_names, layout.of_kind("twist"))):
        entry = {"joint": name, "axis_sd_deg": None, "location_sd_m": None}
        if block.name in unseen:
            entry["unobservable"] = True
        if P is not None:
            entry["axis_sd_deg"] = math.degrees(_normal_plane_sd(P[block.axis, block.axis], basis[i]))
            entry["location_sd_m"] = _normal_plane_sd(P[block.point, block.point], basis[i])
        if P is not None and block.name not in unseen:
            if entry["axis_sd_deg"] > AXIS_SD_WARN_DEG:
                warnings.append(f"joint '{name}': axis not identifiable from the data collected "
                                f"(posterior sd {entry['axis_sd_deg']:.1f} deg > {AXIS_SD_WARN_DEG} deg); collect "
                                "configurations that turn this joint with the marker away from its axis")  # fmt: skip
            if entry["location_sd_m"] > POINT_SD_WARN_M:
                warnings.append(f"joint '{name}': axis location poorly identified "
                                f"(posterior sd {entry['location_sd_m'] * 1e3:.0f} mm > {POINT_SD_WARN_M * 1e3:.0f} mm); "
                                "collect configurations that turn this joint through a wider range")  # fmt: skip
        joints.append(entry)
    out["joints"] = joints
    if tree and chain.compliance is not None:
        out["compliance"] = _compliance_diagnostics(chain, thetas, P, warnings)
    out["warnings"] = warnings
    return out


def _compliance_diagnostics(body, thetas: np.ndarray, P: np.ndarray | None, warnings: list[str]) -> dict:
    """Each compliance coefficient's value, posterior sd and the largest gravity moment the data put on
    it; the ones the data do not determine (a moment below :data:`NO_LOAD_FRACTION` of the largest joint's:
    a vertical axis carries no gravity torque) are named."""
    layout = body.layout
    own = body.with_torques_from(body)  # the moments the estimate itself implies
    peak = np.abs(own.compliance.torques(own, body.joint_angles(thetas))).max(axis=0) if len(thetas) \
        else np.zeros((body.n_joints, 3))  # fmt: skip
    largest = max(float(peak.max()), 1e-300)
    entries, idle = [], []
    x = body.params()
    for block, j, dirs in body.compliance.coefficient_blocks(body.joint_names):
        b = layout.block(block)
        entry = {"block": block, "value_rad_per_nm": x[b.slice].tolist(), "peak_moment_nm": peak[j, dirs].tolist(),
                 "sd_rad_per_nm": None if P is None else np.sqrt(np.diag(P)[b.slice]).tolist()}  # fmt: skip
        if not b.fixed and peak[j, dirs].min() < NO_LOAD_FRACTION * largest:
            entry["unobservable"] = True
            idle.append(block)
        entries.append(entry)
    if idle:
        warnings.append(f"the data put (almost) no gravity moment on {', '.join(idle)} (below "
                        f"{NO_LOAD_FRACTION:g} of the largest joint's; a vertical axis carries none): those "
                        "compliance coefficients are not determined and keep their prior")  # fmt: skip
    return {"coefficients": entries, "unobservable": idle}


def _whitened_rms(chain: Chain, thetas: np.ndarray, ys: np.ndarray, sensor: Sensor, sigma: np.ndarray) -> float:
    predicted = sensor.predict(chain, thetas)
    residual = ys - predicted if sensor.linear else sensor.residual(ys, predicted)
    seen = sensor.seen_entries(ys)
    whitened = residual / sigma
    return float(np.sqrt(np.mean(whitened**2 if seen.all() else whitened[seen] ** 2)))


def batch_comparison(chain: Chain, prior: Chain, prior_var: np.ndarray, thetas: np.ndarray, ys: np.ndarray,
                     sensor: Sensor, sigma: np.ndarray, max_nfev: int = 100) -> dict | None:  # fmt: skip
    """How the estimate ``chain`` fits the rows it learned from, against a batch MAP fit of the same rows.

    The batch fit (Levenberg–Marquardt, :func:`~bodyschema.estimators.batch.map_fit`, whitened by the
    configured ``sigma`` (d,)) starts from ``chain`` and from ``prior`` (with ``prior_var`` (p,)) and keeps
    the lower cost, as ``estimator=batch`` would. Returns the RMS whitened residual of each and their ratio
    (``far_worse`` above :data:`FAR_WORSE_RATIO`), or None with too few rows (d m < 2 × the identifiable
    rank: a fit of that few rows follows the noise).
    """
    thetas, ys = np.asarray(thetas, dtype=float), np.asarray(ys, dtype=float)
    if int(np.count_nonzero(sensor.seen_entries(ys))) < 2 * sensor.identifiable_rank(chain):
        return None
    prior_sd = np.sqrt(np.asarray(prior_var, dtype=float))
    fits = [map_fit(x0, thetas, ys, sigma, prior, prior_sd, max_nfev, covariance=False, sensor=sensor)
            for x0 in (chain.params(), prior.params())]  # fmt: skip
    best = min(fits, key=lambda f: f.cost)
    online = _whitened_rms(chain, thetas, ys, sensor, sigma)
    batch = _whitened_rms(prior.with_params(best.x), thetas, ys, sensor, sigma)
    ratio = online / max(batch, 1e-300)
    return {"n_rows": int(len(ys)), "estimate_rms_whitened": online, "batch_rms_whitened": batch, "ratio": ratio,
            "far_worse": bool(ratio > FAR_WORSE_RATIO)}  # fmt: skip
