"""A calibration you can trust: the tracker's frame, warnings on the console, strict runs, units,
the URDF written in place, checkpoints and resumption, and one-line errors."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from console import refusal_line
from hydra import compose, initialize_config_module
from scipy.spatial.transform import Rotation

from bodyschema import robots, urdf
from bodyschema.alignment import FrameAlignment
from bodyschema.body.kinematics import transform_chain
from bodyschema.config import RunConfig
from bodyschema.datasets import write_dataset
from bodyschema.observations import NoiseModel
from bodyschema.runner import refusal, run

pin = pytest.importorskip("pinocchio")
ROBOTS_DIR = next(Path(sys.prefix).glob("lib/python3*/site-packages/cmeel.prefix/share/example-robot-data/robots"))

BIN = Path(sys.executable).parent
UR5 = ROBOTS_DIR / "ur_description/urdf/ur5_robot.urdf"


def _cfg(*overrides):
    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
        return RunConfig.from_dictconfig(compose(config_name="config", overrides=list(overrides)))


def _frame(seed):
    rng = np.random.default_rng(seed)
    return Rotation.random(random_state=seed).as_matrix(), rng.uniform(-3.0, 3.0, 3)


def _tracker_data(tmp_path, rows=300, frame_seed=7, scale=1.0, build_error_deg=0.0):
    """UR5 data (σ = 0.5 mm, marker off the tool flange; the arm built off its URDF by up to
    ``build_error_deg`` and 4 cm) in a tracker frame; returns (path, R, t)."""
    robot = urdf.from_urdf(UR5, "base_link", "tool0", [0.05, 0.03, 0.1])
    if build_error_deg:
        robot = robot.with_chain(robots.perturb(robot.chain, np.random.default_rng(1), math.radians(build_error_deg),
                                                0.04))  # fmt: skip
    data = tmp_path / "ur5.csv"
    write_dataset(data, robot, NoiseModel(2.5e-7), rows, np.random.default_rng(frame_seed))
    table = pd.read_csv(data)
    R, t = _frame(frame_seed)
    table[["x", "y", "z"]] = (table[["x", "y", "z"]].to_numpy() @ R.T + t) * scale
    table.to_csv(data, index=False, float_format="%.17g")
    return data, R, t


def _ur5(data, *extra):
    return _cfg("robot=urdf", f"robot.path={UR5}", "robot.base_link=base_link", "robot.tip_link=tool0",
                "robot.marker=[0.05,0.03,0.1]", "world=dataset", f"world.path={data}",
                "noise.measurement_var_m2=2.5e-7", "progress=false", *extra)  # fmt: skip


def test_recorded_data_in_a_tracker_frame_learn_like_a_batch_fit(tmp_path):
    data, R, t = _tracker_data(tmp_path)
    run(_ur5(data, "steps=all"), tmp_path / "default")
    run(_ur5(data, "steps=all", "estimator=batch"), tmp_path / "batch")
    default = pd.read_csv(tmp_path / "default" / "summary.csv").iloc[0]
    batch = pd.read_csv(tmp_path / "batch" / "summary.csv").iloc[0]
    # measured 0.79 and 0.79 mm: the default within 5 % of batch (the bar), both near σ √3
    assert 0.6e-3 < batch["final_pred_err_m"] < 1.0e-3
    assert default["final_pred_err_m"] < 1.05 * batch["final_pred_err_m"]
    report = json.loads((tmp_path / "default" / "diagnostics.json").read_text())
    found = report["frame_alignment"]
    assert found["applied"] and found["n_rows"] == 240
    np.testing.assert_allclose(found["rotation_matrix"], R, rtol=0, atol=2e-3)  # the data's build is exact: noise only
    np.testing.assert_allclose(found["translation_m"], t, rtol=0, atol=2e-3)
    assert FrameAlignment.from_dict(found).describe().startswith("the measurement frame is the prior's base frame "
                                                                  "rotated")
    assert report["warnings"] == [] and 1.0 <= report["batch_comparison"]["ratio"] < 1.05  # measured 1.015


def test_a_runaway_noise_estimate_raises_the_alarm_and_recovers(tmp_path):
    # no alignment before learning: the learner meets a frame 30°+ and metres away from its prior
    data, _, _ = _tracker_data(tmp_path)
    run(_ur5(data, "steps=all", "world.align=false"), tmp_path / "run")
    report = json.loads((tmp_path / "run" / "diagnostics.json").read_text())
    assert report["frame_alignment"]["applied"] is False
    assert report["resolves"]["runaway_noise_alarms"] >= 1 and report["resolves"]["realigned_to_measurement_frame"] == 1
    assert any(w.startswith("the noise estimate ran away from the configured sd 0.5 mm") for w in report["warnings"])
    summary = pd.read_csv(tmp_path / "run" / "summary.csv").iloc[0]
    assert summary["final_pred_err_m"] < 1.0e-3  # recovered: 0.79 mm, as with the alignment
    assert report["noise"]["measurement_sd_m"] == pytest.approx(5e-4, rel=0.1)


def test_without_recovery_the_run_says_its_model_does_not_fit(tmp_path):
    data, _, _ = _tracker_data(tmp_path, rows=120)
    run(_ur5(data, "steps=all", "world.align=false", "estimator.runaway_ratio=1e9"), tmp_path / "run")
    report = json.loads((tmp_path / "run" / "diagnostics.json").read_text())
    # the learner did not re-solve by itself; the check against a batch fit did, and says so
    assert report["resolves"]["runaway_noise_alarms"] == 0
    comparison = report["batch_comparison"]
    assert comparison["recovered"] and comparison["ratio_before_recovery"] > 3  # measured 6.7
    assert comparison["ratio"] < 1.05 and not comparison["far_worse"]
    assert any("worse (RMS residual) than a batch fit of the same rows; it re-solved" in w for w in report["warnings"])


# --- units -----------------------------------------------------------------------------------------------


def test_millimetres_read_as_metres_are_named_and_world_units_reads_them(tmp_path):
    data, _, _ = _tracker_data(tmp_path, rows=100, scale=1000.0)
    with pytest.raises(ValueError, match=r"out of range in m \(.*did you mean millimetres\? set world.units=mm\)"):
        run(_ur5(data, "steps=20"), tmp_path / "m")
    run(_ur5(data, "steps=all", "world.units=mm"), tmp_path / "mm")
    assert pd.read_csv(tmp_path / "mm" / "summary.csv").iloc[0]["final_pred_err_m"] < 1.2e-3


# --- the URDF written in place ------------------------------------------------------------------------


def _pinocchio_position(path, names, theta, frame, reference):
    """Pinocchio's position of ``frame``'s origin in ``reference``'s frame at ``theta``."""
    from test_real_robots import _pinocchio_marker  # tests/ is on the path (pytest's prepend import mode)

    return _pinocchio_marker(path, reference, frame, np.zeros(3), names, theta)


