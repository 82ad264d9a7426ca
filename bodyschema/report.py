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

from bodyschema.figures import WHOLE_BODY_METRICS  # noqa: F401  (the report's and the figure's metrics)
from bodyschema.results import read_table

__all__ = ["Claim", "converged_steps", "evaluate_claims", "sensor_claims", "body_claims", "render", "main"]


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


def reached_steps(summary: pd.DataFrame) -> pd.Series:
    """Observations until both errors were first below their thresholds (they may rise again); NaN if never."""
    orient = pd.to_numeric(summary["reached_at_orient"], errors="coerce")
    loc = pd.to_numeric(summary["reached_at_loc"], errors="coerce")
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


def _active_beats_random(results: Path, active: str = "rls_direct", passive: str = "rls_random") -> Claim:
    parts, ok = [], True
    for preset in ("fig3_baltazar", "fig4_arm12", "fig5_real", "doubled_init"):
        summary = _load(results, preset, "summary")
        if summary is None or not {active, passive} <= set(summary["method"]):
            continue
        final = summary.pivot_table(index="seed", columns="method", values="final_orient_err_deg")
        wins = int((final[active] < final[passive]).sum())
        ok &= wins > len(final) / 2
        parts.append(f"{preset}: active {final[active].median():.2f}° vs random "
                     f"{final[passive].median():.2f}°, active lower in {wins}/{len(final)} seeds")  # fmt: skip
    if not parts:
        return Claim("Active beats random on axis orientation", "yes", "no results", "n/a", "")
    return Claim("Active beats random on axis orientation (final relative orientation error)",
                 "yes, in simulation and on the real robot", "; ".join(parts), "yes" if ok else "no",
                 "active lower in more than half of the seeds in every experiment")  # fmt: skip


def _wrist_hardest(results: Path, family: str = "rls") -> Claim:
    wrist = {"fig3_baltazar": ("forearm_rotation", "wrist_flexion"), "fig4_arm12": ("wrist_flexion", "wrist_deviation")}
    parts, ok, seen = [], True, False
    for preset, names in wrist.items():
        joints = _load(results, preset, "joints")
        if joints is None:
            continue
        seen = True
        last = joints[(joints["step"] == joints["step"].max()) & joints["method"].str.startswith(family + "_")]
        per_joint = last.groupby("joint", sort=False)["axis_err_deg"].median()
        hardest = list(per_joint.sort_values(ascending=False).index[:2])
        ok &= set(hardest) == set(names)
        parts.append(f"{preset}: largest final axis errors {hardest[0]} {per_joint[hardest[0]]:.2f}°, "
                     f"{hardest[1]} {per_joint[hardest[1]]:.2f}° (median over {family} runs; "
                     f"others ≤ {per_joint.drop(hardest).max():.2f}°)")  # fmt: skip
    if not seen:
        return Claim("The wrist joints are the hardest", "yes", "no results", "n/a", "")
    return Claim("The wrist joints are the hardest to learn", "yes (the last two joints, 6- and 12-joint arms)",
                 "; ".join(parts), "yes" if ok else "no",
                 "the two joints with the largest median final axis error are the two wrist joints")  # fmt: skip


def evaluate_claims(results: str | Path, active: str = "rls_direct", passive: str = "rls_random") -> list[Claim]:
    """Every claim of the paper (docs/experiments.md) evaluated on the tables under ``results``, for the
    paper's methods or, with ``active``/``passive``, for other methods by the same rules."""
    results = Path(results)
    claims = [
        _convergence_claim(results, "fig5_real", passive, "Real setting: RLS with random exploration converges",
                           "≈ 600 observations", "about", 600),  # fmt: skip
        _convergence_claim(results, "fig5_real", active, "Real setting: active learning converges",
                           "< 80 observations", "below", 80),  # fmt: skip
        _convergence_claim(results, "doubled_init", active, "Doubled initial error: active learning converges",
                           "≈ 250 observations", "about", 250),  # fmt: skip
        _convergence_claim(results, "doubled_init", passive, "Doubled initial error: RLS with random converges",
                           "≈ 1400 observations", "about", 1400),  # fmt: skip
    ]
    if active == "rls_direct":
        claims.insert(2, _convergence_claim(results, "fig5_real", "hersch_random",
                                            "Real setting: the gradient learner has not converged",
                                            "not by 2000 observations", "never", 2000))  # fmt: skip
        claims += [_selection_time_claim(results)]
    return claims + [_active_beats_random(results, active, passive), _wrist_hardest(results, active.split("_")[0])]


def robust_targets(results: str | Path) -> list[Claim]:
    """The robust learner's own bars (beyond the paper), computed from the same tables."""
    results = Path(results)
    claims = []
    fig5, doubled = _load(results, "fig5_real", "summary"), _load(results, "doubled_init", "summary")
    if fig5 is not None and {"robust_direct", "robust_random"} <= set(fig5["method"]):
        active = converged_steps(fig5[fig5["method"] == "robust_direct"])
        passive = converged_steps(fig5[fig5["method"] == "robust_random"])
        med_a, med_p = _median_converged(active), _median_converged(passive)
        claims.append(Claim("Real setting: robust_direct converges in every run, median ≤ 80", "—",
                            _median_iqr(active), "yes" if active.notna().all() and med_a <= 80 else "no",
                            "no run never converges; median ≤ 80"))  # fmt: skip
        ratio = med_p / med_a if med_a > 0 else np.inf
        claims.append(Claim("Real setting: robust_random's median at least 3× later", "—",
                            f"{_median_iqr(passive)}; ratio {ratio:.2f}", "yes" if ratio >= 3 else "no",
                            "median(robust_random) / median(robust_direct) ≥ 3"))  # fmt: skip
        final = fig5[fig5["method"] == "robust_direct"]
        o, loc = final["final_orient_err_deg"].median(), final["final_loc_err_m"].median()
        claims.append(Claim("Real setting: robust_direct after 2000 observations", "—",
                            f"{o:.2f}° / {loc * 1e3:.1f} mm (median)", "yes" if o <= 1.0 and loc <= 0.01 else "no",
                            "median ≤ 1.0° and ≤ 10 mm"))  # fmt: skip
    if doubled is not None and {"robust_direct", "robust_random"} <= set(doubled["method"]):
        active = converged_steps(doubled[doubled["method"] == "robust_direct"])
        passive = converged_steps(doubled[doubled["method"] == "robust_random"])
        n_a, n_p = int(active.notna().sum()), int(passive.notna().sum())
        claims.append(Claim("Doubled error: robust_direct converges in ≥ 19 of 20 runs, median ≤ 250", "—",
                            _median_iqr(active), "yes" if n_a >= 0.95 * len(active) and _median_converged(active)
                            <= 250 else "no", "≥ 95 % of the runs converge; median ≤ 250"))  # fmt: skip
        claims.append(Claim("Doubled error: robust_random converges in ≥ 19 of 20 runs by 2000", "—",
                            _median_iqr(passive), "yes" if n_p >= 0.95 * len(passive) else "no",
                            "≥ 95 % of the runs converge"))  # fmt: skip
    for preset in ("fig3_baltazar", "fig4_arm12"):
        summary = _load(results, preset, "summary")
        if summary is None or not {"robust_direct", "rls_direct", "robust_random", "rls_random"} <= set(summary["method"]):
            continue
        med = summary.groupby("method")["final_orient_err_deg"].median()
        ok = med["robust_direct"] <= 1.1 * med["rls_direct"] and med["robust_random"] <= 1.1 * med["rls_random"]
        claims.append(Claim(f"{preset}: the robust learner no worse than RLS at the end", "—",
                            f"direct {med['robust_direct']:.2f}° vs {med['rls_direct']:.2f}°; random "
                            f"{med['robust_random']:.2f}° vs {med['rls_random']:.2f}°", "yes" if ok else "no",
                            "median final orientation within 10 % of RLS's, per selector"))  # fmt: skip
    return claims


