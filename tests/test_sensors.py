"""Sensors (docs/sensors.md): projection against a hand-computed golden case, every measurement
Jacobian against central differences on every built-in robot, the identifiable rank per sensor,
recovery of a known robot from noise-free pixels and poses, the compiled pixel gain against the
oracle, and recorded rows of each kind."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from oracles import reference_gain

from bodyschema import criteria, robots
from bodyschema.body import kinematics
from bodyschema.config import (
    CameraSensorConfig,
    ConfigError,
    PointSensorConfig,
    PoseSensorConfig,
    SensorConfig,
    load_sensor_preset,
    sensor_config,
)
from bodyschema.datasets import read_dataset, write_dataset
from bodyschema.estimators.batch import map_fit
from bodyschema.estimators.rls import RLS
from bodyschema.estimators.robust import RobustFilter
from bodyschema.observations import NoiseModel
from bodyschema.sensors import CameraSensor, Pinhole, PoseSensor, look_at

NOISE = NoiseModel(1e-4, 0.0)


def placed(robot_name: str, preset: str, **overrides):
    cfg = load_sensor_preset(preset, **overrides)
    robot = cfg.place(robots.load(robot_name))
    return robot.with_sensor(cfg.build(robot.chain, robot))


def _perturbed(robot, rng, angle_deg: float, length_m: float):
    """The robot's chain with an initial error, its marker orientation (if any) turned by 0.05 rad per axis."""
    prior = robots.perturb(robot.chain, rng, math.radians(angle_deg), length_m)
    return prior.with_marker_rotation(robot.chain.marker_rotation + 0.05) if robot.chain.oriented else prior


def test_projection_matches_a_hand_computed_distorted_pinhole():
    # p = (0.1, -0.05, 0.5): x = 0.2, y = -0.1, r² = 0.05; k1 = 0.1, k2 = 0.01, p1 = 0.001, p2 = -0.002, k3 = 0
    cam = Pinhole(500.0, 510.0, 320.0, 240.0, 640, 480, (0.1, 0.01, 0.001, -0.002, 0.0))
    radial = 1 + 0.1 * 0.05 + 0.01 * 0.05**2  # 1.005025
    xd = 0.2 * radial + 2 * 0.001 * 0.2 * -0.1 + -0.002 * (0.05 + 2 * 0.04)  # 0.200705
    yd = -0.1 * radial + 0.001 * (0.05 + 2 * 0.01) + 2 * -0.002 * 0.2 * -0.1  # -0.1003525
    z, _, seen = CameraSensor([cam]).project(np.array([0.1, -0.05, 0.5]))
    assert z == pytest.approx([500 * xd + 320, 510 * yd + 240], abs=1e-9)
    assert z == pytest.approx([420.3525, 188.820225], abs=1e-6)
    assert seen


def test_projection_jacobian_and_visibility_rules():
    sensor = CameraSensor([Pinhole(500, 500, 320, 240, 640, 480, (0.2, -0.05, 0.003, 0.001, 0.01), margin_px=10)])
    p = np.array([0.12, 0.07, 0.6])
    z, A, _ = sensor.project(p)
    num = np.column_stack([(sensor.project(p + e)[0] - sensor.project(p - e)[0]) / 2e-7 for e in np.eye(3) * 1e-7])
    assert np.abs(A - num).max() < 1e-5 * np.abs(A).max()
    assert not sensor.project(np.array([0.0, 0.0, -0.5]))[2]  # behind the camera
    assert not sensor.project(np.array([0.0, 0.0, 0.01]))[2]  # nearer than min_depth_m
    # the image border with its 10 px margin: u = 320 + 500 x / z (no distortion)
    sensor = CameraSensor([Pinhole(500, 500, 320, 240, 640, 480, margin_px=10)])
    edge = (640 - 10 - 320) / 500 * 0.6
    assert sensor.project(np.array([edge - 1e-4, 0.0, 0.6]))[2]
    assert not sensor.project(np.array([edge + 1e-4, 0.0, 0.6]))[2]


@pytest.mark.parametrize("robot_name", sorted(n for n in robots.BUILTIN if not robots.load(n).is_tree))
@pytest.mark.parametrize("preset", ["point", "pixel", "baltazar_stereo", "pose"])
def test_measurement_jacobian_matches_central_differences(robot_name, preset):
    cameras = preset in ("pixel", "baltazar_stereo")
    robot = placed(robot_name, preset, **({"distortion": [0.05, -0.01, 0.001, 0.002, 0.0]} if cameras else {}))
    rng = np.random.default_rng(3)
    chain = robot.chain.with_params(robot.chain.params() + 0.02 * rng.standard_normal(robot.chain.n_params))
    sensor = robot.sensor
    for theta in robot.sample(rng, 3):
        z, H = sensor.measure(chain, theta)
        x = chain.params()
        num = np.empty_like(H)
        for j in range(x.size):
            step = np.zeros(x.size)
            step[j] = 1e-6
            plus = sensor.predict(chain.with_params(x + step), theta)
            minus = sensor.predict(chain.with_params(x - step), theta)
            num[:, j] = (sensor.residual(plus, z) - sensor.residual(minus, z)) / 2e-6
        assert np.abs(H - num).max() < 1e-6 * max(1.0, np.abs(H).max()), (robot_name, preset)


