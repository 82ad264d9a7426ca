"""Compliance under gravity (docs/compliance.md): torques against closed forms and Pinocchio, Jacobians
against finite differences, the compiled measurement against the numpy one, recovery of a known
compliance, what the data cannot determine, the robot file round trip and the configs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bodyschema import robots
from bodyschema.body.compliance import Compliance, joint_centres
from bodyschema.body.tree import Body
from bodyschema.config import ComplianceConfig, ConfigError, WorldComplianceConfig
from bodyschema.sensors import POINT
from bodyschema.sensors.camera import CameraSensor, Pinhole
from bodyschema.sensors.tree import CompiledTree
from tests.test_body import _example_robot_data, _mimic_rules, _pinocchio_q

G = 9.81
L1, L2 = 0.4, 0.3


def _two_link(c1=0.0, c2=0.0) -> Body:
    """Two joints about +y at the origin and at (L1, 0, 0), the marker at (L1 + L2, 0, 0): a planar arm."""
    body = Body.serial([(0, 1, 0), (0, 1, 0)], [(0, 0, 0), (L1, 0, 0)], (L1 + L2, 0, 0))
    return body._replace(compliance=Compliance(body.joint_names, gravity=(0, 0, -G), joint_coeffs=[c1, c2]))


def test_two_link_torques_equal_the_closed_form_and_sag_downwards():
    """Unit masses at the two joint centres and the marker: τ₁ = g (2 L1 cos θ₁ + L2 cos(θ₁+θ₂)),
    τ₂ = g L2 cos(θ₁+θ₂) (a turn about +y takes x towards −z); a compliant joint lowers the marker by
    c τ × its lever, to first order."""
    body = _two_link()
    assert np.allclose(joint_centres(body.axes, body.points, body.parents), [(0, 0, 0), (L1, 0, 0)], atol=1e-15)
    rng = np.random.default_rng(4)
    thetas = rng.uniform(-1.5, 1.5, (20, 2))
    tau = body.compliance.torques(body, thetas)
    c1, c12 = np.cos(thetas[:, 0]), np.cos(thetas.sum(axis=1))
    assert np.allclose(tau[:, 0, 0], G * (2 * L1 * c1 + L2 * c12), rtol=0, atol=1e-12)
    assert np.allclose(tau[:, 1, 0], G * L2 * c12, rtol=0, atol=1e-12)
    # the lateral moments of joints about +y: about x and z through the joint; gravity's about z is 0
    bent = _two_link(1e-4, 2e-4)
    drop = bent.forward(np.zeros(2))[0] - body.forward(np.zeros(2))[0]
    t1, t2 = G * (2 * L1 + L2), G * L2
    expected_dz = -(1e-4 * t1 * (L1 + L2) + 2e-4 * t2 * L2)
    assert drop[2] == pytest.approx(expected_dz, rel=1e-3)  # first order in the (1e-3 rad) sag
    assert abs(drop[1]) < 1e-15


def test_a_vertical_axis_carries_no_torque():
    body = robots.with_compliance(robots.load("dual_arm"), Compliance(("torso_yaw", "torso_pitch"))).chain
    thetas = body.joint_angles(robots.load("dual_arm").sample(np.random.default_rng(1), 200))
    tau = body.compliance.torques(body, thetas)
    assert np.abs(tau[:, 0, 0]).max() < 1e-12  # torso_yaw's axis is +z
    assert np.abs(tau[:, 1, 0]).max() > 5.0  # torso_pitch carries both arms


def _pinocchio_gravity(pin, path, body, q, mimic=None):
    model = pin.buildModelFromUrdf(str(path))
    model.gravity.linear = np.array([0.0, 0.0, -G])
    data = model.createData()
    qp = _pinocchio_q(pin, model, body, q, mimic or {})
    g = pin.computeGeneralizedGravity(model, data, qp)
    return np.array([g[model.joints[model.getJointId(n)].idx_v] for n in body.joint_names])


def test_urdf_link_masses_give_pinocchios_gravity_torques_on_a_chain():
    """UR5 from its URDF: our torque about each joint from the URDF's link masses is minus Pinocchio's
    generalized gravity (the torque that holds the arm), to 1e-9 N·m."""
    pin = pytest.importorskip("pinocchio")
    from bodyschema import urdf

    path = _example_robot_data() / "ur_description/urdf/ur5_robot.urdf"
    robot = urdf.from_urdf(path, "base_link", "tool0")
    assert len(robot.masses) == 6 and sum(m.kg for m in robot.masses) == pytest.approx(16.9939, abs=1e-4)  # base_link (4 kg) loads no joint
    body = robots.with_compliance(robot, Compliance(robot.joint_names, masses=robot.masses, gravity=(0, 0, -G))).chain
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = rng.uniform(-2.5, 2.5, 6)
        ours = body.compliance.torques(body, q[None])[0, :, 0]
        assert np.abs(ours + _pinocchio_gravity(pin, path, body, q)).max() < 1e-9
        assert np.abs(ours).max() > 1.0


def test_urdf_link_masses_give_pinocchios_gravity_torques_on_a_tree():
    """Talos's upper body (two arms and the head on a 2-joint torso): a torso joint carries every branch
    above it — equal to minus Pinocchio's generalized gravity on every body joint (the grippers, off the
    body, at their zero as the model assumes)."""
    pin = pytest.importorskip("pinocchio")
    from bodyschema.urdf import body_from_urdf

    path = _example_robot_data() / "talos_data/robots/talos_full_v2.urdf"
    markers = {"right": ("arm_right_7_link", (0.0, 0.0, -0.2)), "left": ("arm_left_7_link", (0.0, 0.0, -0.2))}
    body, lower, upper, masses = body_from_urdf(path, "base_link", markers, {"rgbd": ("rgbd_optical_frame",)})
    assert {"torso_1_joint", "torso_2_joint", "head_1_joint"} <= set(body.joint_names)
    body = body._replace(compliance=Compliance(body.joint_names, masses=masses, gravity=(0, 0, -G)))
    assert not _mimic_rules(path).keys() & set(body.joint_names)
    rng = np.random.default_rng(8)
    for _ in range(3):
        q = rng.uniform(np.maximum(lower, -math.pi), np.minimum(upper, math.pi))
        ours = body.compliance.torques(body, body.joint_angles(q)[None])[0, :, 0]
        theirs = -_pinocchio_gravity(pin, path, body, q)
        assert np.abs(ours - theirs).max() < 1e-9
        torso = body.joint_names.index("torso_2_joint")
        assert abs(ours[torso]) > 1.0


def _bending(robot_name: str, lateral: bool, tilt=(0.03, -0.02), c=2e-4):
    robot = robots.load(robot_name)
    names = robots.as_body(robot).chain.joint_names
    lat = names[1:5] if lateral else ()
    comp = Compliance(names, lat, learn_gravity=True, joint_coeffs=np.full(len(names), c),
                      lateral_coeffs=np.full((len(lat), 2), c / 2), tilt=tilt)  # fmt: skip
    return robots.with_compliance(robot, comp)


def _fd_jacobian(f, body, eps=1e-6):
    x = body.params()
    cols = []
    for k in range(len(x)):
        xp, xm = x.copy(), x.copy()
        xp[k] += eps
        xm[k] -= eps
        cols.append((f(body.with_params(xp)) - f(body.with_params(xm))) / (2 * eps))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("lateral", [False, True])
def test_compliance_jacobians_match_finite_differences(lateral):
    """Points of two arms on a torso, pixels of the humanoid's head cameras and marker orientations:
    with joint compliance (and the learned gravity tilt) the Jacobian is exact (1e-7 of its scale); the
    lateral turns are first order, their Jacobian right to the turn's size (measured 0.2 %, bound 1 %)."""
    tol = 1e-2 if lateral else 1e-7
    rng = np.random.default_rng(11)
    robot = _bending("dual_arm", lateral)
    q = robot.sample(rng, 4)
    y, J = robot.chain.marker_points(q, want_jac=True)
    Jn = _fd_jacobian(lambda b: b.marker_points(q), robot.chain)
    assert np.abs(J - Jn).max() < tol * np.abs(Jn).max()
    layout = robot.chain.layout
    for block, least in [("torso_pitch.compliance", 1.0), ("gravity", 1e-3)] + \
            ([("right_shoulder_flexion.lateral", 1.0)] if lateral else []):  # fmt: skip
        assert np.abs(J[..., layout.block(block).slice]).max() > least  # the deflection moves the hands
    human = _bending("baltazar_humanoid", lateral)
    qh = human.sample(rng, 3)
    _, Jc = human.chain.markers_in_camera(qh, "left_eye", want_jac=True)
    Jcn = _fd_jacobian(lambda b: b.markers_in_camera(qh, "left_eye"), human.chain)
    assert np.abs(Jc - Jcn).max() < tol * np.abs(Jcn).max()
    posed = robots.with_compliance(human, human.chain.compliance).chain.with_marker_rotations(np.array([0.1, 0.2, 0.3]))
    R, Jr = posed.marker_rotation(qh, want_jac=True)
    x = posed.params()
    for k in range(len(x)):
        xp = x.copy()
        xp[k] += 1e-6
        dR = posed.with_params(xp).marker_rotation(qh) @ np.swapaxes(R, 1, 2)
        omega = np.stack([dR[:, 2, 1] - dR[:, 1, 2], dR[:, 0, 2] - dR[:, 2, 0], dR[:, 1, 0] - dR[:, 0, 1]], 1) / 2e-6
        assert np.abs(omega - Jr[:, :, k]).max() < max(tol, 1e-5) * max(np.abs(Jr).max(), 1.0)