#: the tables of what the robust learner does after a re-solve: report the posterior track (the default),
#: report the filter (estimator.posterior_track=false, results/fig5_filter), and the track with the noise
#: restarted from the posterior (estimator.resolve_noise_fraction=1 estimator.polish_noise_fraction=0.1,
#: results/fig5_noise), and the default with early re-solves brought forward after a large move
#: (estimator.resolve_again_move=0.3, results/fig5_early)
NOISE_SCHEDULES = (("fig5_real", "the posterior track (default)"), ("fig5_filter", "the filter's own estimate"),
                   ("fig5_noise", "the track, noise restarted from the posterior"),
                   ("fig5_early", "early re-solves brought forward after a large move"))


def _rise_after(metrics: pd.DataFrame, method: str, column: str, start: int = 200) -> float:
    """How far the median curve over seeds climbs above its running minimum after ``start`` observations
    (0.1: 10 % above)."""
    median = metrics[metrics["method"] == method].groupby("step")[column].median()
    after = median[median.index >= start]
    return float((after / after.cummin()).max() - 1.0)


def noise_schedule_claims(results: str | Path) -> list[Claim]:
    """The re-solve targets on fig5_real, for each of :data:`NOISE_SCHEDULES` whose tables are there."""
    results = Path(results)
    claims = []
    for preset, schedule in NOISE_SCHEDULES:
        summary, metrics = _load(results, preset, "summary"), _load(results, preset, "metrics")
        if summary is None or metrics is None or not {"robust_direct", "robust_random"} <= set(summary["method"]):
            continue
        final = summary[summary["method"] == "robust_direct"]
        o, loc = final["final_orient_err_deg"].median(), final["final_loc_err_m"].median()
        claims.append(Claim(f"fig5_real, {schedule}: robust_direct after 2000 observations", "—",
                            f"{o:.2f}° / {loc * 1e3:.1f} mm (median, {len(final)} seeds)",
                            "yes" if o <= 0.6 and loc <= 0.004 else "no", "median ≤ 0.6° and ≤ 4 mm"))  # fmt: skip
        active = _median_converged(converged_steps(summary[summary["method"] == "robust_direct"]))
        passive = _median_converged(converged_steps(summary[summary["method"] == "robust_random"]))
        ratio = passive / active if active > 0 else np.inf
        claims.append(Claim(f"fig5_real, {schedule}: strict converged-at, robust_random against robust_direct", "—",
                            f"{passive:g} against {active:g} ({ratio:.2f}×)",
                            "yes" if ratio >= 3 and active <= 50 else "no", "≥ 3×, robust_direct's ≤ 50"))  # fmt: skip
        rises = {(m, c): _rise_after(metrics, m, c) for m in ("robust_direct", "robust_random")
                 for c in ("orient_err_deg", "loc_err_m")}  # fmt: skip
        worst = max(rises, key=rises.get)
        claims.append(Claim(f"fig5_real, {schedule}: the median robust curves after 200 observations", "—",
                            "largest rise above the running minimum " + ", ".join(
                                f"{m.split('_')[1]} {c.split('_')[0]} {v:.0%}" for (m, c), v in rises.items()),
                            "yes" if rises[worst] <= 0.1 else "no", "no rise above 10 %"))  # fmt: skip
    floor = map_floor_claim(results)
    return claims + ([] if floor is None else [floor])


def map_floor_claim(results: str | Path) -> Claim | None:
    """The rise bar applied to the batch MAP of each fig5_real run's own observations
    (``scripts/measure_map_floor.py``, ``results/fig5_real/map_floor``): what the data themselves carry."""
    floor = read_table(Path(results) / "fig5_real", "map_floor")
    methods = ("robust_direct", "robust_random")
    if floor is None or not set(methods) <= set(floor["method"]):
        return None
    rises = {(m, c): (_rise_after(floor, m, f"map_{c}"), _rise_after(floor, m, c))
             for m in methods for c in ("orient_err_deg", "loc_err_m")}  # fmt: skip
    worst = max(best for best, _ in rises.values())
    seeds = floor.groupby("method")["seed"].nunique().min()
    return Claim("fig5_real: the batch MAP of each run's own observations, median curves after 200", "—",
                 "largest rise above the running minimum " + ", ".join(
                     f"{m.split('_')[1]} {c.split('_')[0]} {best:.0%} (reported {mine:.0%})"
                     for (m, c), (best, mine) in rises.items()) + f", {seeds} seeds",
                 "yes" if worst <= 0.1 else "no",
                 "no rise above 10 %: where the MAP itself rises more, no estimator of those data meets the bar")  # fmt: skip


#: the last observation count of experiment=rendered, where its errors are compared
RENDERED_STEP = 300