@pytest.mark.parametrize("preset,expected", [("point", lambda n: 4 * n + 3), ("pixel", lambda n: 4 * n + 2),
                                             ("baltazar_stereo", lambda n: 4 * n + 3), ("pose", lambda n: 4 * n + 6)])
def test_identifiable_rank_per_sensor(preset, expected):
    """The rank of the stacked reduced Jacobian of 60 random configurations, and the sensor's numerical
    identifiable rank (its own generic configurations), equal the closed forms: one camera loses the
    scale, the pose adds the marker orientation's three (derivation in docs/sensors.md)."""
    from bodyschema.diagnostics import diagnose

    robot = placed("baltazar", preset)
    thetas = robot.sample(np.random.default_rng(0), 60)
    report = diagnose(robot.chain, robot.joint_names, thetas, None, 1.0, robot.sensor)
    assert report["rank"] == expected(6) == robot.sensor.identifiable_rank(robot.chain)
    assert report["identifiable_rank"] == expected(6)
    scale_warned = any("global scale" in w for w in report["warnings"])
    assert scale_warned == (preset == "pixel")


def test_a_known_distance_restores_the_single_cameras_scale():
    from bodyschema.diagnostics import diagnose

    theta_b = [0.5, 0.3, 0.0, -0.4, 0.2, 0.0]
    robot = placed("baltazar", "pixel", known_distance_m=True, known_theta_a=[0.0] * 6, known_theta_b=theta_b)
    report = diagnose(robot.chain, robot.joint_names, robot.sample(np.random.default_rng(0), 60), None, 1.0,
                      robot.sensor)  # fmt: skip
    assert report["rank"] == 4 * 6 + 3 and not any("scale" in w for w in report["warnings"])
    # and the learner uses it: a prior scaled by 1.2 about the camera is pulled back by the pseudo-observation
    chain = robot.chain
    scaled = kinematics.Chain(chain.axes, 1.2 * chain.points, 1.2 * chain.marker)
    est = RLS().start(scaled, np.full(scaled.n_params, 0.01), NOISE, robot.sensor)
    known = robot.sensor.known_distance
    length = lambda c: np.linalg.norm(c.forward(known.theta_a) - c.forward(known.theta_b))  # noqa: E731
    assert abs(length(est.chain) - known.distance_m) < 0.05 * abs(length(scaled) - known.distance_m)


@pytest.mark.parametrize("preset", ["baltazar_stereo", "pose"])
def test_noise_free_measurements_recover_the_robot(preset):
    """Batch MAP from a 5°/2 cm prior on 60 noise-free measurements recovers baltazar to round-off."""
    robot = placed("baltazar", preset)
    rng = np.random.default_rng(1)
    prior = _perturbed(robot, rng, 5.0, 0.02)
    thetas = robot.sample(rng, 60)
    thetas = thetas[robot.sees(robot.chain, thetas)]
    ys = robot.sensor.predict(robot.chain, thetas)
    sd = robot.sensor.sd(NOISE)
    fit = map_fit(prior.params(), thetas, ys, sd, prior, np.full(prior.n_params, 100.0), 500,
                  sensor=robot.sensor)  # fmt: skip
    from bodyschema import metrics

    est = prior.with_params(fit.x)
    assert metrics.axis_error_deg(robot.chain, est) < 1e-6
    assert metrics.location_error_m(robot.chain, est) < 1e-8
    if robot.chain.oriented:
        R_true = kinematics.rotvec_to_matrix(robot.chain.marker_rotation)
        assert metrics.orientation_error_deg(R_true, kinematics.rotvec_to_matrix(est.marker_rotation)) < 1e-6


def test_stereo_pixels_teach_more_than_the_triangulated_point():
    """The same pixel draws, learned raw and triangulated: raw pixels end nearer the truth (the
    triangulated point's isotropic R throws away that depth is 10× worse than the image directions)."""
    raw = placed("baltazar4", "baltazar_stereo")
    tri = placed("baltazar4", "baltazar_stereo", triangulate=True)
    errors = {}
    from bodyschema import metrics

    for label, robot in (("raw", raw), ("tri", tri)):
        rng = np.random.default_rng(7)
        prior = robots.perturb(robot.chain, rng, math.radians(3), 0.01)
        sensor = robot.sensor.calibrated(prior, robot.home)
        est = RLS().start(prior, robots.prior_variance(4, math.radians(3), 0.01, "uniform"), NOISE, sensor)
        noise_rng = np.random.default_rng(8)
        for theta in robot.sample(np.random.default_rng(9), 300):
            y = sensor.simulate(robot.chain, theta, noise_rng, NOISE)
            if y is not None:
                est.update(theta, y)
        errors[label] = metrics.relative_orientation_error_deg(robot.chain, est.chain)
    assert errors["raw"] < 0.8 * errors["tri"], errors