@pytest.mark.parametrize("relpath, base, tip", [
    ("ur_description/urdf/ur5_robot.urdf", "base_link", "tool0"),
    ("panda_description/urdf/panda.urdf", "panda_link0", "panda_hand"),
    ("icub_description/robots/icub.urdf", "chest", "r_hand"),
], ids=["ur5", "panda", "icub_right_arm"])  # fmt: skip
def test_the_calibrated_urdf_keeps_the_users_file_and_matches_the_learned_model(tmp_path, relpath, base, tip):
    from lxml import etree

    source = ROBOTS_DIR / relpath
    robot = urdf.from_urdf(source, base, tip, [0.03, 0.02, 0.1])
    rng = np.random.default_rng(4)
    learned = robots.perturb(robot.chain, rng, math.radians(3.0), 0.02)  # a calibration that moved every joint
    R, t = _frame(4)
    in_tracker = transform_chain(learned, R, t)
    base_from_tracker = np.eye(4)
    base_from_tracker[:3, :3], base_from_tracker[:3, 3] = R.T, -R.T @ t
    written = tmp_path / "model.urdf"
    written.write_text(urdf.calibrated_urdf_text(source, base, tip, in_tracker, base_from_tracker))
    for theta in robot.sample(rng, 30):
        np.testing.assert_allclose(
            _pinocchio_position(written, robot.joint_names, theta, urdf.MARKER_LINK, urdf.MEASUREMENT_LINK),
            in_tracker.forward(theta), rtol=0, atol=1e-9)  # fmt: skip
    # importing it back gives the learned chain in the base frame
    back = urdf.from_urdf(written, base, urdf.MARKER_LINK)
    np.testing.assert_allclose(back.chain.forward(theta), learned.forward(theta), rtol=0, atol=1e-9)
    np.testing.assert_allclose(back.lower, robot.lower) and np.testing.assert_allclose(back.upper, robot.upper)
    # every original link, joint, limit, visual, collision and inertial is still there, unchanged but the origins
    old, new = etree.parse(str(source)).getroot(), etree.parse(str(written)).getroot()
    for tag in ("link", "joint", "visual", "collision", "inertial", "limit", "mesh", "transmission"):
        assert len(new.findall(f".//{tag}")) == len(old.findall(f".//{tag}")) + {"link": 2, "joint": 2}.get(tag, 0)
    path_joints = {j.name for j in urdf._path(urdf._parse(source), base, tip, source)}
    for before, after in zip(old.iter("joint"), new.iter("joint")):
        assert before.get("name") == after.get("name")
        if before.get("name") not in path_joints:
            assert etree.tostring(before) == etree.tostring(after)
        else:
            assert etree.tostring(before.find("limit")) == etree.tostring(after.find("limit")) if before.find(
                "limit") is not None else True  # fmt: skip


