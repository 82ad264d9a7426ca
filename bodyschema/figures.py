"""Figures from collected result tables — no simulation here, only pandas and matplotlib.

Every function takes tables as written by ``bodyschema-collect`` and returns a
matplotlib Figure; :func:`save` writes it as PNG and PDF. Methods keep the same
colour in every figure (:func:`method_colour`).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

__all__ = [
    "METRIC_LABELS", "method_colour", "convergence_figure", "joint_convergence_figure",
    "criteria_figure", "selection_time_figure", "converged_at_figure", "sensor_figure", "save",
    "joint_errors_figure", "band_range", "shared_range", "seed_phrase", "default_title",
]  # fmt: skip

METRIC_LABELS = {
    "orient_err_deg": "relative orientation error (deg)",
    "axis_err_deg": "absolute axis error (deg)",
    "loc_err_m": "axis location error (m)",
    "marker_err_m": "marker error (m)",
    "pred_err_m": "prediction error (m)",
    "trace_p": "trace of P",
}
PANELS = ("orient_err_deg", "loc_err_m", "pred_err_m")

# Fixed, strong and distinct colours for the methods of the presets (no two methods of one figure
# share a hue); any other method gets the next free one of the spare list, strong too.
_PALETTE = {
    "rls_random": "#1f77b4", "rls_direct": "#d62728", "hersch_random": "#2ca02c", "robust_random": "#008b8b",
    "robust_direct": "#ff7f0e", "rls_pool": "#9467bd", "rls_bayesopt": "#8c564b", "rls_direct_weighted": "#e377c2",
    "rls_direct_v_opt": "#6b8e23", "rls_direct_d_opt": "#000080", "robust_direct_v_opt": "#b8860b",
    "ukf_random": "#4d4d4d", "ukf_direct": "#4b0082", "batch_random": "#000000",
    "robust_direct_travel": "#c71585",
}  # fmt: skip
_SPARE = ["#e6194b", "#3cb44b", "#4363d8", "#f58231", "#911eb4", "#469990", "#9a6324", "#800000", "#808000",
          "#000075", "#f032e6", "#42d4f4"]  # fmt: skip
METHOD_LABELS = {
    "rls_random": "RLS, random", "rls_direct": "RLS, active (DIRECT-L)", "hersch_random": "gradient (Hersch)",
    "rls_pool": "RLS, active (pool)", "rls_bayesopt": "RLS, active (BO)", "rls_direct_weighted": "RLS, weighted A-opt",
    "rls_direct_v_opt": "RLS, V-opt", "rls_direct_d_opt": "RLS, D-opt", "ukf_random": "UKF, random",
    "ukf_direct": "UKF, active", "batch_random": "batch LM, random", "robust_random": "robust, random",
    "robust_direct": "robust, active (DIRECT-L)", "robust_direct_v_opt": "robust, V-opt",
    "robust_direct_travel": "robust, active per second of robot time",
}  # fmt: skip
#: the words of an estimator+selector label (``robust+direct``, ``rls_pool``) a legend spells out
_WORDS = {"rls": "RLS", "robust": "robust", "ukf": "UKF", "batch": "batch LM", "hersch": "gradient (Hersch)",
          "sgd": "SGD", "random": "random", "direct": "active (DIRECT-L)", "pool": "active (pool)",
          "bayesopt": "active (BO)"}  # fmt: skip


def method_colour(method: str, others: list[str] | None = None) -> str:
    """The colour of ``method``: fixed for known methods, else the next spare in sorted order."""
    if method in _PALETTE:
        return _PALETTE[method]
    unknown = sorted(m for m in (others or [method]) if m not in _PALETTE)
    return _SPARE[unknown.index(method) % len(_SPARE)] if method in unknown else _SPARE[0]


def _label(method: str) -> str:
    """A legend's name for a method or a run label: ``robust+direct`` reads "robust, active (DIRECT-L)"."""
    if method in METHOD_LABELS:
        return METHOD_LABELS[method]
    parts = method.split("+") if "+" in method else [method]
    words = [_WORDS.get(part, part) for part in parts]
    return ", ".join(words)


