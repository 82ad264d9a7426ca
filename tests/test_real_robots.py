"""Real robots and recorded data: URDF against Pinocchio, export round trip, the dataset world,
the Learner API against the runner, bad data files, and diagnostics."""

import json
import math
import re
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from console import refusal_line
from hydra import compose, initialize_config_module

from bodyschema import Learner, robots, urdf
from bodyschema.config import ConfigError, RunConfig, load_sensor_preset
from bodyschema.datasets import read_dataset, write_dataset
from bodyschema.observations import NoiseModel, SimulatedWorld
from bodyschema.runner import RunStreams, run

pin = pytest.importorskip("pinocchio")
ROBOTS_DIR = next(Path(sys.prefix).glob("lib/python3*/site-packages/cmeel.prefix/share/example-robot-data/robots"))
BIN = Path(sys.executable).parent
URDF_CASES = [
    ("panda_description/urdf/panda.urdf", "panda_link0", "panda_hand", 7),
    ("ur_description/urdf/ur5_robot.urdf", "base_link", "tool0", 6),
    ("icub_description/robots/icub.urdf", "chest", "r_hand", 7),  # the iCub right arm
]


def _pinocchio_marker(path, base, tip, marker, names, theta):
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    q = pin.neutral(model)
    for name, angle in zip(names, theta):
        joint = model.joints[model.getJointId(name)]
        if joint.nq == 1:
            q[joint.idx_q] = angle
        else:  # continuous joints are (cos, sin) in Pinocchio
            q[joint.idx_q : joint.idx_q + 2] = np.cos(angle), np.sin(angle)
    pin.framesForwardKinematics(model, data, q)
    return (data.oMf[model.getFrameId(base)].inverse() * data.oMf[model.getFrameId(tip)]).act(marker)


@pytest.mark.parametrize("relpath, base, tip, n", URDF_CASES, ids=["panda", "ur5", "icub_right_arm"])
def test_from_urdf_matches_pinocchio(relpath, base, tip, n):
    path = ROBOTS_DIR / relpath
    marker = np.array([0.02, -0.01, 0.08])
    robot = urdf.from_urdf(path, base, tip, marker)
    assert robot.n_joints == n
    rng = np.random.default_rng(0)
    for theta in robot.sample(rng, 100):
        expected = _pinocchio_marker(path, base, tip, marker, robot.joint_names, theta)
        np.testing.assert_allclose(robot.chain.forward(theta), expected, rtol=0, atol=1e-9)
    # limits as Pinocchio reads them; home is 0 where the limits allow it, else the nearer limit
    model = pin.buildModelFromUrdf(str(path))
    for j, name in enumerate(robot.joint_names):
        joint = model.joints[model.getJointId(name)]
        if joint.nq == 1:
            assert (robot.lower[j], robot.upper[j]) == pytest.approx(
                (model.lowerPositionLimit[joint.idx_q], model.upperPositionLimit[joint.idx_q]))
    np.testing.assert_array_equal(robot.home, np.clip(0.0, robot.lower, robot.upper))
    if relpath.startswith("panda"):
        assert robot.home[3] == robot.upper[3] < 0  # panda_joint4 cannot reach 0: home at its upper limit


def _urdf(tmp_path, joints_xml):
    text = f"""<?xml version="1.0"?>
<robot name="toy">
  <link name="base"/><link name="a"/><link name="b"/><link name="tip"/><link name="loose"/>
  {joints_xml}
</robot>"""
    path = tmp_path / "toy.urdf"
    path.write_text(text)
    return path


