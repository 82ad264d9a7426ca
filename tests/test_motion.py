"""Robot time (bodyschema.motion): trapezoidal moves against hand-computed times, the run's clock, and the
travel-aware selector."""

import math

import numpy as np
import pandas as pd
import pytest
from hydra import compose, initialize_config_module

from bodyschema.config import ConfigError, RunConfig
from bodyschema.motion import Motion, trapezoid_reach_rad, trapezoid_time_s
from bodyschema.runner import run


def test_trapezoid_times_by_hand():
    # v = 1 rad/s, a = 2 rad/s²: the velocity limit is reached for Δ > v²/a = 0.5 rad
    # Δ = 0.5 (the boundary, triangular): 2 √(0.5 / 2) = 1.0 s; Δ = 0.2: 2 √0.1 = 0.6325 s;
    # Δ = 2.0 (trapezoid): 2 / 1 + 1 / 2 = 2.5 s; Δ = 0: 0 s; the sign of Δ does not matter
    times = trapezoid_time_s(np.array([0.5, 0.2, 2.0, 0.0, -2.0]), 1.0, 2.0)
    np.testing.assert_allclose(times, [1.0, 2 * math.sqrt(0.1), 2.5, 0.0, 2.5], rtol=1e-12)
    # continuous at the boundary: just above 0.5 rad, Δ/v + v/a → 0.5 + 0.5 = 1.0
    assert trapezoid_time_s(0.5 + 1e-9, 1.0, 2.0) == pytest.approx(1.0, abs=1e-8)


def test_the_reach_in_a_given_time_inverts_the_trapezoid():
    # v = 1 rad/s, a = 2 rad/s²: triangular up to t = 2 v / a = 1 s, a t² / 4; then v (t − v / a)
    times = np.array([0.0, 0.5, 1.0, 2.5, 4.0])
    np.testing.assert_allclose(trapezoid_reach_rad(times, 1.0, 2.0), [0.0, 0.125, 0.5, 2.0, 3.5], rtol=1e-12)
    distances = np.random.default_rng(3).uniform(0.0, 4.0, 200)
    for v, a in ((1.0, 2.0), (0.4, 3.0), (2.0, 0.5)):
        np.testing.assert_allclose(trapezoid_reach_rad(trapezoid_time_s(distances, v, a), v, a), distances, rtol=1e-12)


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


def test_the_travel_scales_search_shorter_and_shorter_moves_with_the_whole_budget():
    from bodyschema.assembly import fresh_state
    from bodyschema.selectors.direct import DirectSelector

    cfg = _cfg("robot=arm12", "estimator=robust", "seed=3")
    state = fresh_state(cfg, cfg.noise.model())
    robot, estimator = state.learner_robot, state.estimator
    motion = robot.motion
    start = robot.lower + 0.3 * (robot.upper - robot.lower)
    longest = trapezoid_time_s(np.maximum(robot.upper - start, start - robot.lower), 1.0, 2.0).max()
    values = {}
    for scales in (1, 4):
        selector = DirectSelector(max_evals=401, per_second=True, travel_scales=scales)
        selector.at_ = start
        seen = []
        objective = selector.objective

        def recording(prepared, robot_):
            inner = objective(prepared, robot_)
            return lambda theta: seen.append(theta.copy()) or inner(theta)

        selector.objective = recording
        theta = selector.propose(estimator, robot, np.random.default_rng(11))
        assert selector.last_evals_ == 401 and len(seen) == 401
        moves = motion.move_time_s(start, np.array(seen))
        values[scales] = (selector.objective(selector.prepared(estimator, robot, np.random.default_rng(0)), robot)(theta),
                          motion.move_time_s(start, theta))  # fmt: skip
        if scales == 4:  # 101, 100, 100, 100 evaluations in the boxes reached in T, T/2, T/4, T/8
            for k, (first, end) in enumerate(((0, 101), (101, 201), (201, 301), (301, 401))):
                assert moves[first:end].max() <= longest * 0.5**k * (1 + 1e-9)
                reach = trapezoid_reach_rad(longest * 0.5**k, 1.0, 2.0)  # the box, computed here
                lo, hi = np.maximum(robot.lower, start - reach), np.minimum(robot.upper, start + reach)
                points = np.array(seen[first:end])
                assert np.all(points >= lo - 1e-12) and np.all(points <= hi + 1e-12)
                # DIRECT's first trisections sample 1/6 and 5/6 of every side: the box is searched to its edges
                assert np.all(points.min(axis=0) <= lo + (hi - lo) / 6 + 1e-12)
                assert np.all(points.max(axis=0) >= hi - (hi - lo) / 6 - 1e-12)
    # the per-second gain found is larger with the short moves resolved (measured 0.143 -> 0.254, x 1.77),
    # and here the best is to measure again where the robot is (the smallest box's centre; 0.75 s -> 0 s)
    assert 1.5 * values[1][0] < values[4][0] < 2.1 * values[1][0]
    assert values[4][1] < 0.2 * values[1][1]


