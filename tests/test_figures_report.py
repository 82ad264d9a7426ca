"""Plotting and the report on small synthetic tables (no simulation): panels, files, hand-computed claims."""

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from bodyschema import figures, report, robots
from bodyschema.plot import build_all
from bodyschema.plot import main as plot_main

METHODS = ("rls_random", "rls_direct", "hersch_random")


def _metrics(rng, preset, robot="baltazar4", steps=range(0, 201, 10), seeds=range(4)):
    rows = []
    for method, rate in zip(METHODS, (0.01, 0.05, 0.001)):
        for seed in seeds:
            scale = rng.uniform(0.8, 1.2)
            for step in steps:
                decay = scale * np.exp(-rate * step)
                rows.append({"experiment": preset, "method": method, "robot": robot, "estimator": method.split("_")[0],
                             "selector": method.split("_")[1], "noise": "real", "seed": seed, "step": step,
                             "orient_err_deg": 30 * decay, "axis_err_deg": 40 * decay, "loc_err_m": 0.4 * decay,
                             "marker_err_m": 0.5 * decay, "pred_err_m": 0.8 * decay, "trace_p": 5 * decay})  # fmt: skip
    return pd.DataFrame(rows)


def _summary(converged):
    """converged: {method: [(orient, loc), ...] per seed}; None = never."""
    rows = []
    for method, per_seed in converged.items():
        for seed, (o, loc) in enumerate(per_seed):
            rows.append({"method": method, "seed": seed, "robot": "baltazar4", "converged_at_orient": o,
                         "converged_at_loc": loc, "converged_at_pred": None,
                         "final_orient_err_deg": 1.0 + (method == "rls_random") + seed * 0.1,
                         "final_loc_err_m": 0.01, "final_pred_err_m": 0.01})  # fmt: skip
    return pd.DataFrame(rows)


def test_convergence_figure_has_three_panels_and_writes_files(tmp_path):
    table = _metrics(np.random.default_rng(0), "fig5_real")
    fig = figures.convergence_figure(table, "synthetic")
    panels = [ax for ax in fig.axes if ax.get_xlabel() == "observations"]
    assert len(panels) == 3
    assert [ax.get_ylabel() for ax in panels] == [figures.METRIC_LABELS[m] for m in figures.PANELS]
    assert all(ax.get_yscale() == "log" for ax in panels)  # exponential decays span decades
    assert all(len(ax.lines) == 3 for ax in panels)  # one median line per method
    # the plotted values are the table's: per method and step the median over seeds (line) and the
    # quartiles (band), computed here with numpy
    steps = np.arange(0, 201, 10)
    for ax, metric in zip(panels, figures.PANELS):
        for line, band, method in zip(ax.lines, ax.collections, sorted(METHODS)):
            per_step = [table[(table["method"] == method) & (table["step"] == s)][metric].to_numpy() for s in steps]
            np.testing.assert_array_equal(line.get_xdata(), steps)
            np.testing.assert_allclose(line.get_ydata(), [np.median(v) for v in per_step], rtol=1e-12)
            vertices = band.get_paths()[0].vertices
            for s, v in zip(steps, per_step):
                at = vertices[np.isclose(vertices[:, 0], s), 1]
                assert np.isclose(at, np.percentile(v, 25)).any() and np.isclose(at, np.percentile(v, 75)).any()
            assert line.get_label() == figures._label(method)
    png, pdf = figures.save(fig, tmp_path / "fig")
    assert png.stat().st_size > 10_000 and pdf.stat().st_size > 1_000
    assert Image.open(png).size[0] > 1000


def test_method_colours_are_the_same_everywhere():
    assert figures.method_colour("rls_direct") == figures.method_colour("rls_direct", ["x", "rls_direct"])
    assert figures.method_colour("mine", ["mine", "other"]) != figures.method_colour("other", ["mine", "other"])


