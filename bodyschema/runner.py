"""The experiment runner: robot → observations → estimator ⇄ selector → metrics → CSV.

:func:`run` is the plain function (tests call it); :func:`main` is the thin
Hydra entry point behind the ``bodyschema-run`` console script.
"""

from __future__ import annotations

import json
import math
import os
import pickle
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import hydra
import numpy as np
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig
from threadpoolctl import threadpool_limits

from bodyschema import datasets, diagnostics, metrics, robots, urdf
from bodyschema.alignment import MIN_ALIGN_ROWS, FrameAlignment, align_prior, check_units, seen_points
from bodyschema.body import kinematics
from bodyschema.config import ConfigError, RunConfig, build_component, check_group_choices
from bodyschema.estimators import Estimator, NumericalError
from bodyschema.observations import DatasetWorld, SimulatedWorld
from bodyschema.progress import RunProgress
from bodyschema.results import COMPLETE_MARKER, CsvLog, write_atomic
from bodyschema.selectors import NoVisibleConfiguration, Selector

__all__ = ["run", "main", "summarise", "METRIC_COLUMNS", "JOINT_COLUMNS", "TIMING_COLUMNS", "SUMMARY_COLUMNS", "RunStreams"]

METRIC_COLUMNS = (
    "robot", "estimator", "selector", "noise", "seed", "step",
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
    "reached_at_orient", "reached_at_loc", "reached_at_pred",
    "final_orient_err_deg", "final_axis_err_deg", "final_loc_err_m", "final_pred_err_m", "n_observed",
)  # fmt: skip


@dataclass
class RunStreams:
    """Independent random streams of one run, so that a selector drawing more or fewer
    numbers never changes the initial error, the held-out set or the measurement noise."""

    init: np.random.Generator
    heldout: np.random.Generator
    noise: np.random.Generator
    selector: np.random.Generator

    @classmethod
    def from_seed(cls, seed: int) -> RunStreams:
        return cls(*(np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(4)))




def is_complete(cfg: RunConfig, out_dir: str | Path) -> bool:
    """Whether ``out_dir`` holds a finished run of exactly this configuration."""
    marker = Path(out_dir) / COMPLETE_MARKER
    try:
        return json.loads(marker.read_text()).get("config_sha256") == cfg.config_digest()
    except (OSError, ValueError):
        return False


def _check_pair(estimator: Estimator, selector: Selector, cfg: RunConfig, world) -> None:
    if selector.needs_covariance and not estimator.has_covariance:
        raise ConfigError(
            f"selector '{cfg.selector['name']}' needs a covariance, which estimator "
            f"'{cfg.estimator['name']}' does not keep; use estimator=rls or selector=random"
        )
    if cfg.noise.measurement_var_m2 == "auto" and not estimator.estimates_noise:
        raise ConfigError(f"noise.measurement_var_m2=auto needs an estimator that estimates the noise "
                          f"(estimator=robust); estimator '{cfg.estimator['name']}' needs a variance in m²")  # fmt: skip
    if cfg.noise.measurement_var_m2 == "auto" and cfg.world.name == "sim" and cfg.noise.sensor_var_m2 is None:
        raise ConfigError("noise.measurement_var_m2=auto in simulation needs noise.sensor_var_m2 (the simulated sensor)")
    if world.finite and not selector.can_choose:
        raise ConfigError(
            f"selector '{cfg.selector['name']}' searches the continuous joint box and cannot choose among the "
            "rows of a recorded data set; use selector=pool or selector=random with world=dataset"
        )


def _check_camera_sees_something(robot: robots.Robot, name: str) -> None:
    """A camera that sees none of 2,000 configurations (seeded, not the run's streams) is a config error."""
    if not robot.view_limited:
        return
    sample = robot.sample(np.random.default_rng(0), 2000)
    if not robot.sees(robot.chain, sample).any():
        raise ConfigError(f"camera '{name}' sees the marker in none of 2000 sampled configurations of robot "
                          f"'{robot.name}'; check camera.position, camera.direction and camera.half_angle_deg, or "
                          "the camera sensor's sensor.position_m, sensor.look_at_m and image size")  # fmt: skip


