"""Plotting commands: ``bodyschema-plot`` for any collected table, and every figure of ``results/``.

``bodyschema-plot RESULTS_CSV [--metric M ...] [--by COLUMN] [--out STEM]`` draws the
convergence figure of a user's own sweep; ``build_all(results_dir)`` (``make figures``)
rebuilds the paper's figures and the new ones from the committed tables.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

from bodyschema import figures, robots
from bodyschema.results import check_output_file, read_table

__all__ = ["build_all", "main"]

PAPER_FIGURES = {
    "fig3_baltazar": "Fig. 3: simulated 6-joint Baltazar",
    "fig4_arm12": "Fig. 4: simulated 12-joint arm",
    "fig5_real": "Fig. 5: baltazar4, real-robot setting",
    "doubled_init": "baltazar4, real setting, doubled initial error (90°, 0.8 m)",
}


#: The presets whose tables ``make figures`` reads; any other folder under results/ is ignored.
KNOWN_PRESETS = (*PAPER_FIGURES, "criteria", "criteria_bayesopt")


def sensor_tables(results_dir: str | Path) -> pd.DataFrame | None:
    """Every table of ``scripts/measure_sensors.py`` under ``results_dir/sensors`` in one, or None."""
    tables = [read_table(Path(results_dir) / "sensors", name) for name in ("stereo", "pose", "recorded", "cost")]
    tables = [t for t in tables if t is not None]
    return pd.concat(tables, ignore_index=True) if tables else None


def build_all(results_dir: str | Path, commands: dict[str, str] | None = None, verbose: bool = False,
              draw: bool = True) -> list[Path]:  # fmt: skip
    """Every figure that the tables in ``results_dir`` support, into ``results_dir/figures``.

    ``commands``, if given, receives figure stem -> the command that regenerates it (for the report);
    ``verbose`` says each figure on stderr as it is written; ``draw=False`` only lists the figures (into
    ``commands``; nothing is drawn or written, the report's text needs no more).
    """
    results_dir = Path(results_dir)
    out = results_dir / "figures"
    written: list[Path] = []

    def emit(stem: str, command: str, make_figure, *args, **kwargs) -> None:
        if draw:
            written.extend(figures.save(make_figure(*args, **kwargs), out / stem))
            if verbose:
                print(f"  figure {out / stem}.png", file=sys.stderr, flush=True)
        if commands is not None:
            commands[stem] = command

    # the same panel has the same scale in every paper figure, so that they compare at a glance
    tables = {preset: read_table(results_dir / preset, "metrics") for preset in PAPER_FIGURES}
    tables = {preset: table for preset, table in tables.items() if table is not None}
    ylims = {metric: figures.shared_range([figures.band_range(t, metric) for t in tables.values()])
             for metric in figures.PANELS}  # fmt: skip
    converged = ("converged_at_orient", "converged_at_loc")
    summaries = {preset: read_table(results_dir / preset, "summary") for preset in tables}
    counts = [pd.to_numeric(t[c], errors="coerce") for t in summaries.values() if t is not None for c in converged]
    counts = pd.concat(counts).dropna() if counts else pd.Series(dtype=float)
    counts = counts[counts > 0]
    converged_lim = (float(counts.min()), float(counts.max())) if len(counts) else None
    for preset, metrics in tables.items():
        title = PAPER_FIGURES[preset]
        emit(preset, f"bodyschema-plot {results_dir / preset / 'metrics.csv.xz'} --out {out / preset}",
             figures.convergence_figure, metrics, title, ylims=ylims)  # fmt: skip
        if summaries[preset] is not None:
            emit(f"{preset}_converged", "make figures", figures.converged_at_figure, summaries[preset], converged,
                 f"{title}: observations to converge", converged_lim)  # fmt: skip

    joints = read_table(results_dir / "fig5_real", "joints")
    if joints is not None:
        run = joints[(joints["method"] == "rls_direct") & (joints["seed"] == 0)]
        if not run.empty:
            truth = robots.load("baltazar4")
            emit("fig6_joints", "make figures", figures.joint_convergence_figure, run, truth.chain.axes,
                 truth.chain.points, list(truth.joint_names),
                 "Fig. 6: joint convergence, one active run of fig5_real (seed 0)")  # fmt: skip

    whole_body = read_table(results_dir / "whole_body", "metrics")
    if whole_body is not None:
        emit("whole_body", f"bodyschema-plot {results_dir / 'whole_body' / 'metrics.csv.xz'} --by selector",
             figures.whole_body_figure, whole_body, figures.WHOLE_BODY_METRICS,
             "The whole body (experiment=whole_body)")  # fmt: skip

    compliance = read_table(results_dir / "compliance", "metrics")
    if compliance is not None:
        emit("compliance", f"bodyschema-plot {results_dir / 'compliance' / 'metrics.csv.xz'} --by compliance",
             figures.compliance_figure, compliance, "A body that bends (experiment=compliance)")  # fmt: skip

    robot_time = read_table(results_dir / "robot_time", "metrics")
    if robot_time is not None:
        emit("robot_time", "make figures", figures.robot_time_figure, robot_time,
             "Error against robot time (experiment=robot_time)")  # fmt: skip

    rendered = read_table(results_dir / "rendered", "metrics")
    if rendered is not None and "world" in rendered:
        example = results_dir / "rendered" / "example.png"
        image = figures.plt.imread(example) if example.is_file() else None
        emit("rendered", "make figures", figures.rendered_figure, rendered, image,
             "Learning from rendered images (experiment=rendered)")  # fmt: skip

    sensors = sensor_tables(results_dir)
    if sensors is not None:
        emit("sensors", "make figures", figures.sensor_figure, sensors,
             "Sensors (seeds 200-219; scripts/measure_sensors.py)")  # fmt: skip

    criteria = [read_table(results_dir / name, "metrics") for name in ("criteria", "criteria_bayesopt")]
    if criteria[0] is not None:
        table = pd.concat([c for c in criteria if c is not None], ignore_index=True)
        emit("criteria", "make figures", figures.criteria_figure, table,
             "Design criteria and search methods (RLS, sim noise, 300 observations)")  # fmt: skip

    timing_tables = [t for t in (read_table(results_dir / preset, "timing") for preset in KNOWN_PRESETS) if t is not None]
    if timing_tables:
        timing = pd.concat(timing_tables, ignore_index=True)
        n_joints = {name: robots.load(name).n_joints for name in timing["robot"].unique() if name in robots.BUILTIN}
        emit("selection_time", "make figures", figures.selection_time_figure, timing[timing["robot"].isin(n_joints)],
             n_joints)  # fmt: skip
    return written


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="bodyschema-plot", description="Convergence figure of a collected table.")
    parser.add_argument("table", type=Path, metavar="RESULTS_CSV",
                        help="a metrics.csv (a run's or collected), or a joints.csv for per-joint errors")
    parser.add_argument("--metric", action="append", default=None,
                        help=f"a numeric column of the table to plot (repeatable; default {' '.join(figures.PANELS)}; "
                             "also trace_p, measurement_var_m2, n_resolves, and on recorded data pred_median_m, "
                             "pred_max_m, train_residual_m)")  # fmt: skip
    parser.add_argument("--by", default="auto",
                        help="column whose values get one line each (default: method, or the run labels that differ)")  # fmt: skip
    parser.add_argument("--out", type=Path, default=None, help="output path without suffix (default: beside the table)")
    parser.add_argument("--title", default=None)
    args = parser.parse_args(argv)
    try:
        try:
            table = pd.read_csv(args.table)
        except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
            raise ValueError(f"{args.table}: cannot read table ({exc})") from None
        for column in ("step", "seed") if "joint" not in table.columns else ("step", "joint"):
            if column not in table.columns:
                raise ValueError(f"{args.table}: missing column '{column}'")
        labelled = table
        sibling = args.table.with_name("metrics.csv")
        if "robot" not in table.columns and sibling.is_file():  # a run's joints.csv: the labels are beside it
            labelled = pd.read_csv(sibling)
        title = args.title or figures.default_title(labelled, args.table.parent.name)
        stem = args.out or args.table.with_name(args.table.name.split(".")[0] + "_plot")
        if "joint" in table.columns:  # a joints.csv: per-joint errors
            check_output_file(stem, "--out")
            if "seed" not in table.columns:
                table = table.assign(seed=0)
            for path in figures.save(figures.joint_errors_figure(table, title, by=args.by), stem):
                print(path)
            return
        panels = tuple(args.metric or figures.PANELS)
        unknown = [m for m in panels if m not in table.columns or not pd.api.types.is_numeric_dtype(table[m])]
        if unknown:
            numeric = [c for c in table.columns if pd.api.types.is_numeric_dtype(table[c]) and c not in ("step", "seed")
                       and table[c].notna().any()]  # fmt: skip
            raise ValueError(f"--metric {unknown[0]}: not a numeric column of {args.table}; it has "
                             f"{', '.join(numeric)}")  # fmt: skip
        check_output_file(stem, "--out")
        fig = figures.convergence_figure(table, title, by=args.by, panels=panels)
    except ValueError as exc:
        print(f"bodyschema-plot: error: {exc}", file=sys.stderr)
        sys.exit(2)
    for path in figures.save(fig, stem):
        print(path)


def figures_main() -> None:
    """``make figures``: rebuild every figure under results/figures."""
    results = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("results")
    print(f"make figures: every figure from the tables in {results}/ (about 10 s)", file=sys.stderr, flush=True)
    for path in build_all(results):
        print(path)


if __name__ == "__main__":
    main()