def seed_phrase(table: pd.DataFrame, by: str) -> str:
    """"over 20 seeds", "over 1 seed", or "over 20 seeds (RLS, active (BO): 5)" when groups differ."""
    counts = table.groupby(by)["seed"].nunique()
    most = int(counts.max())
    fewer = [f"{_label(str(g))}: {int(n)}" for g, n in counts.items() if n != most]
    phrase = f"over {most} seed{'s' if most != 1 else ''}"
    return f"{phrase} ({'; '.join(fewer)})" if fewer else phrase


def default_title(table: pd.DataFrame, fallback: str) -> str:
    """A title from the run labels every row shares (robot, noise, init, sensor), else ``fallback``."""
    shared = []
    for column, name in (("robot", ""), ("noise", "noise "), ("init", "init "), ("sensor", "sensor ")):
        if column in table.columns and table[column].nunique() == 1 and str(table[column].iloc[0]) not in ("", "nan"):
            shared.append(f"{name}{table[column].iloc[0]}")
    return ", ".join(shared) if shared else fallback


#: Columns that label a run, in the order ``by="auto"`` tries them.
_LABEL_COLUMNS = ("method", "robot", "estimator", "selector", "noise", "init", "sensor")


def group_column(table: pd.DataFrame, by: str = "auto") -> tuple[pd.DataFrame, str]:
    """(table, the column whose values get one line each).

    ``by="auto"`` takes ``method`` where the table has method names (a preset sweep); otherwise the
    run labels that differ between rows, joined (``rls+direct``), so that a plain ``seed=range(…)``
    sweep or a sweep over ``selector=`` plots sensibly; one group if nothing differs.
    """
    if by != "auto":
        if by not in table.columns:
            raise ValueError(f"table has no column '{by}' to group by; columns: {', '.join(table.columns)}")
        return table, by
    def filled(column: str) -> bool:
        return column in table.columns and table[column].notna().any() and (table[column].astype(str) != "").any()

    if filled("method"):
        return table, "method"
    varying = [c for c in _LABEL_COLUMNS[1:] if filled(c) and table[c].nunique() > 1]
    keys = varying or [c for c in ("estimator", "selector") if filled(c)]
    if not keys:
        return table.assign(run="all runs"), "run"
    label = table[keys].astype(str).agg("+".join, axis=1)
    return table.assign(run=label), "run"


def band_range(table: pd.DataFrame, metric: str, by: str = "auto") -> tuple[float, float] | None:
    """(lowest lower quartile, highest upper quartile) of ``metric`` over every group and step — what
    :func:`_band` draws — or None; figures that show the same panel share it (``ylims``)."""
    table, by = group_column(table, by)
    if metric not in table.columns:
        return None
    stats = table.dropna(subset=[metric]).groupby([by, "step"])[metric].quantile([0.25, 0.75]).unstack()
    if stats.empty:
        return None
    return float(stats[0.25].min()), float(stats[0.75].max())


def shared_range(ranges: list[tuple[float, float] | None]) -> tuple[float, float] | None:
    """One range that holds every one of ``ranges`` (None where there is none)."""
    ranges = [r for r in ranges if r is not None]
    return (min(r[0] for r in ranges), max(r[1] for r in ranges)) if ranges else None


def _band(ax, table: pd.DataFrame, metric: str, by: str, ylim: tuple[float, float] | None = None,
          groups: list[str] | None = None) -> None:
    """Median line and inter-quartile band over seeds, one per group (``ylim``: a range shared with
    other figures, log-scaled when it spans decades; ``groups``: every panel's, so that a group keeps
    its colour where another panel lacks some)."""
    groups = sorted(table[by].astype(str).unique()) if groups is None else groups
    for group in groups:
        rows = table[table[by].astype(str) == group].dropna(subset=[metric])
        if rows.empty:  # e.g. no orientation error on recorded data
            continue
        stats = rows.groupby("step")[metric].quantile([0.25, 0.5, 0.75]).unstack()
        colour = method_colour(group, groups)
        ax.plot(stats.index, stats[0.5], color=colour, lw=1.6, label=_label(group))
        ax.fill_between(stats.index, stats[0.25], stats[0.75], color=colour, alpha=0.2, lw=0)
    values = table[metric].to_numpy(dtype=float) if ylim is None else np.array(ylim, dtype=float)
    positive = values[np.isfinite(values) & (values > 0)]
    log = bool(positive.size and positive.max() / max(positive.min(), 1e-300) > 30)  # spans decades
    if log:
        ax.set_yscale("log")
    if ylim is not None:
        low, high = ylim
        ax.set_ylim((low / 1.3, high * 1.3) if log and low > 0 else (min(0.0, low), high * 1.05))
    ax.set_xlabel("observations")
    ax.set_ylabel(METRIC_LABELS.get(metric, metric))
    ax.grid(True, which="major", alpha=0.3)