def rendered_claims(results: str | Path) -> list[Claim]:
    """Detection on rendered images (``results/rendered/detection.csv``, scripts/measure_rendered.py) and
    learning from them against the exact projected pixels with 1 px noise (``experiment=rendered``)."""
    import pandas as pd

    results = Path(results)
    claims = []
    detection_csv = results / "rendered" / "detection.csv"
    if detection_csv.is_file():
        table = pd.read_csv(detection_csv)
        shown = table[table["in_view"]]
        errors = shown.loc[shown["found"], "corner_err_px"]
        found = float(shown["found"].mean())
        claims.append(Claim("Detection on rendered images: the worst corner of each in-view marker against the "
                            "projection of the true corners", "—",
                            f"median {errors.median():.3f} px, 99th percentile {errors.quantile(0.99):.3f} px; found in "
                            f"{found:.1%} of {len(shown)} images with the marker in view ({len(table)} images, "
                            f"seeds {table['seed'].min()}–{table['seed'].max()})",
                            "yes" if errors.median() <= 0.3 and errors.quantile(0.99) <= 1.0 and found >= 0.99 else "no",
                            "median ≤ 0.3 px, 99th percentile ≤ 1 px, ≥ 99 % found"))  # fmt: skip
    metrics = _load(results, "rendered", "metrics")
    if metrics is None or "world" not in metrics:
        return claims
    at = metrics[metrics["step"] == RENDERED_STEP]
    median = at.groupby(["world", "method"])[["orient_err_deg", "pred_err_m"]].median()
    for method in sorted(at["method"].unique()):
        if ("pybullet", method) not in median.index or ("sim", method) not in median.index:
            continue
        rendered, exact = median.loc[("pybullet", method)], median.loc[("sim", method)]
        ratio = rendered["pred_err_m"] / exact["pred_err_m"]
        claims.append(Claim(f"{method}: held-out error after {RENDERED_STEP} proposals, learned from rendered "
                            "images against the exact pixels with 1 px noise", "—",
                            f"{rendered['pred_err_m'] * 1e3:.2f} mm against {exact['pred_err_m'] * 1e3:.2f} mm "
                            f"({ratio:.2f}×); orientation {rendered['orient_err_deg']:.3f}° against "
                            f"{exact['orient_err_deg']:.3f}° (median, {at['seed'].nunique()} seeds)",
                            "yes" if ratio <= 1.5 else "no", "within 1.5×"))  # fmt: skip
    summary = _load(results, "rendered", "summary")
    if {("pybullet", "robust_direct"), ("pybullet", "robust_random")} <= set(median.index) and summary is not None:
        active, passive = median.loc[("pybullet", "robust_direct")], median.loc[("pybullet", "robust_random")]
        seen = summary[summary["world"] == "pybullet"].groupby("method")["n_observed"].median()
        claims.append(Claim(f"Rendered images: active against random after {RENDERED_STEP} proposals", "—",
                            f"orientation {active['orient_err_deg']:.3f}° against {passive['orient_err_deg']:.3f}°, "
                            f"held-out {active['pred_err_m'] * 1e3:.2f} against {passive['pred_err_m'] * 1e3:.2f} mm; "
                            f"the marker was found after {seen['robust_direct']:.0f} of DIRECT-L's {RENDERED_STEP} "
                            f"proposals and {seen['robust_random']:.0f} of random's (median): the selector knows the "
                            "image's bounds, not which way the plate faces",
                            "yes" if active["orient_err_deg"] < passive["orient_err_deg"] else "no",
                            "active's median orientation error lower"))  # fmt: skip
    return claims


#: the UKF's innovation, default against the textbook sigma-point mean, with RLS as the reference
UKF_METHODS = ("ukf_random", "ukf_random_sigma_mean", "rls_random")


def ukf_claims(results: str | Path) -> list[Claim]:
    """The UKF's location in the real-noise presets (``results/ukf``: fig5_real, doubled_init and
    fig3_baltazar, RLS and both UKF innovations, random selection): within 10 % of RLS's."""
    summary = _load(Path(results), "ukf", "summary")
    if summary is None:
        return []
    claims = []
    for preset in sorted(summary["experiment"].unique(), key=lambda p: (p == "fig3_baltazar", p)):
        rows = summary[summary["experiment"] == preset]
        median = rows.groupby("method")[["final_orient_err_deg", "final_loc_err_m", "final_pred_err_m"]].median()
        if not set(UKF_METHODS) <= set(median.index):
            continue
        steps = int(rows["steps"].max())
        ukf, textbook, rls = (median.loc[m] for m in UKF_METHODS)
        ratio = ukf["final_loc_err_m"] / rls["final_loc_err_m"]

        def shown(r):
            return f"{r['final_orient_err_deg']:.2f}° / {r['final_loc_err_m'] * 1e3:.1f} mm / {r['final_pred_err_m'] * 1e3:.1f} mm"

        claims.append(Claim(f"{preset}: the UKF's location error after {steps} observations against RLS's", "—",
                            f"UKF {shown(ukf)}, RLS {shown(rls)} ({ratio:.2f}×); the textbook sigma-point mean "
                            f"{shown(textbook)} (orientation / location / prediction, median of "
                            f"{int((rows['method'] == 'ukf_random').sum())} seeds)",
                            "yes" if ratio <= 1.1 else "no", "UKF within 10 % of RLS"))  # fmt: skip
    return claims


def _stereo_claim(stereo: pd.DataFrame, raw: str, tri: str) -> Claim | None:
    """Raw pixels against the triangulated point, medians over the seeds where both runs finished."""
    done = stereo[stereo["final_orient_err_deg"].notna()]
    a, b = done[done["label"] == raw].set_index("seed"), done[done["label"] == tri].set_index("seed")
    if a.empty or b.empty:
        return None
    seeds = a.index.intersection(b.index)
    med_a, med_b = a.loc[seeds, "final_orient_err_deg"].median(), b.loc[seeds, "final_orient_err_deg"].median()
    lower = 1.0 - med_a / med_b
    n = int((stereo["label"] == raw).sum())
    return Claim(f"Stereo: {raw} vs {tri}", "—",
                 f"{med_a:.2f}° vs {med_b:.2f}° ({lower:.0%} lower; {len(a)} of {n} pixel runs finished, "
                 f"{len(b)} of {int((stereo['label'] == tri).sum())} triangulated; runs ending above 5°: "
                 f"{int((a['final_orient_err_deg'] > 5).sum())} and {int((b['final_orient_err_deg'] > 5).sum())})",
                 "yes" if lower >= 0.4 and len(a) == n else "no",
                 "median over the common seeds ≥ 40 % lower, every pixel run finishing")  # fmt: skip