@pytest.mark.parametrize("robot_name", ["dual_arm", "baltazar_humanoid"])
def test_compiled_measurement_equals_numpy(robot_name):
    """The criteria's compiled measurement of a bending tree (points; the humanoid's two head cameras)
    equals the numpy reference, prediction and Jacobian, to 1e-12 of the scale."""
    robot = _bending(robot_name, lateral=True)
    body = robot.chain
    if body.mounts:
        sensor = CameraSensor([Pinhole(500, 500, 320, 240, 640, 480, mount=m.name) for m in body.mounts])
    else:
        sensor = POINT
    sensor = sensor.for_markers(body.marker_names)
    tree = CompiledTree.for_sensor(body, sensor)
    q = robot.sample(np.random.default_rng(3), 5)
    z, H = sensor.measure(body, q)
    for i in range(len(q)):
        zc, Hc, _ = tree.measure(q[i])
        assert np.abs(zc - z[i]).max() <= 1e-12 * np.abs(z).max()
        assert np.abs(Hc - H[i]).max() <= 1e-12 * np.abs(H).max()
    rigid = sensor.predict(body._replace(compliance=None), q)
    assert np.abs(rigid - z).max() > 1e-4 * np.abs(z).max()  # it does bend


def test_zero_compliance_predicts_exactly_the_rigid_body():
    robot = robots.load("baltazar_humanoid")
    body = robot.chain
    bent = body._replace(compliance=Compliance(body.joint_names, body.joint_names[:3]))
    q = robot.sample(np.random.default_rng(2), 20)
    assert np.array_equal(bent.forward(q), body.forward(q))
    assert np.array_equal(bent.markers_in_camera(q, "left_eye"), body.markers_in_camera(q, "left_eye"))
    J_rigid = body.marker_points(q, want_jac=True)[1]
    J_bent = bent.marker_points(q, want_jac=True)[1]
    assert np.array_equal(J_bent[..., : body.layout.size], J_rigid)


