"""What a run writes: the CSV logs while it learns, its checkpoints, and its result files at the end.

A :class:`Recorder` owns ``metrics.csv``, ``joints.csv`` and ``timing.csv`` for one run (appending
after a resume from the byte lengths its checkpoint recorded), evaluates the estimate on the world's
held-out set, and at the end writes ``model.urdf``, ``diagnostics.json``, ``summary.csv`` and, last,
the completion marker.
"""

from __future__ import annotations

import json
import os
import pickle
from pathlib import Path

import numpy as np

from bodyschema import diagnostics, metrics, robots, urdf
from bodyschema.assembly import RunState
from bodyschema.config import RunConfig
from bodyschema.estimators import NumericalError
from bodyschema.numerics import platform_facts
from bodyschema.progress import RunProgress
from bodyschema.results import COMPLETE_MARKER, CsvLog, read_marker, write_atomic

__all__ = ["Recorder", "summarise", "is_complete", "load_checkpoint", "METRIC_COLUMNS", "JOINT_COLUMNS",
           "TIMING_COLUMNS", "SUMMARY_COLUMNS", "CHECKPOINT"]

METRIC_COLUMNS = (
    "robot", "estimator", "selector", "noise", "seed", "step", "robot_time_s",
    "orient_err_deg", "axis_err_deg", "loc_err_m", "marker_err_m", "pred_err_m", "trace_p",
    "n_repairs", "n_rejected", "n_resolves", "measurement_var_m2",
)  # fmt: skip
JOINT_COLUMNS = (
    "step", "joint", "axis_err_deg", "loc_err_m",
    "axis_x", "axis_y", "axis_z", "point_x", "point_y", "point_z",
)  # fmt: skip
TIMING_COLUMNS = ("step", "select_time_s", "update_time_s")
SUMMARY_COLUMNS = (
    "robot", "estimator", "selector", "noise", "init", "seed", "steps",
    "converged_at_orient", "converged_at_loc", "converged_at_pred",
    "converged_at_orient_s", "converged_at_loc_s", "converged_at_pred_s",
    "reached_at_orient", "reached_at_loc", "reached_at_pred",
    "final_orient_err_deg", "final_axis_err_deg", "final_loc_err_m", "final_pred_err_m", "n_observed",
)  # fmt: skip


#: a run's checkpoint, removed when it completes
CHECKPOINT = "checkpoint.pkl"


def is_complete(cfg: RunConfig, out_dir: str | Path) -> bool:
    """Whether ``out_dir`` holds a finished run of exactly this configuration."""
    marker = read_marker(out_dir)
    return "config_sha256" in marker and marker["config_sha256"] == cfg.config_digest()  # no digest without one


def mark_complete(out_dir: Path, cfg: RunConfig, job_sha256: str | None = None, config_sha256: str | None = None) -> None:
    """Write the completion marker: the typed config's digest (``config_sha256`` if already computed) and,
    from a sweep's job, the composed config's (:func:`bodyschema.resume.job_digest`, which lets a resumed
    sweep skip the job without a worker); then what computed it (:func:`bodyschema.numerics.platform_facts`)."""
    marker = {"config_sha256": config_sha256 or cfg.config_digest()}
    if job_sha256 is not None:
        marker["job_sha256"] = job_sha256
    marker["platform"] = platform_facts()
    write_atomic(Path(out_dir) / COMPLETE_MARKER, json.dumps(marker) + "\n")


def load_checkpoint(cfg: RunConfig, out_dir: Path) -> RunState | None:
    """The checkpoint of this very config in ``out_dir`` whose logs are all there, else None."""
    try:
        with open(out_dir / CHECKPOINT, "rb") as handle:
            digest, state = pickle.load(handle)
    except (OSError, EOFError, pickle.UnpicklingError, AttributeError, ImportError, TypeError, ValueError):
        return None
    if digest != cfg.config_digest():
        return None
    for name, size in state.log_sizes.items():
        if not (out_dir / name).is_file() or (out_dir / name).stat().st_size < size:
            return None
    return state