def test_build_all_writes_every_supported_figure(tmp_path):
    rng = np.random.default_rng(1)
    for preset in ("fig3_baltazar", "fig5_real"):
        (tmp_path / preset).mkdir()
        _metrics(rng, preset).to_csv(tmp_path / preset / "metrics.csv", index=False)
        _summary({m: [(50, 60), (None, 40), (70, 80)] for m in METHODS}).to_csv(tmp_path / preset / "summary.csv",
                                                                               index=False)  # fmt: skip
    truth = robots.load("baltazar4")
    joints = [{"method": "rls_direct", "seed": 0, "step": s, "joint": name,
               **{f"axis_{c}": truth.chain.axes[j][k] for k, c in enumerate("xyz")},
               **{f"point_{c}": truth.chain.points[j][k] + 0.1 / (1 + s) for k, c in enumerate("xyz")}}
              for s in range(0, 101, 10) for j, name in enumerate(truth.joint_names)]  # fmt: skip
    pd.DataFrame(joints).to_csv(tmp_path / "fig5_real" / "joints.csv", index=False)
    timing = pd.DataFrame({"method": ["rls_direct"] * 2, "robot": ["baltazar", "arm12"], "selector": ["direct"] * 2,
                           "median_select_time_s": [0.005, 0.007]})  # fmt: skip
    timing.to_csv(tmp_path / "fig3_baltazar" / "timing.csv", index=False)
    written = build_all(tmp_path)
    stems = {p.stem for p in written if p.suffix == ".png"}
    assert stems == {"fig3_baltazar", "fig3_baltazar_converged", "fig5_real", "fig5_real_converged", "fig6_joints",
                     "selection_time"}  # fmt: skip
    assert all(p.stat().st_size > 5_000 for p in written)
    fig6 = Image.open(tmp_path / "figures" / "fig6_joints.png")
    assert fig6.size[0] > fig6.size[1]  # 4 joints side by side


def test_plot_command_on_a_user_table(tmp_path, capsys):
    table = tmp_path / "metrics.csv"
    _metrics(np.random.default_rng(2), "mine").to_csv(table, index=False)
    plot_main([str(table), "--metric", "trace_p", "--by", "method", "--out", str(tmp_path / "mine")])
    assert (tmp_path / "mine.png").stat().st_size > 5_000
    with pytest.raises(SystemExit) as info:
        plot_main([str(table), "--by", "colour"])
    assert info.value.code == 2
    assert "no column 'colour'" in capsys.readouterr().err


def test_report_computes_converged_at_as_by_hand(tmp_path):
    (tmp_path / "fig5_real").mkdir()
    # rls_random: per-seed max(orient, loc) = 600, 500, never, 700 -> sorted 500, 600, 700, inf
    # -> median ('lower' of 4) = 600, q1 = 500, q3 = 700
    _summary({
        "rls_random": [(600, 300), (200, 500), (None, 100), (700, 650)],
        "rls_direct": [(50, 70), (60, 40), (30, 20), (90, 10)],  # max: 70, 60, 30, 90 -> median 60
        "hersch_random": [(None, None), (None, 1500), (1900, None), (100, 100)],
    }).to_csv(tmp_path / "fig5_real" / "summary.csv", index=False)  # fmt: skip
    claims = {c.claim: c for c in report.evaluate_claims(tmp_path)}
    rls = claims["Real setting: RLS with random exploration converges"]
    assert rls.ours == "600 [500, 700], 1 of 4 runs never" and rls.holds == "yes"
    active = claims["Real setting: active learning converges"]
    assert active.ours.startswith("60 [30, 70]") and active.holds == "yes"
    gradient = claims["Real setting: the gradient learner has not converged"]
    assert gradient.ours.startswith("never [100, never]") and gradient.holds == "yes"
    beats = claims["Active beats random on axis orientation (final relative orientation error)"]
    assert "active lower in 4/4 seeds" in beats.ours and beats.holds == "yes"
    assert claims["Doubled initial error: active learning converges"].holds == "n/a"
    text = report.render(list(claims.values()), report.NOTES, {}, tmp_path)
    assert text.count("\n| ") >= 9 and "| 600 [500, 700]" in text