def test_recovers_a_known_compliance_from_noise_free_bending_data():
    """A batch MAP fit of a bending dual-arm tree's noise-free points, from the geometry a few mm and
    tenths of a degree off and zero compliance, finds every loaded joint's coefficient to 0.1 % and
    predicts held-out points to 1 µm."""
    from bodyschema.estimators.batch import map_fit

    truth = WorldComplianceConfig(joint_deg=0.5).apply(robots.load("dual_arm"), seed=5)
    rng = np.random.default_rng(9)
    q = truth.sample(rng, 150)
    y = truth.chain.forward(q).reshape(len(q), -1)
    guess = robots.perturb_body(truth.chain._replace(compliance=None), rng, math.radians(0.3), 0.003)
    start = guess._replace(compliance=replace_coeffs(truth.chain.compliance, 0.0))
    prior_sd = np.full(start.layout.size, 1.0)
    sensor = POINT.for_markers(truth.chain.marker_names)
    fit = map_fit(start.params(), q, y, np.full(6, 1e-5), start, prior_sd, 200, covariance=False, sensor=sensor)
    est = start.with_params(fit.x)
    true_c = truth.chain.compliance.joint_coeffs
    loaded = true_c > 0
    assert loaded.sum() == 16  # torso_yaw carries no torque
    assert np.abs(est.compliance.joint_coeffs[loaded] / true_c[loaded] - 1).max() < 1e-3
    held = truth.sample(rng, 100)
    assert np.abs(est.forward(held) - truth.chain.forward(held)).max() < 1e-6


