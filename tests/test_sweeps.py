"""Sweeps: every preset composes, a smoke multirun on two joblib workers collects into tidy tables,
a rerun does no work, and an interrupted sweep resumes to exactly the result of an uninterrupted one."""

import filecmp
import itertools
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pandas as pd
import pytest
import yaml
from hydra import compose, initialize_config_module

from bodyschema.collect import collect
from bodyschema.config import RunConfig, build_component
from bodyschema.runner import COMPLETE_MARKER
from bodyschema.selectors import build_selector

ROOT = Path(__file__).resolve().parents[1]
PRESETS = sorted(p.stem for p in (ROOT / "conf" / "experiment").glob("*.yaml"))
METHODS = sorted(p.stem for p in (ROOT / "conf" / "method").glob("*.yaml"))
BIN = Path(sys.executable).parent


def _compose(*overrides, hydra=False):
    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides), return_hydra_config=hydra)


def _sweep_values(value: str) -> list[str]:
    if value.startswith("range("):
        start, stop = map(int, value[6:-1].split(","))
        return [str(v) for v in range(start, stop)]
    return value.split(",")


@pytest.mark.parametrize("preset", PRESETS)
def test_every_preset_composes_and_every_swept_job_instantiates(preset):
    params = _compose(f"experiment={preset}", hydra=True).hydra.sweeper.params
    assert "seed" in params and ("method" in params or "selector" in params)  # whole_body: the default learner
    swept = {k: _sweep_values(str(v)) for k, v in params.items() if k != "seed"}
    for combo in itertools.product(*swept.values()):
        overrides = [f"experiment={preset}"] + [f"{k}={v}" for k, v in zip(swept, combo)]
        cfg = RunConfig.from_dictconfig(_compose(*overrides))
        estimator = build_component(cfg.estimator, "estimator")
        selector = build_selector(cfg.selector)
        assert not selector.needs_covariance or estimator.has_covariance, combo
        assert cfg.robot.load() is not None and cfg.steps > 0


@pytest.mark.parametrize("method", METHODS)
def test_every_method_sets_a_valid_pair(method):
    cfg = RunConfig.from_dictconfig(_compose(f"method={method}"))
    estimator_name, selector_name = method.split("_")[:2]
    assert cfg.estimator["name"] == estimator_name and cfg.selector["name"] == selector_name


def test_paper_presets_match_spec_scenarios():
    fig5 = RunConfig.from_dictconfig(_compose("experiment=fig5_real"))
    assert (fig5.robot.name, fig5.steps, fig5.noise.measurement_var_m2, fig5.noise.state_noise_var) == (
        "baltazar4", 2000, 0.01, 0.005)  # fmt: skip
    assert (fig5.init.mode, fig5.init.angle_deg, fig5.init.length_m) == ("exact", 45.0, 0.4)
    doubled = RunConfig.from_dictconfig(_compose("experiment=doubled_init"))
    assert (doubled.init.angle_deg, doubled.init.length_m) == (90.0, 0.8)
    fig4 = RunConfig.from_dictconfig(_compose("experiment=fig4_arm12"))
    assert (fig4.robot.name, fig4.steps, fig4.noise.measurement_var_m2) == ("arm12", 1000, 1e-4)


def test_wheel_holds_every_module_and_config_file(tmp_path):
    """The built wheel (not the editable install) carries every module of bodyschema/ and every
    file of conf/ (as bodyschema/conf/): a package missed by discovery fails here."""
    res = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps",
                          "-w", str(tmp_path), str(ROOT)], capture_output=True, text=True, timeout=300)  # fmt: skip
    assert res.returncode == 0, res.stderr[-2000:]
    (wheel,) = tmp_path.glob("bodyschema-*.whl")
    shipped = set(zipfile.ZipFile(wheel).namelist())
    expected = {p.relative_to(ROOT).as_posix() for p in (ROOT / "bodyschema").rglob("*.py")}
    expected |= {p.relative_to(ROOT).as_posix() for p in (ROOT / "hydra_plugins").rglob("*.py")}  # the launcher
    expected |= {"bodyschema/" + p.relative_to(ROOT).as_posix() for p in (ROOT / "conf").rglob("*")
                 if p.is_file() and p.suffix in (".py", ".yaml")}  # fmt: skip
    assert expected - shipped == set()
    assert "bodyschema/conf/selector/direct.yaml" in shipped and "bodyschema/criteria/v_opt.py" in shipped


