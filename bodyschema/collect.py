"""Collect a sweep into one tidy table per kind: ``bodyschema-collect SWEEP_DIR [...] [--out DIR]``.

The tables go to ``--out``, by default to ``SWEEP_DIR-collected`` beside the first sweep
directory, never into the committed ``results/`` unless ``--out`` names it (``make reproduce``
does, with ``--compact``: floats rounded to 6 significant digits, xz-compressed).

Every job directory below the sweep directories that holds a completion marker
contributes its ``metrics.csv``, ``joints.csv`` and ``summary.csv``; the sweep keys
(``experiment``, ``method`` and any other override of the job) become columns.
Cells are copied as text, so numbers keep their exact digits, and rows are sorted
by the keys, seed and step, so the same results always give the same bytes.
``timing.csv`` (one row per run: median and 90th-percentile select and update
times) is the one table that differs between reruns: it holds wall-clock times.
``platform.json`` lists what computed the runs (each run's ``complete.json`` platform: CPU, kernels,
library versions) with how many runs each computed; runs computed with more than one set of kernels or
library versions are named in a warning, since a rerun on one machine need not give every run's bytes
(see :mod:`bodyschema.numerics`).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import pandas as pd
import yaml

from bodyschema.results import PLATFORM_FILE, check_output_dir, read_marker, table_path, write_atomic, write_table
from bodyschema.runner import COMPLETE_MARKER

__all__ = ["collect", "default_out_dir", "job_dirs", "job_keys", "main", "platforms"]

TABLES = ("metrics", "joints", "summary")
_SKIP_KEYS = ("hydra.", "experiment", "method", "progress", "resume")
_RUN_LABELS = ("robot", "estimator", "selector", "noise", "init", "seed")  # from each run's summary.csv
#: the platform fields that decide a run's bytes (the CPU's model name does not; the kernels it ran do)
_DECISIVE = ("machine", "kernels", "python", "versions", "unrecorded")


def job_dirs(sweep_dir: Path) -> tuple[list[Path], list[Path]]:
    """(complete job directories, incomplete ones) below ``sweep_dir``, sorted by path — folders reached
    through symbolic links too (a sweep assembled from links to runs elsewhere), each real folder once."""
    complete, incomplete = [], []
    for metrics in sorted(_metrics_files(sweep_dir)):
        (complete if (metrics.parent / COMPLETE_MARKER).exists() else incomplete).append(metrics.parent)
    return complete, incomplete


def _metrics_files(root: Path) -> list[Path]:
    """Every ``metrics.csv`` below ``root``, following links to folders (``Path.rglob`` does not); a folder
    seen before is not entered again, so a link back up the tree ends the walk."""
    seen, found = set(), []
    for folder, subfolders, files in os.walk(root, followlinks=True):
        real = os.path.realpath(folder)
        if real in seen:
            subfolders[:] = []
            continue
        seen.add(real)
        if "metrics.csv" in files:
            found.append(Path(folder) / "metrics.csv")
    return found


def job_keys(job: Path) -> dict[str, str]:
    """Sweep keys of one job: the chosen experiment and method, and its other overrides."""
    keys = {"experiment": "", "method": ""}
    hydra_file = job / ".hydra" / "hydra.yaml"
    if hydra_file.exists():
        choices = yaml.safe_load(hydra_file.read_text())["hydra"]["runtime"]["choices"]
        keys["experiment"] = choices.get("experiment") or ""
        keys["method"] = choices.get("method") or ""
    overrides_file = job / ".hydra" / "overrides.yaml"
    if overrides_file.exists():
        for override in yaml.safe_load(overrides_file.read_text()) or []:
            key, _, value = override.lstrip("+~").partition("=")
            if not key.startswith(_SKIP_KEYS):
                keys[key.replace(".", "_").replace("/", "_")] = value
    return keys


def _numeric_sort_key(column: pd.Series) -> pd.Series:
    as_number = pd.to_numeric(column, errors="coerce")
    return as_number if as_number.notna().all() else column


def default_out_dir(sweep_dir: Path) -> Path:
    """``SWEEP_DIR-collected``, beside the sweep (outside it, so a later collect does not read it back)."""
    sweep_dir = Path(sweep_dir)
    return sweep_dir.parent / f"{sweep_dir.resolve().name}-collected"


def collect(sweep_dirs: list[Path], out_dir: Path, compact: bool = False) -> dict[str, Path]:
    """Write ``out_dir/{metrics,joints,summary,timing}.csv`` (``.csv.xz`` if ``compact``); returns their paths."""
    jobs: list[Path] = []
    incomplete: list[Path] = []
    for sweep in sweep_dirs:
        if not sweep.is_dir():
            raise ValueError(f"{sweep}: no such sweep directory")
        done, partial = job_dirs(sweep)
        jobs += done
        incomplete += partial
    if not jobs:
        raise ValueError(f"{', '.join(map(str, sweep_dirs))}: no complete run found")
    if incomplete:
        print(f"bodyschema-collect: {len(incomplete)} incomplete run(s) left out, e.g. {incomplete[0]}",
              file=sys.stderr)  # fmt: skip
    out_dir.mkdir(parents=True, exist_ok=True)
    keys_by_job = {job: job_keys(job) for job in jobs}
    labels_by_job = {job: pd.read_csv(job / "summary.csv", dtype=str, keep_default_na=False).iloc[0] for job in jobs}
    sweep_keys = list(dict.fromkeys(k for keys in keys_by_job.values() for k in keys))
    paths = {}
    for table in TABLES:
        frames = []
        for job in jobs:
            frame = pd.read_csv(job / f"{table}.csv", dtype=str, keep_default_na=False)
            labels = labels_by_job[job]
            extra = {k: keys_by_job[job].get(k, "") for k in sweep_keys if k not in frame.columns}
            extra.update({k: labels[k] for k in _RUN_LABELS if k not in frame.columns and k not in extra})
            frames.append(frame.assign(**extra)[list(extra) + list(frame.columns)])
        data = pd.concat(frames, ignore_index=True).fillna("")
        order = [c for c in sweep_keys + list(_RUN_LABELS) if c in data.columns and c != "seed"] + ["seed"]
        order += ["step"] if "step" in data.columns else []
        data = data.sort_values(order, key=_numeric_sort_key, kind="mergesort")  # stable: joints keep chain order
        paths[table] = write_table(data, out_dir, table, compact)
        if table == "summary":
            timing = _timing_table(jobs, data[order[:-1] if "step" in order else order])
            paths["timing"] = write_table(timing.astype(str), out_dir, "timing", compact)
    paths["platform"] = _write_platforms(jobs, out_dir)
    return paths


def platforms(jobs: list[Path]) -> list[dict]:
    """The distinct ``platform`` records of the jobs' completion markers, each with ``runs`` (its count),
    most runs first; runs finished before platforms were recorded count under ``{"unrecorded": true}``."""
    counts: dict[str, int] = {}
    for job in jobs:
        key = json.dumps(read_marker(job).get("platform") or {"unrecorded": True}, sort_keys=True)
        counts[key] = counts.get(key, 0) + 1
    return [{**json.loads(key), "runs": n} for key, n in sorted(counts.items(), key=lambda item: (-item[1], item[0]))]


def _write_platforms(jobs: list[Path], out_dir: Path) -> Path:
    """``out_dir/platform.json``; warns when the runs' kernels or library versions were not all the same."""
    found = platforms(jobs)
    decisive = {json.dumps({k: p.get(k) for k in _DECISIVE}, sort_keys=True) for p in found}
    if len(decisive) > 1:
        print(f"bodyschema-collect: warning: the {len(jobs)} runs were computed with {len(decisive)} different sets "
              f"of kernels or library versions (see {PLATFORM_FILE}): a rerun on one machine need not give every "
              "run's bytes", file=sys.stderr)  # fmt: skip
    path = out_dir / PLATFORM_FILE
    write_atomic(path, json.dumps(found, indent=1, sort_keys=True) + "\n")
    return path