def convergence_figure(metrics: pd.DataFrame, title: str, by: str = "auto", panels: tuple[str, ...] = PANELS,
                       ylims: dict[str, tuple[float, float]] | None = None) -> plt.Figure:  # fmt: skip
    """The paper's Figs. 3-5: one panel per metric against observations, median and IQR per method
    (or per ``by`` column; see :func:`group_column`); ``ylims`` per metric: scales shared with other figures."""
    metrics, by = group_column(metrics, by)
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 3.8), squeeze=False)
    for ax, metric, letter in zip(axes[0], panels, "abcdefgh"):
        if metric not in metrics.columns:
            raise ValueError(f"table has no column '{metric}'")
        _band(ax, metrics, metric, by, (ylims or {}).get(metric))
        ax.set_title(f"({letter}) {METRIC_LABELS.get(metric, metric)}", fontsize=10)
    return _finish_bands(fig, axes, metrics, by, title)


def _finish_bands(fig, axes, table: pd.DataFrame, by: str, title: str) -> plt.Figure:
    """A band figure's shared legend below and its title with the seed count."""
    found = {}  # every panel's groups, in the order first seen
    for ax in np.ravel(axes):
        for handle, label in zip(*ax.get_legend_handles_labels()):
            found.setdefault(label, handle)
    handles, labels = list(found.values()), list(found)
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 4), frameon=False, fontsize=9)
    fig.suptitle(f"{title} — median and inter-quartile range {seed_phrase(table, by)}", fontsize=11)
    fig.tight_layout(rect=(0, 0.08, 1, 0.95))
    return fig


def joint_convergence_figure(joints: pd.DataFrame, true_axes: np.ndarray, true_points: np.ndarray,
                             joint_names: list[str], title: str) -> plt.Figure:  # fmt: skip
    """The paper's Fig. 6: per joint, the learned axis point (top) and direction (bottom) of one run.

    A point on an axis is only defined up to sliding along it, so the asterisk marks the point of
    the *true* axis nearest to the final learned point; directions are compared directly.
    """
    n = len(joint_names)
    fig, axes = plt.subplots(2, n, figsize=(3.3 * n, 5.6), squeeze=False, sharex=True)
    colours = ("#1f77b4", "#d62728", "#2ca02c")
    for j, name in enumerate(joint_names):
        rows = joints[joints["joint"] == name].sort_values("step", kind="mergesort")
        steps = rows["step"].to_numpy()
        final_point = rows[["point_x", "point_y", "point_z"]].to_numpy(dtype=float)[-1]
        w = true_axes[j] / np.linalg.norm(true_axes[j])
        true_point = true_points[j] + w * ((final_point - true_points[j]) @ w)
        for k, (axis_name, colour) in enumerate(zip("xyz", colours)):
            axes[0][j].plot(steps, rows[f"point_{axis_name}"], color=colour, lw=1.2, label=axis_name)
            axes[0][j].plot(steps[-1], true_point[k], "*", color=colour, ms=11, mec="k", mew=0.5)
            axes[1][j].plot(steps, rows[f"axis_{axis_name}"], color=colour, lw=1.2, label=axis_name)
            axes[1][j].plot(steps[-1], w[k], "*", color=colour, ms=11, mec="k", mew=0.5)
        axes[0][j].set_title(f"joint {j + 1}: {name}", fontsize=9)
        axes[1][j].set_xlabel("observations")
        axes[1][j].set_ylim(-1.1, 1.1)
        for ax in axes[:, j]:
            ax.grid(True, alpha=0.3)
    axes[0][0].set_ylabel("axis point (m)")
    axes[1][0].set_ylabel("axis direction (unit)")
    axes[0][0].legend(loc="best", fontsize=8, title="coordinate", title_fontsize=8)
    fig.suptitle(f"{title} — true values as asterisks", fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return fig


def criteria_figure(metrics: pd.DataFrame, title: str,
                    panels: tuple[str, ...] = ("orient_err_deg", "pred_err_m")) -> plt.Figure:  # fmt: skip
    """Design criteria side by side: one row per robot, one column per metric."""
    robots_ = sorted(metrics["robot"].unique())
    fig, axes = plt.subplots(len(robots_), len(panels), figsize=(5.0 * len(panels), 3.4 * len(robots_)),
                             squeeze=False)  # fmt: skip
    for r, robot in enumerate(robots_):
        for c, metric in enumerate(panels):
            _band(axes[r][c], metrics[metrics["robot"] == robot], metric, "method")
            axes[r][c].set_title(f"{robot}: {METRIC_LABELS.get(metric, metric)}", fontsize=10)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 3), frameon=False, fontsize=9)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout(rect=(0, 0.1 if len(labels) > 3 else 0.06, 1, 0.95))
    return fig