class Recorder:
    """The logs of one run in ``out_dir`` (a context manager: they close on exit).

    ``state`` is the run's :class:`~bodyschema.assembly.RunState`; ``resumed``: continue the logs from
    the byte lengths of its checkpoint; ``job_sha256``: see :func:`mark_complete`.
    """

    def __init__(self, cfg: RunConfig, out_dir: Path, state: RunState, resumed: bool, job_sha256: str | None = None):
        self.cfg, self.out_dir, self.state = cfg, out_dir, state
        self.job_sha256 = job_sha256  # the composed config's digest, for the completion marker
        self.config_sha256 = cfg.config_digest()  # once: 70 ms each, and every checkpoint carries it
        self._model_due = False  # model.yaml lags the last evaluation until the next checkpoint or the end
        robot = state.learner_robot
        self.labels = {
            "robot": robot.name,
            "estimator": cfg.estimator["name"],
            "selector": cfg.selector["name"],
            # what made the measurements' errors: the noise model, the rendered images' detection, or the data
            "noise": {"sim": cfg.noise.name, "pybullet": "rendered"}.get(cfg.world.name, "recorded"),
            "seed": cfg.seed,
        }
        self.metrics_path = out_dir / "metrics.csv"
        self.progress = RunProgress(f"{robot.name} {cfg.estimator['name']}+{cfg.selector['name']} seed {cfg.seed}",
                                    state.n_steps, cfg.progress, cfg.progress_every_s,
                                    budget_s=cfg.max_robot_time_s)  # fmt: skip
        sizes = state.log_sizes if resumed else {}
        self.logs = {
            "metrics.csv": CsvLog(self.metrics_path, METRIC_COLUMNS + state.world.metric_columns, sizes.get("metrics.csv")),
            "joints.csv": CsvLog(out_dir / "joints.csv", JOINT_COLUMNS, sizes.get("joints.csv")),
            "timing.csv": CsvLog(out_dir / "timing.csv", TIMING_COLUMNS, sizes.get("timing.csv")),
        }

    def __enter__(self) -> Recorder:
        for log in self.logs.values():
            log.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        for log in self.logs.values():
            log.__exit__(*exc)

    def evaluate(self, step: int) -> None:
        """The metrics row and each joint's row of the current estimate at ``step``; ``model.yaml`` at the
        first evaluation, then at each checkpoint and at the end (its YAML costs 5 ms, evaluations are
        every few steps)."""
        state, estimator = self.state, self.state.estimator
        est = estimator.chain
        cov = estimator.covariance
        row = {**self.labels, "step": step, "robot_time_s": state.robot_time_s, **state.world.evaluate(est)}
        row["trace_p"] = None if cov is None else float(np.trace(cov))
        bad = [k for k, v in row.items() if isinstance(v, float) and not np.isfinite(v)]
        if bad:  # never write NaN metrics silently
            raise NumericalError(f"metric {', '.join(bad)} is not finite at step {step}")
        row.update(n_repairs=estimator.n_repairs_, n_rejected=estimator.n_rejected_,
                   n_resolves=estimator.report()[0].get("resolves", {}).get("count"),
                   measurement_var_m2=float(estimator.measurement_cov[0, 0]) if estimator.has_covariance else None)
        self.logs["metrics.csv"].append(row)
        state.history.append(row)
        self.progress.show(row)
        per_joint = state.world.joint_errors(est)
        axes = est.axes / np.linalg.norm(est.axes, axis=1, keepdims=True)
        for j, name in enumerate(state.learner_robot.joint_names):
            self.logs["joints.csv"].append({
                "step": step, "joint": name,
                "axis_err_deg": None if per_joint is None else float(per_joint.axis_err_deg[j]),
                "loc_err_m": None if per_joint is None else float(per_joint.loc_err_m[j]),
                "axis_x": float(axes[j, 0]), "axis_y": float(axes[j, 1]), "axis_z": float(axes[j, 2]),
                "point_x": float(est.points[j, 0]), "point_y": float(est.points[j, 1]),
                "point_z": float(est.points[j, 2]),
            })  # fmt: skip
        self._model_due = True
        if step == 0:
            self.write_model()

    def write_model(self) -> None:
        """``model.yaml``: the learned robot at the last evaluation (replaced atomically)."""
        if self._model_due:
            state = self.state
            write_atomic(self.out_dir / "model.yaml",
                         robots.to_yaml_text(state.learner_robot.with_chain(state.estimator.chain)))  # fmt: skip
            self._model_due = False

    def timing(self, step: int, select_time_s: float, update_time_s: float) -> None:
        self.logs["timing.csv"].append({"step": step, "select_time_s": select_time_s, "update_time_s": update_time_s})

    def checkpoint(self) -> None:
        """The run's state and the logs' byte lengths into ``checkpoint.pkl`` (atomically)."""
        state = self.state
        self.write_model()
        state.log_sizes = {name: log.tell() for name, log in self.logs.items()}
        tmp = self.out_dir / f".{CHECKPOINT}.tmp"
        with open(tmp, "wb") as handle:
            pickle.dump((self.config_sha256, state), handle, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, self.out_dir / CHECKPOINT)

    def finish(self, noise) -> None:
        """The result files of the finished run: ``model.urdf``, ``diagnostics.json``, ``summary.csv`` and,
        last, the completion marker; the checkpoint goes."""
        cfg, out_dir, state = self.cfg, self.out_dir, self.state
        self.progress.close()
        self.write_model()
        estimator, sensor = state.estimator, state.learner_robot.sensor
        observed, n_hidden, comparison = state.observed, state.n_hidden, state.comparison
        final = state.learner_robot.with_chain(estimator.chain)
        write_atomic(out_dir / "model.urdf", _model_urdf(cfg, final, state.world.alignment))
        if final.chain.compliance is not None:  # URDF has no field for it: the sidecar, in model.urdf's frame
            write_atomic(out_dir / "model.compliance.yaml",
                         robots.compliance_sidecar_text(_in_urdf_frame(cfg, final, state.world.alignment)))
        var_m2 = float(estimator.measurement_cov[0, 0]) if estimator.has_covariance else noise.measurement_var_m2
        seen = None
        if final.is_tree:  # which markers each observation had
            ys = np.array(state.observed_y, dtype=float).reshape(-1, sensor.dim)
            seen = sensor.seen_entries(ys).reshape(len(ys), sensor.n_markers, sensor.marker_dim)[:, :, 0]
        generic = final.rank_configurations()  # the rank where the robot observes, as the learner's
        report = diagnostics.diagnose(final.chain, final.joint_names, np.array(observed).reshape(-1, final.n_joints),
                                      estimator.covariance, var_m2, sensor, seen, generic)  # fmt: skip
        report["frame_alignment"] = None if state.world.alignment is None else state.world.alignment.to_dict()
        report["noise"] = {"measurement_var_m2": var_m2, "measurement_sd_m": float(np.sqrt(var_m2)),
                           "estimated_from_data": bool(estimator.adapt_noise),
                           "configured_m2": cfg.noise.measurement_var_m2}  # fmt: skip
        own, own_warnings = estimator.report()
        report.update(own)
        report["batch_comparison"] = comparison or None
        report["proposals_not_visible"] = n_hidden
        report["warnings"] += own_warnings + _run_warnings(cfg, comparison, n_hidden, state.n_steps)
        write_atomic(out_dir / "diagnostics.json", json.dumps(report, indent=2) + "\n")
        summary = summarise(state.history, cfg, state.n_steps)
        summary["n_observed"] = len(observed)
        with CsvLog(out_dir / ".summary.csv.tmp", SUMMARY_COLUMNS) as log:
            log.append(summary)
        os.replace(out_dir / ".summary.csv.tmp", out_dir / "summary.csv")
        mark_complete(out_dir, cfg, self.job_sha256, self.config_sha256)
        (out_dir / CHECKPOINT).unlink(missing_ok=True)