def sensor_claims(results: str | Path) -> list[Claim]:
    """The sensor targets (docs/sensors.md) from the tables of ``scripts/measure_sensors.py``."""
    from bodyschema.plot import sensor_tables

    table = sensor_tables(results)
    if table is None:
        return []
    claims = []
    stereo = table[table["comparison"] == "stereo"]
    for raw, tri in (("rls pixels", "rls triangulated"), ("rls pixels, q 1e-4", "rls triangulated, q 1e-4"),
                     ("robust pixels", "robust triangulated")):  # fmt: skip
        claim = _stereo_claim(stereo, raw, tri)
        if claim is not None:
            claims.append(claim)
    pose = table[table["comparison"] == "pose"]
    if {"pose", "point"} <= set(pose["label"]):
        joints = ("axis_err_deg_forearm_rotation", "axis_err_deg_wrist_flexion")
        med = pose.groupby("label")[list(joints)].median()
        ratios = med.loc["pose"] / med.loc["point"]
        claims.append(Claim("Pose: the wrist axes learnable (baltazar, 1 cm / 1°, 300 obs.)", "—",
                            ", ".join(f"{j.removeprefix('axis_err_deg_')} {med.loc['pose', j]:.2f}° vs "
                                      f"{med.loc['point', j]:.2f}° ({ratios[j]:.3f}×)" for j in joints),
                            "yes" if (ratios <= 0.2).all() else "no", "median with pose ≤ 1/5 of with points, both joints"))  # fmt: skip
    recorded = table[table["comparison"] == "recorded"]
    if {"robust", "batch MAP"} <= set(recorded["label"]):
        mine, best = recorded[recorded["label"] == "robust"].set_index("seed"), \
            recorded[recorded["label"] == "batch MAP"].set_index("seed")  # fmt: skip
        ratio = {c: (mine[c] / best.loc[mine.index, c]) for c in ("pred_err_m", "pred_orient_err_deg")}
        claims.append(Claim("Recorded poses: the robust learner after 50 rows vs batch MAP", "—",
                            f"position {ratio['pred_err_m'].median():.3f}× (worst {ratio['pred_err_m'].max():.3f}×), "
                            f"orientation {ratio['pred_orient_err_deg'].median():.3f}× (worst "
                            f"{ratio['pred_orient_err_deg'].max():.3f}×), {len(mine)} data sets",
                            "yes" if all((r <= 1.1).all() for r in ratio.values()) else "no",
                            "held-out errors within 10 % of batch MAP's on the same rows, every data set"))  # fmt: skip
    cost = table[table["comparison"] == "cost"]
    if {"stereo", "point"} <= set(cost["label"]):
        per_step = cost.groupby("label")["step_time_s"].median()
        ratio = per_step["stereo"] / per_step["point"]
        claims.append(Claim("Stereo per-step cost on arm12 (RLS + DIRECT-L, 1000 evaluations)", "—",
                            f"{per_step['stereo'] * 1e3:.1f} ms vs {per_step['point'] * 1e3:.1f} ms ({ratio:.2f}×)",
                            "yes" if ratio <= 1.5 else "no", "median per-step time ≤ 1.5× the point sensor's"))  # fmt: skip
    return claims


def _at(metrics: pd.DataFrame, setup: str, selector: str, step: int, column: str) -> pd.Series:
    """Per seed: ``column`` at ``step`` of one setup and selector (indexed by seed)."""
    rows = metrics[(metrics["setup"] == setup) & (metrics["selector"] == selector) & (metrics["step"] == step)]
    return rows.set_index("seed")[column].astype(float)


def _reached(metrics: pd.DataFrame, setup: str, selector: str, column: str, threshold: float) -> pd.Series:
    """Per seed: the first evaluated step at which ``column`` is at or below ``threshold`` (inf: never)."""
    rows = metrics[(metrics["setup"] == setup) & (metrics["selector"] == selector)].sort_values("step")
    first = rows[rows[column] <= threshold].groupby("seed")["step"].min()
    return first.reindex(sorted(rows["seed"].unique())).fillna(np.inf)