def _sweep(sweep_dir, *overrides, launcher=("hydra.launcher.n_jobs=2",)):
    res = subprocess.run(
        [str(BIN / "bodyschema-run"), "-m", "experiment=smoke", f"hydra.sweep.dir={sweep_dir}", *launcher,
         *overrides],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr[-2000:]
    return res.stdout


def _same_tables(a: dict, b: dict) -> bool:
    return all(filecmp.cmp(a[t], b[t], shallow=False) for t in ("metrics", "joints", "summary"))


@pytest.mark.slow  # a real multirun, collected and resumed: about 30 s
def test_smoke_multirun_collects_skips_and_resumes_exactly(tmp_path):
    params = yaml.safe_load((ROOT / "conf" / "experiment" / "smoke.yaml").read_text())["hydra"]["sweeper"]["params"]
    methods = set(params["method"].split(","))
    jobs = 2 * len(methods)  # seed: range(0,2)
    assert {"rls_random", "rls_direct", "hersch_random", "rls_pool", "robust_direct"} <= methods
    fresh = tmp_path / "fresh"
    out = _sweep(fresh)
    assert out.count("metrics.csv") == jobs and "skipped" not in out
    tables = collect([fresh], tmp_path / "collected-fresh")
    m = pd.read_csv(tables["metrics"])
    s = pd.read_csv(tables["summary"])
    assert {"experiment", "method", "seed", "step", "orient_err_deg"} <= set(m.columns)
    assert len(s) == jobs and set(s["method"]) == methods
    assert len(m) == jobs * 5  # steps 0, 5, 10, 15, 20
    assert len(pd.read_csv(tables["joints"])) == jobs * 5 * 4
    assert (m["experiment"] == "smoke").all()

    # the same sweep again does no work, starts no worker (the launcher decides) and leaves identical files
    assert "is launching" in out
    again = _sweep(fresh)
    assert again.count("(complete, skipped)") == jobs and "is launching" not in again
    assert _same_tables(tables, collect([fresh], tmp_path / "collected-again"))

    # interrupted: a subset (seed 0) finished, one of its runs killed midway; then the full sweep
    resumed = tmp_path / "resumed"
    shutil.copytree(fresh, resumed)
    not_started = sorted(resumed.glob("*,seed=1"))
    assert len(not_started) == len(methods)
    for job in not_started:
        shutil.rmtree(job)
    killed = resumed / "method=rls_direct,seed=0"
    (killed / COMPLETE_MARKER).unlink()
    lines = (killed / "metrics.csv").read_text().splitlines(keepends=True)
    (killed / "metrics.csv").write_text("".join(lines[:3]))
    (killed / "summary.csv").unlink()
    out = _sweep(resumed)
    assert out.count("(complete, skipped)") == len(methods) - 1 and out.count("metrics.csv") == jobs
    assert f"is launching {len(methods) + 1} jobs" in out  # only the killed run and the ones not started
    assert _same_tables(tables, collect([resumed], tmp_path / "collected-resumed"))


def test_collect_reports_missing_and_incomplete_sweeps(tmp_path):
    with pytest.raises(ValueError, match="no such sweep directory"):
        collect([tmp_path / "nope"], tmp_path / "out")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no complete run found"):
        collect([tmp_path / "empty"], tmp_path / "out")


def test_submitit_local_launcher_runs_a_job(tmp_path):
    out = _sweep(tmp_path / "submitit", "method=rls_random", "seed=0", launcher=("hydra/launcher=submitit_local",))
    assert (tmp_path / "submitit" / "method=rls_random,seed=0" / COMPLETE_MARKER).exists(), out


def test_collect_finds_runs_reached_through_links_and_ends_a_link_loop(tmp_path):
    """A sweep folder assembled from links to runs elsewhere is collected like any other (Path.rglob skips
    linked folders: those runs used to be left out without a word); a link back up the tree is walked once."""
    from bodyschema.collect import job_dirs

    (tmp_path / "elsewhere" / "run_a").mkdir(parents=True)
    (tmp_path / "elsewhere" / "run_a" / "metrics.csv").write_text("step\n0\n")
    (tmp_path / "elsewhere" / "run_a" / COMPLETE_MARKER).write_text("{}")
    sweep = tmp_path / "sweep"
    (sweep / "run_b").mkdir(parents=True)
    (sweep / "run_b" / "metrics.csv").write_text("step\n0\n")  # no marker: incomplete
    (sweep / "linked").symlink_to(tmp_path / "elsewhere" / "run_a")
    (sweep / "run_b" / "up").symlink_to(sweep)  # a loop
    complete, incomplete = job_dirs(sweep)
    assert complete == [sweep / "linked"] and incomplete == [sweep / "run_b"]
