"""What a new user meets first: collect never touching results/, compact tables, plotting a plain sweep,
documented keys without '+', shell completion, --help, progress off a terminal, and the one-line errors
and conveniences of the command-line tools (issue 'a project that stands on its own')."""

import json
import lzma
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

from bodyschema import Learner, datasets, robots, urdf
from bodyschema.collect import collect, default_out_dir
from bodyschema.collect import main as collect_main
from bodyschema.config import RunConfig
from bodyschema.figures import group_column
from bodyschema.plot import build_all
from bodyschema.progress import RunProgress, count_sweep_jobs, format_duration
from bodyschema.results import COMPACT_DIGITS, read_table, write_table
from bodyschema.selectors import build_selector

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
DATA = ROOT / "tests" / "data"


def _cli(name, *args, cwd=None, env=None, timeout=300):
    return subprocess.run([str(BIN / name), *map(str, args)], capture_output=True, text=True, cwd=cwd,
                          env={**os.environ, **(env or {})}, timeout=timeout, check=False)  # fmt: skip


def _compose(*overrides):
    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides))


# --- committed results are read-only to casual use ----------------------------------------------------


def _fake_sweep(root: Path, n_jobs: int = 2) -> Path:
    """A sweep folder whose jobs are real single runs (tiny), so collect sees what Hydra writes."""
    sweep = root / "sweep"
    for seed in range(n_jobs):
        res = _cli("bodyschema-run", "steps=3", "eval_every=1", "n_heldout=10", f"seed={seed}",
                   f"hydra.run.dir={sweep / f'seed_{seed}'}", "progress=false")  # fmt: skip
        assert res.returncode == 0, res.stderr
    return sweep


def test_collect_defaults_beside_the_sweep_and_announces_replacement(tmp_path, monkeypatch, capsys):
    sweep = _fake_sweep(tmp_path)
    assert default_out_dir(sweep) == tmp_path / "sweep-collected"
    monkeypatch.chdir(tmp_path)  # a results/ folder here must stay untouched
    (tmp_path / "results").mkdir()
    collect_main([str(sweep)])
    assert sorted(p.name for p in (tmp_path / "sweep-collected").iterdir()) == [
        "joints.csv", "metrics.csv", "platform.json", "summary.csv", "timing.csv"]  # fmt: skip
    assert list((tmp_path / "results").iterdir()) == []
    assert "replacing" not in capsys.readouterr().err
    collect_main([str(sweep)])
    assert "replacing the tables in" in capsys.readouterr().err
    metrics = pd.read_csv(tmp_path / "sweep-collected" / "metrics.csv")
    assert sorted(metrics["seed"].unique()) == [0, 1] and set(metrics["step"]) == {0, 1, 2, 3}


def test_compact_tables_round_to_significant_digits_and_are_byte_reproducible(tmp_path):
    frame = pd.DataFrame({"method": ["a", "b"], "step": ["10", "20"], "err": ["1.2345678901", "0.000123456789"],
                          "empty": ["", "3.5"]})  # fmt: skip
    (tmp_path / "t.csv.gz").write_bytes(b"an older compact form")
    path = write_table(frame, tmp_path, "t", compact=True)
    first = path.read_bytes()
    assert path.name == "t.csv.xz" and not (tmp_path / "t.csv").exists() and not (tmp_path / "t.csv.gz").exists()
    back = read_table(tmp_path, "t")
    assert back["step"].tolist() == [10, 20]  # integers exact
    assert back["err"].tolist() == [float(f"{1.2345678901:.{COMPACT_DIGITS}g}"), 0.000123457]
    assert back["err"][0] != 1.2345678901 and abs(back["err"][0] - 1.2345678901) < 1e-5
    assert np.isnan(back["empty"][0]) and back["empty"][1] == 3.5
    write_table(frame, tmp_path, "t", compact=True)
    assert path.read_bytes() == first  # xz writes no timestamp: the same table, the same bytes
    assert lzma.decompress(first).decode().splitlines()[0] == "method,step,err,empty"
    write_table(frame, tmp_path, "t")  # plain replaces compact
    assert (tmp_path / "t.csv").exists() and not path.exists()


def test_figures_read_only_known_presets(tmp_path):
    stray = tmp_path / "16-04-30"  # a sweep collected into results/ by hand
    stray.mkdir()
    pd.DataFrame({"robot": ["baltazar"], "selector": ["direct"], "median_select_time_s": [0.01]}).to_csv(
        stray / "timing.csv", index=False)
    assert build_all(tmp_path) == []


