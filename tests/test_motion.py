"""Robot time (bodyschema.motion): trapezoidal moves against hand-computed times, the run's clock, and the
travel-aware selector."""

import math

import numpy as np
import pandas as pd
import pytest
from hydra import compose, initialize_config_module

from bodyschema.config import ConfigError, RunConfig
from bodyschema.motion import Motion, trapezoid_time_s
from bodyschema.runner import run


def test_trapezoid_times_by_hand():
    # v = 1 rad/s, a = 2 rad/s²: the velocity limit is reached for Δ > v²/a = 0.5 rad
    # Δ = 0.5 (the boundary, triangular): 2 √(0.5 / 2) = 1.0 s; Δ = 0.2: 2 √0.1 = 0.6325 s;
    # Δ = 2.0 (trapezoid): 2 / 1 + 1 / 2 = 2.5 s; Δ = 0: 0 s; the sign of Δ does not matter
    times = trapezoid_time_s(np.array([0.5, 0.2, 2.0, 0.0, -2.0]), 1.0, 2.0)
    np.testing.assert_allclose(times, [1.0, 2 * math.sqrt(0.1), 2.5, 0.0, 2.5], rtol=1e-12)
    # continuous at the boundary: just above 0.5 rad, Δ/v + v/a → 0.5 + 0.5 = 1.0
    assert trapezoid_time_s(0.5 + 1e-9, 1.0, 2.0) == pytest.approx(1.0, abs=1e-8)


def test_a_configuration_change_takes_its_slowest_joint_plus_settle_and_measure():
    motion = Motion(np.array([1.0, 0.5, 2.0]), np.array([2.0, 1.0, 4.0]), settle_time_s=0.3, measure_time_s=0.1)
    start = np.zeros(3)
    goal = np.array([2.0, 0.2, -3.0])
    # joint 1: 2.5 s (above); joint 2 (v 0.5, a 1, Δ 0.2 ≤ 0.25: triangular) 2 √0.2 = 0.894 s;
    # joint 3 (v 2, a 4, Δ 3 > 1: trapezoid) 3/2 + 2/4 = 2.0 s → the slowest, 2.5 s
    assert motion.move_time_s(start, goal) == pytest.approx(2.5, rel=1e-12)
    assert motion.step_time_s(start, goal) == pytest.approx(2.9, rel=1e-12)
    both = motion.step_time_s(start, np.array([goal, np.zeros(3)]))  # vectorised over goals
    np.testing.assert_allclose(both, [2.9, 0.4], rtol=1e-12)


@pytest.mark.parametrize("kwargs, message", [
    ({"max_velocity": [1.0, 0.0]}, "robot.max_velocity: every entry must be a positive number"),
    ({"max_acceleration": [1.0, -2.0]}, "robot.max_acceleration: every entry must be a positive number"),
    ({"settle_time_s": -0.1}, "robot.settle_time_s must be >= 0"),
])  # fmt: skip
def test_bad_limits_are_refused_by_name(kwargs, message):
    given = {"max_velocity": [1.0, 1.0], "max_acceleration": [2.0, 2.0], **kwargs}
    with pytest.raises(ValueError, match=message):
        Motion(**given)


def _cfg(*overrides):
    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
        return RunConfig.from_dictconfig(compose(config_name="config", overrides=list(overrides)))


def test_the_limits_come_from_the_config_or_the_urdf():
    motion = _cfg("robot=arm12").robot.load().motion  # the built-ins carry no velocities: 1 rad/s
    np.testing.assert_array_equal(motion.max_velocity, np.full(12, 1.0))
    np.testing.assert_array_equal(motion.max_acceleration, np.full(12, 2.0))
    assert motion.settle_time_s == 0.5 and motion.measure_time_s == 0.0
    given = _cfg("robot=baltazar", "robot.max_velocity=[1,2,3,4,5,6]", "robot.max_acceleration=3").robot.load().motion
    np.testing.assert_array_equal(given.max_velocity, [1, 2, 3, 4, 5, 6])
    np.testing.assert_array_equal(given.max_acceleration, np.full(6, 3.0))
    with pytest.raises(ConfigError, match="robot.max_velocity has 2 entries; robot 'baltazar' has 6"):
        _cfg("robot=baltazar", "robot.max_velocity=[1,2]").robot.load()