def _turned(rotation: np.ndarray, cfg: RunConfig, rng: np.random.Generator) -> np.ndarray:
    """A marker orientation's initial error: ``rotation`` turned with each rotation-vector component
    uniform in ±√3 sd (``uniform``) or exactly ±sd (``exact``), sd = init.orientation_sd_deg."""
    sd = math.radians(cfg.init.orientation_sd_deg)
    turn = (rng.uniform(-1.0, 1.0, 3) * math.sqrt(3.0) if cfg.init.mode == "uniform" else rng.choice([-1.0, 1.0], 3)) * sd
    return kinematics.matrix_to_rotvec(kinematics.rotvec_to_matrix(turn) @ kinematics.rotvec_to_matrix(rotation))


def _perturb_orientation(chain, cfg: RunConfig, rng: np.random.Generator):
    """The chain's marker orientation with its initial error (:func:`_turned`)."""
    return chain.with_marker_rotation(_turned(chain.marker_rotation, cfg, rng))


def build_world(cfg: RunConfig, noise, streams: RunStreams):
    """(world, the robot the learner starts from) for the run's world config."""
    camera = cfg.camera.build()
    if cfg.world.name == "sim":
        truth = cfg.sensor.place(cfg.robot.load()).with_camera(camera)
        truth = cfg.head.attach(truth.with_sensor(cfg.sensor.build(truth.chain, truth)))
        _check_camera_sees_something(truth, cfg.camera.name if camera else cfg.sensor.name)
        prior_chain = cfg.init.perturb(truth.chain, streams.init)
        if truth.chain.oriented and not truth.is_tree:  # drawn after the chain's error, so no other draw moves
            prior_chain = _perturb_orientation(prior_chain.with_marker_rotation(truth.chain.marker_rotation), cfg,
                                               streams.init)  # fmt: skip
        elif truth.chain.oriented:  # a tree: each marker's orientation, in marker order
            prior_chain = prior_chain._replace(markers=tuple(
                replace(m, rotation=_turned(m.rotation, cfg, streams.init)) for m in prior_chain.markers))
        world = SimulatedWorld(truth, noise, streams.noise, truth.sample(streams.heldout, cfg.n_heldout))
        learner = truth.with_chain(prior_chain)  # what the learner knows: names, limits, camera, a guess
        return world, learner.with_sensor(truth.sensor.calibrated(prior_chain, learner.home))
    prior = cfg.sensor.place(cfg.robot.load()).with_camera(camera)
    prior = prior.with_sensor(cfg.sensor.build(None, prior))
    if cfg.head.name != "free":
        raise ConfigError("head=servo moves the robot's head before each observation: simulation only (a recorded "
                          "data set holds the head angles its robot reached)")  # fmt: skip
    data = datasets.read_dataset(cfg.world.path, prior.n_joints, cfg.world.skip_bad_rows, prior.joint_names,
                                 prior.sensor, cfg.world.units, named=prior.is_tree)  # fmt: skip
    train, heldout = data.split(cfg.world.test_fraction, streams.heldout)
    if cfg.steps != "all" and cfg.steps > len(train):
        raise ConfigError(f"steps={cfg.steps} exceeds the {len(train)} training rows of {cfg.world.path} "
                          f"(test_fraction {cfg.world.test_fraction})")  # fmt: skip
    alignment = None
    positioned = prior.sensor.position_columns and (not prior.is_tree or prior.sensor.marker_dim == 3)
    if positioned:  # the tracker's frame, before learning (docs/howto.md)
        positions = train.y if prior.is_tree else train.y[:, :3]  # a tree's: (m, K·3), NaN where not seen
        predicted, measured = prior.chain.forward(train.theta), positions
        if prior.is_tree:  # every marker seen, as one point set
            predicted, measured = seen_points(predicted, positions)
        check_units(predicted, measured, str(cfg.world.path), cfg.world.units)
        if len(train) >= MIN_ALIGN_ROWS:
            alignment = align_prior(prior.chain, train.theta, positions, cfg.world.align_mode)
            if alignment.applied:
                prior = prior.with_chain(alignment.apply(prior.chain))
    prior = prior.with_sensor(prior.sensor.calibrated(prior.chain, prior.home))
    _check_camera_sees_something(prior, cfg.camera.name if camera else cfg.sensor.name)
    return DatasetWorld(train, heldout, prior.sensor, alignment), prior