def test_committed_report_rebuilds_identically_from_the_committed_tables(tmp_path):
    """REPORT.md is computed from results/*.csv.xz: rebuilt from a copy it gives the same text."""
    import shutil

    from bodyschema import report

    for folder in (ROOT / "results").iterdir():
        if folder.is_dir() and folder.name != "figures":
            shutil.copytree(folder, tmp_path / folder.name)
    commands: dict[str, str] = {}
    build_all(tmp_path, commands, draw=False)  # the text needs the figures' commands; drawing them is another test's
    text = report.report_text(tmp_path, commands)[0].replace(str(tmp_path), "results")
    assert text == (ROOT / "results" / "REPORT.md").read_text()
    assert not (tmp_path / "figures").exists()


# --- plotting a plain sweep -----------------------------------------------------------------------------


def test_plot_groups_a_plain_sweep_by_the_labels_that_differ():
    table = pd.DataFrame({"method": [np.nan] * 4, "estimator": ["rls"] * 4, "selector": ["direct", "random"] * 2,
                          "robot": ["baltazar"] * 4, "seed": [0, 0, 1, 1], "step": [0, 0, 0, 0]})  # fmt: skip
    grouped, by = group_column(table)
    assert by == "run" and grouped[by].tolist() == ["direct", "random", "direct", "random"]
    same = table.assign(selector="direct")
    grouped, by = group_column(same)
    assert grouped[by].unique().tolist() == ["rls+direct"]
    named = table.assign(method=["m1", "m2", "m1", "m2"])
    assert group_column(named)[1] == "method"
    with pytest.raises(ValueError, match="no column 'nope'"):
        group_column(table, "nope")


def test_bodyschema_plot_draws_a_collected_plain_sweep(tmp_path):
    sweep = _fake_sweep(tmp_path)
    tables = collect([sweep], tmp_path / "c")
    res = _cli("bodyschema-plot", tables["metrics"], "--out", tmp_path / "fig")
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "fig.png").stat().st_size > 10_000


# --- Hydra conventions ------------------------------------------------------------------------------------


def test_documented_criterion_keys_need_no_plus():
    cfg = RunConfig.from_dictconfig(_compose("selector=direct", "selector.criterion=v_opt",
                                             "selector.criterion_params.n_reference=50"))  # fmt: skip
    assert build_selector(cfg.selector).criterion_.n_reference == 50
    cfg = RunConfig.from_dictconfig(_compose("selector=pool", "selector.criterion=a_opt_weighted",
                                             "selector.criterion_params.length_scale_m=0.2"))  # fmt: skip
    assert build_selector(cfg.selector).criterion_.length_scale_m == 0.2
    cfg = RunConfig.from_dictconfig(_compose("selector=direct", "selector.criterion_params.n_reference=50"))
    with pytest.raises(ValueError, match=r"n_reference=50: criterion 'a_opt' takes no parameters"):
        build_selector(cfg.selector)


def test_shell_completion_installs_and_answers():
    res = _cli("bodyschema-run", "-sc", "install=bash")
    assert res.returncode == 0 and "hydra_bash_completion" in res.stdout, res.stderr
    res = _cli("bodyschema-run", "-sc", "query=bash", env={"COMP_LINE": "bodyschema-run robot=", "COMP_POINT": "21"})
    assert res.returncode == 0, res.stderr
    assert set(res.stdout.split()) == {f"robot={p.stem}" for p in (ROOT / "conf" / "robot").glob("*.yaml")}


def test_help_describes_the_runner_and_every_group():
    res = _cli("bodyschema-run", "--help")
    assert res.returncode == 0 and "powered by Hydra" not in res.stdout
    assert "learns its own kinematic model" in res.stdout
    for group in ("robot", "estimator", "selector", "noise", "init", "camera", "world", "method", "setup",
                  "experiment"):  # fmt: skip
        options = ", ".join(sorted(p.stem for p in (ROOT / "conf" / group).glob("*.yaml")))
        assert f"{group}: {options}" in res.stdout


def test_unavailable_launcher_names_its_extra():
    res = _cli("bodyschema-run", "-m", "hydra/launcher=ray", "seed=0")
    assert res.returncode == 2
    assert res.stderr.strip() == ("bodyschema-run: error: hydra/launcher=ray needs the 'parallel' extra: "
                                  "in the bodyschema checkout, pip install -e '.[parallel]' (the extra is not on a "
                                  "package index)")  # fmt: skip


# --- progress ----------------------------------------------------------------------------------------------


class _Pipe:
    def __init__(self, tty: bool):
        self.tty, self.text = tty, ""

    def isatty(self):
        return self.tty

    def write(self, s):
        self.text += s

    def flush(self):
        pass


