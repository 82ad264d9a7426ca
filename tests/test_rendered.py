"""world=pybullet: the robot in PyBullet, observed through rendered images and marker detection.

Against independent truth: PyBullet's marker link against our forward kinematics, the detected
centres against our pinhole projection, PyBullet's gravity torques against Pinocchio's on the same
URDF, the settled joints against q = q_cmd − τ(q)/k; and a rendered run resumes to the same bytes."""

import pickle

import numpy as np
import pytest
from hydra import compose, initialize_config_module

from bodyschema.assembly import RunStreams, build_world
from bodyschema.config import ConfigError, RunConfig
from bodyschema.observations import NoiseModel
from bodyschema.rendered import Scene, _urdf_with_inertials, link_masses
from bodyschema.runner import run
from bodyschema.vision.markers import MarkerSpec

pytest.importorskip("pybullet")


def _cfg(*overrides):
    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
        return RunConfig.from_dictconfig(compose(config_name="config", overrides=list(overrides)))


@pytest.fixture(scope="module")
def world():
    world, _ = build_world(_cfg("experiment=rendered"), NoiseModel(1e-6), RunStreams.from_seed(0))
    yield world
    world.scene.close()


def test_pybullet_places_the_marker_where_our_kinematics_does(world):
    """Rigid, in camera 1's frame: PyBullet's marker link against the chain's forward kinematics
    (measured to 2e-16 m: PyBullet's forward kinematics runs in double precision)."""
    truth = world.robot.chain
    for q in world.robot.sample(np.random.default_rng(40), 25):
        position, _ = world.scene._marker_frame(q)
        np.testing.assert_allclose(position, truth.forward(q[None])[0], rtol=0, atol=1e-6)


def test_the_detected_centres_are_our_pinhole_projection_of_the_marker(world):
    """Both cameras, 30 configurations: in-view markers found, their centres at the model's
    projection to 0.3 px (median; measured 0.07 px) and 1 px (all; measured 0.5)."""
    truth, sensor = world.robot.chain, world.robot.sensor
    errors, hidden = [], 0
    for q in world.robot.sample(np.random.default_rng(41), 30):
        y = world.observe(q)
        z = sensor.predict(truth, q[None])[0]
        if y is None:
            hidden += 1
            continue
        errors += list(np.linalg.norm((y - z).reshape(2, 2), axis=1))
    assert len(errors) >= 2 * 18 and hidden == sum(world.not_seen.values())
    assert np.median(errors) < 0.3 and np.max(errors) < 1.0


def test_pybullets_gravity_torques_are_pinocchios_and_the_joints_settle_against_them(tmp_path, world):
    pin = pytest.importorskip("pinocchio")
    robot = world.robot
    path = tmp_path / "robot.urdf"
    path.write_text(_urdf_with_inertials(robot, link_masses(robot)))
    model = pin.buildModelFromUrdf(str(path))
    model.gravity.linear = world.scene.gravity
    data = model.createData()
    # the URDF's inertials sit where link_masses says: 1 kg at each link's far end (the next joint, the marker)
    pin.forwardKinematics(model, data, np.zeros(robot.n_joints))
    ends = list(robot.chain.points[1:]) + [robot.chain.marker]
    for j in range(robot.n_joints):
        placed = data.oMi[j + 1]
        np.testing.assert_allclose(placed.translation + placed.rotation @ model.inertias[j + 1].lever, ends[j], atol=1e-12)
        assert model.inertias[j + 1].mass == pytest.approx(1.0)
    scene = Scene(robot, world.scene.cameras, MarkerSpec(), 0.08, world.scene.gravity, stiffness_nm_per_rad=60.0)
    try:
        for q in robot.sample(np.random.default_rng(42), 8):
            np.testing.assert_allclose(scene.gravity_torques(q), pin.computeGeneralizedGravity(model, data, q),
                                       rtol=1e-6, atol=1e-9)  # fmt: skip
            settled = scene.settle(q)
            np.testing.assert_allclose(settled, q - scene.gravity_torques(settled) / 60.0, rtol=0, atol=1e-10)
            # 1 kg per link on baltazar's ~0.3 m links: about 0.1 rad of sag at 60 N·m/rad, never none
            assert 0.005 < np.abs(settled - q).max() < 0.5
    finally:
        scene.close()
    soft = Scene(robot, world.scene.cameras, MarkerSpec(), 0.08, world.scene.gravity, stiffness_nm_per_rad=2.0)
    try:  # 1 kg links: gravity's own stiffness is several N·m/rad, the iteration runs away
        with pytest.raises(ValueError, match=r"stiffness_nm_per_rad=2 is too soft to hold the arm against gravity: "
                                             r"the joints still moved .* rad after 100 iterations"):  # fmt: skip
            soft.settle(np.zeros(robot.n_joints))
    finally:
        soft.close()