def replace_coeffs(compliance: Compliance, value: float) -> Compliance:
    from dataclasses import replace

    return replace(compliance, joint_coeffs=np.full(len(compliance.joints), value))


def test_diagnostics_name_the_coefficient_of_a_vertical_axis():
    from bodyschema.diagnostics import diagnose

    robot = _bending("dual_arm", lateral=False, tilt=(0.0, 0.0))
    body = robot.chain._replace(compliance=Compliance(robot.chain.joint_names))
    q = robot.sample(np.random.default_rng(4), 60)
    sensor = POINT.for_markers(body.marker_names)
    out = diagnose(body, robot.joint_names, q, None, 1e-6, sensor)
    assert out["compliance"]["unobservable"] == ["torso_yaw.compliance"]
    assert any("torso_yaw.compliance" in w and "vertical axis" in w for w in out["warnings"])
    pitch = next(e for e in out["compliance"]["coefficients"] if e["block"] == "torso_pitch.compliance")
    assert pitch["peak_moment_nm"][0] > 5.0 and "unobservable" not in pitch


def test_robot_file_round_trip_keeps_the_bending_exactly(tmp_path):
    robot = _bending("dual_arm", lateral=True)
    body = robot.chain.with_torques_from(robot.chain.with_params(robot.chain.params() * 1.001))
    robot = robot.with_chain(body)
    path = tmp_path / "model.yaml"
    robots.to_yaml(robot, path)
    back = robots.from_yaml(path)
    q = robot.sample(np.random.default_rng(6), 30)
    assert np.array_equal(back.chain.forward(q), robot.chain.forward(q))
    assert back.chain.layout.names == robot.chain.layout.names
    text = path.read_text()
    assert "rad per N·m" in text or "rad per N\\xB7m" in text
    doc = robots.robot_to_dict(robot)
    doc["compliance"]["joints"]["elbow"] = 1.0
    with pytest.raises(ValueError, match="compliance: key 'joints': 'elbow' is not a joint"):
        robots.robot_from_dict(doc, "model.yaml")


def test_world_compliance_bends_the_truth_by_about_the_requested_sag():
    """joint_deg=0.5 on dual_arm: each loaded joint's peak sag in [0.25°, 0.75°] (spread 0.5) and the
    hands move by millimetres (measured median 5.3 mm), the same for the same seed."""
    cfg = WorldComplianceConfig(joint_deg=0.5)
    robot = robots.load("dual_arm")
    truth = cfg.apply(robot, seed=3)
    peak = robots.peak_moments(truth)[:, 0]
    sag = np.degrees(truth.chain.compliance.joint_coeffs * peak)
    assert sag[0] == 0.0 and np.all((sag[1:] > 0.25) & (sag[1:] < 0.75))
    q = robot.sample(np.random.default_rng(1), 300)
    moved = np.linalg.norm(truth.chain.forward(q) - robots.as_body(robot).chain.forward(q), axis=-1)
    assert 3e-3 < np.median(moved) < 8e-3
    assert np.array_equal(cfg.apply(robot, seed=3).chain.compliance.joint_coeffs, truth.chain.compliance.joint_coeffs)
    tilted = WorldComplianceConfig(tilt_deg=[2.0, 0.0]).apply(robot, seed=3)
    assert np.allclose(tilted.chain.compliance.tilt, [math.radians(2.0), 0.0])