def test_progress_off_a_terminal_prints_a_line_every_interval(monkeypatch):
    now = [0.0]
    monkeypatch.setattr("bodyschema.progress.time.monotonic", lambda: now[0])
    pipe = _Pipe(tty=False)
    progress = RunProgress("run", 100, True, every_s=10.0, stream=pipe)  # starts at t = 0
    for step, t in ((10, 1.0), (20, 11.0), (25, 15.0), (30, 25.0)):
        now[0] = t
        progress.show({"step": step, "orient_err_deg": 1.5, "loc_err_m": 0.002, "pred_err_m": None})
    lines = pipe.text.splitlines()
    # t=1: too early; t=11: a line; t=15: only 4 s later; t=25: a line
    assert len(lines) == 2 and "\r" not in pipe.text
    assert lines[0] == "run: step 20/100  orient_err_deg 1.50 deg  loc_err_m 2.0 mm  (11s, about 44s left)"
    assert lines[1].startswith("run: step 30/100") and lines[1].endswith("(25s, about 58s left)")
    tty = _Pipe(tty=True)
    RunProgress("run", 100, True, stream=tty).show({"step": 1})
    assert tty.text.startswith("\rrun: step 1/100")
    quiet = _Pipe(tty=False)
    RunProgress("run", 100, False, every_s=0.0, stream=quiet).show({"step": 1})
    assert quiet.text == ""
    # a robot-time budget: 30 of 3000 steps, but 450 of 900 s of robot time, after 20 s: half done, 20 s left
    budget = _Pipe(tty=False)
    progress = RunProgress("run", 3000, True, every_s=0.0, stream=budget, budget_s=900.0)
    now[0] = 45.0
    progress.show({"step": 30, "robot_time_s": 450.0})
    assert budget.text.endswith("(20s, robot time 7m30s/15m00s, about 20s left)\n")


def test_format_duration():
    assert [format_duration(s) for s in (0.4, 59, 61, 3599, 3600, 7322)] == ["0s", "59s", "1m01s", "59m59s",
                                                                             "1h00m", "2h02m"]  # fmt: skip


def test_sweep_job_count_joins_preset_and_command_line():
    from hydra import compose as hcompose

    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
        cfg = hcompose(config_name="config", overrides=["experiment=fig3_baltazar"], return_hydra_config=True)
    OmegaConf.set_readonly(cfg, False)
    cfg.hydra.overrides.task = ["experiment=fig3_baltazar", "seed=range(0,3)"]
    methods = yaml.safe_load((ROOT / "conf" / "experiment" / "fig3_baltazar.yaml").read_text())
    n_methods = len(methods["hydra"]["sweeper"]["params"]["method"].split(","))
    assert n_methods >= 3 and count_sweep_jobs(cfg.hydra) == n_methods * 3  # the preset's methods x 3 seeds


