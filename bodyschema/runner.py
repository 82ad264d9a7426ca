"""The experiment runner: robot → observations → estimator ⇄ selector → metrics → CSV.

:func:`run` is the plain function (tests call it); :func:`main` is the thin
Hydra entry point behind the ``bodyschema-run`` console script.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import hydra
import numpy as np
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig
from threadpoolctl import threadpool_limits

from bodyschema import datasets, diagnostics, kinematics, metrics, robots, urdf
from bodyschema.config import ConfigError, RunConfig, build_component, check_group_choices
from bodyschema.criteria import observable_basis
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


def _perturb_orientation(chain, cfg: RunConfig, rng: np.random.Generator):
    """The marker orientation's initial error: a turn with each rotation-vector component uniform in
    ±√3 sd (``uniform``) or exactly ±sd (``exact``), sd = init.orientation_sd_deg."""
    sd = math.radians(cfg.init.orientation_sd_deg)
    turn = (rng.uniform(-1.0, 1.0, 3) * math.sqrt(3.0) if cfg.init.mode == "uniform" else rng.choice([-1.0, 1.0], 3)) * sd
    rotation = kinematics.matrix_to_rotvec(kinematics.rotvec_to_matrix(turn)
                                           @ kinematics.rotvec_to_matrix(chain.marker_rotation))  # fmt: skip
    return chain.with_marker_rotation(rotation)


def build_world(cfg: RunConfig, noise, streams: RunStreams):
    """(world, the robot the learner starts from) for the run's world config."""
    camera = cfg.camera.build()
    if cfg.world.name == "sim":
        truth = cfg.sensor.place(cfg.robot.load()).with_camera(camera)
        truth = truth.with_sensor(cfg.sensor.build(truth.chain, truth))
        _check_camera_sees_something(truth, cfg.camera.name if camera else cfg.sensor.name)
        prior_chain = robots.perturb(truth.chain, streams.init, cfg.init.angle_rad, cfg.init.length_m, cfg.init.mode)
        if truth.chain.oriented:  # drawn after the chain's error, so no other draw moves
            prior_chain = _perturb_orientation(prior_chain.with_marker_rotation(truth.chain.marker_rotation), cfg,
                                               streams.init)  # fmt: skip
        world = SimulatedWorld(truth, noise, streams.noise, truth.sample(streams.heldout, cfg.n_heldout))
        learner = truth.with_chain(prior_chain)  # what the learner knows: names, limits, camera, a guess
        return world, learner.with_sensor(truth.sensor.calibrated(prior_chain, learner.home))
    prior = cfg.sensor.place(cfg.robot.load()).with_camera(camera)
    prior = prior.with_sensor(cfg.sensor.build(None, prior))
    prior = prior.with_sensor(prior.sensor.calibrated(prior.chain, prior.home))
    _check_camera_sees_something(prior, cfg.camera.name if camera else cfg.sensor.name)
    data = datasets.read_dataset(cfg.world.path, prior.n_joints, cfg.world.skip_bad_rows, prior.joint_names,
                                 prior.sensor)  # fmt: skip
    train, heldout = data.split(cfg.world.test_fraction, streams.heldout)
    if cfg.steps != "all" and cfg.steps > len(train):
        raise ConfigError(f"steps={cfg.steps} exceeds the {len(train)} training rows of {cfg.world.path} "
                          f"(test_fraction {cfg.world.test_fraction})")  # fmt: skip
    return DatasetWorld(train, heldout, prior.sensor), prior