def selection_time_figure(timing: pd.DataFrame, n_joints: dict[str, int]) -> plt.Figure:
    """Median selection time per step against the number of joints, one line per selector."""
    fig, ax = plt.subplots(figsize=(5.2, 3.8))
    data = timing.assign(n_joints=timing["robot"].map(n_joints))
    for selector, rows in sorted(data.groupby("selector")):
        stats = rows.groupby("n_joints")["median_select_time_s"].median()
        ax.plot(stats.index, stats.to_numpy() * 1e3, "o-", label=selector)
    ax.axhline(300, color="k", ls=":", lw=1)
    ax.annotate("paper, 12 joints: ~0.3 s", (ax.get_xlim()[0], 300), xytext=(2, 4), textcoords="offset points",
                fontsize=8)  # fmt: skip
    ax.set_yscale("log")
    ax.set_xlabel("number of joints")
    ax.set_ylabel("median selection time per step (ms)")
    ax.set_xticks(sorted(data["n_joints"].dropna().unique()))
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, title="selector", title_fontsize=8)
    fig.tight_layout()
    return fig


def converged_at_figure(summary: pd.DataFrame, columns: tuple[str, ...], title: str,
                        ylim: tuple[float, float] | None = None) -> plt.Figure:  # fmt: skip
    """Box plots of converged-at per method (runs that never converged are counted in the label), on a
    log scale, so that a median of 30 and one of 1300 are both readable; ``ylim`` shared with other
    figures."""
    fig, axes = plt.subplots(1, len(columns), figsize=(4.8 * len(columns), 3.8), squeeze=False)
    methods = sorted(summary["method"].astype(str).unique())
    for ax, column in zip(axes[0], columns):
        data, labels = [], []
        for method in methods:
            values = pd.to_numeric(summary.loc[summary["method"] == method, column], errors="coerce")
            data.append(values.dropna().to_numpy())
            never = int(values.isna().sum())
            labels.append(f"{_label(method)}\n({never} never)" if never else _label(method))
        parts = ax.boxplot([d if d.size else [np.nan] for d in data], patch_artist=True, widths=0.6)
        for patch, method in zip(parts["boxes"], methods):
            patch.set_facecolor(method_colour(method, methods))
            patch.set_alpha(0.5)
        ax.set_xticks(range(1, len(methods) + 1), labels, fontsize=8, rotation=20, ha="right")
        ax.set_yscale("log")
        if ylim is not None:
            ax.set_ylim(ylim[0] / 1.3, ylim[1] * 1.3)
        ax.set_ylabel("observations to converge")
        ax.set_title(column.replace("converged_at_", "converged: "), fontsize=10)
        ax.grid(True, axis="y", which="both", alpha=0.3)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    return fig


JOINT_PANELS = ("axis_err_deg", "loc_err_m")