def test_a_single_run_reports_progress_and_final_errors_off_a_terminal(tmp_path):
    res = _cli("bodyschema-run", "steps=30", "n_heldout=20", "progress_every_s=0", "hydra.run.dir=out", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "out/metrics.csv"  # relative, as the user would type it
    progress = [line for line in res.stderr.splitlines() if ": step " in line]
    assert [line.split(": step ")[1].split()[0] for line in progress] == ["0/30", "10/30", "20/30", "30/30"]
    summary = pd.read_csv(tmp_path / "out" / "summary.csv").iloc[0]
    warnings = json.loads((tmp_path / "out" / "diagnostics.json").read_text())["warnings"]
    lines = res.stderr.strip().splitlines()
    final = lines[-1 - len(warnings)]  # then the diagnostics' warnings, one line each
    assert lines[len(lines) - len(warnings):] == [f"bodyschema-run: warning: {w}" for w in warnings]
    assert final.startswith(f"after 30 observations: orientation {summary['final_orient_err_deg']:.2f}°")
    assert "bodyschema-plot out/metrics.csv" in final and "out/summary.csv" in final


# --- recorded data and the command-line tools -------------------------------------------------------------


def _named_dataset(tmp_path, rows=60):
    truth = robots.load("baltazar4")
    noise = __import__("bodyschema.observations", fromlist=["NoiseModel"]).NoiseModel(1e-6)
    data = datasets.write_dataset(tmp_path / "q.csv", truth, noise, rows, np.random.default_rng(3))
    table = pd.read_csv(tmp_path / "q.csv")
    table.columns = [*reversed(truth.joint_names), "x", "y", "z"]  # names, and in another order
    table[list(truth.joint_names)] = data.theta
    table.to_csv(tmp_path / "named.csv", index=False, float_format="%.17g")
    return truth, data


def test_dataset_columns_may_be_the_robots_joint_names(tmp_path):
    truth, data = _named_dataset(tmp_path)
    read = datasets.read_dataset(tmp_path / "named.csv", 4, joint_names=truth.joint_names)
    np.testing.assert_array_equal(read.theta, data.theta)
    np.testing.assert_array_equal(read.y, data.y)
    with pytest.raises(ValueError, match=r"expected q1 … q4 or the joint names a, b, c, d\)"):
        datasets.read_dataset(tmp_path / "named.csv", 4, joint_names=("a", "b", "c", "d"))


def test_steps_all_uses_every_training_row_and_labels_recorded_noise(tmp_path):
    truth, _ = _named_dataset(tmp_path, rows=50)
    robots.to_yaml(truth, tmp_path / "prior.yaml")
    res = _cli("bodyschema-run", "world=dataset", f"world.path={tmp_path / 'named.csv'}", "robot=file",
               f"robot.path={tmp_path / 'prior.yaml'}", "steps=all", "world.test_fraction=0.2",
               "noise.measurement_var_m2=1e-6", f"hydra.run.dir={tmp_path / 'run'}")  # fmt: skip
    assert res.returncode == 0, res.stderr
    summary = pd.read_csv(tmp_path / "run" / "summary.csv").iloc[0]
    assert summary["n_observed"] == 40 and summary["steps"] == 40  # 50 rows, 10 held out
    metrics = pd.read_csv(tmp_path / "run" / "metrics.csv")
    assert set(metrics["noise"]) == {"recorded"} and metrics["step"].iloc[-1] == 40
    res = _cli("bodyschema-run", "steps=all", "hydra.run.dir=x", cwd=tmp_path)
    assert res.returncode == 2 and "steps=all means every row of a recorded data set" in res.stderr


def test_bodyschema_dataset_takes_a_urdf_and_names_unknown_robots(tmp_path):
    res = _cli("bodyschema-dataset", "--robot", DATA / "two_link.urdf", "--base-link", "base", "--tip-link", "fore",
               "--marker", "0.25", "0", "0", "--rows", "5", "--out", tmp_path / "d.csv")  # fmt: skip
    assert res.returncode == 0, res.stderr
    table = pd.read_csv(tmp_path / "d.csv")
    robot = urdf.from_urdf(DATA / "two_link.urdf", "base", "fore", (0.25, 0, 0))
    np.testing.assert_allclose(table[["x", "y", "z"]].to_numpy(),
                               robot.chain.forward(table[["q1", "q2"]].to_numpy()), atol=0.1)  # fmt: skip
    res = _cli("bodyschema-dataset", "--robot", "baltazr", "--out", tmp_path / "x.csv")
    assert res.returncode == 2 and "built-in robot (arm12, baltazar, baltazar4, baltazar_humanoid, dual_arm, icub_upper)" in res.stderr
    res = _cli("bodyschema-dataset", "--robot", tmp_path / "panda.urdf", "--out", tmp_path / "x.csv")
    assert res.returncode == 2 and "needs --base-link and --tip-link" in res.stderr


def test_yaml_error_names_line_and_column(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: r\njoints:\n  - {name: a, axis: [0, 0, 1]\n")  # unclosed flow mapping on line 3
    with pytest.raises(ValueError, match=r"bad.yaml: line 4, column 1: not valid YAML"):
        robots.from_yaml(path)


def test_wrong_tip_link_lists_the_links():
    with pytest.raises(ValueError, match=r"tip_link 'hand' is not a link of robot .*; its links: base, fore, upper"):
        urdf.from_urdf(DATA / "two_link.urdf", "base", "hand")


def test_learner_refuses_a_configuration_outside_the_limits():
    robot = robots.load("baltazar4")
    learner = Learner(robot, selector="random", noise_var_m2=1e-4, seed=0)
    theta = np.zeros(4)
    theta[2] = robot.upper[2] + 0.01  # beyond the 1e-3 rad tolerance
    with pytest.raises(ValueError, match=r"theta\[2\] = .* outside the limits of joint 'humeral_rotation'"):
        learner.observe(theta, np.zeros(3))
    theta[2] = robot.upper[2] + 0.0005  # encoder overshoot within the tolerance is accepted
    learner.observe(theta, robot.chain.forward(theta))
    assert learner.n_observations_ == 1


def test_negative_progress_interval_is_refused():
    with pytest.raises(ValueError, match=r"^progress_every_s must be >= 0 seconds, got -1.0$"):
        RunConfig.from_dictconfig(_compose("progress_every_s=-1"))