@pytest.mark.parametrize("preset", ["point", "pixel", "baltazar_stereo", "pose"])
@pytest.mark.parametrize("name", criteria.available())
def test_every_criterion_with_every_sensor_agrees_with_the_oracle(preset, name):
    """Each criterion's weight is laid out by the chain's parameter layout, so it fits every sensor's
    parameters (the pose's marker orientation too: a_opt_weighted once built a 6 n + 3 weight for a
    6 n + 6 covariance and crashed); its gains equal the Joseph-form oracle's."""
    robot = placed("baltazar4", preset)
    rng = np.random.default_rng(12)
    chain = robots.perturb(robot.chain, rng, math.radians(10), 0.05)
    chain = chain.with_marker_rotation(robot.chain.marker_rotation) if robot.chain.oriented else chain
    A = rng.standard_normal((chain.n_params, chain.n_params))
    P = A @ A.T * 1e-3
    R = np.diag(robot.sensor.sd(NOISE) ** 2)
    prepared = criteria.get(name).prepare(chain, P, R, robot, rng)
    if prepared.G is not None:
        assert prepared.G.shape == P.shape
    thetas = robot.sample(rng, 12)
    gains = prepared.gains(thetas)
    oracle = np.array([reference_gain(chain, P, R, prepared.G, t, None, robot.sensor) for t in thetas])
    assert np.abs(gains - oracle).max() < 1e-8 * max(1.0, np.abs(oracle).max()), (preset, name)
    assert np.abs(oracle).max() > 0


def test_compiled_pixel_gain_agrees_with_the_oracle():
    for preset in ("pixel", "baltazar_stereo"):
        robot = placed("baltazar4", preset)
        rng = np.random.default_rng(2)
        chain = robots.perturb(robot.chain, rng, math.radians(10), 0.05)
        A = rng.standard_normal((chain.n_params, chain.n_params))
        P = A @ A.T * 1e-3
        R = np.eye(robot.sensor.dim)
        for name in ("a_opt", "d_opt"):
            prepared = criteria.get(name).prepare(chain, P, R, robot, rng)
            thetas = robot.sample(rng, 40)
            gains = prepared.gains(thetas)
            G = prepared.G
            oracle = np.array([reference_gain(chain, P, R, G, t, None, robot.sensor) for t in thetas])
            assert np.abs(gains - oracle).max() < 1e-9 * max(1.0, np.abs(oracle).max()), (preset, name)
            assert (gains == 0).any() or robot.sees(chain, thetas).all()
            assert gains[~robot.sees(chain, thetas)].tolist() == [0.0] * int((~robot.sees(chain, thetas)).sum())
    # through the API a cone can sit on top of the cameras (the runner refuses that pair): its unseen
    # configurations are worth 0 too, single calls as batches
    from bodyschema.camera import Camera

    # (the chain lives in camera 1's frame: a cone at its centre, along its view)
    robot = placed("baltazar4", "baltazar_stereo").with_camera(Camera([0, 0, 0], [0, 0, 1], 15.0))
    prepared = criteria.get("a_opt").prepare(robot.chain, P[:27, :27], np.eye(4), robot, rng)
    thetas = robot.sample(rng, 40)
    coned = robot.camera.visible(robot.chain.forward(thetas))
    assert 0 < coned.sum() < 40
    single = np.array([prepared.gain(t) for t in thetas])
    assert np.all(single[~coned] == 0.0) and np.allclose(prepared.gains(thetas), single, rtol=1e-12, atol=0)


@pytest.mark.parametrize("criterion", ["a_opt", "d_opt"])
@pytest.mark.parametrize("coned", [False, True], ids=["open", "cone"])
def test_pose_gain_agrees_with_the_oracle(criterion, coned):
    """The pose criteria (numpy path): batch and single calls against the oracle, trace and log-det
    kinds, and a cone camera zeroing what it cannot see."""
    from bodyschema.camera import Camera

    robot = placed("baltazar", "pose")
    camera = Camera([0.05, 0, 0.35], [0.3, 0, -0.6], 30.0) if coned else None
    robot = robot.with_camera(camera)
    rng = np.random.default_rng(4)
    chain = robot.chain
    A = rng.standard_normal((chain.n_params, chain.n_params))
    P = A @ A.T * 1e-3
    R = np.diag(robot.sensor.sd(NOISE) ** 2)
    prepared = criteria.get(criterion).prepare(chain, P, R, robot, rng)
    thetas = robot.sample(rng, 30)
    oracle = [reference_gain(chain, P, R, prepared.G, t, camera, robot.sensor) for t in thetas]
    assert prepared.gains(thetas) == pytest.approx(oracle, rel=1e-9)
    assert [prepared.gain(t) for t in thetas[:5]] == pytest.approx(oracle[:5], rel=1e-9)
    if coned:
        seen = camera.visible(chain.forward(thetas))
        assert 0 < seen.sum() < len(thetas) and np.all(np.array(oracle)[~seen] == 0.0)


def test_the_simulated_camera_sees_only_inside_its_image():
    robot = placed("baltazar4", "baltazar_stereo")
    thetas = robot.sample(np.random.default_rng(0), 400)
    seen = robot.sees(robot.chain, thetas)
    assert 0.2 < seen.mean() < 1.0  # some configurations leave the image
    rng = np.random.default_rng(1)
    measured = [robot.sensor.simulate(robot.chain, t, rng, NOISE) for t in thetas]
    assert [m is not None for m in measured] == seen.tolist()
    # a seen measurement is the projection plus σ = 1 px of noise, one draw of d per call, seen or not
    draws = np.random.default_rng(1).standard_normal((len(thetas), 4))
    for theta, m, draw, ok in zip(thetas, measured, draws, seen):
        if ok:
            np.testing.assert_allclose(m, robot.sensor.predict(robot.chain, theta) + draw, rtol=0, atol=1e-9)