def test_robust_targets_on_hand_computed_tables(tmp_path):
    """The robust learner's bars, each computed by hand from a constructed summary."""
    fig5 = _summary({"robust_direct": [(40, 20), (60, 30), (50, None), (30, 30)],  # one never: 50 x None
                     "robust_random": [(130, 20), (200, 30), (150, 60), (90, 30)]})
    fig5["final_loc_err_m"] = [0.005, 0.006, 0.02, 0.008] * 2
    doubled = _summary({"robust_direct": [(40, 40)] * 19 + [(None, 40)],
                        "robust_random": [(300, 100)] * 18 + [(None, None)] * 2})
    for name, table in (("fig5_real", fig5), ("doubled_init", doubled)):
        (tmp_path / name).mkdir()
        table.to_csv(tmp_path / name / "summary.csv", index=False)
    claims = {c.claim: c for c in report.robust_targets(tmp_path)}
    every = claims["Real setting: robust_direct converges in every run, median ≤ 80"]
    # sorted 30, 40, 60, inf: lower quartiles at indices 0, 1, 2 of 0..3
    assert every.holds == "no" and every.ours == "40 [30, 60], 1 of 4 runs never"
    ratio = claims["Real setting: robust_random's median at least 3× later"]
    assert ratio.ours.endswith("ratio 3.25") and ratio.holds == "yes"  # lower medians: 130 (of 90..200) / 40
    final = claims["Real setting: robust_direct after 2000 observations"]
    # final orientation 1.0 + 0.1 seed: median of 1.0, 1.1, 1.2, 1.3 = 1.15 > 1.0
    assert final.ours == "1.15° / 7.0 mm (median)" and final.holds == "no"
    assert claims["Doubled error: robust_direct converges in ≥ 19 of 20 runs, median ≤ 250"].holds == "yes"
    assert claims["Doubled error: robust_random converges in ≥ 19 of 20 runs by 2000"].holds == "no"  # 18 of 20


def test_sensor_claims_on_hand_computed_tables(tmp_path):
    """The sensor targets, each computed by hand from constructed tables of scripts/measure_sensors.py."""
    import numpy as np

    from bodyschema import figures
    from bodyschema.plot import sensor_tables

    folder = tmp_path / "sensors"
    folder.mkdir()
    nan = float("nan")
    stereo = pd.DataFrame({
        "comparison": "stereo",
        "label": ["rls pixels"] * 3 + ["rls triangulated"] * 3 + ["robust pixels"] * 3 + ["robust triangulated"] * 3,
        "seed": [1, 2, 3] * 4,
        # rls: seed 3's pixel run failed; medians over seeds 1, 2: 0.5 vs 1.0 -> 50 % lower, but a run lost
        "final_orient_err_deg": [0.4, 0.6, nan, 0.9, 1.1, 1.5, 0.3, 0.2, 0.25, 0.4, 0.5, 0.45],
    })  # fmt: skip
    pose = pd.DataFrame({"comparison": "pose", "label": ["pose"] * 2 + ["point"] * 2, "seed": [1, 2] * 2,
                         "final_orient_err_deg": 1.0,
                         "axis_err_deg_forearm_rotation": [0.2, 0.4, 3.0, 3.0],
                         "axis_err_deg_wrist_flexion": [0.5, 0.9, 3.0, 4.0]})  # fmt: skip
    recorded = pd.DataFrame({"comparison": "recorded", "label": ["robust"] * 2 + ["batch MAP"] * 2,
                             "seed": [1, 2, 1, 2], "final_orient_err_deg": nan,
                             "pred_err_m": [0.0105, 0.020, 0.010, 0.020],
                             "pred_orient_err_deg": [1.0, 2.3, 1.0, 2.0]})  # fmt: skip
    cost = pd.DataFrame({"comparison": "cost", "label": ["stereo", "point"], "seed": [1, 1],
                         "step_time_s": [0.03, 0.02]})  # fmt: skip
    for name, table in (("stereo", stereo), ("pose", pose), ("recorded", recorded), ("cost", cost)):
        table.to_csv(folder / f"{name}.csv", index=False)
    claims = report.sensor_claims(tmp_path)
    by_name = {c.claim: c for c in claims}
    rls = by_name["Stereo: rls pixels vs rls triangulated"]
    assert rls.ours.startswith("0.50° vs 1.00° (50% lower; 2 of 3 pixel runs finished") and rls.holds == "no"
    assert rls.ours.endswith("runs ending above 5°: 0 and 0)")
    robust = by_name["Stereo: robust pixels vs robust triangulated"]
    assert robust.ours.startswith("0.25° vs 0.45° (44% lower; 3 of 3") and robust.holds == "yes"
    wrist = by_name["Pose: the wrist axes learnable (baltazar, 1 cm / 1°, 300 obs.)"]
    # medians 0.3 vs 3.0 (0.1x) and 0.7 vs 3.5 (0.2x, at the bar)
    assert "(0.100×)" in wrist.ours and "(0.200×)" in wrist.ours and wrist.holds == "yes"
    rec = by_name["Recorded poses: the robust learner after 50 rows vs batch MAP"]
    # position ratios 1.05 and 1.0; orientation 1.0 and 1.15 > 1.1 on data set 2
    assert rec.ours.startswith("position 1.025× (worst 1.050×), orientation 1.075× (worst 1.150×)")
    assert rec.holds == "no"
    assert by_name["Stereo per-step cost on arm12 (RLS + DIRECT-L, 1000 evaluations)"].ours.endswith("(1.50×)")
    fig = figures.sensor_figure(sensor_tables(tmp_path), "t")
    stereo_axis, pose_axis, recorded_axis = fig.axes
    # the recorded panel's bars are the medians of the table (position in mm, orientation in degrees)
    heights = [round(p.get_height(), 6) for p in recorded_axis.patches]
    assert heights == [15.25, 15.0, 1.65, 1.5]
    # the stereo panel's box medians are the labels' medians over finished runs (each box adds 7 lines:
    # box, 2 whiskers, 2 caps, the median, the fliers)
    medians = [float(np.median(line.get_ydata())) for line in stereo_axis.lines[5::7]]
    assert medians == pytest.approx([0.5, 1.1, 0.25, 0.45])