@dataclass
class RunState:
    """Everything a run carries from one step to the next: pickled into ``checkpoint.pkl`` every
    ``checkpoint_every`` steps, with the byte length of each CSV log at that moment, so that a
    resumed run continues exactly (the same bytes as an uninterrupted one)."""

    world: object
    learner_robot: robots.Robot
    estimator: Estimator
    selector: Selector
    streams: RunStreams
    prior_var: np.ndarray
    n_steps: int
    step: int = 0
    history: list = field(default_factory=list)
    observed: list = field(default_factory=list)
    observed_y: list = field(default_factory=list)
    n_hidden: int = 0  # proposals the camera did not see: steps without an observation
    comparison: dict = field(default_factory=dict)
    log_sizes: dict = field(default_factory=dict)


#: a run's checkpoint, removed when it completes
CHECKPOINT = "checkpoint.pkl"


def _fresh_state(cfg: RunConfig, noise) -> RunState:
    streams = RunStreams.from_seed(cfg.seed)
    world, learner_robot = build_world(cfg, noise, streams)
    estimator: Estimator = build_component(cfg.estimator, "estimator")
    selector: Selector = build_component(cfg.selector, "selector")
    _check_pair(estimator, selector, cfg, world)
    prior_var = cfg.init.prior_variance_for(learner_robot.chain)
    estimator.start(learner_robot.chain, prior_var, noise, learner_robot.sensor)
    n_steps = len(world.train) if cfg.steps == "all" else cfg.steps  # "all": every training row, once
    return RunState(world, learner_robot, estimator, selector, streams, prior_var, n_steps)


def _load_checkpoint(cfg: RunConfig, out_dir: Path) -> RunState | None:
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


def _save_checkpoint(cfg: RunConfig, out_dir: Path, state: RunState, logs: dict) -> None:
    state.log_sizes = {name: log.tell() for name, log in logs.items()}
    tmp = out_dir / f".{CHECKPOINT}.tmp"
    with open(tmp, "wb") as handle:
        pickle.dump((cfg.config_digest(), state), handle, protocol=pickle.HIGHEST_PROTOCOL)
    os.replace(tmp, out_dir / CHECKPOINT)