@pytest.mark.parametrize("preset", ["pixel", "baltazar_stereo", "pose"])
def test_recorded_rows_of_each_sensor_round_trip(tmp_path, preset):
    robot = placed("baltazar4", preset)
    data = write_dataset(tmp_path / "d.csv", robot, NOISE, 20, np.random.default_rng(0))
    back = read_dataset(tmp_path / "d.csv", 4, sensor=robot.sensor)
    assert back.y.shape == (20, robot.sensor.dim)
    assert np.abs(robot.sensor.residual(back.y, data.y)).max() < 1e-12
    header = (tmp_path / "d.csv").read_text().splitlines()[0].split(",")
    assert header[4:] == list(robot.sensor.columns)


def test_bad_pose_and_pixel_rows_name_file_line_and_column(tmp_path):
    pose = PoseSensor()
    path = tmp_path / "pose.csv"
    path.write_text("q1,q2,q3,q4,x,y,z,qw,qx,qy,qz\n0,0,0,0,0.3,0,0,1,0,0,0\n0,0,0,0,0.3,0,0,0.9,0.1,0,0\n")
    with pytest.raises(ValueError, match=r"pose.csv: line 3, columns 'qw', 'qx', 'qy', 'qz': the quaternion has norm"):
        read_dataset(path, 4, sensor=pose)
    path.write_text("q1,q2,q3,q4,x,y,z,qw,qx,qy\n0,0,0,0,0.3,0,0,1,0,0\n")
    with pytest.raises(ValueError, match=r"pose.csv: missing column 'qz'"):
        read_dataset(path, 4, sensor=pose)
    path.write_text("q1,q2,q3,q4,x,y,z,qw,qx,qy,qz\n0,0,0,0,0.3,0,0,1,0,0,0,7\n")
    with pytest.raises(ValueError, match=r"pose.csv: line 2 has 12 fields, the header has 11"):
        read_dataset(path, 4, sensor=pose)
    pixel = placed("baltazar4", "pixel").sensor
    path = tmp_path / "px.csv"
    path.write_text("q1,q2,q3,q4,u,v\n0,0,0,0,300,200\n0,0,0,0,abc,200\n")
    with pytest.raises(ValueError, match=r"px.csv: line 3, column 'u': value 'abc' is not a finite number"):
        read_dataset(path, 4, sensor=pixel)


def test_estimators_that_cannot_use_a_sensor_say_so():
    from bodyschema.estimators.hersch import Hersch
    from bodyschema.estimators.sgd import SGD

    robot = placed("baltazar4", "pixel")
    for est in (Hersch(), SGD()):
        with pytest.raises(ValueError, match="learns from 3-D marker positions only, not from sensor 'pixel'"):
            est.start(robot.chain, np.ones(robot.chain.n_params), NOISE, robot.sensor)
    pose = placed("baltazar4", "pose")
    with pytest.raises(ValueError, match="needs the marker orientation"):
        RLS().start(robots.load("baltazar4").chain, np.ones(27), NOISE, pose.sensor)
    # their steps are lengths in metres of a 3-D error: a planar or a millimetre sensor is refused too,
    # and the triangulated stereo point (3-D, metres) is accepted
    from bodyschema.sensors import PointSensor

    planar = type("Planar", (PointSensor,), {"name": "planar", "dim": 2})()
    millimetres = type("Millimetres", (PointSensor,), {"name": "mm", "unit": "mm"})()
    chain = robots.load("baltazar4").chain
    for sensor in (planar, millimetres):
        for est in (Hersch(), SGD()):
            with pytest.raises(ValueError, match=f"not from sensor '{sensor.name}'"):
                est.start(chain, np.ones(27), NOISE, sensor)
    triangulated = placed("baltazar4", "baltazar_stereo", triangulate=True)
    Hersch().start(triangulated.chain, np.ones(27), NOISE, triangulated.sensor)


def test_robust_learner_recovers_from_noisy_stereo():
    robot = placed("baltazar4", "baltazar_stereo")
    rng = np.random.default_rng(11)
    prior = robots.perturb(robot.chain, rng, math.radians(30), 0.15)
    est = RobustFilter(seed=0).start(prior, robots.prior_variance(4, math.radians(30), 0.15, "uniform"),
                                     NoiseModel(1e-4, 1e-4), robot.sensor)  # fmt: skip
    noise_rng = np.random.default_rng(12)
    for theta in robot.sample(np.random.default_rng(13), 150):
        y = robot.sensor.simulate(robot.chain, theta, noise_rng, NOISE)
        if y is not None:
            est.update(theta, y)
    from bodyschema import metrics

    assert metrics.relative_orientation_error_deg(robot.chain, est.chain) < 0.5
    assert est.measurement_cov[0, 0] == pytest.approx(1.0, rel=0.3)  # the 1 px² it was simulated with


def test_look_at_builds_a_right_handed_camera_frame():
    R, t = look_at([0.0, 0.0, 1.0], [1.0, 0.0, 1.0])
    assert np.allclose(R @ R.T, np.eye(3)) and np.linalg.det(R) == pytest.approx(1.0)
    assert R @ np.array([1.0, 0.0, 1.0]) + t == pytest.approx([0.0, 0.0, 1.0])  # straight ahead
    assert R @ np.array([0.0, 0.0, 2.0]) + t == pytest.approx([0.0, -1.0, 0.0])  # up is −y (image rows grow down)
    with pytest.raises(ValueError, match="straight up or down"):
        look_at([0, 0, 0], [0, 0, 1])
    with pytest.raises(ConfigError, match="sensor.known_distance_m needs"):
        load_sensor_preset("pixel", known_distance_m=0.3).build()