def body_claims(results: str | Path) -> list[Claim]:
    """The whole-body targets (docs/body.md) from ``experiment=whole_body`` and ``scripts/measure_shared_torso.py``."""
    results = Path(results)
    claims = []
    torso = read_table(results / "body", "shared_torso")
    if torso is not None:
        tree = torso["torso_axis_deg_tree"].median()
        chains = [torso[f"torso_axis_deg_{h}_chain"].median() for h in ("right_hand", "left_hand")]
        hands = [(torso[f"pred_mm_{h}_tree"].median(), torso[f"pred_mm_{h}_chain"].median())
                 for h in ("right_hand", "left_hand")]  # fmt: skip
        claims.append(Claim(f"Two arms share a torso (dual_arm, a fixed tracker, {len(torso)} seeds)", "—",
                            f"torso axes {tree:.3f}° as a tree vs {chains[0]:.3f}° / {chains[1]:.3f}° as each arm's "
                            f"chain; hands {hands[0][0]:.2f} / {hands[1][0]:.2f} mm vs {hands[0][1]:.2f} / "
                            f"{hands[1][1]:.2f} mm",
                            "yes" if tree < min(chains) and all(t <= c for t, c in hands) else "no",
                            "the tree's median torso error below both chains', neither hand worse"))  # fmt: skip
    metrics = _load(results, "whole_body", "metrics")
    summary = _load(results, "whole_body", "summary")
    if metrics is None or summary is None:
        return claims
    if "humanoid" in set(metrics["setup"]):
        last = int(metrics.loc[metrics["setup"] == "humanoid", "step"].max())
        px = _at(metrics, "humanoid", "direct", last, "pred_err_px")
        claims.append(Claim(f"The humanoid learns its head and eyes: reprojection after {last} observations", "—",
                            f"{px.median():.2f} px median (IQR {px.quantile(0.25):.2f}–{px.quantile(0.75):.2f}), "
                            f"{len(px)} seeds", "yes" if px.median() <= 0.5 else "no",
                            "median held-out reprojection error ≤ 0.5 px (DIRECT-L, head servoing)"))  # fmt: skip
        if "humanoid_known_head" in set(metrics["setup"]):
            learned = _at(metrics, "humanoid", "direct", last, "orient_err_deg_hand")
            known = _at(metrics, "humanoid_known_head", "direct", last, "orient_err_deg_hand")
            seeds = learned.index.intersection(known.index)
            learned_deg, known_deg = learned.loc[seeds].median(), known.loc[seeds].median()
            ratio = learned_deg / known_deg
            claims.append(Claim(f"The humanoid's arm, head and eyes learned vs the head and eyes known, after {last} "
                                "observations", "the paper assumes the head known",
                                f"the arm's relative orientation {learned_deg:.3f}° vs {known_deg:.3f}° median "
                                f"({ratio:.2f}×), {len(seeds)} seeds",
                                "yes" if ratio <= 1.25 else "no",
                                "within 1.25× of the known head's (DIRECT-L, ratio of the medians)"))  # fmt: skip
        step = 200 if 200 in set(metrics["step"]) else last
        active, passive = (_at(metrics, "humanoid", s, step, "pred_err_px") for s in ("direct", "random"))
        seeds = active.index.intersection(passive.index)
        wins = int((active.loc[seeds] < passive.loc[seeds]).sum())
        if len(seeds):
                claims.append(Claim(f"The humanoid: DIRECT-L beats random at {step} observations", "—",
                                f"{wins} of {len(seeds)} seeds ({active.loc[seeds].median():.2f} vs "
                                f"{passive.loc[seeds].median():.2f} px median)",
                                "yes" if wins >= 0.75 * len(seeds) else "no",
                                "lower reprojection in ≥ 3/4 of the seeds (15 of 20)"))  # fmt: skip
    if "icub_upper" in set(metrics["setup"]):
        last = int(metrics.loc[metrics["setup"] == "icub_upper", "step"].max())
        cam = _at(metrics, "icub_upper", "direct", last, "pred_err_cam_m") * 1e3
        claims.append(Claim(f"iCub upper body (20 joints, stereo head): after {last} observations", "≈ 1 mm (simulated "
                            "iCub study, random poses)",
                            f"{cam.median():.2f} mm median in the head camera's frame (IQR {cam.quantile(0.25):.2f}–"
                            f"{cam.quantile(0.75):.2f}), {len(cam)} seeds", "yes" if cam.median() <= 1.0 else "no",
                            "median ≤ 1 mm with DIRECT-L"))  # fmt: skip
        active, passive = (_reached(metrics, "icub_upper", s, "pred_err_cam_m", 0.002) for s in ("direct", "random"))
        ratio = passive.median() / active.median()
        if len(active) and len(passive):
                claims.append(Claim("iCub: observations to reach 2 mm, random vs DIRECT-L", "—",
                                f"{passive.median():.0f} vs {active.median():.0f} (median; {ratio:.2f}×)",
                                "yes" if ratio >= 2.0 else "no", "random's median count ≥ 2× DIRECT-L's"))  # fmt: skip
    cameras = summary[summary["setup"].isin(["humanoid", "icub_upper"]) & (summary["selector"] == "direct")]
    if not cameras.empty:
        share = cameras["n_observed"].astype(float) / cameras["steps"].astype(float)
        by_setup = share.groupby(cameras["setup"]).agg(["median", "min"])
        claims.append(Claim("Under head cameras, DIRECT-L's chosen configurations give a detection", "—",
                            "; ".join(f"{k}: {v['median']:.1%} median, worst run {v['min']:.1%}"
                                      for k, v in by_setup.iterrows()),
                            "yes" if (by_setup["median"] >= 0.95).all() else "no",
                            "median share of proposals the cameras saw ≥ 95 %, per setup"))  # fmt: skip
    return claims


def _compliance_column(metrics: pd.DataFrame) -> pd.Series:
    """experiment=compliance's learner model per row: ``none``, ``joint``, ``lateral`` or ``known``."""
    known = metrics["compliance_known"].astype(str).str.lower() == "true" if "compliance_known" in metrics \
        else pd.Series(False, index=metrics.index)  # fmt: skip
    return metrics["compliance"].astype(str).where(~known, "known")


def _final(metrics: pd.DataFrame, setup: str, model: str, selector: str, column: str) -> pd.Series:
    """Per seed: ``column`` at the last step of one setup, learner model and selector."""
    rows = metrics[(metrics["setup"] == setup) & (metrics["model"] == model) & (metrics["selector"] == selector)]
    return rows[rows["step"] == rows["step"].max()].set_index("seed")[column].astype(float)