def test_from_urdf_errors_name_the_joint_or_link(tmp_path):
    good = """<joint name="j1" type="continuous"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/></joint>
      <joint name="j2" type="fixed"><parent link="a"/><child link="b"/><origin xyz="0.3 0 0" rpy="0 0 1.5708"/></joint>
      <joint name="j3" type="revolute"><parent link="b"/><child link="tip"/><axis xyz="1 0 0"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"""
    robot = urdf.from_urdf(_urdf(tmp_path, good), "base", "tip")
    assert robot.joint_names == ("j1", "j3")  # the fixed joint is folded in
    np.testing.assert_allclose(robot.lower, [-math.pi, -1])
    np.testing.assert_allclose(robot.upper, [math.pi, 1])
    np.testing.assert_allclose(robot.chain.axes[1], [0, 1, 0], atol=1e-5)  # x rotated by the fixed joint's yaw
    np.testing.assert_allclose(robot.chain.points[1], [0.3, 0, 0])
    prismatic = good.replace('name="j3" type="revolute"', 'name="j3" type="prismatic"')
    with pytest.raises(ValueError, match="joint 'j3' is prismatic"):
        urdf.from_urdf(_urdf(tmp_path, prismatic), "base", "tip")
    with pytest.raises(ValueError, match="tip_link 'hand' is not a link"):
        urdf.from_urdf(_urdf(tmp_path, good), "base", "hand")
    with pytest.raises(ValueError, match="tip_link 'loose' is not below base_link 'base'"):
        urdf.from_urdf(_urdf(tmp_path, good), "base", "loose")
    with pytest.raises(ValueError, match="tip_link 'base' is not below base_link 'tip'"):
        urdf.from_urdf(_urdf(tmp_path, good), "tip", "base")
    with pytest.raises(ValueError, match="cannot read URDF file"):
        urdf.from_urdf(tmp_path / "nope.urdf", "base", "tip")
    (tmp_path / "broken.urdf").write_text("<robot name='toy'><link name='base'>")
    with pytest.raises(ValueError, match=r"broken.urdf: not valid XML \("):
        urdf.from_urdf(tmp_path / "broken.urdf", "base", "tip")
    for marker in ([0.1, 0.2], [0.1, 0.2, 0.3, 0.4], [0.0, float("nan"), 0.0]):
        with pytest.raises(ValueError, match="marker must be 3 finite numbers in the 'tip' frame"):
            urdf.from_urdf(_urdf(tmp_path, good), "base", "tip", marker)


def test_urdf_export_round_trip_reproduces_the_learned_kinematics(tmp_path):
    rng = np.random.default_rng(1)
    truth = robots.load("arm12")
    learned = truth.with_chain(robots.perturb(truth.chain, rng, 0.5, 0.2))
    urdf.to_urdf(learned, tmp_path / "learned.urdf")
    # the export claims no effort or velocity limit it does not know: URDF's required attributes, zero
    text = (tmp_path / "learned.urdf").read_text()
    limits = re.findall(r'<limit effort="([^"]+)" lower="([^"]+)" upper="([^"]+)" velocity="([^"]+)"/>', text)
    assert [(e, v) for e, _, _, v in limits] == [("0.0", "0.0")] * learned.n_joints
    back = urdf.from_urdf(tmp_path / "learned.urdf", "base_link", "marker")
    thetas = learned.sample(rng, 200)
    np.testing.assert_allclose(back.chain.forward(thetas), learned.chain.forward(thetas), rtol=0, atol=1e-9)
    assert back.joint_names == learned.joint_names
    np.testing.assert_allclose(back.lower, learned.lower)
    # and Pinocchio reads our export the same way
    marker = _pinocchio_marker(tmp_path / "learned.urdf", "base_link", "marker", np.zeros(3), back.joint_names,
                               thetas[0])  # fmt: skip
    np.testing.assert_allclose(marker, learned.chain.forward(thetas[0]), atol=1e-9)


def _cfg(*overrides):
    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
        return RunConfig.from_dictconfig(compose(config_name="config", overrides=list(overrides)))


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """600 rows of baltazar with sigma = 1 mm, a 5 deg / 2 cm perturbed prior."""
    folder = tmp_path_factory.mktemp("recorded")
    rng = np.random.default_rng(7)
    truth = robots.load("baltazar")
    write_dataset(folder / "data.csv", truth, NoiseModel(1e-6), 600, rng)
    robots.to_yaml(truth.with_chain(robots.perturb(truth.chain, rng, math.radians(5), 0.02)), folder / "prior.yaml")
    return folder


def _dataset_run(folder, out, selector, seed, steps=200, eval_every=10):
    cfg = _cfg("world=dataset", f"world.path={folder / 'data.csv'}", "robot=file", f"robot.path={folder / 'prior.yaml'}",
               f"selector={selector}", "noise.measurement_var_m2=1e-6", f"steps={steps}", f"eval_every={eval_every}",
               f"seed={seed}")  # fmt: skip
    run(cfg, out)
    return pd.read_csv(out / "metrics.csv")