def joint_errors_figure(joints: pd.DataFrame, title: str, by: str = "auto") -> plt.Figure:
    """Per-joint errors from a ``joints.csv`` (a run's or a collected one): one panel per metric and
    group, a line per joint (the median over seeds)."""
    joints, by = group_column(joints, by)
    groups = sorted(joints[by].astype(str).unique())
    names = list(dict.fromkeys(joints["joint"]))
    fig, axes = plt.subplots(len(groups), len(JOINT_PANELS), figsize=(5.0 * len(JOINT_PANELS), 3.4 * len(groups)),
                             squeeze=False)  # fmt: skip
    for r, group in enumerate(groups):
        rows = joints[joints[by].astype(str) == group]
        for c, metric in enumerate(JOINT_PANELS):
            ax = axes[r][c]
            for j, name in enumerate(names):
                median = rows[rows["joint"] == name].dropna(subset=[metric]).groupby("step")[metric].median()
                if not median.empty:
                    ax.plot(median.index, median.to_numpy(), color=_SPARE[j % len(_SPARE)], lw=1.4, label=name)
            values = rows[metric].to_numpy(dtype=float)
            positive = values[np.isfinite(values) & (values > 0)]
            if positive.size and positive.max() / positive.min() > 30:
                ax.set_yscale("log")
            ax.set_title(f"{_label(group)}: {METRIC_LABELS.get(metric, metric)}" if len(groups) > 1 else
                         METRIC_LABELS.get(metric, metric), fontsize=10)  # fmt: skip
            ax.set_xlabel("observations")
            ax.grid(True, which="major", alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    if not handles:
        raise ValueError("the joints table has no per-joint errors (recorded data have no ground truth)")
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 6), frameon=False, fontsize=8)
    fig.suptitle(f"{title} — per joint, median {seed_phrase(joints, by)}", fontsize=11)
    fig.tight_layout(rect=(0, 0.1 if len(labels) > 6 else 0.07, 1, 0.94))
    return fig


#: experiment=whole_body: each setup's gauge-free held-out metric (column, scale, unit, label)
WHOLE_BODY_METRICS = {
    "dual_arm": ("pred_err_m", 1e3, "mm", "held-out hand error"),
    "humanoid": ("pred_err_px", 1.0, "px", "held-out reprojection error"),
    "icub_upper": ("pred_err_cam_m", 1e3, "mm", "held-out error, head camera frame"),
}


def whole_body_figure(metrics: pd.DataFrame, panels: dict[str, tuple[str, float, str, str]], title: str) -> plt.Figure:
    """experiment=whole_body: one panel per setup (``panels``: setup -> (column, scale, unit, label)), its
    gauge-free held-out error against observations, median and IQR per selector."""
    present = [k for k in panels if k in set(metrics["setup"])]
    fig, axes = plt.subplots(1, len(present), figsize=(4.8 * len(present), 3.9), squeeze=False)
    for ax, setup, letter in zip(axes[0], present, "abcdefgh"):
        column, scale, unit, label = panels[setup]
        rows = metrics[metrics["setup"] == setup].assign(**{column: lambda t: t[column] * scale})
        _band(ax, rows, column, "selector")
        ax.set_ylabel(f"{label} ({unit})", fontsize=8)
        ax.set_title(f"({letter}) {setup} ({rows['robot'].iloc[0]})", fontsize=10)
    return _finish_bands(fig, axes, metrics, "selector", title)


#: experiment=compliance: the setups, in panel order
COMPLIANCE_SETUPS = ("bending_dual_arm", "bending_arm12")