def test_the_calibrated_urdf_loads_in_pybullet_with_every_link_limit_and_visual(tmp_path):
    pybullet = pytest.importorskip("pybullet")
    robot = urdf.from_urdf(UR5, "base_link", "tool0", [0.05, 0.03, 0.1])
    rng = np.random.default_rng(6)
    learned = robots.perturb(robot.chain, rng, math.radians(3.0), 0.02)
    R, t = _frame(6)
    base_from_tracker = np.eye(4)
    base_from_tracker[:3, :3], base_from_tracker[:3, 3] = R.T, -R.T @ t
    # written where the original's mesh paths resolve, as model.urdf would sit in the user's package
    package = tmp_path / "example-robot-data" / "robots" / "ur_description"
    (package / "urdf").mkdir(parents=True)
    (package / "meshes").symlink_to(UR5.parents[1] / "meshes")
    written = package / "urdf" / "model.urdf"
    written.write_text(urdf.calibrated_urdf_text(UR5, "base_link", "tool0", transform_chain(learned, R, t),
                                                 base_from_tracker))  # fmt: skip
    client = pybullet.connect(pybullet.DIRECT)
    try:
        original = pybullet.loadURDF(str(UR5), physicsClientId=client)
        body = pybullet.loadURDF(str(written), useFixedBase=True, physicsClientId=client)

        def joints(b):
            return {info[1].decode(): info for info in (pybullet.getJointInfo(b, i, physicsClientId=client)
                                                        for i in range(pybullet.getNumJoints(b, physicsClientId=client)))}  # fmt: skip

        before, after = joints(original), joints(body)
        assert set(after) == set(before) | {f"{urdf.MARKER_LINK}_joint", f"{urdf.MEASUREMENT_LINK}_joint"}
        for name, info in before.items():  # type, limits, effort, velocity and child link names kept
            assert (after[name][2], after[name][8:12], after[name][12]) == (info[2], info[8:12], info[12]), name
        visuals = {v[1] for v in pybullet.getVisualShapeData(original, physicsClientId=client)}
        assert visuals <= {v[1] for v in pybullet.getVisualShapeData(body, physicsClientId=client)}
        index = {name: info[0] for name, info in after.items()}
        marker, frame = index[f"{urdf.MARKER_LINK}_joint"], index[f"{urdf.MEASUREMENT_LINK}_joint"]
        for theta in robot.sample(rng, 10):
            for name, angle in zip(robot.joint_names, theta):
                pybullet.resetJointState(body, index[name], angle, physicsClientId=client)
            p_marker = np.array(pybullet.getLinkState(body, marker, physicsClientId=client)[4])
            p_frame, q_frame = pybullet.getLinkState(body, frame, physicsClientId=client)[4:6]
            R_frame = np.array(pybullet.getMatrixFromQuaternion(q_frame)).reshape(3, 3)
            # PyBullet works in float32 in places: its link poses agree to a few micrometres
            np.testing.assert_allclose(R_frame.T @ (p_marker - p_frame), R @ learned.forward(theta) + t, rtol=0,
                                       atol=1e-5)  # fmt: skip
    finally:
        pybullet.disconnect(client)


def test_a_urdf_run_writes_model_urdf_in_place(tmp_path):
    data, R, t = _tracker_data(tmp_path, rows=150)
    run(_ur5(data, "steps=all"), tmp_path / "run")
    learned = robots.from_yaml(tmp_path / "run" / "model.yaml")
    written = tmp_path / "run" / "model.urdf"
    assert "ur5" in written.read_text() and 'name="wrist_3_link"' in written.read_text()
    for theta in learned.sample(np.random.default_rng(0), 10):
        np.testing.assert_allclose(
            _pinocchio_position(written, learned.joint_names, theta, urdf.MARKER_LINK, urdf.MEASUREMENT_LINK),
            learned.chain.forward(theta), rtol=0, atol=1e-9)  # fmt: skip