def test_dataset_world_reaches_the_noise_floor_and_pool_beats_random(recorded, tmp_path):
    """The held-out error after 200 rows sits just above the noise floor (the mean norm of the held-out
    rows' own noise, which no model can remove); pool reaches 1.5× the floor in fewer rows than random in
    every seed. Measured, 5 seeds: final error 1.03–1.13× the floor (mean 1.07×); rows to 1.5×, pool
    12–16 (mean 13.2) against random 14–22 (mean 19.2), judged every 2 rows."""
    noise_floor = 1.5957691216 * 1e-3  # mean norm of 3-D Gaussian noise: 2 sqrt(2/pi) sigma, sigma = 1 mm
    target = 1.5 * noise_floor
    needed = {"random": [], "pool": []}
    finals = []
    for seed in range(5):
        for selector in needed:
            m = _dataset_run(recorded, tmp_path / f"{selector}{seed}", selector, seed, eval_every=2)
            assert m["orient_err_deg"].isna().all()  # no ground truth on recorded data
            assert (m["pred_max_m"] >= m["pred_median_m"]).all()
            finals.append(m["pred_err_m"].iloc[-1] / noise_floor)
            below = m.index[m["pred_err_m"] <= target]
            needed[selector].append(m["step"][below[0]] if len(below) else 10_000)
    # the floor bounds the error from below (a model below it would be fitting the held-out noise)
    assert 0.98 < np.mean(finals) < 1.12 and max(finals) < 1.2, finals
    assert all(p < r for p, r in zip(needed["pool"], needed["random"])), needed
    assert np.mean(needed["pool"]) <= 0.8 * np.mean(needed["random"]), needed
    summary = pd.read_csv(tmp_path / "pool0" / "summary.csv", keep_default_na=False)
    assert summary["converged_at_orient"].iloc[0] == "" and summary["n_observed"].iloc[0] == 200


def test_learner_loop_reproduces_the_runner(tmp_path):
    overrides = ["robot=baltazar4", "selector=direct", "steps=25", "eval_every=25", "n_heldout=20", "seed=4"]
    cfg = _cfg(*overrides)
    run(cfg, tmp_path)
    truth = robots.load("baltazar4")
    streams = RunStreams.from_seed(4)
    prior = truth.with_chain(robots.perturb(truth.chain, streams.init, cfg.init.angle_rad, cfg.init.length_m))
    assert cfg.estimator["name"] == "robust"  # the default learner, with its seeded multi-start stream
    learner = Learner(prior, estimator="robust", selector="direct", noise_var_m2=cfg.noise.measurement_var_m2,
                      state_noise_var=cfg.noise.state_noise_var, prior_var=cfg.init.prior_variance(4), seed=4)  # fmt: skip
    world = SimulatedWorld(truth, cfg.noise.model(), streams.noise)
    for _ in range(25):
        theta = learner.suggest()
        assert np.all(theta >= truth.lower) and np.all(theta <= truth.upper)
        learner.observe(theta, world.observe(theta))
    assert robots.to_yaml_text(learner.robot) == (tmp_path / "model.yaml").read_text()
    assert learner.predict(np.zeros(4)).shape == (3,) and learner.covariance.shape == (27, 27)


@pytest.mark.parametrize("estimator, selector", [("robust", "pool"), ("rls", "pool"), ("ukf", "pool"), ("batch", "pool"),
                                                ("hersch", "random"), ("sgd", "random")])  # fmt: skip