def test_learner_observes_the_sensors_measurement_and_continues_exactly(tmp_path):
    from bodyschema import Learner

    truth = placed("baltazar4", "pose")
    rng = np.random.default_rng(5)
    prior = truth.with_chain(robots.perturb(truth.chain, rng, math.radians(5), 0.03).with_marker_rotation([0.05, 0, 0]))
    learner = Learner(prior, estimator="rls", selector="random", sensor="pose", seed=1)
    with pytest.raises(ValueError, match=r"y \(7,\) \(x, y, z, qw, qx, qy, qz\)"):
        learner.observe(np.zeros(4), np.zeros(3))
    noise_rng = np.random.default_rng(6)
    for _ in range(40):
        theta = learner.suggest()
        y = truth.sensor.simulate(truth.chain, theta, noise_rng, NOISE)
        learner.observe(theta, truth.sensor.to_columns(y)[0])
    from bodyschema import metrics

    assert metrics.relative_orientation_error_deg(truth.chain, learner.robot.chain) < 1.0
    learner.save(tmp_path / "l.yaml")
    again = Learner.load(tmp_path / "l.yaml")
    theta = learner.suggest()
    assert np.array_equal(again.suggest(), theta)
    assert np.array_equal(again.robot.chain.params(), learner.robot.chain.params())


def test_a_lost_estimate_explores_the_whole_box():
    """Under a camera sensor an estimate that sees the marker nowhere, or whose view failed LOST_AFTER
    times in a row, proposes uniform configurations (the camera sees the true arm; the estimate is
    wrong). Under a cone camera nothing changes: no visible configuration is an error."""
    from bodyschema.camera import Camera
    from bodyschema.selectors import NoVisibleConfiguration
    from bodyschema.selectors.direct import DirectSelector
    from bodyschema.selectors.random import RandomSelector

    robot = placed("baltazar4", "baltazar_stereo")
    lost = kinematics.Chain(robot.chain.axes, robot.chain.points + [2.0, 0.0, 0.0], robot.chain.marker + [2.0, 0, 0])
    prior_var = np.full(lost.n_params, 0.01)
    est = RLS().start(lost, prior_var, NOISE, robot.sensor)
    assert not robot.sees(lost, robot.sample(np.random.default_rng(0), 2000)).any()
    selector = RandomSelector(max_tries=2)
    rng = np.random.default_rng(1)
    theta = selector.propose(est, robot.with_chain(lost), rng)
    assert selector.n_lost_ == 1 and np.all((robot.lower <= theta) & (theta <= robot.upper))
    # a view that fails in a row: the third unseen proposal from an unchanged estimate is uniform
    good = RLS().start(robot.chain, prior_var, NOISE, robot.sensor)
    direct = DirectSelector(max_evals=60)
    proposals = [direct.propose(good, robot, np.random.default_rng(2)) for _ in range(5)]
    # streaks 0, 1, 2, 3, 4: the second repeats the first (replaced), the 4th and 5th are uniform
    assert direct.n_lost_ == 2 and direct.n_fallbacks_ == 1 and robot.sees(robot.chain, proposals[0])
    assert not np.array_equal(proposals[1], proposals[0])  # the first repeat is already replaced
    np.testing.assert_array_equal(proposals[2], proposals[0])  # then DIRECT's answer again (not a repeat of #2)
    good.update(proposals[0], robot.sensor.predict(robot.chain, proposals[0]))  # seen: the streak ends
    direct.propose(good, robot, np.random.default_rng(2))
    assert direct.unseen_streak_ == 0
    coned = robot.with_sensor(load_sensor_preset("point").build()).with_camera(Camera([0, 0, 0], [0, 0, -1], 5.0))
    with pytest.raises(NoVisibleConfiguration):
        RandomSelector(max_tries=2).propose(RLS().start(lost, prior_var, NOISE), coned.with_chain(lost), rng)


def test_a_camera_sensor_replaces_the_cone(tmp_path):
    """With a camera sensor the image bounds are the visibility rule: the cone of camera= is refused."""
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "bodyschema.runner", "sensor=baltazar_stereo", "camera=baltazar_head", "steps=2",
           f"hydra.run.dir={tmp_path}"]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.strip() == ("bodyschema-run: error: camera=baltazar_head is the field-of-view cone of a 3-D "
                                   "sensor; a camera sensor (sensor=baltazar_stereo) sees what its image shows: use "
                                   "camera=none")  # fmt: skip


def test_a_single_camera_run_warns_and_says_so_in_its_diagnostics(tmp_path):
    import json
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "bodyschema.runner", "robot=baltazar4", "sensor=pixel", "steps=20", "n_heldout=20",
           "progress=false", f"hydra.run.dir={tmp_path}"]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "warning: sensor 'pixel' cannot identify the global scale" in done.stderr
    report = json.loads((tmp_path / "diagnostics.json").read_text())
    assert report["identifiable_rank"] == 4 * 4 + 2 and report["unobservable"] == ["global scale"]
    assert report["sensor"]["name"] == "pixel" and report["sensor"]["unit"] == "px"