def _measurement_from_base(cfg: RunConfig, alignment) -> np.ndarray:
    """4 × 4: the base link's frame to the measurement frame (the sensor's, camera 1, then the tracker's
    found by the alignment)."""
    measurement_from_base = np.eye(4)
    if cfg.sensor.frame is not None:
        measurement_from_base[:3, :3], measurement_from_base[:3, 3] = cfg.sensor.frame
    if alignment is not None and alignment.applied:
        aligned = np.eye(4)
        aligned[:3, :3], aligned[:3, 3] = alignment.rotation, alignment.translation
        measurement_from_base = aligned @ measurement_from_base
    return measurement_from_base


def _in_urdf_frame(cfg: RunConfig, final: robots.Robot, alignment) -> robots.Robot:
    """The learned robot in model.urdf's frame: the measurement frame, or the base link's (robot=urdf)."""
    if cfg.robot.name != "urdf":
        return final
    back = np.linalg.inv(_measurement_from_base(cfg, alignment))
    return final.with_chain(final.chain.transformed(back[:3, :3], back[:3, 3]))


def _model_urdf(cfg: RunConfig, final: robots.Robot, alignment) -> str:
    """model.urdf: the user's own URDF with the learned joints written in place (robot=urdf), else a
    URDF of the learned chain. The chain is in the measurement frame: the sensor's (camera 1), then
    the tracker's found by the alignment; in place it goes back to the base link's frame."""
    if cfg.robot.name != "urdf":
        return urdf.to_urdf_text(final)
    measurement_from_base = _measurement_from_base(cfg, alignment)
    moved = not np.array_equal(measurement_from_base, np.eye(4))
    return urdf.calibrated_urdf_text(cfg.robot.path, cfg.robot.base_link, cfg.robot.tip_link, final.chain,
                                     np.linalg.inv(measurement_from_base) if moved else None)  # fmt: skip