def _timing_table(jobs: list[Path], keys: pd.DataFrame) -> pd.DataFrame:
    """Per-run timing statistics, in the row order of the summary table."""
    by_job = {}
    for job in jobs:
        t = pd.read_csv(job / "timing.csv")
        by_job[job] = {
            "median_select_time_s": t["select_time_s"].median(),
            "p90_select_time_s": t["select_time_s"].quantile(0.9),
            "median_update_time_s": t["update_time_s"].median(),
            "total_time_s": float((t["select_time_s"] + t["update_time_s"]).sum()),
        }
    stats = pd.DataFrame([by_job[job] for job in jobs], index=range(len(jobs)))
    return pd.concat([keys, stats.loc[keys.index]], axis=1)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="bodyschema-collect", description=__doc__.splitlines()[0])
    parser.add_argument("sweep_dirs", nargs="+", type=Path, metavar="SWEEP_DIR")
    parser.add_argument("--out", type=Path, default=None,
                        help="output folder (default: SWEEP_DIR-collected beside the first sweep directory)")  # fmt: skip
    parser.add_argument("--compact", action="store_true",
                        help="round floats to 6 significant digits and xz-compress (NAME.csv.xz), as in results/")  # fmt: skip
    args = parser.parse_args(argv)
    out = args.out or default_out_dir(args.sweep_dirs[0])
    try:
        check_output_dir(out, "--out")
        existing = [name for name in (*TABLES, "timing") if table_path(out, name) is not None]
        if existing:
            print(f"bodyschema-collect: replacing the tables in {out} ({', '.join(existing)})", file=sys.stderr)
        paths = collect(args.sweep_dirs, out, args.compact)
    except ValueError as exc:
        print(f"bodyschema-collect: error: {exc}", file=sys.stderr)
        sys.exit(2)
    for path in paths.values():
        print(path)


if __name__ == "__main__":
    main()