def test_converged_at_boxes_and_selection_times_plot_the_tables_values():
    summary = _summary({"rls_direct": [(50, 60), (None, 40), (70, 80), (30, None)],
                        "rls_random": [(90, 100), (110, None), (None, None), (130, 150)]})  # fmt: skip
    fig = figures.converged_at_figure(summary, ("converged_at_orient", "converged_at_loc"), "t")
    for ax, column in zip(fig.axes, ("converged_at_orient", "converged_at_loc")):
        labels = [t.get_text() for t in ax.get_xticklabels()]
        for method, label in zip(("rls_direct", "rls_random"), labels):
            values = pd.to_numeric(summary.loc[summary["method"] == method, column]).dropna()
            assert (f"({4 - len(values)} never)" in label) if len(values) < 4 else ("never" not in label)
        expected = [np.median(pd.to_numeric(summary.loc[summary["method"] == m, column]).dropna()) for m in
                    ("rls_direct", "rls_random")]  # fmt: skip
        box_medians = [ax.lines[6 * k + 4].get_ydata()[0] for k in range(2)]  # per box: 2 whiskers, 2 caps, median, fliers
        assert box_medians == pytest.approx(expected), column
    timing = pd.DataFrame({"robot": ["baltazar", "baltazar", "arm12", "baltazar"], "selector": ["direct"] * 3 + ["pool"],
                           "median_select_time_s": [0.004, 0.006, 0.009, 0.002]})  # fmt: skip
    ax = figures.selection_time_figure(timing, {"baltazar": 6, "arm12": 12}).axes[0]
    lines = {line.get_label(): line for line in ax.lines if not line.get_label().startswith("_")}
    np.testing.assert_allclose(lines["direct"].get_xdata(), [6, 12])
    np.testing.assert_allclose(lines["direct"].get_ydata(), [5.0, 9.0])  # medians in ms
    np.testing.assert_allclose(lines["pool"].get_ydata(), [2.0])


def test_converged_at_boxes_are_on_a_log_scale_shared_between_figures():
    summary = _summary({"robust_direct": [(30, 20), (40, 30)], "rls_random": [(1300, 1900), (1500, None)]})
    fig = figures.converged_at_figure(summary, ("converged_at_orient", "converged_at_loc"), "t", (20.0, 1900.0))
    for ax in fig.axes:
        assert ax.get_yscale() == "log"  # a median of 35 and one of 1400 both readable
        assert ax.get_ylim() == pytest.approx((20.0 / 1.3, 1900.0 * 1.3))


def test_every_preset_method_has_its_own_strong_colour_and_a_readable_name():
    from matplotlib.colors import to_rgb

    colours = list(figures._PALETTE.values())
    assert len(set(colours)) == len(colours)
    for colour in colours + figures._SPARE:  # strong: no pale pastel (every channel above 0.75 is washed out)
        assert min(to_rgb(colour)) < 0.75, colour
    for method in figures._PALETTE:
        assert figures._label(method) != method and "_" not in figures._label(method)
    assert figures._label("robust+direct") == "robust, active (DIRECT-L)"
    assert figures._label("mine") == "mine"