def _run_warnings(cfg: RunConfig, comparison: dict, n_hidden: int, n_steps: int) -> list[str]:
    """What the run itself noticed: the estimate against a batch fit, hidden proposals, a default marker."""
    warnings = []
    if comparison.get("recovered"):
        warnings.append(f"the learner's fit of its {comparison['n_rows']} observations was "
                        f"{comparison['ratio_before_recovery']:.3g}x worse (RMS residual) than a batch fit of the "
                        f"same rows; it re-solved, and is now {comparison['ratio']:.3g}x")  # fmt: skip
    if comparison.get("far_worse"):
        warnings.append(f"the estimate fits its {comparison['n_rows']} observations {comparison['ratio']:.3g}x "
                        "worse (RMS residual) than a batch fit of the same rows: it is in a wrong solution; "
                        f"try estimator=robust or estimator=batch")  # fmt: skip
    if n_hidden:
        warnings.append(f"{n_hidden} of {n_steps} proposals not visible: the model predicted the marker in view "
                        "and the camera did not see it (those steps passed without an observation)")  # fmt: skip
    if cfg.robot.name == "urdf" and not any(cfg.robot.marker):
        warnings.append(f"robot.marker is left at its default [0, 0, 0], the origin of robot.tip_link "
                        f"'{cfg.robot.tip_link}': set robot.marker to where the marker sits in that link's "
                        "frame (metres)")  # fmt: skip
    return warnings


def summarise(history: list[dict], cfg: RunConfig, n_steps: int | None = None) -> dict:
    """Converged-at steps and final errors of one run from its evaluated metric rows
    (``n_steps``: the run's length, when ``cfg.steps`` is ``"all"``)."""
    steps = np.array([r["step"] for r in history])
    conv = cfg.converged
    last = history[-1]

    def converged(key: str, threshold: float, rule=metrics.converged_at):
        values = [r[key] for r in history]
        return None if any(v is None for v in values) else rule(steps, values, threshold)

    at = {
        "converged_at_orient": converged("orient_err_deg", conv.orient_err_deg),
        "converged_at_loc": converged("loc_err_m", conv.loc_err_m),
        "converged_at_pred": converged("pred_err_m", conv.pred_err_m),
    }
    clock = {r["step"]: r.get("robot_time_s") for r in history}  # the robot time at each evaluated step
    return {
        **{k: last[k] for k in ("robot", "estimator", "selector", "noise", "seed")},
        "init": cfg.init.name,
        "steps": cfg.steps if n_steps is None else n_steps,
        **at,
        **{f"{key}_s": None if step is None else clock.get(step) for key, step in at.items()},
        "reached_at_orient": converged("orient_err_deg", conv.orient_err_deg, metrics.reached_at),
        "reached_at_loc": converged("loc_err_m", conv.loc_err_m, metrics.reached_at),
        "reached_at_pred": converged("pred_err_m", conv.pred_err_m, metrics.reached_at),
        "final_orient_err_deg": last["orient_err_deg"],
        "final_axis_err_deg": last["axis_err_deg"],
        "final_loc_err_m": last["loc_err_m"],
        "final_pred_err_m": last["pred_err_m"],
    }