def test_compliance_config_errors_name_the_key():
    robot = robots.load("dual_arm")
    with pytest.raises(ConfigError, match="compliance.joints: 'elbow' matches no joint"):
        ComplianceConfig(name="joint", joints=["elbow"]).structure(robot)
    with pytest.raises(ConfigError, match="compliance.lateral .* needs compliance=lateral"):
        ComplianceConfig(name="joint", lateral=["*"]).check()
    with pytest.raises(ConfigError, match="compliance.masses=urdf: robot 'dual_arm' carries no link masses"):
        ComplianceConfig(name="joint", masses="urdf").structure(robot)
    with pytest.raises(ConfigError, match="compliance.known=true .* needs world=sim"):
        ComplianceConfig(name="joint", known=True).attach(robot, robot)
    with pytest.raises(ConfigError, match="world.compliance.joint_deg must be in"):
        WorldComplianceConfig(joint_deg=-1).check()
    from bodyschema.estimators.hersch import Hersch
    from bodyschema.observations import NoiseModel

    bending = _bending("arm12", lateral=False).chain
    with pytest.raises(ValueError, match="estimator Hersch learns a rigid serial chain, not a tree or a body that bends"):
        Hersch().start(bending, np.ones(bending.n_params), NoiseModel(1e-4))


def test_prior_sd_is_the_configured_sag_at_each_joints_largest_torque():
    robot = robots.load("dual_arm")
    cfg = ComplianceConfig(name="lateral", prior_deflection_deg=1.0, gravity="learned", gravity_prior_deg=5.0)
    learner = cfg.attach(robot)
    layout = learner.chain.layout
    var = cfg.prior_variance(learner, np.full(layout.size, np.nan))
    peak = robots.peak_moments(learner)
    elbow = layout.block("right_elbow.compliance").offset
    j = learner.chain.joint_names.index("right_elbow")
    assert math.sqrt(var[elbow]) * peak[j, 0] == pytest.approx(math.radians(1.0), rel=1e-12)
    assert np.allclose(np.sqrt(var[layout.block("gravity").slice]), math.radians(5.0))
    assert math.sqrt(var[layout.block("torso_yaw.compliance").offset]) == pytest.approx(math.radians(1.0))
    assert np.isnan(var[layout.block("right_elbow").slice]).all()  # geometry untouched


def test_learner_learns_the_sag_and_saves_it(tmp_path):
    """The Python Learner with compliance='joint' on a bending dual arm's points (0.1 mm noise): after 80
    observations its held-out error is below a third of the rigid learner's on the same data and below
    0.3 mm (measured 0.14 vs 2.0 mm), and Learner.load continues with the same predictions."""
    from bodyschema import Learner

    truth = WorldComplianceConfig(joint_deg=0.5).apply(robots.load("dual_arm"), seed=2)
    rng = np.random.default_rng(12)
    prior = robots.load("dual_arm").with_chain(robots.perturb_body(robots.load("dual_arm").chain, rng,
                                                                    math.radians(2.0), 0.01))  # fmt: skip
    q = truth.sample(rng, 80)
    y = truth.chain.forward(q).reshape(len(q), -1) + 1e-4 * rng.standard_normal((len(q), 6))
    held = truth.sample(rng, 200)
    errors = {}
    for model in ("none", "joint"):
        learner = Learner(prior, estimator="robust", selector="random", noise_var_m2=1e-8, compliance=model,
                          align="false")  # fmt: skip
        for t, row in zip(q, y):
            learner.observe(t, row)
        errors[model] = np.median(np.linalg.norm(learner.robot.chain.forward(held) - truth.chain.forward(held),
                                                 axis=-1))  # fmt: skip
    assert errors["joint"] < errors["none"] / 3 and errors["joint"] < 3e-4
    learner.save(tmp_path / "model.yaml")
    back = Learner.load(tmp_path / "model.yaml")
    assert np.array_equal(back.predict(held), learner.predict(held))
    assert back.robot.chain.compliance is not None and "right_elbow.compliance" in back.robot.chain.layout
    rigid = robots.from_yaml(tmp_path / "model.yaml")
    assert np.array_equal(rigid.chain.forward(held), learner.robot.chain.forward(held))


def test_robust_recovery_of_a_tree_realigns_on_every_markers_points():
    """A tree's recovery (the rigid learner cannot fit a bending truth, so its noise runs away) aligns on
    both hands' points — it used to take the first three columns only and stop with a reshape error."""
    from bodyschema.estimators.robust import RobustFilter
    from bodyschema.observations import NoiseModel

    truth = WorldComplianceConfig(joint_deg=3.0).apply(robots.load("dual_arm"), seed=1)
    prior = robots.load("dual_arm").chain
    sensor = POINT.for_markers(prior.marker_names)
    est = RobustFilter(seed=0).start(prior, np.full(prior.n_params, 1e-4), NoiseModel(1e-8), sensor)
    rng = np.random.default_rng(3)
    for t in truth.sample(rng, 60):
        est.update(t, truth.chain.forward(t).reshape(-1))
    report, _ = est.report()
    assert report["resolves"]["runaway_noise_alarms"] + report["resolves"]["inconsistency_alarms"] >= 1


