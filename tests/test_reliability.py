"""Reliability: bad input is one line and exit 2, killed runs leave valid files, concurrent sweeps do
not interfere, and the filter stays healthy in long and extreme runs."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from console import refusal_line

from bodyschema import criteria, robots
from bodyschema.body.kinematics import Chain
from bodyschema.collect import collect
from bodyschema.config import ConfigError, check_group_choices
from bodyschema.estimators import NumericalError, repair_covariance
from bodyschema.estimators.rls import RLS
from bodyschema.estimators.ukf import UKF
from bodyschema.observations import NoiseModel, SimulatedWorld
from bodyschema.runner import COMPLETE_MARKER, JOINT_COLUMNS, METRIC_COLUMNS

BIN = Path(sys.executable).parent


@pytest.mark.parametrize(
    "args, message",
    [(["robot=r2d2"], "robot=r2d2: no such robot; choose one of arm12, baltazar, baltazar4, baltazar_humanoid, dual_arm, file, icub_upper, urdf"),
     (["estimator=kalman"], "estimator=kalman: no such estimator; choose one of batch, hersch, rls"),
     (["selector=simplex"], "selector=simplex: no such selector; choose one of bayesopt, direct, pool, random"),
     (["hydra/launcher=slurmm"], "hydra/launcher=slurmm: no such hydra/launcher; choose one of basic, joblib"),
     (["experiment=fig7"], "experiment=fig7: no such experiment; choose one of compliance, criteria"),
     (["method=rls_random,rls_bogus"], "method=rls_bogus: no such method"),
     (["selector.criterion=e_opt"], "selector has no key 'criterion'; its keys: _target_, batch_size, max_tries, "
                                    "name"),
     (["selector=direct,pool", "selector.max_evals=5"], "selector has no key 'max_evals'; its keys: _target_, "
                                                        "batch_size, criterion, criterion_params, handover_sd, "
                                                        "n_candidates, name, posterior_samples")],
)  # fmt: skip
def test_unknown_group_options_and_keys_are_named_with_the_choices(args, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        check_group_choices(args)


def _cli(tmp_path, *args, env=None):
    return subprocess.run([str(BIN / "bodyschema-run"), *args, f"hydra.run.dir={tmp_path / 'run'}"],
                          capture_output=True, text=True, timeout=300, env=env)  # fmt: skip


@pytest.mark.parametrize(
    "args, message",
    [(["robot=r2d2"], "no such robot"), (["selector=direct", "selector.criterion=e_opt"], "criterion 'e_opt' is unknown"),
     (["noise.measurement_var_m2=-1"], "measurement_var_m2 must be > 0"), (["steps=many"], "steps"),
     (["selector=direct", "selector.max_evals=0"], "selector.max_evals must be a positive integer, got 0"),
     (["camera=baltazar_head", "camera.direction=[0,0,1]"], "sees the marker in none of 2000"),
     (["init.length_m=-0.1"], "init.angle_deg and init.length_m must be >= 0")],
)  # fmt: skip
def test_console_errors_are_one_line_exit_2_without_traceback(tmp_path, args, message):
    assert message in refusal_line(args, tmp_path / "run")


def test_hydra_full_error_shows_the_traceback(tmp_path):
    res = _cli(tmp_path, "steps=0", env={**os.environ, "HYDRA_FULL_ERROR": "1"})
    assert res.returncode != 0 and "Traceback" in res.stderr and "steps must be a positive integer" in res.stderr


def _check_files_whole(out: Path) -> None:
    metrics = pd.read_csv(out / "metrics.csv", keep_default_na=False)
    assert tuple(metrics.columns) == METRIC_COLUMNS
    numeric = metrics[["step", "orient_err_deg", "loc_err_m", "pred_err_m", "trace_p"]].apply(pd.to_numeric)
    assert numeric.notna().all().all()  # no cut-off row
    joints = pd.read_csv(out / "joints.csv")
    assert tuple(joints.columns) == JOINT_COLUMNS and joints.notna().all().all()
    timing = pd.read_csv(out / "timing.csv")
    assert timing.notna().all().all() and (np.diff(timing["step"]) == 1).all()
    if (out / "model.yaml").exists():
        robots.from_yaml(out / "model.yaml")


@pytest.mark.xdist_group("signals")  # signal timing: one at a time, on one worker
@pytest.mark.slow  # kills real sweeps: about 17 s
def test_sigkill_at_random_moments_leaves_only_complete_rows_and_resume_finishes(tmp_path):
    rng = np.random.default_rng(0)
    out = tmp_path / "run"
    args = [str(BIN / "bodyschema-run"), "selector=direct", "steps=4000", "eval_every=5", f"hydra.run.dir={out}"]
    for delay in sorted(rng.uniform(0.2, 3.5, size=4)):
        started = time.time()
        proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        # kill a random moment after this run began writing (start-up time varies between machines)
        deadline = started + 120
        while time.time() < deadline and proc.poll() is None and not (
            (out / "metrics.csv").exists() and (out / "metrics.csv").stat().st_mtime >= started
        ):
            time.sleep(0.05)
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        assert (out / "metrics.csv").exists(), "the run had not started writing"
        _check_files_whole(out)
        assert not (out / COMPLETE_MARKER).exists()
    res = subprocess.run(args[:2] + ["steps=30", "eval_every=5", f"hydra.run.dir={out}"], capture_output=True,
                         text=True, timeout=300)  # fmt: skip
    assert res.returncode == 0 and "skipped" not in res.stdout
    _check_files_whole(out)
    assert (out / COMPLETE_MARKER).exists() and len(pd.read_csv(out / "metrics.csv")) == 7


@pytest.mark.slow  # two real sweeps: about 8 s
def test_two_sweeps_at_the_same_time_do_not_interfere(tmp_path):
    procs = [subprocess.Popen([str(BIN / "bodyschema-run"), "-m", "experiment=smoke", f"hydra.sweep.dir={tmp_path / n}",
                               "hydra.launcher.n_jobs=1", "seed=0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for n in ("a", "b")]  # fmt: skip
    for proc in procs:
        assert proc.wait(timeout=600) == 0, proc.stderr.read().decode()[-2000:]
    a, b = collect([tmp_path / "a"], tmp_path / "ca"), collect([tmp_path / "b"], tmp_path / "cb")
    for table in ("metrics", "joints", "summary"):
        assert a[table].read_bytes() == b[table].read_bytes()


# --- numerical health ---------------------------------------------------------------------------


def test_repair_covariance_symmetrises_and_floors_eigenvalues():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(6, 6))
    P = A @ A.T + np.eye(6)
    same, repaired = repair_covariance(P)
    assert not repaired and np.array_equal(same, P)
    broken = P - 20 * np.outer(np.ones(6), np.ones(6)) / 6  # one negative eigenvalue
    fixed, repaired = repair_covariance(broken + 1e-9 * np.triu(np.ones((6, 6))))  # and a little asymmetric
    assert repaired and np.array_equal(fixed, fixed.T) and np.linalg.eigvalsh(fixed).min() > 0
    with pytest.raises(NumericalError, match="non-finite"):
        repair_covariance(np.full((3, 3), np.nan))


def _start(robot, seed, angle, length, noise, estimator=None):
    rng = np.random.default_rng(seed)
    est = (estimator or RLS()).start(robots.perturb(robot.chain, rng, angle, length),
                                     robots.prior_variance(robot.n_joints, angle, length, "uniform"), noise)  # fmt: skip
    return est, SimulatedWorld(robot, noise, rng), rng


def _healthy(est):
    """Finite, symmetric, positive definite, and so without a repair (the repair always returns such a
    matrix: a check after it alone would pass whatever the update did)."""
    assert np.all(np.isfinite(est.x)) and np.all(np.isfinite(est.P))
    np.testing.assert_array_equal(est.P, est.P.T)
    np.linalg.cholesky(est.P)
    assert est.n_repairs_ == 0


def test_non_finite_observations_are_rejected_and_counted():
    robot = robots.load("baltazar")
    est, world, rng = _start(robot, 2, 0.2, 0.05, NoiseModel(1e-4, 1e-8))
    x = est.x.copy()
    est.update(robot.sample(rng), np.array([np.nan, 0.0, 0.0]))
    est.update(robot.sample(rng), np.array([np.inf, 0.0, 0.0]))
    assert est.n_rejected_ == 2 and np.array_equal(est.x, x)


def test_20000_updates_on_arm12_stay_healthy():
    robot = robots.load("arm12")
    est, world, rng = _start(robot, 3, math.radians(30), 0.15, NoiseModel(1e-4, 1e-8))
    T = robot.sample(rng, 200)

    def prediction_error():
        return np.mean(np.linalg.norm(est.chain.forward(T) - robot.chain.forward(T), axis=1))

    for k, theta in enumerate(robot.sample(rng, 20_000), 1):
        est.update(theta, world.observe(theta))
        if k == 1000:
            after_1000 = prediction_error()
        if k % 5000 == 0:
            _healthy(est)
    # no drift: no worse than after 1,000 updates, and far below the 1 cm sensor noise
    assert prediction_error() <= after_1000 and prediction_error() < 4e-3
    assert est.n_repairs_ == 0


@pytest.mark.parametrize("var", [1e-12, 1e-8, 1e-4, 1e-2, 1.0])
@pytest.mark.parametrize("estimator", [RLS, UKF])
def test_noise_variance_from_1e_12_to_1_stays_healthy(var, estimator):
    robot = robots.load("baltazar")
    est, world, rng = _start(robot, 4, math.radians(10), 0.05, NoiseModel(var, 0.0), estimator())
    for theta in robot.sample(rng, 300):
        est.update(theta, world.observe(theta))
    _healthy(est)


def test_doubled_initial_error_stays_healthy():
    robot = robots.load("baltazar4")
    est, world, rng = _start(robot, 5, math.radians(90), 0.8, NoiseModel(0.01, 0.005))
    for theta in robot.sample(rng, 500):
        est.update(theta, world.observe(theta))
    _healthy(est)


def test_a_configuration_exactly_at_a_singularity():
    # the marker on joint 1's axis: at theta = 0 joint 1's rotation cannot move it
    base = robots.load("baltazar4")
    robot = base.with_chain(Chain(base.chain.axes, base.chain.points, [0.0, 0.3, 0.0]))
    est, world, rng = _start(robot, 6, 0.1, 0.03, NoiseModel(1e-6, 0.0))
    singular = np.zeros(4)
    H = robot.chain.param_jacobian(singular)
    assert np.allclose(H[:, :6], 0.0)  # joint 1's axis and point columns vanish
    for _ in range(200):
        est.update(singular, world.observe(singular))
    _healthy(est)
    prepared = criteria.get("a_opt").prepare(est.chain, est.P, 1e-6 * np.eye(3), robot, rng)
    gains = prepared.gains(np.vstack([singular, robot.sample(rng, 100)]))
    assert np.all(np.isfinite(gains)) and np.all(gains >= 0)


def test_metrics_report_repairs_and_rejections(tmp_path):
    from hydra import compose, initialize_config_module

    from bodyschema.config import RunConfig
    from bodyschema.runner import run

    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
        cfg = RunConfig.from_dictconfig(compose(config_name="config", overrides=["steps=10", "n_heldout=20"]))
    run(cfg, tmp_path)
    m = pd.read_csv(tmp_path / "metrics.csv")
    assert {"n_repairs", "n_rejected"} <= set(m.columns) and (m["n_rejected"] == 0).all()
    assert json.loads((tmp_path / "diagnostics.json").read_text())["n_measurements"] == 10