def test_a_urdf_run_in_the_base_frame_writes_no_measurement_frame_link(tmp_path):
    # simulated data are in the base frame: model.urdf keeps the user's links and adds only the marker
    run(_cfg("robot=urdf", f"robot.path={UR5}", "robot.base_link=base_link", "robot.tip_link=tool0",
             "robot.marker=[0.05,0.03,0.1]", "steps=5", "eval_every=5", "n_heldout=20", "progress=false"),
        tmp_path / "run")  # fmt: skip
    text = (tmp_path / "run" / "model.urdf").read_text()
    assert urdf.MARKER_LINK in text and urdf.MEASUREMENT_LINK not in text
    learned = robots.from_yaml(tmp_path / "run" / "model.yaml")
    for theta in learned.sample(np.random.default_rng(1), 5):
        np.testing.assert_allclose(
            _pinocchio_position(tmp_path / "run" / "model.urdf", learned.joint_names, theta, urdf.MARKER_LINK,
                                "base_link"), learned.chain.forward(theta), rtol=0, atol=1e-9)  # fmt: skip


# --- warnings where the user looks --------------------------------------------------------------------


def test_the_console_shows_every_warning_of_diagnostics(tmp_path):
    # a URDF marker left at the tool flange's origin, and too few observations for 27 parameters
    data, _, _ = _tracker_data(tmp_path, rows=60)
    result = _cli("robot=urdf", f"robot.path={UR5}", "robot.base_link=base_link", "robot.tip_link=tool0",
                  "world=dataset", f"world.path={data}", "noise.measurement_var_m2=2.5e-7", "progress=false", "steps=5",
                  f"hydra.run.dir={tmp_path / 'run'}")  # fmt: skip
    warnings = json.loads((tmp_path / "run" / "diagnostics.json").read_text())["warnings"]
    lines = result.stderr.splitlines()
    assert lines[-len(warnings) - 2].startswith("after 5 observations: prediction")  # last, after the summary line
    assert lines[-len(warnings) - 1].startswith("bodyschema-run: the measurement frame is the prior's base frame")
    assert [line.removeprefix("bodyschema-run: warning: ") for line in lines[-len(warnings):]] == warnings
    assert "the data determine 15 of 27 parameters (rank-deficient Jacobian): collect more, and more varied, " \
           "configurations" in warnings
    assert ("robot.marker is left at its default [0, 0, 0], the origin of robot.tip_link 'tool0': set robot.marker to "
            "where the marker sits in that link's frame (metres)") in warnings


def test_a_marker_on_the_last_axis_is_named(tmp_path):
    from bodyschema.diagnostics import diagnose

    robot = robots.load("baltazar")
    on_axis = robot.chain.points[-1] + 0.2 * robot.chain.axes[-1]  # on the wrist's axis line
    chain = type(robot.chain)(robot.chain.axes, robot.chain.points, on_axis)
    report = diagnose(chain, robot.joint_names, robot.sample(np.random.default_rng(0), 100), None, 1e-6)
    assert report["marker_off_last_axis_m"] == pytest.approx(0.0, abs=1e-12)
    assert ("the marker is 0.0 mm from the axis of the last joint 'wrist_flexion': turning that joint hardly moves "
            "it, so its axis cannot be learned; move the marker off the axis (robot.marker)") in report["warnings"]
    assert not any("from the axis of the last joint" in w for w in
                   diagnose(robot.chain, robot.joint_names, robot.sample(np.random.default_rng(0), 100), None,
                            1e-6)["warnings"])  # fmt: skip


def test_hidden_proposals_are_counted_and_warned(tmp_path):
    run(_cfg("robot=baltazar4", "camera=baltazar_head", "selector=random", "steps=40", "n_heldout=20",
             "progress=false", "init=real"), tmp_path / "run")  # fmt: skip
    report = json.loads((tmp_path / "run" / "diagnostics.json").read_text())
    hidden = report["proposals_not_visible"]
    n_observed = int(pd.read_csv(tmp_path / "run" / "summary.csv").iloc[0]["n_observed"])
    assert hidden == 40 - n_observed
    if hidden:
        assert f"{hidden} of 40 proposals not visible: the model predicted the marker in view and the camera did not " \
               "see it (those steps passed without an observation)" in report["warnings"]


def _cli(*args, cwd=None):
    return subprocess.run([str(BIN / "bodyschema-run"), *args], capture_output=True, text=True, cwd=cwd)


def test_strict_turns_warnings_into_exit_code_4(tmp_path):
    data, _, _ = _tracker_data(tmp_path, rows=60)
    common = ["robot=urdf", f"robot.path={UR5}", "robot.base_link=base_link", "robot.tip_link=tool0", "world=dataset",
              f"world.path={data}", "noise.measurement_var_m2=2.5e-7", "progress=false", "steps=5"]  # fmt: skip
    lax = _cli(*common, f"hydra.run.dir={tmp_path / 'lax'}")
    strict = _cli(*common, "strict=true", f"hydra.run.dir={tmp_path / 'strict'}")
    assert lax.returncode == 0 and strict.returncode == 4
    warnings = json.loads((tmp_path / "strict" / "diagnostics.json").read_text())["warnings"]
    assert strict.stderr.splitlines()[-1] == (f"bodyschema-run: error: strict=true: the run has {len(warnings)} "
                                              f"warning(s) (above, and in {tmp_path / 'strict' / 'diagnostics.json'})")  # fmt: skip
    assert (tmp_path / "strict" / "complete.json").is_file()  # everything was written first
    clean = _cli("robot=baltazar4", "steps=100", "n_heldout=20", "progress=false", "strict=true",
                 f"hydra.run.dir={tmp_path / 'clean'}")  # fmt: skip
    assert clean.returncode == 0, clean.stderr