@pytest.mark.parametrize("name", ["rls", "ukf", "batch", "robust"])
def test_every_geometric_estimator_learns_the_sag(name):
    """A two-link arm sagging by up to about 0.3° (c = 1e-3 and 2e-3 rad/N·m), seen by a 3-D point sensor
    with 0.1 mm noise: from zero compliance and the geometry 2 mm off, each estimator that learns geometry
    finds both coefficients to 10 % in 80 observations (a rigid learner's residual would stay at the
    sag's millimetres)."""
    from bodyschema.estimators.batch import BatchMAP
    from bodyschema.estimators.rls import RLS
    from bodyschema.estimators.robust import RobustFilter
    from bodyschema.estimators.ukf import UKF
    from bodyschema.observations import NoiseModel

    truth = _two_link(1e-3, 2e-3)
    rng = np.random.default_rng(21)
    x = truth.params()
    x[:15] += rng.uniform(-2e-3, 2e-3, 15)  # the twists and the marker; the two coefficients start at 0
    x[15:] = 0.0
    prior = truth.with_params(x)
    var = np.r_[np.full(15, 1e-5), np.full(2, (5e-3) ** 2)]
    make = {"rls": RLS, "ukf": UKF, "batch": lambda: BatchMAP(refit_every=20), "robust": lambda: RobustFilter(seed=0)}
    est = make[name]().start(prior, var, NoiseModel(1e-8))
    q = rng.uniform(-1.4, 1.4, (80, 2))
    for t in q:
        est.update(t, truth.forward(t)[0] + 1e-4 * rng.standard_normal(3))
    assert np.allclose(est.chain.compliance.joint_coeffs, [1e-3, 2e-3], rtol=0.1)
    assert np.abs(est.chain.forward(q) - truth.forward(q)).max() < 5e-4


def test_a_optimality_weighs_a_coefficient_as_the_sag_at_its_largest_torque():
    """In raw units a coefficient's variance ((rad/N·m)², about 1e-7) would vanish beside an axis's
    (about 1e-3): G scales it by the joint's peak moment² so both read as rad²; the geometry's weights
    stay 1 (a rigid chain's G is the identity, as before)."""
    from bodyschema import criteria

    learner = ComplianceConfig(name="lateral").attach(robots.load("arm12"))
    body = learner.chain
    G = criteria.get("a_opt").weight(body, learner, np.random.default_rng(0))
    peak = robots.peak_moments(learner)
    layout = body.layout
    j = body.joint_names.index("elbow")
    assert G[layout.block("elbow.compliance").offset, layout.block("elbow.compliance").offset] == pytest.approx(
        peak[j, 0] ** 2, rel=1e-12)
    lateral = layout.block("elbow.lateral").slice
    assert np.allclose(np.diag(G)[lateral], peak[j, 1:] ** 2, rtol=1e-12) and peak[j, 0] > 1.0
    assert np.all(np.diag(G)[: layout.block("marker").offset + 3] == 1.0)
    weighted = criteria.get("a_opt_weighted", length_scale_m=0.5).weight(body, learner, np.random.default_rng(0))
    assert weighted[layout.block("elbow.compliance").offset, layout.block("elbow.compliance").offset] == \
        pytest.approx(0.25 * peak[j, 0] ** 2, rel=1e-12)  # fmt: skip
    rigid = robots.load("arm12")
    assert np.array_equal(criteria.get("a_opt").weight(rigid.chain, rigid, None), np.eye(rigid.chain.n_params))