def compliance_claims(results: str | Path) -> list[Claim]:
    """The compliance targets (docs/compliance.md) from ``experiment=compliance`` and
    ``scripts/measure_compliance.py``."""
    results = Path(results)
    claims = []
    metrics = _load(results, "compliance", "metrics")
    if metrics is not None:
        metrics = metrics.assign(model=_compliance_column(metrics))
        if "bending_dual_arm" in set(metrics["setup"]):
            last = int(metrics.loc[metrics["setup"] == "bending_dual_arm", "step"].max())
            learned, known, rigid = (_final(metrics, "bending_dual_arm", m, "random", "pred_err_m") * 1e3
                                     for m in ("joint", "known", "none"))  # fmt: skip
            seeds = learned.index.intersection(known.index).intersection(rigid.index)
            ratio = learned.loc[seeds].median() / known.loc[seeds].median()
            active = _final(metrics, "bending_dual_arm", "joint", "direct", "pred_err_m") * 1e3
            also = f"; learned with DIRECT-L {active.median():.3f} mm" if len(active) else ""
            claims.append(Claim(f"A bending dual arm (about 5 mm of sag, 1 mm tracker): compliance learned vs known, "
                                f"{last} observations", "—",
                                f"{learned.loc[seeds].median():.3f} vs {known.loc[seeds].median():.3f} mm median "
                                f"held-out error ({ratio:.2f}×), {len(seeds)} seeds, random selection{also}",
                                "yes" if ratio <= 1.2 else "no", "within 1.2× of the known compliance's (both "
                                "random)"))  # fmt: skip
            worse = rigid.loc[seeds].median() / learned.loc[seeds].median()
            claims.append(Claim(f"A bending dual arm: the geometric model against joint compliance, {last} "
                                "observations", "—",
                                f"{rigid.loc[seeds].median():.3f} vs {learned.loc[seeds].median():.3f} mm ({worse:.1f}×)",
                                "yes" if worse >= 3.0 else "no", "the rigid model's error ≥ 3× the compliance model's"))
            rows = metrics[(metrics["setup"] == "bending_dual_arm") & (metrics["model"] == "joint")]
            level = _final(metrics, "bending_dual_arm", "joint", "random", "pred_err_m").median()
            needed = _reached(rows, "bending_dual_arm", "direct", "pred_err_m", level)
            if len(needed):  # random's own count is the last step: the level is its median there
                share = needed.median() / last
                claims.append(Claim("A bending dual arm: observations to the compliance model's error after "
                                    f"{last} random ones ({level * 1e3:.3f} mm), DIRECT-L vs random", "—",
                                    f"{needed.median():.0f} vs {last} (median over {len(needed)} seeds; {share:.2f}×)",
                                    "yes" if share <= 0.5 else "no",
                                    "DIRECT-L needs at most half of random's observations"))  # fmt: skip
        if "bending_arm12" in set(metrics["setup"]):
            last = int(metrics.loc[metrics["setup"] == "bending_arm12", "step"].max())
            by = {(m, s): _final(metrics, "bending_arm12", m, s, "pred_err_m").median() * 1e3
                  for m in ("none", "joint", "lateral", "known") for s in ("direct", "random")}  # fmt: skip
            text = "; ".join(f"{m} {by[(m, 'direct')]:.3f} / {by[(m, 'random')]:.3f}" for m in ("none", "joint", "lateral"))
            claims.append(Claim(f"arm12 bending at its joints and laterally: held-out error after {last} observations, "
                                "DIRECT-L / random (mm, median)", "—",
                                f"{text}; known (random) {by[('known', 'random')]:.3f}",
                                "yes" if by[("lateral", "direct")] < by[("joint", "direct")] < by[("none", "direct")]
                                else "no", "each richer model below the simpler one (DIRECT-L)"))  # fmt: skip
    recorded = read_table(results / "compliance", "recorded")
    if recorded is not None:
        online = recorded[recorded["compliance"] == "joint"]
        worst_ratio = float(online["batch_ratio"].max())
        claims.append(Claim(f"Recorded bending data (our own: {online['seed'].nunique()} data sets per robot, tilted "
                            "gravity, 200 rows): the robust learner online against batch MAP of the same model and "
                            "rows", "—",
                            f"RMS training residual {online['batch_ratio'].median():.4f}× the batch fit's (median; "
                            f"worst {worst_ratio:.4f}×); worst evaluated step {online['worst_over_prior'].max():.3f}× "
                            "the prior's held-out error", "yes" if worst_ratio <= 1.05 and
                            online["worst_over_prior"].max() < 1.0 else "no",
                            "within 5 % of the batch optimum; never worse than the prior at any evaluated step"))
        final = recorded.pivot_table(index=["robot", "seed"], columns="label", values="final_err_m")
        if {"joint, pool", "joint, random", "geometry only, pool"} <= set(final.columns):
            pool, rand, rigid = (final[c].median() * 1e3 for c in ("joint, pool", "joint, random", "geometry only, pool"))
            claims.append(Claim("Recorded bending data: held-out error, joint compliance by pool and by random, "
                                "and geometry only", "—",
                                f"{pool:.3f} / {rand:.3f} mm / {rigid:.3f} mm (median over both robots; the "
                                "tracker's 1 mm noise is in the held-out rows)", "yes" if pool <= rand else "no",
                                "pool no worse than random"))  # fmt: skip
    return claims


#: experiment=robot_time: the observations at which the per-observation selector's error is the bar
ROBOT_TIME_STEP = 300


def robot_time_claims(results: str | Path) -> list[Claim]:
    """The robot-time targets (docs/selection.md) from ``experiment=robot_time``: per robot, the robot time
    the travel-aware selector needs to reach DIRECT-L's median error after 300 observations, against
    DIRECT-L's median time for them (both on the medians over seeds), and its error per observation
    against random's at 300."""
    from bodyschema.figures import over_robot_time

    metrics = _load(Path(results), "robot_time", "metrics")
    if metrics is None or "robot_time_s" not in metrics:
        return []
    claims = []
    step, column = ROBOT_TIME_STEP, "orient_err_deg"
    for robot in sorted(metrics["robot"].unique()):
        rows = metrics[metrics["robot"] == robot]
        at = rows[rows["step"] == step].groupby("method")
        if not {"robust_direct", "robust_direct_travel", "robust_random"} <= set(at.groups):
            continue
        target = float(at.get_group("robust_direct")[column].median())
        direct_s = float(at.get_group("robust_direct")["robot_time_s"].median())
        travel = rows[rows["method"] == "robust_direct_travel"]
        grid = np.linspace(0.0, travel.groupby("seed")["robot_time_s"].max().min(), 2000)
        median = over_robot_time(travel, column, grid).median(axis=1)
        below = np.flatnonzero(median.to_numpy() <= target)
        travel_s = float(grid[below[0]]) if below.size else np.inf
        ratio = travel_s / direct_s
        steps = int(travel["step"].max())
        ours = (f"{ratio:.2f}× ({travel_s / 60:.1f} against {direct_s / 60:.1f} min" if below.size else
                f"not reached in its {steps} observations ({grid[-1] / 60:.1f} min, {grid[-1] / direct_s:.2f}× "
                f"DIRECT-L's {direct_s / 60:.1f} min; the median there {median.iloc[-1]:.3g}°")  # fmt: skip
        claims.append(Claim(f"{robot}: robot time to DIRECT-L's {step}-observation orientation error "
                            f"({target:.3g}°), travel-aware against DIRECT-L", "—",
                            f"{ours}; median over {travel['seed'].nunique()} seeds)", "yes" if ratio <= 0.6 else "no",
                            "≤ 0.6× the robot time"))  # fmt: skip
        per_obs = float(at.get_group("robust_direct_travel")[column].median())
        random = float(at.get_group("robust_random")[column].median())
        claims.append(Claim(f"{robot}: orientation error after {step} observations, travel-aware against random",
                            "—", f"{per_obs:.3g}° against {random:.3g}°", "yes" if per_obs <= random else "no",
                            "no worse per observation than random"))  # fmt: skip
        batch = _load(Path(results), "batch", "metrics")
        if batch is not None:
            planned = batch[(batch["robot"] == robot) & (batch["step"] == step)]
            for error, unit, scale in (("orient_err_deg", "°", 1.0), ("loc_err_m", " mm", 1e3)):
                if planned.empty:
                    continue
                sequential = float(at.get_group("robust_direct")[error].median())
                batched = float(planned[error].median())
                claims.append(Claim(f"{robot}: DIRECT-L in batches of 10 against one at a time, {error} after "
                                    f"{step} observations", "—", f"{batched * scale:.3g}{unit} against "
                                    f"{sequential * scale:.3g}{unit} ({batched / sequential:.2f}×; "
                                    f"{planned['seed'].nunique()} seeds)", "yes" if batched <= 1.1 * sequential
                                    else "no", "within 10 % of sequential selection"))  # fmt: skip
    return claims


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
            cells.append(_median_iqr(reached_steps(runs)) if "reached_at_orient" in runs else "—")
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


