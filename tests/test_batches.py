"""Batches (selector.batch_size): k configurations planned at once, each against the covariance as if the
ones before it had been observed (the linearised update does not depend on y), then observed one per step."""

import numpy as np
import pandas as pd
import pytest
from hydra import compose, initialize_config_module

from bodyschema import robots
from bodyschema.config import ConfigError, RunConfig, load_sensor_preset
from bodyschema.datasets import write_dataset
from bodyschema.estimators.rls import RLS
from bodyschema.observations import NoiseModel
from bodyschema.runner import run
from bodyschema.selectors import AsIfObserved
from bodyschema.selectors.direct import DirectSelector
from bodyschema.selectors.random import RandomSelector

NOISE = NoiseModel(1e-4, 0.0)


def _estimator(robot, seed=0, angle=0.3, length=0.1):
    rng = np.random.default_rng(seed)
    serial = isinstance(robot.chain, robots.Chain)
    prior = (robots.perturb if serial else robots.perturb_body)(robot.chain, rng, angle, length)
    axis_var, point_var = robots.box_variances(angle, length, "uniform")
    prior_var = prior.layout.prior_variance({"twist": (axis_var, point_var), "marker": point_var,
                                             "mount": robots.mount_variances(angle, length, "uniform")})
    return RLS().start(prior, prior_var, NOISE, robot.sensor)


def _robot(name: str, preset: str):
    robot = robots.load(name)
    sensor = load_sensor_preset(preset).build(robot.chain, robot)
    return robot.with_sensor(sensor)


@pytest.mark.parametrize("name, preset, trace_ratio", [("baltazar", "point", 0.64), ("dual_arm", "point", 0.709),
                                                       ("baltazar_humanoid", "head_stereo", 0.953)])  # fmt: skip
def test_the_planned_covariance_is_the_information_form_and_what_sequential_updates_give(name, preset, trace_ratio):
    """Point sensors, a tree's two hands, and head cameras that see some hands in some configurations."""
    robot = _robot(name, preset)
    est = _estimator(robot)
    thetas = robot.sample_completed(np.random.default_rng(1), est.chain, 6)
    view = AsIfObserved(est, robot)
    P0 = est.covariance.copy()
    for theta in thetas:
        view.observe(theta)
    np.testing.assert_array_equal(est.covariance, P0)  # planning leaves the estimator alone
    # independent truth: the information form at the estimate, (P0⁻¹ + Σ Hᵀ R⁻¹ H)⁻¹ over the seen entries
    info = np.linalg.inv(P0)
    n_seen = 0
    for theta in thetas:
        H = robot.sensor.measure(est.chain, theta)[1]
        rows = np.repeat(robot.sees_markers(est.chain, theta), robot.sensor.marker_dim)
        n_seen += rows.any()
        H, R = H[rows], est.measurement_cov[np.ix_(rows, rows)]
        info += H.T @ np.linalg.solve(R, H)
    expected = np.linalg.inv(info)
    scale = np.abs(expected).max()
    np.testing.assert_allclose(view.covariance, expected, rtol=0, atol=1e-9 * scale)
    # sequential updates with the same configurations, each observation the estimate's own prediction
    # (the mean does not move, so H is the same): the same covariance
    for theta in thetas:
        y = robot.sensor.hide_unseen(robot.sensor.measure(est.chain, theta)[0], robot.sees_markers(est.chain, theta))
        est.update(theta, y)
    np.testing.assert_allclose(est.covariance, view.covariance, rtol=0, atol=1e-9 * scale)
    # six observations teach something, not everything: tr P⁺ / tr P0 as measured, ± 0.02 (the head
    # cameras' 75 numbers include a gauge and the eyes' mounts, which six views barely touch)
    assert abs(np.trace(view.covariance) / np.trace(P0) - trace_ratio) < 0.02
    if preset == "head_stereo":
        assert 0 < n_seen < len(thetas)  # the head cameras see the hand in some of the configurations only