def test_titles_count_the_seeds_truly():
    one = _metrics(np.random.default_rng(0), "p", seeds=range(1))
    assert figures.seed_phrase(*figures.group_column(one)) == "over 1 seed"
    mixed = pd.concat([_metrics(np.random.default_rng(0), "p"), _metrics(np.random.default_rng(1), "p", seeds=range(2))
                       .assign(method="rls_bayesopt")])  # fmt: skip
    assert figures.seed_phrase(*figures.group_column(mixed)) == "over 4 seeds (RLS, active (BO): 2)"
    assert figures.default_title(one, "folder") == "baltazar4, noise real"
    assert figures.default_title(pd.concat([one, one.assign(robot="arm12", noise="sim")]), "folder") == "folder"


def test_paper_figures_share_each_panels_scale(tmp_path):
    rng = np.random.default_rng(0)
    for preset, scale in (("fig3_baltazar", 1.0), ("fig5_real", 100.0)):
        (tmp_path / preset).mkdir()
        table = _metrics(rng, preset)
        table[["orient_err_deg", "loc_err_m", "pred_err_m"]] *= scale
        table.to_csv(tmp_path / preset / "metrics.csv", index=False)
    build_all(tmp_path)
    limits = {}
    for preset in ("fig3_baltazar", "fig5_real"):
        table = pd.read_csv(tmp_path / preset / "metrics.csv")
        fig = figures.convergence_figure(table, "t", ylims={m: figures.shared_range(
            [figures.band_range(pd.read_csv(tmp_path / p / "metrics.csv"), m) for p in ("fig3_baltazar", "fig5_real")])
            for m in figures.PANELS})  # fmt: skip
        limits[preset] = [ax.get_ylim() for ax in fig.axes[:3]]
    assert limits["fig3_baltazar"] == limits["fig5_real"]
    low, high = figures.band_range(pd.read_csv(tmp_path / "fig5_real" / "metrics.csv"), "orient_err_deg")
    assert limits["fig5_real"][0][1] == pytest.approx(high * 1.3)  # the larger preset sets the top, log-scaled


def test_plot_takes_a_joints_table_and_names_the_metrics_it_accepts(tmp_path, capsys):
    rng = np.random.default_rng(0)
    rows = [{"step": s, "joint": j, "axis_err_deg": 10 * np.exp(-0.01 * s) * rng.uniform(0.5, 2),
             "loc_err_m": 0.1 * np.exp(-0.01 * s)} for s in range(0, 101, 10) for j in ("shoulder", "elbow")]  # fmt: skip
    pd.DataFrame(rows).to_csv(tmp_path / "joints.csv", index=False)
    _metrics(rng, "p", seeds=range(1)).to_csv(tmp_path / "metrics.csv", index=False)
    plot_main([str(tmp_path / "joints.csv"), "--out", str(tmp_path / "j")])
    assert (tmp_path / "j.png").is_file()
    fig = figures.joint_errors_figure(pd.DataFrame(rows).assign(seed=0), "t")
    assert [line.get_label() for line in fig.axes[0].lines] == ["shoulder", "elbow"]
    np.testing.assert_allclose(fig.axes[1].lines[1].get_ydata(), [0.1 * np.exp(-0.01 * s) for s in range(0, 101, 10)])
    with pytest.raises(SystemExit) as code:
        plot_main([str(tmp_path / "metrics.csv"), "--metric", "orient_err"])
    assert code.value.code == 2
    assert capsys.readouterr().err.strip().startswith(
        f"bodyschema-plot: error: --metric orient_err: not a numeric column of {tmp_path / 'metrics.csv'}; it has "
        "orient_err_deg, axis_err_deg, loc_err_m")