def provenance_table(results: str | Path) -> list[str]:
    """One row per collected folder of ``results``: what computed its runs (its ``platform.json``, written
    by ``bodyschema-collect``), or that it was not recorded (tables collected before it was)."""
    import json

    from bodyschema.results import PLATFORM_FILE

    rows = []
    for folder in sorted(p for p in Path(results).iterdir() if p.is_dir() and p.name != "figures"):
        platform_file = folder / PLATFORM_FILE
        if not platform_file.is_file():
            rows.append(f"| {folder.name} | not recorded | | |")
            continue
        for p in json.loads(platform_file.read_text()):
            if p.get("unrecorded"):
                rows.append(f"| {folder.name} | not recorded | | {p['runs']} |")
                continue
            k, v = p["kernels"], p["versions"]
            features = {"": "", "host": " (host features)"}.get(k["numba_features"], " +features")
            kernels = (f"OpenBLAS {'/'.join(k['openblas'])}, numba {k['numba_cpu']}{features}, numpy "
                       f"{'/'.join(k['numpy_simd']) or 'baseline'}")  # fmt: skip
            versions = ", ".join(f"{name} {v[name]}" for name in ("numpy", "scipy", "numba", "nlopt") if v.get(name))
            rows.append(f"| {folder.name} | {kernels} | {versions} | {p['runs']} |")
    return rows


def _claims_table(claims: list[Claim]) -> list[str]:
    return ["| claim | paper | ours | holds | rule |", "|---|---|---|---|---|",
            *(f"| {c.claim} | {c.paper} | {c.ours} | {c.holds} | {c.rule} |" for c in claims)]