def test_a_massless_link_gets_a_zero_mass_at_its_joint(world):
    """A URDF link of 0 kg (a frame link): its inertial sits at its joint, never at 0/0."""
    import xml.etree.ElementTree as ET

    robot = world.robot
    masses = [(0, 0.0, robot.chain.points[1])] + [m for m in link_masses(robot) if m[0] != 0]
    link = ET.fromstring(_urdf_with_inertials(robot, masses)).find(f"link[@name='{robot.joint_names[0]}_link']")
    assert link.find("inertial/origin").get("xyz") == "0 0 0" and float(link.find("inertial/mass").get("value")) == 0.0


def test_the_detected_corners_are_the_black_squares_of_the_configured_side(world):
    """The plate's black square is world.pybullet.marker_side_m across: its projected corners against the
    detected ones, corner by corner: the marker's first corner (its top left) is the plate's (measured 0.14 px
    median over 1489 images: scripts/measure_rendered.py)."""
    from bodyschema.vision.markers import detect_marker

    scene, cam = world.scene, world.scene.cameras[0]
    h = 0.5 * scene.marker_side_m
    errors = []
    for q in world.robot.sample(np.random.default_rng(44), 15):
        position, R_link = scene._marker_frame(q)
        corners = position + np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]]) @ (R_link @ scene.plate_in_link).T
        truth = np.column_stack([cam.fx * corners[:, 0] / corners[:, 2] + cam.cx,
                                 cam.fy * corners[:, 1] / corners[:, 2] + cam.cy])  # fmt: skip
        found = detect_marker(scene.render(q)[0], scene.marker)
        if found.seen:
            errors.append(np.linalg.norm(found.corners - truth, axis=1))
    errors = np.concatenate(errors)
    assert len(errors) >= 4 * 8 and np.median(errors) < 0.3 and errors.max() < 1.5


def test_the_plate_faces_camera_1_at_home_with_its_x_axis_level():
    """At home the plate's normal points at camera 1 and its x axis has no component along the camera's
    y (the marker's image up is the camera's −y), wherever camera 1 looks: here 0.1 m beside the marker."""
    world, _ = build_world(_cfg("experiment=rendered", "sensor.look_at_m=[0.35,0.1,-0.15]"), NoiseModel(1e-6),
                           RunStreams.from_seed(0))  # fmt: skip
    try:
        scene = world.scene
        position, R_link = scene._marker_frame(np.zeros(world.robot.n_joints))
        plate = R_link @ scene.plate_in_link  # columns: the plate's x, y, normal in camera 1's frame
        np.testing.assert_allclose(plate[:, 2], -position / np.linalg.norm(position), atol=1e-12)
        assert abs(position[0]) > 0.05 and abs(plate[1, 0]) < 1e-12 and plate[0, 0] > 0.9  # off-axis, level
        np.testing.assert_allclose(plate.T @ plate, np.eye(3), atol=1e-12)
    finally:
        world.scene.close()


def test_the_plate_renders_black_and_white_whatever_its_turn(world):
    """Even light: inside the detected marker every pixel is 0 or 255 (a printed marker under a lab's lamps),
    not the greys of a shaded or tinted plate."""
    from bodyschema.vision.markers import detect_marker

    boxes = 0
    for q in world.robot.sample(np.random.default_rng(46), 6):
        image = world.scene.render(q)[0]
        found = detect_marker(image, world.scene.marker)
        if found.seen:
            (x0, y0), (x1, y1) = np.floor(found.corners.min(0)).astype(int), np.ceil(found.corners.max(0)).astype(int)
            assert np.isin(image[y0:y1, x0:x1], [0, 255]).all()
            boxes += 1
    assert boxes >= 3