def test_learner_save_and_load_continue_exactly(tmp_path, estimator, selector):
    """Every estimator: 12 observations, saved, loaded, 8 more equal 20 straight, bit for bit (estimate,
    covariance and the next suggestion: the selector's random stream is restored too)."""
    truth = robots.load("baltazar")
    rng = np.random.default_rng(3)
    prior = truth.with_chain(robots.perturb(truth.chain, rng, 0.1, 0.03))
    world = SimulatedWorld(truth, NoiseModel(1e-4), np.random.default_rng(4))
    params = {"n_candidates": 500} if selector == "pool" else None
    estimator_params = {"refit_every": 5} if estimator == "batch" else None  # so that a fit falls on each side

    def drive(learner, n):
        for _ in range(n):
            theta = learner.suggest()
            learner.observe(theta, world.observe(theta))

    def new_learner():
        return Learner(prior, estimator=estimator, selector=selector, selector_params=params,
                       estimator_params=estimator_params, seed=1)  # fmt: skip

    straight = new_learner()
    drive(straight, 20)
    world.rng = np.random.default_rng(4)
    first = new_learner()
    drive(first, 12)
    first.save(tmp_path / "model.yaml")
    resumed = Learner.load(tmp_path / "model.yaml")
    drive(resumed, 8)
    np.testing.assert_array_equal(resumed.robot.chain.params(), straight.robot.chain.params())
    if straight.covariance is not None:
        np.testing.assert_array_equal(resumed.covariance, straight.covariance)
    np.testing.assert_array_equal(resumed.suggest(), straight.suggest())
    assert not np.array_equal(resumed.robot.chain.params(), first.robot.chain.params())  # it did learn after loading
    assert robots.from_yaml(tmp_path / "model.yaml").n_joints == 6  # still a plain robot file


def test_learner_refuses_unknown_or_unfit_pairs():
    prior = robots.load("baltazar")
    with pytest.raises(ValueError, match="needs a covariance"):
        Learner(prior, estimator="hersch", selector="direct")
    with pytest.raises(ValueError, match="selector 'simplex' is unknown"):
        Learner(prior, selector="simplex")


def test_learner_choose_picks_the_candidate_of_largest_gain():
    """Learner.choose among given configurations (a planner's reachable set) is the argmax of the
    criterion, computed here by the Joseph-form oracle."""
    from oracles import reference_gain

    truth = robots.load("baltazar4")
    prior = truth.with_chain(robots.perturb(truth.chain, np.random.default_rng(0), 0.1, 0.03))
    learner = Learner(prior, estimator="rls", selector="pool", seed=0)
    world = SimulatedWorld(truth, NoiseModel(1e-4), np.random.default_rng(1))
    for theta in truth.sample(np.random.default_rng(2), 10):
        learner.observe(theta, world.observe(theta))
    candidates = truth.sample(np.random.default_rng(3), 50)
    est = learner.estimator
    prepared = learner.selector.prepared(est, learner.robot, np.random.default_rng(0))
    oracle = np.array([reference_gain(est.chain, est.covariance, est.measurement_cov, prepared.G, t) for t in candidates])
    best = learner.choose(candidates)
    assert best == int(np.argmax(oracle)) and oracle[best] > np.sort(oracle)[-2]  # a strict best
    with pytest.raises(ValueError, match="cannot choose among recorded rows"):
        Learner(prior, estimator="rls", selector="direct").choose(candidates)


BAD_DATA = [
    (lambda t: t.drop(columns="x"), "missing column 'x'"),
    (lambda t: t.drop(columns="q6"), "joint columns q1, q2, q3, q4, q5 do not match the prior robot's 6 joints"),
    (lambda t: t.astype(object).assign(q3=lambda d: d["q3"].where(d.index != 4, "abc")),
     "line 6, column 'q3': value 'abc' is not a finite number"),
    (lambda t: t.assign(y=lambda d: d["y"].where(d.index != 9, np.nan)), "line 11, column 'y'"),
    (lambda t: t.assign(z=lambda d: d["z"].where(d.index != 2, 250.0)), "line 4, column 'z': value '250.0' is out of range"),
    (lambda t: t.assign(q1=lambda d: d["q1"].where(d.index != 0, 40.0)), "line 2, column 'q1'"),
]  # fmt: skip


@pytest.mark.parametrize("corrupt, message", BAD_DATA, ids=["no_x", "joint_count", "text", "nan", "z_units", "q_units"])
def test_bad_data_is_one_line_naming_file_row_column_and_exit_2(recorded, tmp_path, corrupt, message):
    table = pd.read_csv(recorded / "data.csv")
    bad = tmp_path / "bad.csv"
    corrupt(table).to_csv(bad, index=False)
    line = refusal_line(["world=dataset", f"world.path={bad}", "robot=file", f"robot.path={recorded / 'prior.yaml'}",
                         "steps=5"], tmp_path / "out")  # fmt: skip
    assert str(bad) in line and message in line, line
    assert not (tmp_path / "out" / "metrics.csv").exists()


