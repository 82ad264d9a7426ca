"""Progress a person can see: one run's progress line, and a sweep's jobs done / total with time left.

:class:`RunProgress` rewrites one line in place on a terminal; when stderr is not a terminal (a log
file, CI, a batch job) it prints a plain line every ``every_s`` seconds instead, so a long run is
never silent. :class:`SweepProgress` is a Hydra callback (``hydra.callbacks`` in ``conf/config.yaml``):
at the start of a multirun it counts the jobs, and after each job it prints
``sweep: 7/40 jobs done, 1m20s elapsed, about 6m left``. Jobs may finish in other processes (joblib
workers, Slurm nodes), so the count is read from the sweep folder itself (the ``complete.json``
markers) rather than kept in memory: of the sweep's own job folders where the launcher named them
(:func:`note_sweep_jobs`, ``hydra/launcher=local``), else of every run folder below the sweep's.
"""

from __future__ import annotations

import json
import re
import sys
import time
from pathlib import Path

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from bodyschema.results import COMPLETE_MARKER

__all__ = ["RunProgress", "SweepProgress", "format_duration", "count_sweep_jobs"]


def _say(line: str, stream=None) -> None:
    """One whole line in one write: a Ctrl-C between a print's text and its newline would leave the
    interrupt message glued to this line."""
    stream = sys.stderr if stream is None else stream
    stream.write(line + "\n")
    stream.flush()

_STATE_FILE = ".sweep-progress.json"


def format_duration(seconds: float) -> str:
    """``42s``, ``3m05s``, ``1h02m``."""
    seconds = max(0, int(round(seconds)))
    if seconds < 60:
        return f"{seconds}s"
    if seconds < 3600:
        return f"{seconds // 60}m{seconds % 60:02d}s"
    return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m"


class RunProgress:
    """Progress of one run on stderr: in place on a terminal, else a line every ``every_s`` seconds. With a
    robot-time budget ``budget_s`` (``max_robot_time_s``) the run may end before ``total`` steps: the line
    shows the robot clock, and the time left counts from whichever of the two is further along."""

    _ERRORS = (("orient_err_deg", 1, 2, "deg"), ("loc_err_m", 1e3, 1, "mm"), ("pred_err_m", 1e3, 1, "mm"))

    def __init__(self, label: str, total: int, enabled: bool, every_s: float = 10.0, stream=None,
                 budget_s: float | None = None):  # fmt: skip
        self.label, self.total, self.every_s, self.budget_s = label, total, every_s, budget_s
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = enabled and self.stream.isatty()
        self.start = time.monotonic()
        self.last_line = self.start

    def _text(self, row: dict) -> str:
        errors = "  ".join(f"{key} {row[key] * scale:.{digits}f} {unit}" for key, scale, digits, unit in self._ERRORS
                           if row.get(key) is not None)  # fmt: skip
        elapsed = time.monotonic() - self.start
        step = row["step"]
        done, clock = step / self.total, ""
        if self.budget_s is not None and row.get("robot_time_s") is not None:
            done = max(done, row["robot_time_s"] / self.budget_s)
            clock = f", robot time {format_duration(row['robot_time_s'])}/{format_duration(self.budget_s)}"
        left = f", about {format_duration(elapsed / done * (1.0 - done))} left" if 0 < done < 1 else ""
        return f"{self.label}: step {step}/{self.total}  {errors}  ({format_duration(elapsed)}{clock}{left})"

    def show(self, row: dict) -> None:
        if not self.enabled:
            return
        if self.tty:
            self.stream.write(f"\r{self._text(row)}   ")
            self.stream.flush()
            return
        now = time.monotonic()
        if now - self.last_line >= self.every_s:
            self.last_line = now
            _say(self._text(row), self.stream)

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")


def count_sweep_jobs(hydra_cfg: DictConfig) -> int | None:
    """Number of jobs a basic-sweeper multirun will launch (preset params and command line), or None."""
    try:
        from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
        from hydra.core.override_parser.overrides_parser import OverridesParser

        params = hydra_cfg.sweeper.get("params") or {}
        arguments = [f"{key}={value}" for key, value in params.items()] + list(hydra_cfg.overrides.task)
        overrides = OverridesParser.create().parse_overrides(arguments)
        return sum(len(batch) for batch in BasicSweeper.split_arguments(overrides, None))
    except Exception:  # another sweeper, or a Hydra version with another internal API: no total
        return None


def _complete_jobs(sweep_dir: Path, folders: list | None = None) -> int:
    """Finished runs: of this sweep's own job folders where the launcher named them (``local``), else every
    run folder below the sweep's (which counts finished runs of other configs there too)."""
    if folders and all(folders):
        return sum((Path(folder) / COMPLETE_MARKER).is_file() for folder in folders)
    return sum(1 for _ in sweep_dir.rglob(COMPLETE_MARKER))


def note_sweep_jobs(sweep_dir, folders: list, n_finished: int) -> None:
    """The launcher's word on a sweep (called before any job starts): its jobs' folders, and how many
    held a finished run of their config and were skipped. Says so in one line; the progress lines after
    each job count those folders only."""
    path = Path(str(sweep_dir)) / _STATE_FILE
    try:
        state = json.loads(path.read_text())
    except (OSError, ValueError):
        return  # a sweep without the progress callback
    state.update(folders=[str(f) if f is not None else None for f in folders], already_complete=n_finished)
    path.write_text(json.dumps(state) + "\n")
    if n_finished:
        _say(f"sweep: {n_finished} of {len(folders)} jobs already finished: skipped, no worker started for them")


class SweepProgress(Callback):
    """Hydra callback: ``sweep: done/total jobs, elapsed, time left`` on stderr after every job."""

    def on_multirun_start(self, config: DictConfig, **kwargs) -> None:
        sweep_dir = Path(config.hydra.sweep.dir)
        sweep_dir.mkdir(parents=True, exist_ok=True)
        total = count_sweep_jobs(config.hydra)
        already = _complete_jobs(sweep_dir)  # until the launcher says which of them are this sweep's
        state = {"start": time.time(), "total": total, "already_complete": already}
        (sweep_dir / _STATE_FILE).write_text(json.dumps(state) + "\n")
        jobs = f"{total} jobs" if total is not None else "jobs"
        _say(f"sweep: {jobs} into {sweep_dir}")
        if re.search(r"\d{4}-\d{2}-\d{2}", str(sweep_dir)):  # Hydra's dated default: a rerun would start afresh
            _say(f"sweep: to resume it if interrupted, rerun the same command with hydra.sweep.dir={sweep_dir}")

    def on_job_end(self, config: DictConfig, job_return=None, **kwargs) -> None:
        if str(config.hydra.get("mode")) != "RunMode.MULTIRUN":
            return
        try:
            sweep_dir = Path(config.hydra.sweep.dir)
            state = json.loads((sweep_dir / _STATE_FILE).read_text())
        except (OSError, ValueError, KeyError, AttributeError):
            return  # a single run, or a sweep started without this callback
        done = _complete_jobs(sweep_dir, state.get("folders"))
        elapsed = time.time() - state["start"]
        total = state["total"]
        new = done - state["already_complete"]
        line = f"sweep: {done}/{total} jobs done" if total else f"sweep: {done} jobs done"
        line += f", {format_duration(elapsed)} elapsed"
        if total and 0 < new and done < total:
            line += f", about {format_duration(elapsed / new * (total - done))} left"
        _say(line)