# --- checkpoints and resumption -------------------------------------------------------------------------


def test_an_interrupted_run_resumes_from_its_checkpoint_with_the_same_bytes(tmp_path, monkeypatch):
    from bodyschema.selectors.random import RandomSelector

    overrides = ("robot=baltazar4", "steps=70", "eval_every=5", "n_heldout=30", "checkpoint_every=20", "progress=false")
    run(_cfg(*overrides), tmp_path / "whole")
    calls = []
    propose = RandomSelector.propose

    def interrupted(self, *args):
        calls.append(1)
        if len(calls) == 53:  # after the checkpoints at 20 and 40
            raise KeyboardInterrupt
        return propose(self, *args)

    monkeypatch.setattr(RandomSelector, "propose", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run(_cfg(*overrides), tmp_path / "split")
    assert (tmp_path / "split" / "checkpoint.pkl").is_file() and not (tmp_path / "split" / "complete.json").exists()
    calls.clear()
    monkeypatch.setattr(RandomSelector, "propose", lambda self, *a: (calls.append(1), propose(self, *a))[1])
    run(_cfg(*overrides), tmp_path / "split")
    assert len(calls) == 30  # steps 41-70: continued from the checkpoint at 40, not from the start
    for name in ("metrics.csv", "joints.csv", "summary.csv", "model.yaml", "model.urdf", "diagnostics.json"):
        assert (tmp_path / "split" / name).read_bytes() == (tmp_path / "whole" / name).read_bytes(), name
    assert not (tmp_path / "split" / "checkpoint.pkl").exists()
    # a checkpoint of another config is not used
    calls.clear()
    monkeypatch.setattr(RandomSelector, "propose", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run(_cfg(*overrides), tmp_path / "other")
    calls.clear()
    monkeypatch.setattr(RandomSelector, "propose", lambda self, *a: (calls.append(1), propose(self, *a))[1])
    run(_cfg(*overrides[:-1], "seed=1", "progress=false"), tmp_path / "other")
    assert len(calls) == 70


def test_a_finished_run_of_another_config_is_not_overwritten(tmp_path):
    first = _cli("robot=baltazar4", "steps=5", "n_heldout=20", "progress=false", f"hydra.run.dir={tmp_path}")
    assert first.returncode == 0
    other = _cli("robot=baltazar4", "steps=6", "n_heldout=20", "progress=false", f"hydra.run.dir={tmp_path}")
    assert other.returncode == 2
    assert other.stderr.strip() == (f"bodyschema-run: error: {tmp_path} holds a finished run of another configuration; "
                                    "choose another folder (hydra.run.dir=, or hydra.sweep.dir= for a sweep) or set "
                                    "overwrite=true")  # fmt: skip
    assert pd.read_csv(tmp_path / "summary.csv").iloc[0]["steps"] == 5
    forced = _cli("robot=baltazar4", "steps=6", "n_heldout=20", "progress=false", "overwrite=true",
                  f"hydra.run.dir={tmp_path}")  # fmt: skip
    assert forced.returncode == 0 and pd.read_csv(tmp_path / "summary.csv").iloc[0]["steps"] == 6


# --- one-line errors ----------------------------------------------------------------------------------


@pytest.mark.parametrize("args, message", [
    (["selector=direct", "selector.max_eval=5"],
     "selector has no key 'max_eval'; did you mean 'max_evals'? its keys: _target_, algorithm, batch_size, box_map, "
     "criterion, criterion_params, handover_sd, max_evals, name, per_second, posterior_samples"),
    (["stepz=5"], "the config has no key 'stepz'; did you mean 'steps'?"),
    (["steps"], "'steps' is not an override: write key=value (e.g. steps=...); bodyschema-run --help lists the groups "
                "and keys"),
    (["-m", "seed=0,1", "steps=5,-5"], "steps must be a positive integer, got -5"),
    (["world.align=maybe"], "world.align must be one of auto, true, false, got 'maybe'"),
    (["world.units=inch"], "world.units must be one of m, mm, got 'inch'"),
    (["checkpoint_every=0"], "checkpoint_every must be a positive integer, got 0"),
], ids=["key-typo", "top-level-typo", "no-equals", "sweep-value", "align", "units", "checkpoint"])  # fmt: skip
def test_bad_command_lines_are_one_line_and_exit_2(tmp_path, args, message):
    assert refusal(list(args)).startswith(f"bodyschema-run: error: {message}")  # before Hydra starts a job


@pytest.mark.parametrize("args", [
    ["robot=r2d2"],  # the command line's own checks
    ["selector=direct", "selector.criterion=e_opt"],  # the run's, as it builds the selector
    ["-m", "seed=0,1", "steps=5,-5"],  # a sweep's value, before any worker starts
    ["world=dataset", "world.path=DATA", "robot=baltazar"],  # a file's, as the run reads it
], ids=["group", "component", "sweep", "file"])  # fmt: skip
def test_the_console_prints_the_refusal_line_and_exits_2(tmp_path, args):
    """The tests of each message ask ``console.refusal_line`` in-process; the console prints that line,
    alone and without a traceback, exits with 2, and leaves no output folder."""
    write_dataset(tmp_path / "data.csv", robots.load("baltazar"), NoiseModel(1e-6), 5, np.random.default_rng(0))
    table = pd.read_csv(tmp_path / "data.csv")
    table.loc[2, "z"] = 250.0  # millimetres among metres
    table.to_csv(tmp_path / "data.csv", index=False)
    args = [a.replace("DATA", str(tmp_path / "data.csv")) for a in args]
    out = f"hydra.sweep.dir={tmp_path / 'sweep'}" if "-m" in args else f"hydra.run.dir={tmp_path / 'run'}"
    result = _cli(*args, out, cwd=tmp_path)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.strip() == refusal_line([*args, out], tmp_path / "in-process")
    assert not (tmp_path / "sweep").exists() and not (tmp_path / "run" / "metrics.csv").exists()


def test_bad_output_paths_are_one_line_errors(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    run_result = _cli("steps=5", f"hydra.run.dir={blocker / 'out'}")
    sweep = _cli("-m", "seed=0,1", f"hydra.sweep.dir={blocker}")
    dataset = subprocess.run([str(BIN / "bodyschema-dataset"), "--rows", "5", "--out", str(blocker / "d.csv")],
                             capture_output=True, text=True)  # fmt: skip
    collect = subprocess.run([str(BIN / "bodyschema-collect"), str(tmp_path), "--out", str(blocker / "c")],
                             capture_output=True, text=True)  # fmt: skip
    for result, expected in (
        (run_result, f"bodyschema-run: error: hydra.run.dir {blocker / 'out'}: '{blocker}' is a file, not a folder"),
        (sweep, f"bodyschema-run: error: hydra.sweep.dir {blocker}: is a file, not a folder"),
        (dataset, f"bodyschema-dataset: error: --out {blocker / 'd.csv'}: '{blocker}' is a file, not a folder"),
        (collect, f"bodyschema-collect: error: --out {blocker / 'c'}: '{blocker}' is a file, not a folder"),
    ):
        assert result.returncode == 2 and result.stderr.strip() == expected, result.stderr


def test_urdf_errors_name_the_joint_and_link_and_a_missing_limit_warns(tmp_path, capsys):
    text = ('<robot name="bad"><link name="base"/><link name="l1"/>'
            '<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/></joint>'
            '<joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><axis xyz="0 1 0"/>'
            '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>')  # fmt: skip
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    with pytest.raises(ValueError) as err:
        urdf.from_urdf(path, "base", "l1")
    assert str(err.value) == f"{path}: joint 'j2' names child link 'l2', which robot 'bad' does not define"
    path.write_text(text.replace('<link name="l1"/>', '<link name="l1"/><link name="l2"/>'))
    robot = urdf.from_urdf(path, "base", "l2", [0.1, 0.0, 0.0])
    assert robot.lower[0] == -math.pi and robot.upper[0] == math.pi
    assert capsys.readouterr().err.strip() == (f"warning: {path}: revolute joint 'j1' has no <limit>; its range is "
                                               "taken as ±π")  # fmt: skip


# --- interrupts (slow: real processes and signals) ---------------------------------------------------


def _interrupt(args, sig, ready, cwd):
    """Start bodyschema-run in its own process group (as a shell's foreground job), send ``sig`` once
    ``ready()`` holds (SIGINT to the whole group, like Ctrl-C; SIGTERM to the process, like kill), and
    return (exit code, seconds it took to exit after the signal, processes of its group left, stderr)."""
    import os
    import signal
    import time

    proc = subprocess.Popen([str(BIN / "bodyschema-run"), *args], cwd=cwd, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)  # fmt: skip
    deadline = time.monotonic() + 120
    while not ready() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    sent = time.monotonic()
    if sig == signal.SIGINT:
        os.killpg(proc.pid, sig)
    else:
        proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    took = time.monotonic() - sent
    time.sleep(0.5)
    ps = subprocess.run(["ps", "-e", "-o", "pgid="], capture_output=True, text=True).stdout.split()
    return proc.returncode, took, sum(int(g) == proc.pid for g in ps), err


SWEEP = ["-m", "seed=range(0,6)", "robot=baltazar4", "steps=150", "n_heldout=30", "checkpoint_every=40",
         "progress=false", "hydra.launcher.n_jobs=2"]  # fmt: skip


@pytest.fixture(scope="module")
def whole_sweep(tmp_path_factory):
    """The sweep the interrupted ones are compared with, run once to the end."""
    folder = tmp_path_factory.mktemp("sweep") / "whole"
    subprocess.run([str(BIN / "bodyschema-run"), *SWEEP, f"hydra.sweep.dir={folder}"], check=True, capture_output=True,
                   cwd=folder.parent)  # fmt: skip
    return folder


@pytest.mark.xdist_group("signals")  # signal timing: one at a time, on one worker
@pytest.mark.slow
@pytest.mark.parametrize("sig, code", [("SIGINT", 130), ("SIGTERM", 143)])
def test_an_interrupted_sweep_stops_at_once_leaves_nothing_and_resumes_to_the_same_tables(tmp_path, whole_sweep, sig,
                                                                                         code):  # fmt: skip
    import signal

    split = [*SWEEP, f"hydra.sweep.dir={tmp_path / 'split'}"]
    returncode, took, left, err = _interrupt(split, getattr(signal, sig),
                                             lambda: any((tmp_path / "split").glob("*/complete.json")), tmp_path)
    assert returncode == code and took <= 5.0 and left == 0, (returncode, took, left, err)
    assert err.strip().splitlines()[-1] == "bodyschema-run: interrupted; rerun the same command to resume"
    done = len(list((tmp_path / "split").glob("*/complete.json")))
    assert done < 6  # it was stopped part-way
    again = subprocess.run([str(BIN / "bodyschema-run"), *split], capture_output=True, text=True, cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert again.stdout.count("(complete, skipped)") == done
    for job in sorted(whole_sweep.glob("seed=*")):
        for name in ("metrics.csv", "joints.csv", "summary.csv", "model.yaml", "diagnostics.json"):
            assert (tmp_path / "split" / job.name / name).read_bytes() == (job / name).read_bytes(), (job.name, name)


@pytest.mark.xdist_group("signals")  # signal timing: one at a time, on one worker
@pytest.mark.slow
def test_a_single_run_stops_on_sigterm_and_resumes_from_its_checkpoint(tmp_path):
    import signal

    args = ["robot=arm12", "steps=150", "n_heldout=30", "checkpoint_every=20", "progress=false"]
    subprocess.run([str(BIN / "bodyschema-run"), *args, f"hydra.run.dir={tmp_path / 'whole'}"], check=True,
                   capture_output=True, cwd=tmp_path)  # fmt: skip
    returncode, took, left, _ = _interrupt([*args, f"hydra.run.dir={tmp_path / 'split'}"], signal.SIGTERM,
                                           lambda: (tmp_path / "split" / "checkpoint.pkl").is_file(), tmp_path)
    assert returncode == 143 and took <= 5.0 and left == 0
    assert (tmp_path / "split" / "checkpoint.pkl").is_file()
    subprocess.run([str(BIN / "bodyschema-run"), *args, f"hydra.run.dir={tmp_path / 'split'}"], check=True,
                   capture_output=True, cwd=tmp_path)  # fmt: skip
    for name in ("metrics.csv", "joints.csv", "summary.csv", "model.yaml", "diagnostics.json"):
        assert (tmp_path / "split" / name).read_bytes() == (tmp_path / "whole" / name).read_bytes(), name


# --- the Learner in a tracker's frame ---------------------------------------------------------------


def test_the_learner_aligns_after_its_first_observations_and_continues_exactly_after_load(tmp_path):
    from bodyschema import Learner

    robot = urdf.from_urdf(UR5, "base_link", "tool0", [0.05, 0.03, 0.1])
    R, t = _frame(9)
    rng = np.random.default_rng(9)
    thetas = robot.sample(rng, 160)
    measured = (robot.chain.forward(thetas) @ R.T + t + 5e-4 * rng.standard_normal((160, 3))) * 1000.0  # mm
    learner = Learner(robot, estimator="rls", selector="random", noise_var_m2=2.5e-7, state_noise_var=0.0,
                      seed=0, units="mm")  # fmt: skip
    for theta, y in zip(thetas[:9], measured[:9]):
        learner.observe(theta, y)
    assert learner.alignment_ is None  # not yet: 10 observations first
    learner.observe(thetas[9], measured[9])
    found = learner.alignment_
    assert found["applied"] and found["n_rows"] == 10
    np.testing.assert_allclose(found["rotation_matrix"], R, rtol=0, atol=1e-2)  # from 10 rows, the URDF's start
    for theta, y in zip(thetas[10:80], measured[10:80]):
        learner.observe(theta, y)
    learner.save(tmp_path / "half.yaml")
    again = Learner.load(tmp_path / "half.yaml")
    for theta, y in zip(thetas[80:], measured[80:]):
        learner.observe(theta, y)
        again.observe(theta, y)
    np.testing.assert_array_equal(learner.robot.chain.params(), again.robot.chain.params())
    held_out = robot.sample(np.random.default_rng(99), 50)
    error = np.linalg.norm(learner.predict(held_out) - (robot.chain.forward(held_out) @ R.T + t), axis=1).mean()
    assert error < 1e-3  # the paper's RLS, which on its own never leaves the URDF's base frame: measured 0.3 mm


def test_the_learner_refuses_millimetres_given_as_metres():
    from bodyschema import Learner

    robot = urdf.from_urdf(UR5, "base_link", "tool0", [0.05, 0.03, 0.1])
    thetas = robot.sample(np.random.default_rng(0), 10)
    learner = Learner(robot, estimator="rls", selector="random", seed=0)
    with pytest.raises(ValueError) as err:
        learner.observe(thetas[0], robot.chain.forward(thetas[0]) * 1000.0 + 500.0)
    assert str(err.value).endswith("m from the tracker; did you mean millimetres? pass units='mm'")
    small = Learner(robot, estimator="rls", selector="random", seed=0)
    with pytest.raises(ValueError, match="spread 50x as far .* did you mean millimetres\\? set units=mm"):
        for theta in thetas:  # a small robot's millimetres stay below 100: the spread gives them away
            small.observe(theta, robot.chain.forward(theta) * 1000.0 / 20.0)
    with pytest.raises(ValueError, match="units must be one of m, mm, got 'cm'"):
        Learner(robot, units="cm")


def test_a_model_far_worse_than_a_batch_fit_never_exits_0(tmp_path):
    # the gradient learner (no recovery) has barely left the URDF after 80 rows, a batch fit is at the noise
    data, _, _ = _tracker_data(tmp_path, rows=100, build_error_deg=5.0)
    result = _cli("robot=urdf", f"robot.path={UR5}", "robot.base_link=base_link", "robot.tip_link=tool0",
                  "robot.marker=[0.05,0.03,0.1]", "world=dataset", f"world.path={data}", "init.point_sd_m=0.05",
                  "noise.measurement_var_m2=2.5e-7", "estimator=hersch", "steps=all", "progress=false",
                  f"hydra.run.dir={tmp_path / 'run'}")  # fmt: skip
    comparison = json.loads((tmp_path / "run" / "diagnostics.json").read_text())["batch_comparison"]
    assert comparison["ratio"] > 10 and not comparison["recovered"]
    assert result.returncode == 3
    assert result.stderr.strip().splitlines()[-1].startswith(
        f"bodyschema-run: error: the learned model fits its 80 observations {comparison['ratio']:.3g}x worse than a "
        "batch fit of the same rows (over 10x): it is not a calibration")


def test_a_joint_without_an_axis_element_is_calibrated_about_x(tmp_path):
    # URDF's default axis is (1, 0, 0): the written origin must turn that axis onto the learned one
    path = tmp_path / "two.urdf"
    path.write_text('<robot name="two"><link name="base"/><link name="l1"/><link name="l2"/>'
                    '<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>'
                    '<origin xyz="0 0 0.1" rpy="0.1 0.2 0.3"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
                    '<joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.3 0 0"/>'
                    '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>')  # fmt: skip
    robot = urdf.from_urdf(path, "base", "l2", [0.1, 0.05, 0.0])
    learned = robots.perturb(robot.chain, np.random.default_rng(2), math.radians(4.0), 0.02)
    written = tmp_path / "model.urdf"
    written.write_text(urdf.calibrated_urdf_text(path, "base", "l2", learned))
    for theta in robot.sample(np.random.default_rng(3), 20):
        np.testing.assert_allclose(_pinocchio_position(written, robot.joint_names, theta, urdf.MARKER_LINK, "base"),
                                   learned.forward(theta), rtol=0, atol=1e-9)  # fmt: skip