def test_skip_bad_rows_warns_with_the_count(recorded, tmp_path, capsys):
    table = pd.read_csv(recorded / "data.csv")
    table.loc[[3, 8, 20], "x"] = np.nan
    table.to_csv(tmp_path / "bad.csv", index=False)
    data = read_dataset(tmp_path / "bad.csv", 6, skip_bad_rows=True)
    assert len(data) == 597 and 5 not in data.lines and 10 not in data.lines and 22 not in data.lines
    assert "skipped 3 of 600 rows" in capsys.readouterr().err


def test_diagnostics_flag_a_joint_the_data_never_moved(tmp_path):
    robot = robots.load("baltazar4")
    rng = np.random.default_rng(5)
    thetas = robot.sample(rng, 300)
    thetas[:, 2] = 0.0  # joint 3 never moves: its axis direction is not identifiable
    table = pd.DataFrame(thetas, columns=[f"q{i}" for i in range(1, 5)])
    table[["x", "y", "z"]] = robot.chain.forward(thetas) + 1e-3 * rng.standard_normal((300, 3))
    table.to_csv(tmp_path / "frozen.csv", index=False)
    robots.to_yaml(robot.with_chain(robots.perturb(robot.chain, rng, 0.05, 0.01)), tmp_path / "prior.yaml")
    run(_cfg(*_frozen_overrides(tmp_path)[:-1], "estimator=hersch"), tmp_path / "out")  # no covariance
    report = json.loads((tmp_path / "out" / "diagnostics.json").read_text())
    assert report["rank"] < report["n_observable_parameters"] == 19
    assert any("rank-deficient" in w for w in report["warnings"])
    # with a covariance, the frozen joint's axis keeps its prior uncertainty and is named
    run(_cfg(*_frozen_overrides(tmp_path)), tmp_path / "out_rls")
    report = json.loads((tmp_path / "out_rls" / "diagnostics.json").read_text())
    flagged = [w for w in report["warnings"] if "axis not identifiable" in w]
    assert flagged and all("humeral_rotation" in w for w in flagged), report["warnings"]
    good = {j["joint"]: j for j in report["joints"]}
    assert good["elbow"]["axis_sd_deg"] < 1.0 and good["humeral_rotation"]["axis_sd_deg"] > 5.0


def _frozen_overrides(folder):
    return ["world=dataset", f"world.path={folder / 'frozen.csv'}", "robot=file", f"robot.path={folder / 'prior.yaml'}",
            "noise.measurement_var_m2=1e-6", "steps=200", "init.axis_sd=0.3"]  # fmt: skip


def test_urdf_roll_pitch_yaw_is_scipys_extrinsic_xyz():
    """URDF's rpy is R = Rz(yaw) Ry(pitch) Rx(roll): scipy's extrinsic 'xyz' Euler angles, at random angles
    where every entry of the matrix matters (no zero or ±90° angle)."""
    from scipy.spatial.transform import Rotation

    from bodyschema.urdf import _rotation_rpy

    for rpy in np.random.default_rng(0).uniform(-3.0, 3.0, (20, 3)):
        np.testing.assert_allclose(_rotation_rpy(rpy), Rotation.from_euler("xyz", rpy).as_matrix(), atol=1e-14)


def test_a_saved_learner_keeps_its_sensor_parameters(tmp_path):
    """sensor_params survive save and load: the loaded learner's camera has the saved pixel noise, not the
    preset's 1 px."""
    robot = robots.load("baltazar")
    cfg = load_sensor_preset("pixel")
    placed = cfg.place(robot)
    learner = Learner(placed, estimator="rls", selector="random", sensor="pixel", sensor_params={"pixel_sd_px": 2.5})
    assert learner.robot.sensor.pixel_sd_px == 2.5
    learner.save(tmp_path / "model.yaml")
    loaded = Learner.load(tmp_path / "model.yaml")
    assert loaded.sensor_params == {"pixel_sd_px": 2.5} and loaded.robot.sensor.pixel_sd_px == 2.5


@pytest.mark.parametrize("value", [12.5, True, 3])
def test_the_learner_refuses_an_alignment_count_that_is_not_an_integer_of_at_least_the_minimum(value):
    with pytest.raises(ConfigError, match=rf"^align_after_obs must be an integer >= \d+, got {value!r}$"):
        Learner(robots.load("baltazar"), estimator="rls", selector="random", align_after_obs=value)