def test_images_dir_keeps_a_log_that_a_resumed_run_truncates_to_its_checkpoint(tmp_path):
    world, _ = build_world(_cfg("experiment=rendered", f"world.pybullet.images_dir={tmp_path / 'log'}"),
                           NoiseModel(1e-6), RunStreams.from_seed(0))  # fmt: skip
    q = world.robot.sample(np.random.default_rng(45), 5)
    try:
        for theta in q[:3]:
            world.observe(theta)
        checkpoint = pickle.dumps(world)
        for theta in q[3:]:
            world.observe(theta)
        log = (tmp_path / "log" / "joints.csv").read_text().splitlines()
        assert log[0] == "image1,image2,q1,q2,q3,q4,q5,q6" and len(log) == 6
        assert log[4].split(",")[:2] == ["000004_1.png", "000004_2.png"]
        np.testing.assert_array_equal([float(v) for v in log[4].split(",")[2:]], q[3])
        assert (tmp_path / "log" / "000005_2.png").is_file()
        resumed = pickle.loads(checkpoint)  # as a run resumed from that checkpoint: what followed is gone
        assert (tmp_path / "log" / "joints.csv").read_text().splitlines() == log[:4]
        resumed.scene.close()
    finally:
        world.scene.close()
    one, _ = build_world(_cfg("experiment=rendered", "sensor=pixel", f"world.pybullet.images_dir={tmp_path / 'one'}"),
                         NoiseModel(1e-6), RunStreams.from_seed(0))  # fmt: skip
    try:
        one.observe(q[0])
        assert sorted(p.name for p in (tmp_path / "one").iterdir()) == ["000001.png", "joints.csv"]
        assert (tmp_path / "one" / "joints.csv").read_text().splitlines()[0] == "image,q1,q2,q3,q4,q5,q6"
    finally:
        one.scene.close()


def test_pybullets_banner_stays_off_the_console_and_stderr_is_given_back():
    import subprocess
    import sys

    code = ("from bodyschema.rendered import _pybullet; _pybullet(); import sys; print('after', file=sys.stderr); "
            "print('out')")  # fmt: skip
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and res.stderr == "after\n" and res.stdout == "out\n", (res.stdout, res.stderr)


def test_a_pickled_world_renders_the_same_observations(world):
    q = world.robot.sample(np.random.default_rng(43), 4)
    again = pickle.loads(pickle.dumps(world))
    try:
        for theta in q:
            a, b = world.observe(theta), again.observe(theta)
            assert (a is None and b is None) or np.array_equal(a, b)
    finally:
        again.scene.close()


def test_a_rendered_run_resumes_from_its_checkpoint_with_the_same_bytes(tmp_path, monkeypatch):
    from bodyschema.selectors.random import RandomSelector

    overrides = ("experiment=rendered", "method=robust_random", "steps=30", "eval_every=10", "n_heldout=20",
                 "checkpoint_every=10", "progress=false")  # fmt: skip
    run(_cfg(*overrides), tmp_path / "whole")
    calls, propose = [], RandomSelector.propose

    def interrupted(self, *args):
        calls.append(1)
        if len(calls) == 24:
            raise KeyboardInterrupt
        return propose(self, *args)

    monkeypatch.setattr(RandomSelector, "propose", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run(_cfg(*overrides), tmp_path / "split")
    monkeypatch.setattr(RandomSelector, "propose", propose)
    run(_cfg(*overrides), tmp_path / "split")
    for name in ("metrics.csv", "joints.csv", "summary.csv", "model.yaml"):
        assert (tmp_path / "split" / name).read_bytes() == (tmp_path / "whole" / name).read_bytes(), name


@pytest.mark.parametrize("overrides, message", [
    (["world=pybullet", "sensor=point"], "world=pybullet renders camera images: use sensor=pixel or sensor=stereo"),
    (["world=pybullet", "sensor=stereo", "sensor.triangulate=true"], "not sensor=stereo"),
    (["world=pybullet", "sensor=pixel", "sensor.distortion=[0.1,0,0,0,0]"], "undistorted pinhole"),
    (["world=pybullet", "sensor=pixel", "world.compliance.joint_deg=1"], "set world.pybullet.stiffness_nm_per_rad"),
    (["world=pybullet", "sensor=pixel", "world.pybullet.marker_id=77"], "world.pybullet: marker id must be an integer in 0 … 49"),
    (["world=pybullet", "sensor=pixel", "world.pybullet.stiffness_nm_per_rad=0"], "must be > 0 or null (rigid)"),
])  # fmt: skip
def test_what_the_rendered_world_cannot_do_is_refused_by_name(overrides, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        _cfg(*overrides)


def test_a_tree_is_refused_by_name():
    cfg = _cfg("world=pybullet", "robot=dual_arm", "sensor=pixel")
    with pytest.raises(ConfigError, match="world=pybullet renders serial chains; robot 'dual_arm' is a tree"):
        build_world(cfg, NoiseModel(1e-6), RunStreams.from_seed(0))