def test_whole_body_claims_on_hand_computed_tables(tmp_path):
    """The whole-body targets from constructed experiment=whole_body tables: the humanoid's final
    reprojection median, DIRECT-L's wins at 200, iCub's camera-frame median and counts to 2 mm, detections."""
    import numpy as np

    from bodyschema import figures

    rows, summary = [], []
    for seed in range(4):
        for selector in ("direct", "random"):
            for step in (0, 100, 200, 500):  # humanoid: direct wins at 200 in seeds 0-2, not in 3
                px = {0: 100.0, 100: 3.0, 200: (1.0 + 0.5 * seed if selector == "direct" else 2.5), 500: 0.3 + 0.1 * seed}[step]
                rows.append({"setup": "humanoid", "robot": "baltazar_humanoid", "selector": selector, "seed": seed,
                             "step": step, "pred_err_px": px, "pred_err_cam_m": np.nan, "pred_err_m": 0.01,
                             "orient_err_deg_hand": 0.10 + 0.02 * seed})  # fmt: skip
                if selector == "direct":  # the head and eyes known: the arm's orientation error 0.09 … 0.15°
                    rows.append({"setup": "humanoid_known_head", "robot": "baltazar_humanoid", "selector": selector,
                                 "seed": seed, "step": step, "pred_err_px": px, "pred_err_cam_m": np.nan,
                                 "pred_err_m": 0.01, "orient_err_deg_hand": 0.09 + 0.02 * seed})  # fmt: skip
            for step in (0, 20, 40, 60, 80, 100):  # iCub: direct reaches 2 mm at 20 or 40, random at 60 or 80
                reach = (20 if seed % 2 else 40) if selector == "direct" else (60 if seed % 2 else 80)
                cam = 0.01 if step < reach else (0.0015 if step < 100 else 0.0008 + 0.0001 * seed)
                rows.append({"setup": "icub_upper", "robot": "icub_upper", "selector": selector, "seed": seed,
                             "step": step, "pred_err_px": 1.0, "pred_err_cam_m": cam, "pred_err_m": 0.01})
            for setup, steps, seen in (("humanoid", 500, 490 - seed), ("icub_upper", 100, 100 - 3 * seed)):
                summary.append({"setup": setup, "selector": selector, "seed": seed, "steps": steps, "n_observed": seen})
    folder = tmp_path / "whole_body"
    folder.mkdir()
    metrics = pd.DataFrame(rows)
    metrics.to_csv(folder / "metrics.csv", index=False)
    pd.DataFrame(summary).to_csv(folder / "summary.csv", index=False)
    by_name = {c.claim: c for c in report.body_claims(tmp_path)}
    final = by_name["The humanoid learns its head and eyes: reprojection after 500 observations"]
    assert final.ours.startswith("0.45 px median (IQR 0.38–0.53), 4 seeds") and final.holds == "yes"
    wins = by_name["The humanoid: DIRECT-L beats random at 200 observations"]
    assert wins.ours == "3 of 4 seeds (1.75 vs 2.50 px median)" and wins.holds == "yes"  # 3/4 is the bar
    head = by_name["The humanoid's arm, head and eyes learned vs the head and eyes known, after 500 observations"]
    # medians 0.13° (0.10 … 0.16) and 0.12° (0.09 … 0.15): 1.08×, within the 1.25× bar
    assert head.ours == "the arm's relative orientation 0.130° vs 0.120° median (1.08×), 4 seeds" and head.holds == "yes"
    cam = by_name["iCub upper body (20 joints, stereo head): after 100 observations"]
    assert cam.ours.startswith("0.95 mm median in the head camera's frame") and cam.holds == "yes"
    counts = by_name["iCub: observations to reach 2 mm, random vs DIRECT-L"]
    assert counts.ours == "70 vs 30 (median; 2.33×)" and counts.holds == "yes"
    seen = by_name["Under head cameras, DIRECT-L's chosen configurations give a detection"]
    # humanoid 490..487 of 500 (median 97.7 %), iCub 100..91 of 100 (median 95.5 %, worst 91 %)
    assert seen.ours == "humanoid: 97.7% median, worst run 97.4%; icub_upper: 95.5% median, worst run 91.0%"
    assert seen.holds == "yes"
    # the learned head 1.5× the known head's error: the claim fails
    metrics.loc[metrics["setup"] == "humanoid", "orient_err_deg_hand"] = 1.5 * (0.09 + 0.02 * metrics["seed"])
    metrics.to_csv(folder / "metrics.csv", index=False)
    head = {c.claim: c for c in report.body_claims(tmp_path)}[head.claim]
    assert head.ours.startswith("the arm's relative orientation 0.180° vs 0.120° median (1.50×)") and head.holds == "no"
    fig = figures.whole_body_figure(metrics, figures.WHOLE_BODY_METRICS, "t")
    humanoid, icub = fig.axes
    medians = {tuple(line.get_xdata()): line.get_ydata() for line in icub.get_lines()}
    assert np.allclose(medians[(0, 20, 40, 60, 80, 100)][-1], 0.95)  # mm: the median of 0.8 … 1.1 mm
    assert humanoid.get_yscale() == "log" and len(humanoid.get_lines()) == 2