def render(claims: list[Claim], notes: dict[str, str], figures: dict[str, str], results: Path,
           robust: list[Claim] | None = None, sensors: list[Claim] | None = None,
           body: list[Claim] | None = None, compliance: list[Claim] | None = None,
           robot_time: list[Claim] | None = None, noise: list[Claim] | None = None,
           ukf: list[Claim] | None = None, rendered: list[Claim] | None = None) -> str:  # fmt: skip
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
        *_claims_table(claims),
    ]
    table = convergence_table(results)
    if table:
        lines += ["", "## Converged-at per metric", "",
                  "Observations until each error stays below its threshold to the end, per preset and method "
                  "(median [inter-quartile range]; runs that never converged are counted), and the final "
                  "median orientation / location errors.", "",
                  "The *reached* column is the first evaluated step at which both orientation and location were "
                  "below their thresholds (they may rise again); the paper's convergence counts, read off "
                  "median curves, resemble this column more than the strict converged-at.", "",
                  "| preset | method | orientation | location | prediction | reached (both) | final orientation / location |",
                  "|---|---|---|---|---|---|---|", *table]  # fmt: skip
    crit = criteria_table(results)
    if crit:
        lines += ["", "## Beyond the paper: design criteria", "",
                  "RLS with each criterion (DIRECT-L, 1000 evaluations), the pool search and Bayesian "
                  "optimisation, after 300 observations in simulation (median [inter-quartile range]).", "",
                  "| robot | method | seeds | orientation | location | prediction |", "|---|---|---|---|---|---|",
                  *crit]  # fmt: skip
    sections = [  # (claims, heading, what was run)
        (robust, "## The robust learner: the paper's claims again, and its own bars",
         "The same rules applied to `robust_direct` (active) and `robust_random` (random) in the same "
         "presets and seeds (docs/estimators.md explains the learner). The paper's method above stays "
         "the reproduction."),
        (noise, "### After its re-solves: the posterior track and the stabilising noise",
         "fig5_real's robust jobs reporting the posterior track, restarted at each re-solve's MAP and fed "
         "without stabilising noise (the default; `results/fig5_real/`); reporting the filter's own "
         "estimate, whose noise decays on its clock (`estimator.posterior_track=false`, "
         "`results/fig5_filter/`); and the track with the filter's noise restarted from what the "
         "re-solve's posterior justifies (`estimator.resolve_noise_fraction=1 "
         "estimator.polish_noise_fraction=0.1`, `results/fig5_noise/`); and the default with an early "
         "re-solve brought forward to the next multiple of (4n+3)/3 observations whenever the last one moved "
         "the filter by more than 0.3 (mean squared move per observable direction, in posterior sd; "
         "`estimator.resolve_again_move=0.3`, `results/fig5_early/`); the same seeds (docs/estimators.md). "
         "The last row applies the rise bar to the batch MAP of each default run's own observations, every "
         "10 observations (`scripts/measure_map_floor.py`, `results/fig5_real/map_floor.csv.xz`)."),
        (ukf, "### The unscented filter's innovation",
         "RLS and the UKF with its innovation at the estimate (the default) and at the sigma points' mean "
         "(the textbook UKF, `method=ukf_random_sigma_mean`), random selection, seeds 100–107 of fig5_real, "
         "doubled_init and fig3_baltazar (`results/ukf/`; docs/estimators.md)."),
        (sensors, "## Beyond the paper: sensors",
         "Cameras, a stereo head and full poses (docs/sensors.md), measured by "
         "`scripts/measure_sensors.py` on seeds 200-219 (recorded poses: 20 simulated data sets); "
         "the tables are in `results/sensors/`."),
        (body, "## Beyond the paper: the whole body",
         "Trees, several markers and cameras carried by the head (docs/body.md): "
         "`bodyschema-run -m experiment=whole_body` (the robust learner, DIRECT-L and random, 20 seeds; "
         "`results/whole_body/`; the known-head reference `setup=humanoid_known_head`, DIRECT-L, as "
         "conf/experiment/whole_body.yaml says) and `scripts/measure_shared_torso.py` (`results/body/`)."),
        (compliance, "## Beyond the paper: a body that bends",
         "Joint and lateral compliance under gravity, learned with the geometry (docs/compliance.md): "
         "`bodyschema-run -m experiment=compliance` (the robust learner; the bending dual arm and arm12 "
         "as rigid, joint and joint + lateral models, DIRECT-L and random, 20 seeds; the known-compliance "
         "reference as conf/experiment/compliance.yaml says; `results/compliance/`) and "
         "`scripts/measure_compliance.py` (recorded data sets of our own, seeds 300–309, "
         "`results/compliance/recorded.csv`)."),
        (rendered, "## Beyond the paper: learning from rendered images",
         "baltazar in PyBullet with a stereo pair of fixed 640 × 480 cameras and an ArUco marker on the hand, "
         "found by OpenCV in every image (docs/images.md): `bodyschema-run -m experiment=rendered` (the robust "
         "learner, DIRECT-L and random, 20 seeds, `results/rendered/`), against the same runs given the exact "
         "projected pixels with 1 px noise (`world=sim`); the detection measured by "
         "`scripts/measure_rendered.py` on seeds 500–519 (`results/rendered/detection.csv`)."),
        (robot_time, "## Beyond the paper: robot time and batches",
         "Each run's simulated clock (trapezoidal moves at 1 rad/s and 2 rad/s², 0.5 s settle; "
         "docs/selection.md): `bodyschema-run -m experiment=robot_time` (the robust learner; DIRECT-L per "
         "observation, DIRECT-L per second of robot time (the D-optimal gain, searched over the joint box and the half-length moves) "
         "and random on baltazar and arm12, 15 minutes of robot time each, 20 seeds; "
         "`results/robot_time/`), and the same preset's DIRECT-L planning 10 configurations at a time "
         "(`method=robust_direct selector.batch_size=10`, `results/batch/`)."),
    ]
    for section, heading, intro in sections:
        if section:
            lines += ["", heading, "", intro, "", *_claims_table(section)]
    differing = [c for c in claims if c.holds == "no"]
    if differing:
        lines += ["", "## Where we differ from the paper", ""]
        for c in differing:
            lines.append(f"- **{c.claim}** — paper: {c.paper}; ours: {c.ours}. {notes.get(c.claim, '')}".rstrip())
    provenance = provenance_table(results)
    if provenance:
        lines += ["", "## What computed these tables", "",
                  "From each folder's `platform.json` (`bodyschema-collect` writes it from the runs' "
                  "`complete.json`). Tables with the kernels pinned (docs/reference.md, \"The same bytes on "
                  "another machine\") rerun to the same bytes on any x86-64 host with these library versions; "
                  "where it is not recorded, the tables were collected before 18 December, the host's "
                  "kernels computed them, and a rerun elsewhere may follow other DIRECT-L paths; they also "
                  "predate the robust learner's posterior track, so their robust rows report the filter's own "
                  "estimate (what `estimator.posterior_track=false` gives today). The `scripts/measure_*.py` "
                  "tables record no platform: of those with robust rows, `sensors/stereo.csv`, "
                  "`sensors/recorded.csv` and `compliance/recorded.csv` were computed on 18 December with the "
                  "kernels pinned and the posterior track.", "",
                  "| folder | kernels | libraries | runs |", "|---|---|---|---|", *provenance]  # fmt: skip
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
    "Active beats random on axis orientation (final relative orientation error)": (
        "RLS with DIRECT-L ends with the lower median orientation error in every experiment, but seed by seed "
        "it wins barely half the time except in fig5_real: RLS's final errors spread over a band wider than "
        "the gap. Which configurations DIRECT-L proposes follows the criterion's last bits, so both the "
        "medians and the count of winning seeds move when the numeric kernels change (docs/reference.md, "
        "\"The same bytes on another machine\"). The robust learner, the default, beats random clearly in "
        "every experiment (its section below)."
    ),
    "The wrist joints are the hardest to learn": (
        "It holds on baltazar (joints 5-6). On arm12 the last joint (wrist deviation) is by far the hardest, "
        "but second comes the forearm rotation (joint 10), whose axis passes only 5 cm from the marker in "
        "the arm12 geometry of bodyschema/robots.py — a small lever arm, as for the wrist; the paper's 12-joint "
        "geometry is unpublished."
    ),
}


def report_text(results: Path, commands: dict[str, str]) -> tuple[str, list[Claim]]:
    """(REPORT.md's text, the paper's claims) from the tables under ``results``; ``commands``: figure
    stem -> the command that regenerates it (from :func:`bodyschema.plot.build_all`)."""
    claims = evaluate_claims(results)
    robust = evaluate_claims(results, "robust_direct", "robust_random") + robust_targets(results)
    robust = [c for c in robust if c.holds != "n/a"]
    return render(claims, NOTES, commands, results, robust, sensor_claims(results), body_claims(results),
                  compliance_claims(results), robot_time_claims(results), noise_schedule_claims(results),
                  ukf_claims(results), rendered_claims(results)), claims  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    """``make report``: figures first, then results/REPORT.md."""
    from bodyschema.plot import build_all

    argv = sys.argv[1:] if argv is None else argv
    results = Path(argv[0]) if argv else Path("results")
    commands: dict[str, str] = {}
    print(f"make report: figures from the tables in {results}/", file=sys.stderr, flush=True)
    build_all(results, commands, verbose=True)
    print("make report: evaluating the paper's claims on the tables", file=sys.stderr, flush=True)
    text, claims = report_text(results, commands)
    (results / "REPORT.md").write_text(text)
    print(f"make report: wrote {results / 'REPORT.md'} ({sum(c.holds == 'yes' for c in claims)} of "
          f"{len(claims)} claims hold)", file=sys.stderr)  # fmt: skip
    print(results / "REPORT.md")


if __name__ == "__main__":
    main()