def compliance_figure(metrics: pd.DataFrame, title: str) -> plt.Figure:
    """experiment=compliance: one panel per bending setup, the held-out error (mm) against observations,
    median and IQR per learner model (rigid, joint, joint + lateral, the compliance known) and selector."""
    known = metrics["compliance_known"].astype(str).str.lower() == "true" if "compliance_known" in metrics \
        else pd.Series(False, index=metrics.index)  # fmt: skip
    model = metrics["compliance"].astype(str).map({"none": "rigid", "joint": "joint", "lateral": "joint & lateral"})
    model = model.where(~known, "known")
    table = metrics.assign(model=model + ", " + metrics["selector"].astype(str), pred_err_mm=metrics["pred_err_m"] * 1e3)
    present = [s for s in COMPLIANCE_SETUPS if s in set(table["setup"])]
    groups = sorted(table["model"].unique())
    fig, axes = plt.subplots(1, len(present), figsize=(5.6 * len(present), 4.2), squeeze=False)
    for ax, setup, letter in zip(axes[0], present, "abcd"):
        rows = table[table["setup"] == setup]
        _band(ax, rows, "pred_err_mm", "model", groups=groups)
        ax.set_ylabel("held-out error (mm)", fontsize=8)
        seeds = rows.groupby("model")["seed"].nunique()
        count = f"{seeds.min()}" if seeds.min() == seeds.max() else f"{seeds.min()}–{seeds.max()}"
        ax.set_title(f"({letter}) {setup}, {count} seeds", fontsize=10)
    fig = _finish_bands(fig, axes, table, "model", title)
    fig.suptitle(f"{title} — median and inter-quartile range over seeds", fontsize=11)
    return fig


def over_robot_time(rows: pd.DataFrame, column: str, grid_s: np.ndarray) -> pd.DataFrame:
    """Per seed, ``column`` against the run's clock ``robot_time_s``, read at the times ``grid_s`` (s) as the
    error the estimate had then (the last evaluated step at or before each time; NaN past a run's end):
    a table (len(grid_s), seeds)."""
    out = {}
    for seed, run in rows.sort_values("step").groupby("seed"):
        times, values = run["robot_time_s"].to_numpy(float), run[column].to_numpy(float)
        at = np.searchsorted(times, grid_s, side="right") - 1
        out[seed] = np.where((at >= 0) & (grid_s <= times[-1]), values[np.clip(at, 0, None)], np.nan)
    return pd.DataFrame(out, index=grid_s)


def _log_panel(ax, xlabel: str, column: str, title: str, title_size: int) -> None:
    """A curves panel's dressing: log errors, the metric's label, a light grid, the title, a small legend."""
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(METRIC_LABELS.get(column, column))
    ax.grid(True, which="major", alpha=0.3)
    ax.set_title(title, fontsize=title_size)
    ax.legend(fontsize=title_size - 2)


def robot_time_figure(metrics: pd.DataFrame, title: str, column: str = "orient_err_deg") -> plt.Figure:
    """experiment=robot_time: one panel per robot, ``column`` against the robot's time (minutes), median and
    inter-quartile range over seeds per method, up to the time every run of the panel has reached."""
    robots_present = sorted(metrics["robot"].unique())
    methods = sorted(metrics["method"].unique())
    fig, axes = plt.subplots(1, len(robots_present), figsize=(5.6 * len(robots_present), 4.2), squeeze=False)
    for ax, robot, letter in zip(axes[0], robots_present, "abcd"):
        rows = metrics[metrics["robot"] == robot]
        end_s = rows.groupby(["method", "seed"])["robot_time_s"].max().min()
        grid = np.linspace(0.0, end_s, 200)
        for method in methods:
            table = over_robot_time(rows[rows["method"] == method], column, grid)
            if table.empty:
                continue
            q = table.quantile([0.25, 0.5, 0.75], axis=1).T
            colour = method_colour(method, methods)
            ax.plot(grid / 60, q[0.5], color=colour, lw=1.6, label=_label(method))
            ax.fill_between(grid / 60, q[0.25], q[0.75], color=colour, alpha=0.2, lw=0)
        _log_panel(ax, "robot time (min): moves, settling, measurements", column,
                   f"({letter}) {robot}, {rows['seed'].nunique()} seeds", 10)
    fig.suptitle(f"{title} — median and inter-quartile range over seeds", fontsize=11)
    fig.tight_layout()
    return fig


