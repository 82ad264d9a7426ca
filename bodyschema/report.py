"""The reproduction report: every claim of the paper beside our measurement (``make report``).

All numbers are computed from the collected tables in ``results/`` (summary, timing and joints);
nothing is typed by hand except the paper's own numbers and the rule that decides whether a
claim holds. A run *converged* when both its orientation and its location error stayed below the
preset's thresholds to the end (``max`` of ``converged_at_orient`` and ``converged_at_loc``).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from bodyschema.results import read_table

__all__ = ["Claim", "converged_steps", "evaluate_claims", "render", "main"]


@dataclass
class Claim:
    claim: str
    paper: str
    ours: str
    holds: str  # "yes" / "no" / "n/a"
    rule: str
    note: str = ""


def converged_steps(summary: pd.DataFrame) -> pd.Series:
    """Observations to converge per run (orientation and location); NaN if never."""
    orient = pd.to_numeric(summary["converged_at_orient"], errors="coerce")
    loc = pd.to_numeric(summary["converged_at_loc"], errors="coerce")
    return pd.concat([orient, loc], axis=1).max(axis=1, skipna=False)


def _median_iqr(values: pd.Series) -> str:
    """'median [q1, q3] (k of n never)' of a converged-at series, never-converged counted as ∞."""
    n = len(values)
    never = int(values.isna().sum())
    filled = values.fillna(np.inf)
    q1, med, q3 = (float(np.quantile(filled, q, method="lower")) for q in (0.25, 0.5, 0.75))

    def fmt(x: float) -> str:
        return "never" if np.isinf(x) else f"{x:.0f}"

    text = f"{fmt(med)} [{fmt(q1)}, {fmt(q3)}]"
    return text + (f", {never} of {n} runs never" if never else f", all {n} runs converged")


def _median_converged(values: pd.Series) -> float:
    return float(np.quantile(values.fillna(np.inf), 0.5, method="lower"))


def _load(results: Path, preset: str, table: str) -> pd.DataFrame | None:
    return read_table(results / preset, table)


def _convergence_claim(results, preset, method, claim, paper, kind, number, note_if_not="") -> Claim:
    summary = _load(results, preset, "summary")
    if summary is None or method not in set(summary["method"]):
        return Claim(claim, paper, "no results", "n/a", "")
    steps = converged_steps(summary[summary["method"] == method])
    med = _median_converged(steps)
    if kind == "about":
        ok = number / 2 <= med <= number * 2
        rule = f"median within {number / 2:.0f}–{number * 2:.0f} (a factor of 2 of 'about {number}')"
    elif kind == "below":
        ok = med < number
        rule = f"median < {number}"
    else:  # "never": not converged by the end
        ok = np.isinf(med)
        rule = "the median run has not converged by the last observation"
    return Claim(claim, paper, _median_iqr(steps), "yes" if ok else "no", rule, "" if ok else note_if_not)


def _selection_time_claim(results: Path) -> Claim:
    timing = _load(results, "fig4_arm12", "timing")
    claim, paper = "12-joint selection time (DIRECT-L, A-optimal)", "≈ 0.3 s per selection"
    if timing is None:
        return Claim(claim, paper, "no results", "n/a", "")
    t = timing.loc[timing["method"] == "rls_direct", "median_select_time_s"]
    q1, med, q3 = np.quantile(t, [0.25, 0.5, 0.75])
    ours = f"{med * 1e3:.1f} ms [{q1 * 1e3:.1f}, {q3 * 1e3:.1f}] (median of per-run medians, {len(t)} runs)"
    return Claim(claim, paper, ours, "yes" if med <= 0.3 else "no", "median ≤ 0.3 s (at least as fast)")


def _active_beats_random(results: Path) -> Claim:
    parts, ok = [], True
    for preset in ("fig3_baltazar", "fig4_arm12", "fig5_real", "doubled_init"):
        summary = _load(results, preset, "summary")
        if summary is None or not {"rls_direct", "rls_random"} <= set(summary["method"]):
            continue
        final = summary.pivot_table(index="seed", columns="method", values="final_orient_err_deg")
        wins = int((final["rls_direct"] < final["rls_random"]).sum())
        ok &= wins > len(final) / 2
        parts.append(f"{preset}: active {final['rls_direct'].median():.2f}° vs random "
                     f"{final['rls_random'].median():.2f}°, active lower in {wins}/{len(final)} seeds")  # fmt: skip
    if not parts:
        return Claim("Active beats random on axis orientation", "yes", "no results", "n/a", "")
    return Claim("Active beats random on axis orientation (final relative orientation error)",
                 "yes, in simulation and on the real robot", "; ".join(parts), "yes" if ok else "no",
                 "active lower in more than half of the seeds in every experiment")  # fmt: skip


def _wrist_hardest(results: Path) -> Claim:
    wrist = {"fig3_baltazar": ("forearm_rotation", "wrist_flexion"), "fig4_arm12": ("wrist_flexion", "wrist_deviation")}
    parts, ok, seen = [], True, False
    for preset, names in wrist.items():
        joints = _load(results, preset, "joints")
        if joints is None:
            continue
        seen = True
        last = joints[(joints["step"] == joints["step"].max()) & joints["method"].str.startswith("rls")]
        per_joint = last.groupby("joint", sort=False)["axis_err_deg"].median()
        hardest = list(per_joint.sort_values(ascending=False).index[:2])
        ok &= set(hardest) == set(names)
        parts.append(f"{preset}: largest final axis errors {hardest[0]} {per_joint[hardest[0]]:.2f}°, "
                     f"{hardest[1]} {per_joint[hardest[1]]:.2f}° (median over RLS runs; "
                     f"others ≤ {per_joint.drop(hardest).max():.2f}°)")  # fmt: skip
    if not seen:
        return Claim("The wrist joints are the hardest", "yes", "no results", "n/a", "")
    return Claim("The wrist joints are the hardest to learn", "yes (the last two joints, 6- and 12-joint arms)",
                 "; ".join(parts), "yes" if ok else "no",
                 "the two joints with the largest median final axis error are the two wrist joints")  # fmt: skip


def evaluate_claims(results: str | Path) -> list[Claim]:
    """Every claim of docs/experiments.md evaluated on the tables under ``results``."""
    results = Path(results)
    return [
        _convergence_claim(results, "fig5_real", "rls_random", "Real setting: RLS with random exploration converges",
                           "≈ 600 observations", "about", 600),  # fmt: skip
        _convergence_claim(results, "fig5_real", "rls_direct", "Real setting: active learning converges",
                           "< 80 observations", "below", 80),  # fmt: skip
        _convergence_claim(results, "fig5_real", "hersch_random", "Real setting: the gradient learner has not converged",
                           "not by 2000 observations", "never", 2000),  # fmt: skip
        _convergence_claim(results, "doubled_init", "rls_direct", "Doubled initial error: active learning converges",
                           "≈ 250 observations", "about", 250),  # fmt: skip
        _convergence_claim(results, "doubled_init", "rls_random", "Doubled initial error: RLS with random converges",
                           "≈ 1400 observations", "about", 1400),  # fmt: skip
        _selection_time_claim(results),
        _active_beats_random(results),
        _wrist_hardest(results),
    ]


def convergence_table(results: str | Path) -> list[str]:
    """Markdown rows: converged-at per metric, per preset and method (median [IQR], never counted)."""
    rows = []
    for preset in ("fig3_baltazar", "fig4_arm12", "fig5_real", "doubled_init", "criteria"):
        summary = _load(Path(results), preset, "summary")
        if summary is None:
            continue
        group_keys = ["robot", "method"] if summary["robot"].nunique() > 1 else ["method"]
        for keys, runs in summary.groupby(group_keys, sort=True):
            label = " / ".join(map(str, keys)) if isinstance(keys, tuple) else str(keys)
            cells = [_median_iqr(pd.to_numeric(runs[c], errors="coerce"))
                     for c in ("converged_at_orient", "converged_at_loc", "converged_at_pred")]  # fmt: skip
            final = f"{runs['final_orient_err_deg'].median():.2f}° / {runs['final_loc_err_m'].median() * 1e3:.1f} mm"
            rows.append(f"| {preset} | {label} | {' | '.join(cells)} | {final} |")
    return rows


def criteria_table(results: str | Path) -> list[str]:
    """Markdown rows: final errors per robot and criterion/search method (median [IQR] over seeds)."""
    frames = [_load(Path(results), name, "summary") for name in ("criteria", "criteria_bayesopt")]
    frames = [f for f in frames if f is not None]
    if not frames:
        return []
    summary = pd.concat(frames, ignore_index=True)
    rows = []
    for (robot, method), runs in summary.groupby(["robot", "method"], sort=True):
        cells = []
        for column, scale, unit in (("final_orient_err_deg", 1, "°"), ("final_loc_err_m", 1e3, " mm"),
                                    ("final_pred_err_m", 1e3, " mm")):  # fmt: skip
            q1, med, q3 = np.quantile(runs[column] * scale, [0.25, 0.5, 0.75])
            cells.append(f"{med:.2f}{unit} [{q1:.2f}, {q3:.2f}]")
        rows.append(f"| {robot} | {method} | {len(runs)} | {' | '.join(cells)} |")
    return rows


def render(claims: list[Claim], notes: dict[str, str], figures: dict[str, str], results: Path) -> str:
    """The report as Markdown: the claims table, notes on the differences, and the figures."""
    lines = [
        "# Reproduction report",
        "",
        "Generated by `make report` from the collected tables in `results/`; every number below is "
        "computed from them (`bodyschema/report.py`). A run *converged* when both its relative "
        "orientation error and its axis location error stay below the preset's thresholds to the end "
        "(fig5_real and doubled_init: 5° and 0.05 m, the sensor's ±5 cm; fig3/fig4: 1° and 5 mm). "
        "Ranges are the median and inter-quartile range over seeds; a run that never converged "
        "counts as infinitely late.",
        "",
        "| claim | paper | ours | holds | rule |",
        "|---|---|---|---|---|",
    ]
    for c in claims:
        lines.append(f"| {c.claim} | {c.paper} | {c.ours} | {c.holds} | {c.rule} |")
    table = convergence_table(results)
    if table:
        lines += ["", "## Converged-at per metric", "",
                  "Observations until each error stays below its threshold to the end, per preset and method "
                  "(median [inter-quartile range]; runs that never converged are counted), and the final "
                  "median orientation / location errors.", "",
                  "| preset | method | orientation | location | prediction | final orientation / location |",
                  "|---|---|---|---|---|---|", *table]  # fmt: skip
    crit = criteria_table(results)
    if crit:
        lines += ["", "## Beyond the paper: design criteria", "",
                  "RLS with each criterion (DIRECT-L, 1000 evaluations), the pool search and Bayesian "
                  "optimisation, after 300 observations in simulation (median [inter-quartile range]).", "",
                  "| robot | method | seeds | orientation | location | prediction |", "|---|---|---|---|---|---|",
                  *crit]  # fmt: skip
    differing = [c for c in claims if c.holds == "no"]
    if differing:
        lines += ["", "## Where we differ from the paper", ""]
        for c in differing:
            lines.append(f"- **{c.claim}** — paper: {c.paper}; ours: {c.ours}. {notes.get(c.claim, '')}".rstrip())
    lines += ["", "## Figures", ""]
    for stem, command in figures.items():
        lines += [f"### {stem}", "", f"![{stem}](figures/{stem}.png)", "", f"Regenerate: `{command}`", ""]
    return "\n".join(lines) + "\n"


#: Likely reasons where our result differs, shown only for claims that do not hold.
NOTES = {
    "Real setting: RLS with random exploration converges": (
        "The median curve reaches its stationary band within a few hundred observations "
        "(results/figures/fig5_real.png), but the stabilising noise σ_Q² = 0.005 that the paper prescribes "
        "keeps the estimate oscillating, and the band's upper edge sits near the 5° threshold, so a run "
        "stays below it only late or never. The paper's number is read off one real run by eye."
    ),
    "Real setting: active learning converges": (
        "Active learning does settle early: its axis locations stay within 5 cm after a few dozen "
        "observations, far sooner than random (location column of the table above), and the orientation "
        "error drops into its band within about a hundred. What comes late is the orientation staying "
        "below 5° *to the end*: the σ_Q² oscillation still spikes past 5° now and then. Measured with "
        "the definition in docs/model.md and a threshold fixed before the runs; the paper's number comes from one "
        "real run."
    ),
    "Doubled initial error: active learning converges": (
        "From 90° and 0.8 m many runs of both methods never converge: the upper band of the location error "
        "(results/figures/doubled_init.png) shows runs that settled in a wrong local solution, as the paper "
        "warns ('partly local and depends on the initialization'). Active learning stays ahead on "
        "orientation (claim 'active beats random' above)."
    ),
    "Doubled initial error: RLS with random converges": (
        "As above: a share of the random-exploration runs stays in a local solution for all 2000 "
        "observations, which puts the median run at 'never'."
    ),
    "The wrist joints are the hardest to learn": (
        "It holds on baltazar (joints 5-6). On arm12 the last joint (wrist deviation) is by far the hardest, "
        "but second comes the forearm rotation (joint 10), whose axis passes only 5 cm from the marker in "
        "the arm12 geometry of bodyschema/robots.py — a small lever arm, as for the wrist; the paper's 12-joint "
        "geometry is unpublished."
    ),
}


def main(argv: list[str] | None = None) -> None:
    """``make report``: figures first, then results/REPORT.md."""
    from bodyschema.plot import build_all

    argv = sys.argv[1:] if argv is None else argv
    results = Path(argv[0]) if argv else Path("results")
    commands: dict[str, str] = {}
    print(f"make report: figures from the tables in {results}/", file=sys.stderr, flush=True)
    build_all(results, commands, verbose=True)
    print("make report: evaluating the paper's claims on the tables", file=sys.stderr, flush=True)
    claims = evaluate_claims(results)
    text = render(claims, NOTES, commands, results)
    (results / "REPORT.md").write_text(text)
    print(f"make report: wrote {results / 'REPORT.md'} ({sum(c.holds == 'yes' for c in claims)} of "
          f"{len(claims)} claims hold)", file=sys.stderr)  # fmt: skip
    print(results / "REPORT.md")


if __name__ == "__main__":
    main()