@pytest.mark.parametrize("preset", ["baltazar_stereo", "pose"])
def test_the_ukf_learns_from_every_sensor(preset):
    """The UKF on 80 noisy measurements from a 10°/3 cm prior: at least 5× nearer the truth in orientation."""
    from bodyschema import metrics
    from bodyschema.estimators.ukf import UKF

    robot = placed("baltazar4", preset)
    rng = np.random.default_rng(21)
    prior = _perturbed(robot, rng, 10.0, 0.03)
    var = np.r_[robots.prior_variance(4, math.radians(10), 0.03, "uniform"), [0.01] * (3 * robot.chain.oriented)]
    est = UKF().start(prior, var, NoiseModel(1e-4, 1e-8), robot.sensor)
    noise_rng = np.random.default_rng(22)
    for theta in robot.sample(np.random.default_rng(23), 80):
        y = robot.sensor.simulate(robot.chain, theta, noise_rng, NOISE)
        if y is not None:
            est.update(theta, y)
    before = metrics.relative_orientation_error_deg(robot.chain, prior)
    after = metrics.relative_orientation_error_deg(robot.chain, est.chain)
    assert after < before / 5, (before, after)
    if robot.chain.oriented:
        R_true = kinematics.rotvec_to_matrix(robot.chain.marker_rotation)
        assert metrics.orientation_error_deg(R_true, kinematics.rotvec_to_matrix(est.chain.marker_rotation)) < 0.5


def test_bodyschema_dataset_writes_each_sensors_columns(tmp_path):
    from bodyschema.datasets import main

    for preset, columns in (("pose", "x,y,z,qw,qx,qy,qz"), ("baltazar_stereo", "u1,v1,u2,v2"), ("pixel", "u,v")):
        out = tmp_path / f"{preset}.csv"
        main(["--robot", "baltazar4", "--sensor", preset, "--rows", "12", "--seed", "3", "--out", str(out)])
        lines = out.read_text().splitlines()
        assert lines[0] == "q1,q2,q3,q4," + columns and len(lines) == 13
    with pytest.raises(SystemExit) as stop:
        main(["--robot", "baltazar4", "--sensor", "nope", "--out", str(tmp_path / "x.csv")])
    assert stop.value.code == 2


@pytest.mark.parametrize("preset", ["point", "pixel", "pose"])
def test_the_map_fits_whitened_jacobian_is_the_derivative_of_its_residual(preset):
    """Levenberg–Marquardt and the fit's covariance both use J = ∂r/∂x of the whitened residual (the
    measurements, the prior rows and, for the camera, the known distance): checked by central differences."""
    from bodyschema.estimators.batch import _whitened

    extra = {"known_distance_m": True, "known_theta_a": [0.0] * 4, "known_theta_b": [0.4, -0.3, 0.2, 0.1],
             "known_distance_sd_m": 0.002} if preset == "pixel" else {}  # fmt: skip
    robot = placed("baltazar4", preset, **extra)
    rng = np.random.default_rng(5)
    x = robot.chain.params() + 0.02 * rng.standard_normal(robot.chain.n_params)
    thetas = robot.sample(rng, 4)
    # the rotation residual log(R_y R̂ᵀ) has slope −H only where it vanishes (Gauss–Newton drops the
    # inverse right Jacobian), so the pose is measured at x itself; the linear residuals at the truth
    ys = robot.sensor.predict(robot.chain.with_params(x) if preset == "pose" else robot.chain, thetas)
    sigma = 0.5 + np.arange(robot.sensor.dim)  # one per coordinate, all different
    x_prior, prior_sd = robot.chain.params(), 0.01 + 0.1 * rng.random(x.size)
    r, J = _whitened(x, thetas, ys, sigma, robot.chain, prior_sd, robot.sensor)
    assert r.size == thetas.shape[0] * robot.sensor.dim + x.size + (preset == "pixel")
    num = np.empty_like(J)
    for j in range(x.size):
        step = np.zeros(x.size)
        step[j] = 1e-6
        num[:, j] = (_whitened(x + step, thetas, ys, sigma, robot.chain, prior_sd, robot.sensor)[0]
                     - _whitened(x - step, thetas, ys, sigma, robot.chain, prior_sd, robot.sensor)[0]) / 2e-6  # fmt: skip
    assert np.abs(J - num).max() < 1e-5 * np.abs(J).max()
    # the prior rows and the known-distance row hold their values, not only their slopes
    np.testing.assert_allclose(r[thetas.shape[0] * robot.sensor.dim :][: x.size], (x - x_prior) / prior_sd)
    if preset == "pixel":
        value, _ = robot.sensor.known_distance.residual_and_jacobian(robot.chain.with_params(x))
        assert r[-1] == pytest.approx(value / 0.002, rel=1e-12)