def rendered_figure(metrics: pd.DataFrame, image: np.ndarray | None, title: str) -> plt.Figure:
    """experiment=rendered: a rendered camera image with its detection (``image``, RGB, or None), then the
    median orientation and held-out prediction errors against observations per method, learned from the
    rendered images (solid) and from the exact projected pixels with 1 px noise (dashed)."""
    panels = 3 if image is not None else 2
    fig, axes = plt.subplots(1, panels, figsize=(5.0 * panels, 4.0), squeeze=False)
    axes = list(axes[0])
    if image is not None:
        axes[0].imshow(image)
        axes[0].set_axis_off()
        axes[0].set_title("(a) camera 1, rendered; the marker found (green) and its centre (red)", fontsize=9)
    methods = sorted(metrics["method"].unique())
    for ax, column, letter in zip(axes[-2:], ("orient_err_deg", "pred_err_m"), "bc" if image is not None else "ab"):
        for (world, method), rows in sorted(metrics.groupby(["world", "method"])):
            median = rows.groupby("step")[column].median()
            ax.plot(median.index, median.to_numpy(), color=method_colour(method, methods),
                    ls="-" if world == "pybullet" else "--", lw=1.5,
                    label=f"{_label(method)}, {'rendered images' if world == 'pybullet' else 'exact pixels + 1 px'}")  # fmt: skip
        _log_panel(ax, "steps (a proposal whose marker is not found passes without an observation)", column,
                   f"({letter}) median over {metrics['seed'].nunique()} seeds", 9)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return fig


def sensor_figure(table: pd.DataFrame, title: str) -> plt.Figure:
    """The sensor comparisons of ``scripts/measure_sensors.py`` (one row per run, a ``comparison``
    column): final orientation error per stereo variant, the wrist axes' errors with poses and points,
    and held-out errors of the recorded poses (robust learner against batch MAP)."""
    panels = [c for c in ("stereo", "pose", "recorded") if c in set(table["comparison"])]
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 4.2), squeeze=False)
    for ax, comparison in zip(axes[0], panels):
        rows = table[(table["comparison"] == comparison) & table["final_orient_err_deg"].notna()] \
            if comparison != "recorded" else table[table["comparison"] == comparison]  # fmt: skip
        labels = list(dict.fromkeys(rows["label"]))
        if comparison == "stereo":
            data = [rows.loc[rows["label"] == lab, "final_orient_err_deg"] for lab in labels]
            ax.boxplot(data, showfliers=True)
            ax.set_xticks(range(1, len(labels) + 1), [lab.replace(", ", "\n").replace(" ", "\n", 1) for lab in labels],
                          fontsize=7)
            ax.set_yscale("log")
            ax.set_ylabel("final relative orientation error (deg)")
            ax.set_title("stereo head: pixels vs triangulated (300 obs.)", fontsize=9)
        elif comparison == "pose":
            joints = [c for c in rows.columns if c in ("axis_err_deg_forearm_rotation", "axis_err_deg_wrist_flexion")]
            data, names = [], []
            for lab in labels:
                for joint in joints:
                    data.append(rows.loc[rows["label"] == lab, joint])
                    names.append(f"{lab}\n{joint.removeprefix('axis_err_deg_')}")
            ax.boxplot(data)
            ax.set_xticks(range(1, len(names) + 1), names, fontsize=7)
            ax.set_yscale("log")
            ax.set_ylabel("final axis error (deg)")
            ax.set_title("wrist joints: full pose vs point (1 cm, 1°)", fontsize=9)
        else:
            medians = rows.groupby("label", sort=False)[["pred_err_m", "pred_orient_err_deg"]].median()
            x = np.arange(len(medians))
            ax.bar(x - 0.2, medians["pred_err_m"] * 1e3, 0.4, label="position (mm)")
            ax.bar(x + 0.2, medians["pred_orient_err_deg"], 0.4, label="orientation (deg)")
            ax.set_xticks(x, medians.index)
            ax.legend(fontsize=8)
            ax.set_title("recorded poses, 50 rows: held-out error (median)", fontsize=9)
        ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def save(fig: plt.Figure, path_stem: str | Path) -> list[Path]:
    """Write ``path_stem``.png (150 dpi) and .pdf, without timestamps; returns both paths."""
    stem = Path(path_stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = [stem.with_suffix(".png"), stem.with_suffix(".pdf")]
    # No timestamps in the files, so that `make figures` on the same tables gives the same bytes.
    fig.savefig(paths[0], dpi=150, metadata={"Software": None})
    fig.savefig(paths[1], metadata={"CreationDate": None, "Producer": None, "Creator": None})
    plt.close(fig)
    return paths