def test_a_urdf_s_velocity_limits_are_used(tmp_path):
    from bodyschema.urdf import from_urdf

    urdf = tmp_path / "two.urdf"  # two joints, one with a velocity limit
    urdf.write_text("""<robot name="two"><link name="base"/><link name="l1"/><link name="l2"/>
<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
<limit lower="-1" upper="1" velocity="2.5" effort="1"/></joint>
<joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.3 0 0"/><axis xyz="0 1 0"/>
<limit lower="-1" upper="1" velocity="0" effort="1"/></joint></robot>""")
    robot = from_urdf(urdf, "base", "l2", (0.2, 0, 0))
    np.testing.assert_array_equal(robot.max_velocity, [2.5, np.nan])
    motion = _cfg("robot=urdf", f"robot.path={urdf}", "robot.base_link=base", "robot.tip_link=l2").robot.load().motion
    np.testing.assert_array_equal(motion.max_velocity, [2.5, 1.0])  # 0 in a URDF means none given


def test_the_run_clock_sums_every_move_from_home_and_converged_at_has_its_seconds(tmp_path):
    overrides = ["robot=baltazar4", "estimator=rls", "steps=12", "eval_every=3", "n_heldout=20", "seed=4",
                 "progress=false", "robot.settle_time_s=0.25", "robot.measure_time_s=0.05"]  # fmt: skip
    cfg = _cfg(*overrides)
    run(cfg, tmp_path / "run")
    m = pd.read_csv(tmp_path / "run" / "metrics.csv")
    # the configurations the run observed, in its timing order: replayed by the same stream
    from bodyschema.assembly import fresh_state

    state = fresh_state(cfg, cfg.noise.model())
    motion = state.learner_robot.motion
    at, clock, expected = state.learner_robot.home, 0.0, {0: 0.0}
    for step in range(1, 13):
        theta = state.selector.propose(state.estimator, state.learner_robot, state.streams.selector)
        clock += motion.step_time_s(at, theta)
        at = theta
        expected[step] = clock
        state.estimator.update(*state.world.measure(theta))
    np.testing.assert_allclose(m["robot_time_s"], [expected[s] for s in m["step"]], rtol=1e-12)
    # each observation: settle + measure (0.3 s) plus a move no longer than the widest joint range's
    longest = 0.3 + trapezoid_time_s(np.max(state.learner_robot.upper - state.learner_robot.lower), 1.0, 2.0)
    per_step = np.diff(m["robot_time_s"]) / 3
    assert np.all(per_step > 0.3 + 0.2) and np.all(per_step < longest)
    s = pd.read_csv(tmp_path / "run" / "summary.csv").iloc[0]
    for key in ("orient", "loc", "pred"):
        if pd.notna(s[f"converged_at_{key}"]):
            assert s[f"converged_at_{key}_s"] == pytest.approx(expected[int(s[f"converged_at_{key}"])], rel=1e-12)


def test_the_travel_aware_selector_moves_less_per_observation(tmp_path):
    base = ["robot=arm12", "selector=direct", "selector.max_evals=300", "steps=40", "eval_every=40",
            "n_heldout=20", "seed=7", "progress=false"]  # fmt: skip
    run(_cfg(*base), tmp_path / "plain")
    run(_cfg(*base, "selector.per_second=true"), tmp_path / "travel")
    plain, travel = (pd.read_csv(tmp_path / d / "metrics.csv")["robot_time_s"].iloc[-1] for d in ("plain", "travel"))
    assert travel < 0.85 * plain


def test_errors_read_at_robot_times_are_the_last_evaluated_before_each_time():
    from bodyschema.figures import over_robot_time

    rows = pd.DataFrame({"seed": [0, 0, 0, 1, 1], "step": [0, 10, 20, 0, 10], "robot_time_s": [0.0, 10.0, 20.0, 0.0, 4.0],
                         "orient_err_deg": [3.0, 2.0, 1.0, 9.0, 8.0]})  # fmt: skip
    table = over_robot_time(rows, "orient_err_deg", np.array([0.0, 5.0, 10.0, 15.0, 25.0]))
    np.testing.assert_array_equal(table[0], [3.0, 3.0, 2.0, 2.0, np.nan])  # past the run's end: no value
    np.testing.assert_array_equal(table[1], [9.0, np.nan, np.nan, np.nan, np.nan])