def test_quaternions_of_rotation_vectors_are_the_closed_form_with_w_positive():
    from bodyschema.sensors import quaternion_to_rotvec, rotvec_to_quaternion

    rng = np.random.default_rng(0)
    axes = rng.normal(size=(50, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = rng.uniform(0.0, 0.99 * math.pi, 50)
    expected = np.column_stack([np.cos(angles / 2), np.sin(angles / 2)[:, None] * axes])
    q = rotvec_to_quaternion(angles[:, None] * axes)
    np.testing.assert_allclose(q, expected, atol=1e-12)
    np.testing.assert_allclose(quaternion_to_rotvec(-q), angles[:, None] * axes, atol=1e-12)  # q and −q: one rotation


def test_bad_sensor_settings_name_the_key():
    cam = Pinhole(500, 500, 320, 240, 640, 480)
    for kwargs, message in (({"fx": 0}, r"sensor.fx must be > 0, got 0"), ({"height_px": -1}, "sensor.height_px"),
                            ({"distortion": (0.1, 0.0)}, r"distortion must hold 5 numbers .*got \[0.1, 0.0\]"),
                            ({"margin_px": 240}, r"margin_px must be in \[0, half the image\), got 240")):  # fmt: skip
        args = {"fx": 500, "fy": 500, "cx": 320, "cy": 240, "width_px": 640, "height_px": 480, **kwargs}
        with pytest.raises(ValueError, match=message):
            Pinhole(**args)
    with pytest.raises(ValueError, match="needs at least one camera"):
        CameraSensor([])
    with pytest.raises(ValueError, match="sensor.pixel_sd_px must be > 0, got 0"):
        CameraSensor([cam], pixel_sd_px=0)
    with pytest.raises(ValueError, match="triangulate=true needs two cameras"):
        CameraSensor([cam], triangulate=True)
    with pytest.raises(ValueError, match="needs calibrated"):
        CameraSensor([cam, cam], triangulate=True).sd(NOISE)
    for kwargs, key in (({"position_sd_m": 0}, "position_sd_m"), ({"orientation_sd_deg": -1}, "orientation_sd_deg")):
        with pytest.raises(ValueError, match=f"sensor.{key} must be > 0"):
            PoseSensor(**kwargs)


def test_each_sensor_describes_itself_for_the_diagnostics():
    assert PoseSensor(0.002, 0.5).describe() == {"name": "pose", "dim": 6, "unit": "m, rad", "position_sd_m": 0.002,
                                                 "orientation_sd_deg": 0.5}  # fmt: skip
    robot = placed("baltazar4", "baltazar_stereo", triangulate=True)
    stereo = robot.sensor
    assert "triangulated_sd_m" not in stereo.describe()  # not calibrated yet
    described = stereo.calibrated(robot.chain, robot.home).describe()
    assert {k: described[k] for k in ("dim", "unit", "cameras", "pixel_sd_px", "triangulate")} == \
        {"dim": 3, "unit": "m", "cameras": 2, "pixel_sd_px": 1.0, "triangulate": True}  # fmt: skip
    # σ² = σ_px² tr((AᵀA)⁻¹)/3 at the marker at home, A (4, 3) here by central differences of the projection
    p = robot.chain.forward(robot.home)
    A = np.column_stack([(stereo.project(p + e)[0] - stereo.project(p - e)[0]) / 2e-7 for e in np.eye(3) * 1e-7])
    expected = math.sqrt(np.trace(np.linalg.inv(A.T @ A)) / 3.0)
    assert described["triangulated_sd_m"] == pytest.approx(expected, rel=1e-6)
    np.testing.assert_allclose(stereo.sd(NOISE), np.full(3, described["triangulated_sd_m"]))


def test_a_second_cameras_pose_moves_the_point_before_projection():
    """Camera k sees R p + t (camera 1's frame to its own): a hand-computed case with a rotation of 90°
    about z and a translation along all three axes, no distortion."""
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    t = np.array([0.05, -0.02, 0.1])
    first = Pinhole(500, 500, 320, 240, 640, 480)
    second = Pinhole(400, 450, 300, 200, 640, 480, rotation=R, translation=t)
    p = np.array([0.1, 0.04, 0.5])
    q = R @ p + t  # (0.01, 0.08, 0.6)
    z, A, seen = CameraSensor([first, second]).project(p)
    assert z == pytest.approx([320 + 500 * 0.2, 240 + 500 * 0.08, 300 + 400 * q[0] / q[2], 200 + 450 * q[1] / q[2]],
                              abs=1e-9)  # fmt: skip
    assert seen
    num = np.column_stack([(CameraSensor([first, second]).project(p + e)[0]
                            - CameraSensor([first, second]).project(p - e)[0]) / 2e-7 for e in np.eye(3) * 1e-7])  # fmt: skip
    assert np.abs(A - num).max() < 1e-5 * np.abs(A).max()


def test_undistorting_a_distorted_pixel_gives_back_the_normalised_point():
    from bodyschema.sensors.camera import _undistort

    cam = Pinhole(500.0, 510.0, 320.0, 240.0, 640, 480, (0.1, 0.01, 0.001, -0.002, 0.0))
    # the hand-computed case of the projection test: (x, y) = (0.2, −0.1) lands on (420.3525, 188.820225)
    assert _undistort(cam, 420.3525, 188.820225) == pytest.approx((0.2, -0.1), abs=1e-9)


@pytest.mark.parametrize("learner", ["rls", "ukf", "robust"])
def test_poses_near_a_half_turn_are_compared_as_rotations_not_vectors(learner):
    """Near a rotation of π the measured rotation vector flips between ±(π − ε)u from one noisy sample to the
    next: subtracted as vectors the innovation would be ~2π. Every learner compares rotations (log R_y R̂ᵀ)."""
    from bodyschema import metrics
    from bodyschema.estimators.ukf import UKF

    robot = placed("baltazar4", "pose")
    u = np.array([0.0, 0.6, 0.8])
    truth = robot.chain.with_marker_rotation((math.pi - 0.002) * u)
    est = {"rls": RLS(), "ukf": UKF(), "robust": RobustFilter()}[learner]
    est.start(truth, np.full(truth.n_params, 1e-6), NoiseModel(1e-4, 1e-10), robot.sensor)
    rng = np.random.default_rng(5)
    flips = 0
    for _ in range(30):
        theta = 0.01 * rng.standard_normal(4)  # near home, where the marker's turn is the half-turn itself
        y = robot.sensor.simulate(truth, theta, rng, NOISE)
        flips += float(y[3:] @ u) < 0
        est.update(theta, y)
    assert 5 <= flips <= 25  # the measurements do flip
    R_true = kinematics.rotvec_to_matrix(truth.marker_rotation)
    assert metrics.orientation_error_deg(R_true, kinematics.rotvec_to_matrix(est.chain.marker_rotation)) < 0.5


def test_the_simulated_point_is_the_marker_plus_the_simulated_noise():
    """σ from noise.sensor_var_m2 (the simulated sensor), not from what the learner assumes."""
    from bodyschema.sensors import POINT

    robot = robots.load("baltazar4")
    noise = NoiseModel(1e-4, 0.0, sensor_var_m2=4e-6)
    thetas = robot.sample(np.random.default_rng(0), 5)
    rng, draws = np.random.default_rng(3), np.random.default_rng(3).standard_normal((5, 3))
    for theta, draw in zip(thetas, draws):
        np.testing.assert_allclose(POINT.simulate(robot.chain, theta, rng, noise), robot.chain.forward(theta) + 2e-3 * draw,
                                   rtol=0, atol=1e-15)  # fmt: skip


@dataclass
class PoseInMillimetres(SensorConfig):
    """A sensor of a user's own (docs/sensors.md): a pose sensor whose position noise is given in mm."""

    name: str = "pose_mm"
    kind: str = "pose"
    position_sd_mm: float = 2.0

    KINDS = ("pose",)

    def _build(self, truth, robot):
        return PoseSensor(self.position_sd_mm / 1000.0, 0.5)


def test_sensor_presets_are_built_by_the_class_their_target_names():
    head = load_sensor_preset("head_stereo")
    assert type(head) is CameraSensorConfig and head.kind == "stereo"
    # head_stereo is stereo (its Hydra defaults) plus its own keys
    assert (head.fx_px, head.baseline_m, head.mounts, head.frame) == (500.0, 0.07, ["left_eye", "right_eye"], None)
    assert type(load_sensor_preset("point")) is PointSensorConfig
    pose = load_sensor_preset("pose", orientation_sd_deg=2.5)
    assert type(pose) is PoseSensorConfig and pose.orientation_sd_deg == 2.5
    # a fixed camera's frame is its look-at pose; overrides apply on top of the preset
    pixel = load_sensor_preset("pixel", position_m=[1.0, 0.0, 0.0], look_at_m=[0.0, 0.0, 0.0])
    rotation, translation = pixel.frame  # base -> camera: the camera at x = 1 m looking back along -x
    assert rotation @ np.array([1.0, 0.0, 0.0]) + translation == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)
    assert rotation @ np.array([0.0, 0.0, 0.0]) + translation == pytest.approx([0.0, 0.0, 1.0], abs=1e-12)


def test_a_sensor_of_ones_own_is_its_class_and_a_target():
    cfg = sensor_config({"_target_": f"{__name__}.PoseInMillimetres", "name": "pose_mm", "position_sd_mm": 4.0})
    sensor = cfg.build()
    assert isinstance(sensor, PoseSensor)
    assert sensor.position_sd_m == pytest.approx(0.004, rel=1e-12)
    with pytest.raises(ConfigError, match=r"sensor\.position_sd_m: Key 'position_sd_m' not in 'PoseInMillimetres'"):
        sensor_config({"_target_": f"{__name__}.PoseInMillimetres", "position_sd_m": 0.004})


@pytest.mark.parametrize(("preset", "overrides", "message"), [
    ("point", {"fx_px": 600.0}, r"^sensor=point \(PointSensorConfig\): sensor\.fx_px: Key 'fx_px' not in"),
    ("pixel", {"kind": "pose"}, r"^sensor\.kind 'pose' is not one of pixel, stereo .*; for pose use sensor=pose$"),
    ("pose", {"position_sd_m": "a lot"}, r"^sensor=pose \(PoseSensorConfig\): sensor\.position_sd_m: Value 'a lot'"),
    ("stereo", {"_target_": "bodyschema.config.RobotConfig"}, r"_target_ bodyschema.config.RobotConfig is not a Sens"),
    ("stereo", {"_target_": "bodyschema.nowhere.Camera"}, r"^sensor 'stereo': cannot import _target_ bodyschema\.now"),
    ("no_such_sensor", {}, r"^sensor 'no_such_sensor' is unknown; choose one of baltazar_stereo, head_stereo, pix"),
])  # fmt: skip
def test_a_wrong_sensor_key_kind_type_or_target_is_one_line_naming_it(preset, overrides, message):
    with pytest.raises(ConfigError, match=message) as caught:
        load_sensor_preset(preset, **overrides)
    assert "\n" not in str(caught.value)


def test_a_sensor_preset_composed_inside_a_hydra_context_leaves_the_context_usable():
    """The measurement scripts compose run configs inside ``initialize_config_module`` and write data sets
    that compose a sensor preset; the preset's own Hydra context must hand the outer one back (it used to
    leave Hydra uninitialised: the next compose failed)."""
    from hydra import compose, initialize_config_module

    from bodyschema.config import _composed_sensor, load_sensor_preset

    _composed_sensor.cache_clear()
    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
        assert load_sensor_preset("pose").kind == "pose"
        assert compose("config", ["robot=arm12"]).robot.name == "arm12"