def test_compliance_claims_on_hand_computed_tables(tmp_path):
    """experiment=compliance's targets from constructed tables: learned vs known at the last step (random),
    the rigid model's factor, and DIRECT-L's observations to random's last-step median; recorded data
    against batch MAP and pool against random."""
    import numpy as np

    from bodyschema import figures

    rows = []
    for seed in range(4):
        for model, known, selector, final in (("none", "", "random", 2.0), ("joint", "", "random", 0.40),
                                              ("joint", "True", "random", 0.36), ("joint", "", "direct", 0.30)):
            for step in (0, 100, 200, 300):
                if selector == "direct":  # reaches random's final median (0.40 + 0.01 × 1.5) at 200
                    err = {0: 30.0, 100: 0.9, 200: 0.40, 300: final}[step]
                else:
                    err = {0: 30.0, 100: 1.0, 200: 0.6, 300: final + 0.01 * seed}[step]
                rows.append({"setup": "bending_dual_arm", "compliance": model, "compliance_known": known,
                             "selector": selector, "seed": seed, "step": step, "pred_err_m": err * 1e-3})
    folder = tmp_path / "compliance"
    folder.mkdir()
    metrics = pd.DataFrame(rows).replace({"compliance_known": {"": np.nan}})
    metrics.to_csv(folder / "metrics.csv", index=False)
    pd.DataFrame([{"robot": r, "seed": s, "label": label, "compliance": c, "selector": sel, "final_err_m": e,
                   "worst_over_prior": w, "batch_ratio": b}
                  for r in ("dual_arm", "arm12") for s in (1, 2)
                  for label, c, sel, e, w, b in (("joint, pool", "joint", "pool", 1.6e-3, 0.5, 1.01 + 0.01 * s),
                                                 ("joint, random", "joint", "random", 1.7e-3, 0.6, 1.0),
                                                 ("geometry only, pool", "none", "pool", 2.5e-3, 0.7, 1.0))]
                 ).to_csv(folder / "recorded.csv", index=False)  # fmt: skip
    by_name = {c.claim: c for c in report.compliance_claims(tmp_path)}
    known = by_name["A bending dual arm (about 5 mm of sag, 1 mm tracker): compliance learned vs known, 300 observations"]
    # medians 0.415 (0.40 … 0.43) and 0.375 (0.36 … 0.39): 1.11×
    assert known.ours.startswith("0.415 vs 0.375 mm median held-out error (1.11×), 4 seeds") and known.holds == "yes"
    rigid = by_name["A bending dual arm: the geometric model against joint compliance, 300 observations"]
    assert rigid.ours == "2.015 vs 0.415 mm (4.9×)" and rigid.holds == "yes"
    active = next(c for name, c in by_name.items() if name.startswith("A bending dual arm: observations to"))
    assert active.ours == "200 vs 300 (median over 4 seeds; 0.67×)" and active.holds == "no"  # the bar is half
    batch = next(c for name, c in by_name.items() if name.startswith("Recorded bending data (our own"))
    # pool 1.02, 1.03 and random 1.00 per robot: median 1.01, worst 1.03
    assert "1.0100× the batch fit's (median; worst 1.0300×)" in batch.ours and batch.holds == "yes"
    pool = by_name["Recorded bending data: held-out error, joint compliance by pool and by random, and geometry only"]
    assert pool.ours.startswith("1.600 / 1.700 mm / 2.500 mm") and pool.holds == "yes"
    fig = figures.compliance_figure(metrics, "t")
    assert len(fig.axes) == 1 and len(fig.axes[0].get_lines()) == 4  # rigid, joint, known (random); joint (direct)