def run(cfg: RunConfig, out_dir: str | Path) -> Path:
    """Run one learning experiment and write its result files into ``out_dir``.

    Writes ``metrics.csv`` (one row per evaluated step; step 0 always),
    ``joints.csv`` (per-joint errors and learned axes, long format),
    ``timing.csv`` (every step), ``model.yaml`` and ``model.urdf`` (the learned robot),
    ``summary.csv`` (one row: converged-at steps, final errors; no timings, so it is
    reproducible like metrics.csv), ``diagnostics.json`` (identifiability of the data
    used) and, last, the completion marker ``complete.json`` (the config digest) that
    lets a resumed sweep skip it. Returns the path of ``metrics.csv``.

    Every ``checkpoint_every`` steps the run's state goes to ``checkpoint.pkl``; with ``resume``
    an interrupted run of the same config continues from there, with the same results.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / COMPLETE_MARKER).unlink(missing_ok=True)  # a rerun is incomplete until it finishes
    noise = cfg.noise.model()
    state = _load_checkpoint(cfg, out_dir) if cfg.resume else None
    resumed = state is not None
    if state is None:
        state = _fresh_state(cfg, noise)
    world, learner_robot, estimator, selector = state.world, state.learner_robot, state.estimator, state.selector
    streams, n_steps = state.streams, state.n_steps
    sensor = learner_robot.sensor

    labels = {
        "robot": learner_robot.name,
        "estimator": cfg.estimator["name"],
        "selector": cfg.selector["name"],
        "noise": cfg.noise.name if cfg.world.name == "sim" else "recorded",
        "seed": cfg.seed,
    }
    metrics_path = out_dir / "metrics.csv"
    progress = RunProgress(f"{labels['robot']} {labels['estimator']}+{labels['selector']} seed {cfg.seed}",
                           n_steps, cfg.progress, cfg.progress_every_s)  # fmt: skip
    history = state.history
    sizes = state.log_sizes if resumed else {}
    with (
        CsvLog(metrics_path, METRIC_COLUMNS + world.metric_columns, sizes.get("metrics.csv")) as metric_log,
        CsvLog(out_dir / "joints.csv", JOINT_COLUMNS, sizes.get("joints.csv")) as joint_log,
        CsvLog(out_dir / "timing.csv", TIMING_COLUMNS, sizes.get("timing.csv")) as timing_log,
    ):
        logs = {"metrics.csv": metric_log, "joints.csv": joint_log, "timing.csv": timing_log}

        def evaluate(step: int) -> None:
            est = estimator.chain
            cov = estimator.covariance
            row = {**labels, "step": step, **world.evaluate(est)}
            row["trace_p"] = None if cov is None else float(np.trace(cov))
            bad = [k for k, v in row.items() if isinstance(v, float) and not np.isfinite(v)]
            if bad:  # never write NaN metrics silently
                raise NumericalError(f"metric {', '.join(bad)} is not finite at step {step}")
            row.update(n_repairs=estimator.n_repairs_, n_rejected=estimator.n_rejected_,
                       n_resolves=estimator.report()[0].get("resolves", {}).get("count"),
                       measurement_var_m2=float(estimator.measurement_cov[0, 0]) if estimator.has_covariance else None)
            metric_log.append(row)
            history.append(row)
            progress.show(row)
            per_joint = world.joint_errors(est)
            axes = est.axes / np.linalg.norm(est.axes, axis=1, keepdims=True)
            for j, name in enumerate(learner_robot.joint_names):
                joint_log.append({
                    "step": step, "joint": name,
                    "axis_err_deg": None if per_joint is None else float(per_joint.axis_err_deg[j]),
                    "loc_err_m": None if per_joint is None else float(per_joint.loc_err_m[j]),
                    "axis_x": float(axes[j, 0]), "axis_y": float(axes[j, 1]), "axis_z": float(axes[j, 2]),
                    "point_x": float(est.points[j, 0]), "point_y": float(est.points[j, 1]),
                    "point_z": float(est.points[j, 2]),
                })  # fmt: skip
            write_atomic(out_dir / "model.yaml", robots.to_yaml_text(learner_robot.with_chain(est)))

        if not resumed:
            evaluate(0)
        for step in range(state.step + 1, n_steps + 1):
            t0 = time.perf_counter()
            if world.finite:
                k = selector.choose(estimator, learner_robot, world.candidates(), streams.selector)
                t1 = time.perf_counter()
                theta, y = world.take(k)
            else:
                theta = selector.propose(estimator, learner_robot, streams.selector)
                t1 = time.perf_counter()
                theta, y = world.measure(theta)  # a servoing head moves first: the angles it reached
            if y is not None:  # out of the camera's view: the step passes without an observation
                estimator.update(theta, y)
                state.observed.append(theta)
                state.observed_y.append(y)
            else:
                state.n_hidden += 1
            t2 = time.perf_counter()
            timing_log.append({"step": step, "select_time_s": t1 - t0, "update_time_s": t2 - t1})
            if step == n_steps:  # before the last evaluation, so that a recovery shows in it
                state.comparison = _check_against_batch(estimator, learner_robot.chain, state.prior_var,
                                                        state.observed, state.observed_y, sensor, noise)  # fmt: skip
            if step % cfg.eval_every == 0 or step == n_steps:
                evaluate(step)
            state.step = step
            if step % cfg.checkpoint_every == 0 and step < n_steps:
                _save_checkpoint(cfg, out_dir, state, logs)
    observed, n_hidden, comparison = state.observed, state.n_hidden, state.comparison
    progress.close()
    final = learner_robot.with_chain(estimator.chain)
    write_atomic(out_dir / "model.urdf", _model_urdf(cfg, final, world.alignment))
    var_m2 = float(estimator.measurement_cov[0, 0]) if estimator.has_covariance else noise.measurement_var_m2
    seen = generic = None
    if final.is_tree:  # which markers each observation had; the rank at configurations of the joint box
        ys = np.array(state.observed_y, dtype=float).reshape(-1, sensor.dim)
        seen = sensor.seen_entries(ys).reshape(len(ys), sensor.n_markers, sensor.marker_dim)[:, :, 0]
        generic = final.sample(np.random.default_rng(0), 20 * (3 * final.chain.layout.reduced_size // sensor.marker_dim + 3))
    report = diagnostics.diagnose(final.chain, final.joint_names, np.array(observed).reshape(-1, final.n_joints),
                                  estimator.covariance, var_m2, sensor, seen, generic)  # fmt: skip
    report["frame_alignment"] = None if world.alignment is None else world.alignment.to_dict()
    report["noise"] = {"measurement_var_m2": var_m2, "measurement_sd_m": float(np.sqrt(var_m2)),
                       "estimated_from_data": bool(estimator.adapt_noise),
                       "configured_m2": cfg.noise.measurement_var_m2}  # fmt: skip
    own, own_warnings = estimator.report()
    report.update(own)
    report["batch_comparison"] = comparison or None
    report["proposals_not_visible"] = n_hidden
    report["warnings"] += own_warnings + _run_warnings(cfg, comparison, n_hidden, n_steps)
    write_atomic(out_dir / "diagnostics.json", json.dumps(report, indent=2) + "\n")
    summary = summarise(history, cfg, n_steps)
    summary["n_observed"] = len(observed)
    with CsvLog(out_dir / ".summary.csv.tmp", SUMMARY_COLUMNS) as log:
        log.append(summary)
    os.replace(out_dir / ".summary.csv.tmp", out_dir / "summary.csv")
    write_atomic(out_dir / COMPLETE_MARKER, json.dumps({"config_sha256": cfg.config_digest()}) + "\n")
    (out_dir / CHECKPOINT).unlink(missing_ok=True)
    return metrics_path


def _model_urdf(cfg: RunConfig, final: robots.Robot, alignment) -> str:
    """model.urdf: the user's own URDF with the learned joints written in place (robot=urdf), else a
    URDF of the learned chain. The chain is in the measurement frame: the sensor's (camera 1), then
    the tracker's found by the alignment; in place it goes back to the base link's frame."""
    if cfg.robot.name != "urdf":
        return urdf.to_urdf_text(final)
    measurement_from_base = np.eye(4)
    if cfg.sensor.frame is not None:
        measurement_from_base[:3, :3], measurement_from_base[:3, 3] = cfg.sensor.frame
    if alignment is not None and alignment.applied:
        aligned = np.eye(4)
        aligned[:3, :3], aligned[:3, 3] = alignment.rotation, alignment.translation
        measurement_from_base = aligned @ measurement_from_base
    moved = not np.array_equal(measurement_from_base, np.eye(4))
    return urdf.calibrated_urdf_text(cfg.robot.path, cfg.robot.base_link, cfg.robot.tip_link, final.chain,
                                     np.linalg.inv(measurement_from_base) if moved else None)  # fmt: skip


def _check_against_batch(estimator: Estimator, prior: kinematics.Chain, prior_var: np.ndarray, thetas: list,
                         ys: list, sensor, noise) -> dict:  # fmt: skip
    """diagnostics.batch_comparison of the estimate on the rows it used; an estimator that
    :attr:`~bodyschema.estimators.Estimator.recovers` and is far worse re-solves, and is compared again."""
    if not thetas:
        return {}
    thetas, ys, sigma = np.array(thetas), np.array(ys), sensor.sd(noise)
    first = diagnostics.batch_comparison(estimator.chain, prior, prior_var, thetas, ys, sensor, sigma)
    if first is None:
        return {}
    first["recovered"] = False
    if first["far_worse"] and estimator.recovers:
        estimator.recover()
        again = diagnostics.batch_comparison(estimator.chain, prior, prior_var, thetas, ys, sensor, sigma)
        first.update(recovered=True, ratio_before_recovery=first["ratio"], ratio=again["ratio"],
                     estimate_rms_whitened=again["estimate_rms_whitened"], far_worse=again["far_worse"])  # fmt: skip
    return first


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

    return {
        **{k: last[k] for k in ("robot", "estimator", "selector", "noise", "seed")},
        "init": cfg.init.name,
        "steps": cfg.steps if n_steps is None else n_steps,
        "converged_at_orient": converged("orient_err_deg", conv.orient_err_deg),
        "converged_at_loc": converged("loc_err_m", conv.loc_err_m),
        "converged_at_pred": converged("pred_err_m", conv.pred_err_m),
        "reached_at_orient": converged("orient_err_deg", conv.orient_err_deg, metrics.reached_at),
        "reached_at_loc": converged("loc_err_m", conv.loc_err_m, metrics.reached_at),
        "reached_at_pred": converged("pred_err_m", conv.pred_err_m, metrics.reached_at),
        "final_orient_err_deg": last["orient_err_deg"],
        "final_axis_err_deg": last["axis_err_deg"],
        "final_loc_err_m": last["loc_err_m"],
        "final_pred_err_m": last["pred_err_m"],
    }


@hydra.main(version_base="1.3", config_path="pkg://bodyschema.conf", config_name="config")
def main(cfg: DictConfig) -> None:
    """``bodyschema-run``: one run per Hydra job; prints the path of the metrics CSV (a line per job)."""
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    try:
        run_cfg = RunConfig.from_dictconfig(cfg)
        if run_cfg.resume and is_complete(run_cfg, out_dir):
            print(f"{out_dir / 'metrics.csv'} (complete, skipped)")
            return
        if (out_dir / COMPLETE_MARKER).is_file() and not run_cfg.overwrite and not is_complete(run_cfg, out_dir):
            raise ConfigError(f"{_display_path(out_dir)} holds a finished run of another configuration; choose "
                              "another folder (hydra.run.dir=, or hydra.sweep.dir= for a sweep) or set "
                              "overwrite=true")  # fmt: skip
        if str(HydraConfig.get().mode) == "RunMode.MULTIRUN" and os.getpid() != _CLI_PID:
            import signal

            signal.signal(signal.SIGINT, signal.SIG_IGN)  # a sweep worker: the sweep's own process stops it
        # One BLAS thread: parallel jobs share the cores, and the matrices here are small.
        # A diverging learner overflows before the run's own checks stop it (exit code 3); numpy's
        # warnings would bury that one line.
        with threadpool_limits(limits=1), np.errstate(over="ignore", invalid="ignore"):
            path = run(run_cfg, out_dir)
    except (ValueError, NoVisibleConfiguration, NumericalError) as exc:
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        # config, files, camera: one line, exit code 2; a filter that cannot be repaired: exit code 3
        print(f"bodyschema-run: error: {exc}", file=sys.stderr)
        sys.exit(3 if isinstance(exc, NumericalError) else 2)
    shown = _display_path(path)
    print(shown)
    sweep = str(HydraConfig.get().mode) == "RunMode.MULTIRUN"
    if not sweep:
        print(final_message(path.parent, shown), file=sys.stderr)
    report = json.loads((path.parent / "diagnostics.json").read_text())
    warnings = report["warnings"]
    if report.get("frame_alignment") and not sweep:
        print(f"bodyschema-run: {FrameAlignment.from_dict(report['frame_alignment']).describe()}", file=sys.stderr)
    if sweep and warnings:  # one line a job: a sweep's console is its progress, diagnostics.json the detail
        print(f"bodyschema-run: warning: {shown.parent}: {len(warnings)} warning(s) in diagnostics.json, the first: "
              f"{warnings[0]}", file=sys.stderr)  # fmt: skip
    for warning in warnings if not sweep else ():  # what diagnostics.json knows, where the user looks
        print(f"bodyschema-run: warning: {warning}", file=sys.stderr)
    comparison = report.get("batch_comparison") or {}
    # a calibration from recorded data is never handed over when a batch fit of its rows is 10x better
    # (in simulation the paper's gradient learner is meant to be that far off: a warning says so)
    if run_cfg.world.name == "dataset" and comparison.get("ratio", 0.0) > diagnostics.FAILED_RATIO:
        print(f"bodyschema-run: error: the learned model fits its {comparison['n_rows']} observations "
              f"{comparison['ratio']:.3g}x worse than a batch fit of the same rows (over "
              f"{diagnostics.FAILED_RATIO:g}x): it is not a calibration; estimator=batch, or check the robot, the "
              f"marker and the units ({_display_path(path.parent / 'diagnostics.json')})", file=sys.stderr)  # fmt: skip
        sys.exit(3)
    if run_cfg.strict:
        if warnings:
            print(f"bodyschema-run: error: strict=true: the run has {len(warnings)} warning(s) (above, and in "
                  f"{_display_path(path.parent / 'diagnostics.json')})", file=sys.stderr)  # fmt: skip
            sys.exit(4)


def _display_path(path: Path) -> Path:
    """``path`` relative to the working directory when it lies below it (as a user typed it)."""
    try:
        return path.resolve().relative_to(Path.cwd().resolve())
    except ValueError:
        return path


def final_message(out_dir: Path, metrics_shown: Path) -> str:
    """What a finished run tells its user: final errors and where to look next."""
    import pandas as pd

    summary = pd.read_csv(out_dir / "summary.csv").iloc[0]
    parts = []
    for key, scale, unit, label in (("final_orient_err_deg", 1, "°", "orientation"), ("final_loc_err_m", 1e3, " mm",
                                    "location"), ("final_pred_err_m", 1e3, " mm", "prediction")):  # fmt: skip
        if pd.notna(summary.get(key)):
            parts.append(f"{label} {summary[key] * scale:.2f}{unit}")
    last = pd.read_csv(out_dir / "metrics.csv").iloc[-1]
    for key, scale, unit, label in (("pred_err_px", 1, " px", "reprojection"),
                                    ("pred_err_cam_m", 1e3, " mm", "in the head camera")):  # fmt: skip
        if pd.notna(last.get(key)):
            parts.append(f"{label} {last[key] * scale:.2f}{unit}")
    folder = metrics_shown.parent
    return (f"after {int(summary['n_observed'])} observations: {', '.join(parts)} "
            f"(summary: {folder / 'summary.csv'}; learned robot: {folder / 'model.yaml'}; "
            f"plot: bodyschema-plot {metrics_shown})")  # fmt: skip


#: Hydra flags whose arguments are not overrides (shell completion install/query, help): not checked.
_NOT_OVERRIDES = ("-sc", "--shell-completion", "-h", "--help", "-hh", "--hydra-help")


#: the process that runs ``bodyschema-run`` itself (a sweep's workers are others)
_CLI_PID = os.getpid()


class Terminated(BaseException):
    """SIGTERM, raised in the main thread like Ctrl-C's KeyboardInterrupt (not an Exception: Hydra
    must not report it as a failed job)."""


def _terminated(signum, frame) -> None:
    raise Terminated()


def _descendants(pid: int) -> list[int]:
    """Every process below ``pid`` (Linux /proc; elsewhere none are found)."""
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    found, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.append(child)
            todo.append(child)
    return found


def _reap(pids: list[int]) -> list[int]:
    """The processes of ``pids`` still there, after reaping those that are our own finished children."""
    for pid in pids:
        try:
            os.waitpid(pid, os.WNOHANG)
        except ChildProcessError:  # not our child, or already reaped
            pass
    return [pid for pid in pids if Path(f"/proc/{pid}").exists()]


def stop_workers(grace_s: float = 1.0) -> None:
    """Terminate every process this one started (a sweep's workers and their helpers): SIGTERM, then
    SIGKILL for any still there after ``grace_s`` seconds (multiprocessing's resource trackers ignore
    SIGTERM), each reaped so that none is left behind, not even as a zombie."""
    import signal

    pids = _descendants(os.getpid())
    for sig, wait_s in ((signal.SIGTERM, grace_s), (signal.SIGKILL, grace_s)):
        for pid in pids:
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + wait_s
        while (pids := _reap(pids)) and time.monotonic() < deadline:
            time.sleep(0.02)


def cli() -> None:
    """The ``bodyschema-run`` console script: check the config group choices, then run Hydra.

    Ctrl-C (SIGINT) or SIGTERM stops the run or sweep with one line, stops every worker, and exits with
    130 or 143; what was written stays, and the same command resumes (finished jobs are skipped, an
    interrupted run continues from its last checkpoint)."""
    import signal

    signal.signal(signal.SIGTERM, _terminated)
    try:
        if not any(arg in _NOT_OVERRIDES for arg in sys.argv[1:]):
            check_group_choices(sys.argv[1:])
        main()
    except ConfigError as exc:
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        print(f"bodyschema-run: error: {exc}", file=sys.stderr)
        sys.exit(2)
    except (KeyboardInterrupt, Terminated) as exc:
        code = 143 if isinstance(exc, Terminated) else 130
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C must not interrupt the clean-up
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        stop_workers()
        print("bodyschema-run: interrupted; rerun the same command to resume", file=sys.stderr)
        sys.stderr.flush()
        os._exit(code)  # not sys.exit: joblib's atexit handlers would wait for the workers just stopped


if __name__ == "__main__":
    cli()
