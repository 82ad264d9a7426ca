"""Trees from recorded data and from a robot loop, and the iCub preset.

Independent truths: the true robot's own visibility (which cells a data set leaves empty), the true
tree's predictions on held-out configurations, the iCub URDF (the preset file must be what the
generator writes from it), and the closed-form count of what head cameras can identify.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bodyschema import robots
from bodyschema.config import RobotConfig, load_sensor_preset
from bodyschema.datasets import read_dataset, write_dataset
from bodyschema.observations import NoiseModel

ROOT = Path(__file__).resolve().parents[1]


def _measured(name: str, sensor: str):
    robot = robots.load(name)
    cfg = load_sensor_preset(sensor)
    robot = cfg.place(robot)
    return robot.with_sensor(cfg.build(robot.chain, robot))


def test_a_tree_data_set_names_its_joints_and_leaves_hidden_markers_empty(tmp_path):
    """iCub's head cameras see one hand but not the other in many rows: the file leaves exactly those
    cells empty (by the true robot's visibility), and reads back to what was written, NaN where empty."""
    robot = _measured("icub_upper", "head_stereo")
    path = tmp_path / "icub.csv"
    written = write_dataset(path, robot, NoiseModel(1e-6), 80, np.random.default_rng(4))
    header = path.read_text().splitlines()[0].split(",")
    assert header[:20] == list(robot.joint_names)
    assert header[20:] == [f"{m}.{c}" for m in ("right_hand", "left_hand") for c in ("u1", "v1", "u2", "v2")]
    hidden = ~robot.sees_markers(robot.chain, written.theta)  # (80, 2), the truth's own rule
    assert 5 <= hidden.sum() <= 75 and not hidden.all(axis=1).any()  # some rows miss one hand, none both
    table = pd.read_csv(path)
    for k, marker in enumerate(("right_hand", "left_hand")):
        cells = table[[f"{marker}.u1", f"{marker}.v2"]].isna().to_numpy()
        np.testing.assert_array_equal(cells[:, 0], hidden[:, k])
        np.testing.assert_array_equal(cells[:, 1], hidden[:, k])
    back = read_dataset(path, 20, joint_names=robot.joint_names, sensor=robot.sensor, named=True)
    np.testing.assert_array_equal(back.theta, written.theta)
    np.testing.assert_array_equal(np.isnan(back.y), np.isnan(written.y))
    np.testing.assert_allclose(back.y, written.y, rtol=1e-15, atol=0)  # %.17g: exact, NaN = NaN
    # the pixels are the true projections plus 1 px-scale noise, not something else
    truth = robot.sensor.predict(robot.chain, written.theta)
    seen = np.isfinite(written.y)
    assert 0.3 < np.abs(written.y[seen] - truth[seen]).mean() < 1.5


def _dual_arm_file(tmp_path: Path, rows: int = 40) -> Path:
    """A recorded data set of a dual_arm as built: 3 deg / 2 cm off the preset (the prior a run starts from)."""
    path = tmp_path / "dual.csv"
    robot = _measured("dual_arm", "point")
    rng = np.random.default_rng(1)
    built = robot.with_chain(robots.perturb_body(robot.chain, rng, np.radians(3.0), 0.02))
    write_dataset(path, built, NoiseModel(1e-6), rows, rng)
    return path


def _edited(path: Path, edit) -> Path:
    table = pd.read_csv(path)
    edit(table)
    out = path.with_name("edited.csv")
    table.to_csv(out, index=False, float_format="%.17g")
    return out


def _read(path: Path):
    robot = _measured("dual_arm", "point")
    return read_dataset(path, robot.n_joints, joint_names=robot.joint_names, sensor=robot.sensor, named=True)


def test_bad_tree_rows_name_the_file_line_and_column(tmp_path, capsys):
    path = _dual_arm_file(tmp_path)

    def half_empty(t):
        t.loc[1, "left_hand.y"] = np.nan

    with pytest.raises(ValueError, match=r"edited.csv: line 3, column 'left_hand.y': empty while marker 'left_hand' "
                                         r"has other values in that row"):  # fmt: skip
        _read(_edited(path, half_empty))

    def misspelt(t):
        t.columns = ["right_elbw" if c == "right_elbow" else c for c in t.columns]

    with pytest.raises(ValueError, match=r"edited.csv: no column for joint 'right_elbow' \(1 of the robot's 17 joints "
                                         r"missing; a tree's data set names every joint\); line 1, column 7 is "
                                         r"'right_elbw', which is not a joint of the robot"):  # fmt: skip
        _read(_edited(path, misspelt))

    def text(t):
        t["right_hand.z"] = t["right_hand.z"].astype(object)
        t.loc[4, "right_hand.z"] = "abc"

    with pytest.raises(ValueError, match=r"line 6, column 'right_hand.z': value 'abc' is not a finite number"):
        _read(_edited(path, text))

    def one_hand(t):  # rows 0, 2: the left hand not seen; row 3: no hand at all
        for row in (0, 2, 3):
            t.loc[row, [c for c in t.columns if c.startswith("left_hand.")]] = np.nan
        t.loc[3, [c for c in t.columns if c.startswith("right_hand.")]] = np.nan

    data = _read(_edited(path, one_hand))
    assert "dropped 1 of 40 rows that see no marker (first: line 5)" in capsys.readouterr().err
    assert len(data) == 39 and list(data.lines[:4]) == [2, 3, 4, 6]
    assert np.isnan(data.y[[0, 2], 3:]).all() and np.isfinite(data.y[[0, 2], :3]).all()
    assert np.isfinite(data.y[[1, 3]]).all()

    def blind(t):
        t.loc[:, [c for c in t.columns if "." in c]] = np.nan

    with pytest.raises(ValueError, match="no row sees any marker"):
        _read(_edited(path, blind))


def test_a_tree_learns_from_recorded_rows_with_one_hand_missing(tmp_path):
    """bodyschema-run on a recorded dual_arm data set (1 mm) whose every third row misses the left hand:
    the held-out error per hand falls from the prior's centimetres to the rows' own noise."""
    path = _dual_arm_file(tmp_path, 150)

    def hide(t):
        t.loc[::3, [c for c in t.columns if c.startswith("left_hand.")]] = np.nan

    data = _edited(path, hide)
    out = tmp_path / "run"
    res = subprocess.run([str(Path(sys.executable).parent / "bodyschema-run"), "robot=dual_arm", "world=dataset",
                          f"world.path={data}", "init=nominal", "steps=100", "noise.measurement_var_m2=1e-6",
                          f"hydra.run.dir={out}", "progress=false"],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert res.returncode == 0, res.stderr[-1500:]
    metrics = pd.read_csv(out / "metrics.csv")
    first, last = metrics.iloc[0], metrics.iloc[-1]
    for hand in ("right_hand", "left_hand"):
        assert 0.01 < first[f"pred_err_m_{hand}"] < 0.1  # the preset, 3 deg / 2 cm off the robot as built
        # measured 1.9 / 1.8 mm against noisy held-out rows, whose own noise floor is about 1.6 mm
        assert 1.2e-3 < last[f"pred_err_m_{hand}"] < 2.6e-3, hand
    assert last["pred_err_m"] == pytest.approx(np.nanmean([last["pred_err_m_right_hand"],
                                                           last["pred_err_m_left_hand"]]), rel=0.2)  # fmt: skip


def test_the_learner_learns_a_tree_from_rows_that_miss_a_hand(tmp_path):
    """Learner on dual_arm: NaN for a hand not seen, refused when half NaN; save and load continue exactly."""
    from bodyschema import Learner

    truth = robots.load("dual_arm")
    rng = np.random.default_rng(12)
    prior = truth.with_chain(robots.perturb_body(truth.chain, rng, np.radians(3.0), 0.02))
    learner = Learner(prior, estimator="robust", selector="direct", noise_var_m2=1e-6, seed=3)
    test = truth.sample(np.random.default_rng(5), 200)

    def error(model) -> float:
        return float(np.linalg.norm(model.predict(test).reshape(200, 2, 3) - truth.chain.marker_points(test),
                                    axis=-1).mean())  # fmt: skip

    before = error(learner)
    for i in range(60):
        theta = learner.suggest()
        y = truth.chain.marker_points(theta).ravel() + 1e-3 * rng.standard_normal(6)
        if i % 3 == 0:
            y[3:] = np.nan
        learner.observe(theta, y)
    after = error(learner)
    assert 0.02 < before < 0.06 and 3e-4 < after < 1.2e-3, (before, after)  # measured 34.7 and 0.68 mm
    learner.save(tmp_path / "model.yaml")
    again = Learner.load(tmp_path / "model.yaml")
    np.testing.assert_array_equal(again.predict(test), learner.predict(test))
    np.testing.assert_array_equal(again.suggest(), learner.suggest())
    half = truth.chain.marker_points(test[0]).ravel()
    half[4] = np.nan
    with pytest.raises(ValueError, match="observe: marker 'left_hand' is partly NaN"):
        learner.observe(test[0], half)
    with pytest.raises(ValueError, match="observe: y sees no marker"):
        learner.observe(test[0], np.full(6, np.nan))


def test_icub_upper_is_what_its_generator_writes_from_the_urdf():
    """The committed preset is the generator's output from example-robot-data's icub.urdf, byte for byte;
    its head cameras identify everything but the torso (20 twists x 4 + 2 markers x 3 - 3 torso x 4 = 74)."""
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import make_icub_upper
    finally:
        sys.path.pop(0)
    try:
        urdf = make_icub_upper.default_urdf()
    except FileNotFoundError:
        pytest.skip("example-robot-data is not installed")
    text = make_icub_upper.header(urdf.name) + robots.to_yaml_text(make_icub_upper.build(urdf))
    assert text == (ROOT / "bodyschema" / "data" / "icub_upper.yaml").read_text()
    robot = RobotConfig(name="icub_upper", known=["*.mount"]).load()
    assert robot.n_joints == 20 and robot.chain.marker_names == ("right_hand", "left_hand")
    assert np.all(robot.lower <= robot.home) and np.all(robot.home <= robot.upper)
    sensor = load_sensor_preset("head_stereo").build(robot.chain, robot)
    assert sensor.identifiable_rank(robot.chain, None) == 74
    from bodyschema.diagnostics import diagnose

    thetas = robot.sample(np.random.default_rng(0), 40)
    found = diagnose(robot.chain, robot.joint_names, thetas, None, 1.0, sensor)
    assert found["unobservable"] == {"blocks": ["torso_pitch", "torso_roll", "torso_yaw"], "other_directions": 0}
    torso = [j for j in found["joints"] if j["joint"].startswith("torso")]
    assert [j.get("unobservable") for j in found["joints"]].count(True) == 3 == len(torso)
    assert not any("joint 'torso" in w for w in found["warnings"])
    assert any("cannot see torso_pitch, torso_roll, torso_yaw" in w for w in found["warnings"])


def test_the_head_camera_metric_is_the_markers_in_the_cameras_frame():
    """pred_err_cam_m against a loop over camera poses and marker positions of truth and estimate."""
    from bodyschema import metrics

    truth = robots.load("baltazar_humanoid").chain
    rng = np.random.default_rng(8)
    est = robots.perturb_body(truth, rng, np.radians(2.0), 0.01)
    theta = robots.load("baltazar_humanoid").sample(rng, 30)
    p_true = truth.markers_in_camera(theta, "left_eye")
    expected = []
    for q in theta:
        R, t = est.camera_pose(q, "left_eye")
        R0, t0 = truth.camera_pose(q, "left_eye")
        expected.append(np.linalg.norm(R.T @ (est.marker_position(q, "hand") - t)
                                       - R0.T @ (truth.marker_position(q, "hand") - t0)))  # fmt: skip
    got = metrics.camera_frame_error_m(est, theta, "left_eye", p_true)
    assert got == pytest.approx(np.mean(expected), rel=1e-12) and 1e-3 < got < 0.1
    assert metrics.camera_frame_error_m(est, theta[:0], "left_eye", p_true[:0]) is None