def test_noise_schedule_claims_and_the_rise_above_the_running_minimum_by_hand(tmp_path):
    # two seeds whose median curve after 200 observations is 1.0, 0.8, 1.0, 0.6, 0.66 (orientation) and
    # 0.004, 0.004, 0.0041, 0.004, 0.0039 (location): rises 1.0/0.8 - 1 = 25 % and 0.0041/0.004 - 1 = 2.5 %;
    # the early 30° at step 100 lies before the window and does not count
    steps = [100, 200, 210, 220, 230, 240]
    orient = {0: [30, 0.9, 0.7, 0.9, 0.5, 0.56], 1: [30, 1.1, 0.9, 1.1, 0.7, 0.76]}
    loc = {0: [0.1, 0.003, 0.003, 0.0031, 0.003, 0.0029], 1: [0.1, 0.005, 0.005, 0.0051, 0.005, 0.0049]}
    rows = [{"method": m, "seed": s, "step": t, "orient_err_deg": orient[s][i] * (1 if m == "robust_direct" else 2),
             "loc_err_m": loc[s][i]} for m in ("robust_direct", "robust_random") for s in (0, 1)
            for i, t in enumerate(steps)]  # fmt: skip
    metrics = pd.DataFrame(rows)
    assert report._rise_after(metrics, "robust_direct", "orient_err_deg") == pytest.approx(0.25, rel=1e-12)
    assert report._rise_after(metrics, "robust_direct", "loc_err_m") == pytest.approx(0.025, rel=1e-9)
    summary = _summary({"robust_direct": [(30, 20), (40, 30)], "robust_random": [(90, 20), (120, 30)]})
    summary["final_orient_err_deg"] = [0.5, 0.6, 1.0, 1.2]
    summary["final_loc_err_m"] = [0.002, 0.004, 0.005, 0.006]
    (tmp_path / "fig5_real").mkdir()
    summary.to_csv(tmp_path / "fig5_real" / "summary.csv", index=False)
    metrics.to_csv(tmp_path / "fig5_real" / "metrics.csv", index=False)
    claims = report.noise_schedule_claims(tmp_path)
    assert len(claims) == 3  # only the default's folder exists
    final, converged, rise = claims
    assert final.ours == "0.55° / 3.0 mm (median, 2 seeds)" and final.holds == "yes"
    # strict converged-at, the lower median of max(orient, loc) per run: 30 (of 30, 40) and 90 (of 90, 120)
    assert converged.ours == "90 against 30 (3.00×)" and converged.holds == "yes"
    assert rise.ours == ("largest rise above the running minimum direct orient 25%, direct loc 3%, random orient 25%, "
                         "random loc 3%")
    assert rise.holds == "no"


def test_the_map_floor_claim_applies_the_rise_bar_to_the_data_s_own_map_by_hand(tmp_path):
    # the MAP's median curves (two seeds) after 200: 1.0, 0.9, 0.95 (orientation, +5.6 %) and 2, 2, 2 mm
    # (flat); the reported ones 1.0, 0.8, 1.0 (+25 %) and 2, 2, 2.2 mm (+10 %); random doubles both
    steps = [190, 200, 210, 220]
    rows = []
    for m, k in (("robust_direct", 1.0), ("robust_random", 2.0)):
        for s, d in ((0, -0.1), (1, 0.1)):
            for t, best, mine, mine_mm in zip(steps, [9, 1.0, 0.9, 0.95], [9, 1.0, 0.8, 1.0], [9, 2, 2, 2.2]):
                rows.append({"method": m, "seed": s, "step": t, "map_orient_err_deg": k * (best + d),
                             "orient_err_deg": k * (mine + d), "map_loc_err_m": k * 2e-3 * (1 + d),
                             "loc_err_m": k * 1e-3 * (mine_mm + 2 * d)})  # fmt: skip
    assert report.map_floor_claim(tmp_path) is None  # no table, no claim
    (tmp_path / "fig5_real").mkdir()
    pd.DataFrame(rows).to_csv(tmp_path / "fig5_real" / "map_floor.csv", index=False)
    claim = report.map_floor_claim(tmp_path)
    assert claim.ours == ("largest rise above the running minimum direct orient 6% (reported 25%), direct loc 0% "
                          "(reported 10%), random orient 6% (reported 25%), random loc 0% (reported 10%), 2 seeds")
    assert claim.holds == "yes"
    pd.DataFrame(rows).assign(map_orient_err_deg=lambda f: f["orient_err_deg"]).to_csv(
        tmp_path / "fig5_real" / "map_floor.csv", index=False)
    assert report.map_floor_claim(tmp_path).holds == "no"  # the MAP's orientation now rises 25 %
    # no summary: the schedules' own claims need one; the floor's does not
    assert [c.claim for c in report.noise_schedule_claims(tmp_path)] == [claim.claim]
