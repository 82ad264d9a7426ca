"""The experiment runner: robot → observations → estimator ⇄ selector → metrics → CSV.

:func:`run` is the plain function (tests call it): it assembles a run (:mod:`bodyschema.assembly`),
learns step by step, and hands what it sees to a :class:`~bodyschema.recorder.Recorder`, which
writes the files. :func:`main` is the thin Hydra entry point behind the ``bodyschema-run`` console
script.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import hydra
import numpy as np
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig
from threadpoolctl import threadpool_limits

from bodyschema import diagnostics
from bodyschema.alignment import FrameAlignment
from bodyschema.assembly import RunState, RunStreams, build_world, fresh_state
from bodyschema.body import kinematics
from bodyschema.config import ConfigError, RunConfig, check_group_choices
from bodyschema.estimators import Estimator, NumericalError
from bodyschema.recorder import (
    JOINT_COLUMNS,
    METRIC_COLUMNS,
    SUMMARY_COLUMNS,
    TIMING_COLUMNS,
    Recorder,
    is_complete,
    load_checkpoint,
    mark_complete,
    summarise,
)
from bodyschema.results import COMPLETE_MARKER, read_marker
from bodyschema.selectors import NoVisibleConfiguration

__all__ = ["run", "learn", "main", "summarise", "is_complete", "build_world", "METRIC_COLUMNS", "JOINT_COLUMNS",
           "TIMING_COLUMNS", "SUMMARY_COLUMNS", "COMPLETE_MARKER", "RunStreams"]


def run(cfg: RunConfig, out_dir: str | Path, job_sha256: str | None = None) -> Path:
    """Run one learning experiment and write its result files into ``out_dir``.

    Writes ``metrics.csv`` (one row per evaluated step; step 0 always),
    ``joints.csv`` (per-joint errors and learned axes, long format),
    ``timing.csv`` (every step), ``model.yaml`` and ``model.urdf`` (the learned robot),
    ``summary.csv`` (one row: converged-at steps, final errors; no timings, so it is
    reproducible like metrics.csv), ``diagnostics.json`` (identifiability of the data
    used) and, last, the completion marker ``complete.json`` (the config digest) that
    lets a resumed sweep skip it. Returns the path of ``metrics.csv``.

    Every ``checkpoint_every`` steps the run's state goes to ``checkpoint.pkl``; with ``resume``
    an interrupted run of the same config continues from there, with the same results. ``job_sha256``
    (a sweep job's composed config, :func:`bodyschema.resume.job_digest`) goes into the marker too.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / COMPLETE_MARKER).unlink(missing_ok=True)  # a rerun is incomplete until it finishes
    noise = cfg.noise.model()
    state = load_checkpoint(cfg, out_dir) if cfg.resume else None
    resumed = state is not None
    if state is None:
        state = fresh_state(cfg, noise)
    with Recorder(cfg, out_dir, state, resumed, job_sha256) as recorder:
        if not resumed:
            recorder.evaluate(0)
        learn(cfg, state, recorder, noise)
    recorder.finish(noise)
    return recorder.metrics_path


def learn(cfg: RunConfig, state: RunState, recorder: Recorder, noise) -> None:
    """The steps from ``state.step + 1`` to the end: choose, observe, learn; evaluate every
    ``eval_every`` steps and checkpoint every ``checkpoint_every``; the last step is ``steps``, or the first
    whose robot clock reaches ``max_robot_time_s`` (``state.n_steps`` is then set to it). ``recorder`` is the run's
    :class:`Recorder` or anything with its ``evaluate(step)``, ``timing(step, select_s, update_s)`` and
    ``checkpoint()`` (a measurement script's probe)."""
    world, robot, estimator, selector = state.world, state.learner_robot, state.estimator, state.selector
    n_steps = state.n_steps
    for step in range(state.step + 1, n_steps + 1):
        t0 = time.perf_counter()
        if world.finite:
            k = selector.choose(estimator.planning, robot, world.candidates(), state.streams.selector)
            t1 = time.perf_counter()
            theta, y = world.take(k)
        else:
            if not state.planned:  # a batch of selector.batch_size, observed one per step
                state.planned = selector.plan(estimator, robot, state.streams.selector, at=_at(state))
            theta = state.planned.pop(0)
            t1 = time.perf_counter()
            theta, y = world.measure(theta)  # a servoing head moves first: the angles it reached
        if robot.motion is not None:  # the robot moved there, settled and measured, seen or not
            state.robot_time_s += robot.motion.step_time_s(_at(state), theta)
            state.at = np.array(theta, dtype=float)
        if y is not None:  # out of the camera's view: the step passes without an observation
            estimator.update(theta, y)
            state.observed.append(theta)
            state.observed_y.append(y)
        else:
            state.n_hidden += 1
        t2 = time.perf_counter()
        recorder.timing(step, t1 - t0, t2 - t1)
        last = step == n_steps or (cfg.max_robot_time_s is not None and state.robot_time_s >= cfg.max_robot_time_s)
        if last:  # before the last evaluation, so that a recovery shows in it
            state.comparison = _check_against_batch(estimator, robot.chain, state.prior_var, state.observed,
                                                    state.observed_y, robot.sensor, noise)  # fmt: skip
        if step % cfg.eval_every == 0 or last:
            recorder.evaluate(step)
        state.step = step
        if last:
            state.n_steps = step
            break
        if step % cfg.checkpoint_every == 0:
            recorder.checkpoint()


def _at(state: RunState) -> np.ndarray:
    """The configuration the robot is at: the last it moved to, or its home before the first move."""
    return state.learner_robot.home if state.at is None else state.at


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


@hydra.main(version_base="1.3", config_path="pkg://bodyschema.conf", config_name="config")
def main(cfg: DictConfig) -> None:
    """``bodyschema-run``: one run per Hydra job; prints the path of the metrics CSV (a line per job)."""
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    try:
        run_cfg = RunConfig.from_dictconfig(cfg)
        job_sha256 = _job_digest(cfg)
        if run_cfg.resume and is_complete(run_cfg, out_dir):
            if job_sha256 is not None and read_marker(out_dir).get("job_sha256") != job_sha256:
                mark_complete(out_dir, run_cfg, job_sha256)  # a marker from before: the next resume needs no worker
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
            path = run(run_cfg, out_dir, job_sha256)
    except (ValueError, NoVisibleConfiguration, NumericalError) as exc:
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        # config, files, camera: one line, exit code 2; a filter that cannot be repaired: exit code 3
        print(error_line(exc), file=sys.stderr)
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


def _job_digest(cfg: DictConfig) -> str | None:
    """The composed config's digest (None where it does not resolve without the hydra node: then a
    resumed sweep leaves the job to its worker)."""
    from bodyschema.resume import job_digest

    try:
        return job_digest(cfg)
    except Exception:  # an interpolation into hydra's node: the typed digest alone decides
        return None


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
    metrics_csv = out_dir / "metrics.csv"
    last = pd.read_csv(metrics_csv).iloc[-1] if metrics_csv.is_file() else {}
    if parts and parts[-1].startswith("prediction") and pd.notna(last.get("pred_median_m")):
        # recorded rows held out keep their glitches, which the mean follows and the median does not
        parts[-1] += f", median {last['pred_median_m'] * 1e3:.2f} mm"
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


def error_line(exc: Exception) -> str:
    """The one line ``bodyschema-run`` prints on stderr when it refuses a run (then exits with 2 or 3)."""
    return f"bodyschema-run: error: {exc}"


def refusal(args: list[str]) -> str | None:
    """The line ``bodyschema-run ARGS`` prints when it refuses the command line before Hydra starts
    (unknown groups, keys and values, bad files; exit code 2), or None when ARGS pass those checks."""
    try:
        check_group_choices(args)
    except ConfigError as exc:
        return error_line(exc)
    return None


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
        print(error_line(exc), file=sys.stderr)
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