def test_a_travel_search_that_finds_no_gain_still_proposes_a_configuration_in_the_box():
    from bodyschema.selectors.direct import DirectSelector

    robot = _cfg("robot=baltazar").robot.load()
    selector = DirectSelector(max_evals=90, per_second=True, travel_scales=3)
    theta, evals = selector.search(lambda th: 0.0, robot, slice(None), seed=1)  # all out of view, say
    assert evals == 90
    assert np.all(theta >= robot.lower) and np.all(theta <= robot.upper)


def test_travel_scales_without_the_per_second_gain_are_refused_by_name():
    from bodyschema.selectors.direct import DirectSelector

    with pytest.raises(ValueError, match="selector.travel_scales=3 splits the search of the gain per second of robot "
                                         "time: it needs selector.per_second=true"):  # fmt: skip
        DirectSelector(travel_scales=3)
    assert DirectSelector(travel_scales=1).travel_scales == 1  # the default: the whole box, with or without


def test_the_motion_limits_cannot_be_changed_after_the_fact():
    motion = Motion(np.array([1.0, 2.0]), np.array([2.0, 2.0]))
    with pytest.raises(ValueError, match="read-only"):
        motion.max_velocity[0] = 5.0


def test_errors_read_at_robot_times_are_the_last_evaluated_before_each_time():
    from bodyschema.figures import over_robot_time

    rows = pd.DataFrame({"seed": [0, 0, 0, 1, 1], "step": [0, 10, 20, 0, 10], "robot_time_s": [0.0, 10.0, 20.0, 0.0, 4.0],
                         "orient_err_deg": [3.0, 2.0, 1.0, 9.0, 8.0]})  # fmt: skip
    table = over_robot_time(rows, "orient_err_deg", np.array([0.0, 5.0, 10.0, 15.0, 25.0]))
    np.testing.assert_array_equal(table[0], [3.0, 3.0, 2.0, 2.0, np.nan])  # past the run's end: no value
    np.testing.assert_array_equal(table[1], [9.0, np.nan, np.nan, np.nan, np.nan])


def test_a_robot_time_budget_ends_the_run_at_the_first_step_past_it(tmp_path):
    overrides = ["robot=baltazar4", "estimator=rls", "steps=200", "eval_every=1", "n_heldout=20", "seed=2",
                 "progress=false", "max_robot_time_s=30"]  # fmt: skip
    run(_cfg(*overrides), tmp_path / "budget")
    m = pd.read_csv(tmp_path / "budget" / "metrics.csv")
    clock = m["robot_time_s"].to_numpy()
    assert clock[-1] >= 30.0 > clock[-2]  # the step that reached 30 s is the last
    last = int(m["step"].iloc[-1])
    assert 12 <= last <= 24  # each observation takes 1-3 s here (measured: 17 steps)
    assert pd.read_csv(tmp_path / "budget" / "summary.csv")["steps"].iloc[0] == last
    # the same run capped by steps instead: the same bytes up to there
    run(_cfg(*overrides[:-1], f"steps={last}"), tmp_path / "steps")
    assert (tmp_path / "steps" / "metrics.csv").read_bytes() == (tmp_path / "budget" / "metrics.csv").read_bytes()


@pytest.mark.parametrize("value, message", [
    ("0", "max_robot_time_s must be a positive number of seconds or null, got 0"),
    ("-5", "max_robot_time_s must be a positive number of seconds or null, got -5"),
    ("abc", "max_robot_time_s must be a positive number of seconds or null, got 'abc'"),
    ("true", "max_robot_time_s must be a positive number of seconds or null, got True"),
])  # fmt: skip
def test_a_bad_robot_time_budget_is_refused_by_name(value, message):
    with pytest.raises(ConfigError, match=message):
        _cfg(f"max_robot_time_s={value}")


def test_a_robot_time_budget_on_recorded_data_is_refused_by_name(tmp_path):
    from bodyschema import robots
    from bodyschema.datasets import write_dataset
    from bodyschema.observations import NoiseModel

    data = tmp_path / "data.csv"
    write_dataset(data, robots.load("baltazar4"), NoiseModel(1e-6), 20, np.random.default_rng(0))
    cfg = _cfg("steps=2", "robot=baltazar4", "world=dataset", f"world.path={data}", "selector=pool",
               "max_robot_time_s=60")  # fmt: skip
    with pytest.raises(ConfigError, match="max_robot_time_s=60 stops a run by its robot clock, which a recorded data"):
        run(cfg, tmp_path / "run")