def run(cfg: RunConfig, out_dir: str | Path) -> Path:
    """Run one learning experiment and write its result files into ``out_dir``.

    Writes ``metrics.csv`` (one row per evaluated step; step 0 always),
    ``joints.csv`` (per-joint errors and learned axes, long format),
    ``timing.csv`` (every step), ``model.yaml`` and ``model.urdf`` (the learned robot),
    ``summary.csv`` (one row: converged-at steps, final errors; no timings, so it is
    reproducible like metrics.csv), ``diagnostics.json`` (identifiability of the data
    used) and, last, the completion marker ``complete.json`` (the config digest) that
    lets a resumed sweep skip it. Returns the path of ``metrics.csv``.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / COMPLETE_MARKER).unlink(missing_ok=True)  # a rerun is incomplete until it finishes
    noise = cfg.noise.model()
    streams = RunStreams.from_seed(cfg.seed)
    world, learner_robot = build_world(cfg, noise, streams)
    estimator: Estimator = build_component(cfg.estimator, "estimator")
    selector: Selector = build_component(cfg.selector, "selector")
    _check_pair(estimator, selector, cfg, world)
    sensor = learner_robot.sensor
    estimator.start(learner_robot.chain, cfg.init.prior_variance_for(learner_robot.chain), noise, sensor)
    if sensor.observable_rank(learner_robot.n_joints) < observable_basis(learner_robot.chain).shape[1]:
        print(f"bodyschema-run: warning: sensor '{sensor.name}' cannot identify the global scale (one camera sees "
              "directions only); set sensor.known_distance_m with sensor.known_theta_a/known_theta_b "
              "(docs/sensors.md)", file=sys.stderr)  # fmt: skip
    n_steps = len(world.train) if cfg.steps == "all" else cfg.steps  # "all": every training row, once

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
    history: list[dict] = []
    observed: list[np.ndarray] = []
    with (
        CsvLog(metrics_path, METRIC_COLUMNS + world.metric_columns) as metric_log,
        CsvLog(out_dir / "joints.csv", JOINT_COLUMNS) as joint_log,
        CsvLog(out_dir / "timing.csv", TIMING_COLUMNS) as timing_log,
    ):

        def evaluate(step: int) -> None:
            est = estimator.chain
            cov = estimator.covariance
            row = {**labels, "step": step, **world.evaluate(est)}
            row["trace_p"] = None if cov is None else float(np.trace(cov))
            bad = [k for k, v in row.items() if isinstance(v, float) and not np.isfinite(v)]
            if bad:  # never write NaN metrics silently
                raise NumericalError(f"metric {', '.join(bad)} is not finite at step {step}")
            row.update(n_repairs=estimator.n_repairs_, n_rejected=estimator.n_rejected_,
                       n_resolves=getattr(estimator, "n_resolves_", None),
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

        evaluate(0)
        for step in range(1, n_steps + 1):
            t0 = time.perf_counter()
            if world.finite:
                k = selector.choose(estimator, learner_robot, world.candidates(), streams.selector)
                t1 = time.perf_counter()
                theta, y = world.take(k)
            else:
                theta = selector.propose(estimator, learner_robot, streams.selector)
                t1 = time.perf_counter()
                y = world.observe(theta)
            if y is not None:  # out of the camera's view: the step passes without an observation
                estimator.update(theta, y)
                observed.append(theta)
            t2 = time.perf_counter()
            timing_log.append({"step": step, "select_time_s": t1 - t0, "update_time_s": t2 - t1})
            if step % cfg.eval_every == 0 or step == n_steps:
                evaluate(step)
    progress.close()
    final = learner_robot.with_chain(estimator.chain)
    write_atomic(out_dir / "model.urdf", urdf.to_urdf_text(final))
    var_m2 = float(estimator.measurement_cov[0, 0]) if estimator.has_covariance else noise.measurement_var_m2
    report = diagnostics.diagnose(final.chain, final.joint_names, np.array(observed).reshape(-1, final.n_joints),
                                  estimator.covariance, var_m2, sensor)  # fmt: skip
    report["noise"] = {"measurement_var_m2": var_m2, "measurement_sd_m": float(np.sqrt(var_m2)),
                       "estimated_from_data": bool(getattr(estimator, "adapt_noise", False)),
                       "configured_m2": cfg.noise.measurement_var_m2}  # fmt: skip
    if hasattr(estimator, "n_resolves_"):
        report["resolves"] = {"count": estimator.n_resolves_, "last_at_observation": estimator.last_resolve_obs_,
                              "inconsistency_alarms": estimator.n_inconsistent_}  # fmt: skip
    write_atomic(out_dir / "diagnostics.json", json.dumps(report, indent=2) + "\n")
    summary = summarise(history, cfg, n_steps)
    summary["n_observed"] = len(observed)
    with CsvLog(out_dir / ".summary.csv.tmp", SUMMARY_COLUMNS) as log:
        log.append(summary)
    os.replace(out_dir / ".summary.csv.tmp", out_dir / "summary.csv")
    write_atomic(out_dir / COMPLETE_MARKER, json.dumps({"config_sha256": cfg.config_digest()}) + "\n")
    return metrics_path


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
    if str(HydraConfig.get().mode) != "RunMode.MULTIRUN":
        print(final_message(path.parent, shown), file=sys.stderr)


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
    folder = metrics_shown.parent
    return (f"after {int(summary['n_observed'])} observations: {', '.join(parts)} "
            f"(summary: {folder / 'summary.csv'}; learned robot: {folder / 'model.yaml'}; "
            f"plot: bodyschema-plot {metrics_shown})")  # fmt: skip


#: Hydra flags whose arguments are not overrides (shell completion install/query, help): not checked.
_NOT_OVERRIDES = ("-sc", "--shell-completion", "-h", "--help", "-hh", "--hydra-help")


def cli() -> None:
    """The ``bodyschema-run`` console script: check the config group choices, then run Hydra."""
    try:
        if not any(arg in _NOT_OVERRIDES for arg in sys.argv[1:]):
            check_group_choices(sys.argv[1:])
    except ConfigError as exc:
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        print(f"bodyschema-run: error: {exc}", file=sys.stderr)
        sys.exit(2)
    main()


if __name__ == "__main__":
    cli()