def test_a_direct_batch_spreads_where_repeating_the_plain_proposal_would_not():
    robot = robots.load("baltazar")
    est = _estimator(robot)
    selector = DirectSelector(max_evals=300)
    first = selector.propose(est, robot, np.random.default_rng(4))
    selector.batch_size = 4
    batch = selector.plan(est, robot, np.random.default_rng(4))
    assert len(batch) == 4
    np.testing.assert_array_equal(batch[0], first)  # the first of a batch is the sequential proposal
    # without the as-if update every proposal would be the first again (the estimate has not moved)
    gaps = [np.abs(a - b).max() for i, a in enumerate(batch) for b in batch[i + 1:]]
    assert min(gaps) > 0.05
    # each later one is worth more, at the covariance the plan had reached, than the first would be again
    view = AsIfObserved(est, robot)
    for i in range(1, 4):
        view.observe(batch[i - 1])
        prepared = selector.prepared(view, robot, np.random.default_rng(0))
        assert prepared.gain(batch[i]) > 1.05 * prepared.gain(batch[0])


def test_a_random_batch_draws_what_sequential_proposals_draw():
    robot = robots.load("baltazar")
    est = _estimator(robot)
    rng = np.random.default_rng(9)
    sequential = [RandomSelector().propose(est, robot, rng) for _ in range(5)]
    selector = RandomSelector()
    selector.batch_size = 5
    np.testing.assert_array_equal(selector.plan(est, robot, np.random.default_rng(9)), sequential)


def _cfg(*overrides):
    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
        return RunConfig.from_dictconfig(compose(config_name="config", overrides=list(overrides)))


def test_a_batch_run_plans_every_k_steps_and_resumes_mid_batch_to_the_same_bytes(tmp_path, monkeypatch):
    overrides = ["robot=baltazar4", "estimator=rls", "selector=direct", "selector.max_evals=150",
                 "selector.batch_size=4", "steps=22", "eval_every=2", "n_heldout=30", "seed=3", "checkpoint_every=6",
                 "progress=false"]  # fmt: skip
    calls = []
    propose = DirectSelector.propose

    def counted(self, *args):
        calls.append(1)
        if len(calls) == stop_at:
            raise KeyboardInterrupt
        return propose(self, *args)

    monkeypatch.setattr(DirectSelector, "propose", counted)
    stop_at = 0
    run(_cfg(*overrides), tmp_path / "whole")
    assert len(calls) == 24  # batches planned at steps 1, 5, ..., 21: the last one cut at step 22
    assert pd.read_csv(tmp_path / "whole" / "metrics.csv")["step"].iloc[-1] == 22
    # interrupted while planning the batch of step 21: the checkpoint at 18 holds steps 19 and 20 of its batch
    calls.clear()
    stop_at = 21
    with pytest.raises(KeyboardInterrupt):
        run(_cfg(*overrides), tmp_path / "split")
    calls.clear()
    stop_at = 0
    run(_cfg(*overrides), tmp_path / "split")
    assert len(calls) == 4  # only the batch of step 21: 19 and 20 came from the checkpoint, not planned again
    for name in ("metrics.csv", "joints.csv", "summary.csv", "model.yaml"):
        assert (tmp_path / "split" / name).read_bytes() == (tmp_path / "whole" / name).read_bytes(), name


def test_a_batch_of_one_is_the_sequential_run(tmp_path):
    base = ["robot=baltazar4", "estimator=rls", "selector=direct", "selector.max_evals=150", "steps=12",
            "eval_every=3", "n_heldout=30", "seed=2", "progress=false"]  # fmt: skip
    run(_cfg(*base), tmp_path / "default")
    run(_cfg(*base, "selector.batch_size=1"), tmp_path / "one")
    run(_cfg(*base, "selector.batch_size=3"), tmp_path / "three")
    default, one, three = (pd.read_csv(tmp_path / d / "metrics.csv") for d in ("default", "one", "three"))
    pd.testing.assert_frame_equal(default, one)
    assert not np.allclose(default["orient_err_deg"].iloc[1:], three["orient_err_deg"].iloc[1:])


@pytest.mark.parametrize("overrides, message", [
    (["selector.batch_size=0"], "selector.batch_size must be a positive integer, got 0"),
    (["selector.batch_size=2.5"], "selector.batch_size must be a positive integer, got 2.5"),
    (["world=dataset", "world.path={data}", "selector=pool", "selector.batch_size=2"],
     "selector.batch_size=2 plans configurations in the joint box; the rows of a recorded data set"),
])  # fmt: skip
def test_bad_batch_sizes_are_refused_by_name(tmp_path, overrides, message):
    data = tmp_path / "data.csv"
    write_dataset(data, robots.load("baltazar4"), NoiseModel(1e-6), 20, np.random.default_rng(0))
    with pytest.raises(ConfigError, match=message):
        run(_cfg("steps=2", "robot=baltazar4", *(o.format(data=data) for o in overrides)), tmp_path / "run")