@pytest.mark.parametrize("criterion", ["a_opt", "d_opt"])
def test_a_bending_trees_compiled_gain_equals_the_numpy_gain(criterion):
    """The compiled gain of a bending tree forms H U by the layout's reduction plan (U's few nonzeros per
    column) instead of the dense product: it equals the numpy gain (dense H U) to 1e-12, and differs
    from the rigid tree's gain at the same estimate (the compliance columns count)."""
    from bodyschema import criteria

    robot = _bending("dual_arm", lateral=True)
    body = robot.chain
    robot = robot.with_sensor(POINT.for_markers(body.marker_names))
    rng = np.random.default_rng(31)
    A = rng.standard_normal((body.n_params, body.n_params))
    P = A @ A.T * 1e-6
    R = np.eye(6) * 1e-6
    prepared = criteria.get(criterion).prepare(body, P, R, robot, rng)
    assert prepared._tree is not None
    thetas = robot.sample(rng, 50)
    fast = prepared.gains(thetas)
    np.testing.assert_allclose(fast, prepared._gains_numpy(thetas), rtol=1e-12, atol=0)
    rigid_body = body._replace(compliance=None)
    assert body.layout.names[: len(rigid_body.layout.names)] == rigid_body.layout.names  # the compliance after
    rigid = criteria.get(criterion).prepare(rigid_body, P[: rigid_body.n_params, : rigid_body.n_params], R,
                                            robot.with_chain(rigid_body), rng)  # fmt: skip
    assert np.min(np.abs(fast - rigid.gains(thetas)) / np.abs(fast)) > 1e-6


def test_map_fit_moves_only_the_free_numbers():
    """``free``: LM moves those numbers and keeps the others at x0 exactly; with the held numbers at the
    truth it reaches the full fit's optimum (noise-free two-link sag data, the geometry 2 mm off)."""
    from bodyschema.estimators.batch import map_fit

    truth = _two_link(1e-3, 2e-3)
    rng = np.random.default_rng(5)
    thetas = rng.uniform(-1.5, 1.5, (40, 2))
    ys = truth.forward(thetas).reshape(40, -1)
    prior = _two_link()
    x_true = truth.params()
    x0 = x_true.copy()
    geometry = ~prior.layout.free_mask(["joint_compliance"])
    assert geometry.sum() == prior.n_params - 2
    x0[geometry] += 2e-3 * rng.standard_normal(geometry.sum())
    sd = np.full(prior.n_params, 1.0)
    held = map_fit(x0, thetas, ys, 1e-5, prior, sd, 100, free=geometry)
    assert np.array_equal(held.x[~geometry], x_true[~geometry])
    full = map_fit(x0, thetas, ys, 1e-5, prior, sd, 100)
    for fit in (held, full):  # both fit the data (the sag is 0.3 mm at most); the full fit finds the coefficients
        np.testing.assert_allclose(truth.with_params(fit.x).forward(thetas).reshape(40, -1), ys, rtol=0, atol=1e-8)
    np.testing.assert_allclose(full.x[~geometry], x_true[~geometry], rtol=1e-3)


def test_a_bending_bodys_starts_are_screened_over_the_geometry_at_the_current_compliance(monkeypatch):
    """multistart_map screens every start with the compliance numbers of the first start (the current
    estimate) and LM moving only the geometry; the polish moves every number. A rigid body's screening
    moves everything, as before."""
    from bodyschema.estimators import robust

    calls = []
    real = robust.map_fit

    def spy(x0, *args, free=None, **kwargs):
        calls.append((x0.copy(), None if free is None else free.copy()))
        return real(x0, *args, free=free, **kwargs)

    monkeypatch.setattr(robust, "map_fit", spy)
    truth = _two_link(1e-3, 2e-3)
    rng = np.random.default_rng(9)
    thetas = rng.uniform(-1.5, 1.5, (30, 2))
    ys = truth.forward(thetas).reshape(30, -1)
    prior = _two_link()
    bends = prior.layout.free_mask(["joint_compliance"])
    starts = truth.params() + 1e-3 * rng.standard_normal((4, prior.n_params))
    robust.multistart_map(starts, thetas, ys, 1e-4, prior, np.ones(prior.n_params), 3, 5)
    screened, polish = calls[:-1], calls[-1]
    assert len(screened) == 4 and polish[1] is None
    for x0, free in screened:
        assert np.array_equal(free, ~bends)
        assert np.array_equal(x0[bends], starts[0, bends])
    assert np.array_equal(screened[2][0][~bends], starts[2, ~bends])
    calls.clear()
    rigid = prior._replace(compliance=None)
    robust.multistart_map(starts[:, : rigid.n_params], thetas, ys, 1e-4, rigid, np.ones(rigid.n_params), 3, 5)
    assert all(free is None for _, free in calls)
