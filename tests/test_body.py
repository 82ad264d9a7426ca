"""The body model: kinematic trees, coupled joints, markers and moving cameras, and their layout.

Independent truths: the serial chain's own kernels (a one-branch tree must be that chain to the last
bit), central differences for every Jacobian, Pinocchio's forward kinematics of the humanoid and
dual-arm URDFs that example-robot-data ships, and hand-derived identifiable ranks.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from bodyschema.body import kinematics as K
from bodyschema.body.layout import Layout, chain_layout, identifiable_rank
from bodyschema.body.tree import BASE, Body, Marker, Mount
from bodyschema.sensors import CameraSensor, Pinhole

ROBOTS = Path(__file__).resolve().parents[1] / ".venv/lib/python3.11/site-packages/cmeel.prefix/share/example-robot-data/robots"


def _example_robot_data() -> Path:
    try:
        import example_robot_data  # noqa: F401
        from example_robot_data.path import EXAMPLE_ROBOT_DATA_MODEL_DIR

        return Path(EXAMPLE_ROBOT_DATA_MODEL_DIR)
    except ImportError:
        return ROBOTS


def _unit(rng, k):
    v = rng.standard_normal((k, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def humanoid(rng: np.random.Generator, oriented: bool = True) -> Body:
    """A random torso (3 joints) carrying a head (2 joints, a camera on it) and two 4-joint arms with a
    marker each (the right one oriented): the shapes every test below needs."""
    names = ["t1", "t2", "t3", "h1", "h2", "r1", "r2", "r3", "r4", "l1", "l2", "l3", "l4"]
    parents = [BASE, 0, 1, 2, 3, 2, 5, 6, 7, 2, 9, 10, 11]
    n = len(names)
    axes = _unit(rng, n) * rng.uniform(0.5, 2.0, (n, 1))  # not unit: the Jacobians carry the projection
    points = rng.uniform(-0.4, 0.4, (n, 3))
    markers = (Marker("right", 8, rng.uniform(-0.5, 0.5, 3), rng.uniform(-1, 1, 3) if oriented else None),
               Marker("left", 12, rng.uniform(-0.5, 0.5, 3)))  # fmt: skip
    mounts = (Mount("eye", 4, rng.uniform(-1, 1, 3), rng.uniform(-0.3, 0.3, 3)),)
    return Body(tuple(names), tuple(parents), axes, points, markers, mounts)


def _fd(f, x, h=1e-6):
    """Central differences (…, p) of f at x (p,)."""
    cols = []
    for j in range(x.size):
        e = np.zeros_like(x)
        e[j] = h
        cols.append((f(x + e) - f(x - e)) / (2 * h))
    return np.stack(cols, axis=-1)


def _rotation_fd(R_of, x, h=1e-6):
    """Central differences (3, p) of a rotation as a spatial rotation vector: log(R(x ± h) R(x)ᵀ) / 2h."""
    R0 = R_of(x)
    cols = []
    for j in range(x.size):
        e = np.zeros_like(x)
        e[j] = h
        cols.append((K.matrix_to_rotvec(R_of(x + e) @ R0.T) - K.matrix_to_rotvec(R_of(x - e) @ R0.T)) / (2 * h))
    return np.stack(cols, axis=-1)


# --- a serial chain is a one-branch tree --------------------------------------------------------------


@pytest.mark.parametrize("oriented", [False, True])
def test_a_serial_body_is_the_chain_bit_for_bit(oriented):
    rng = np.random.default_rng(0)
    n = 7
    chain = K.Chain(_unit(rng, n) * 1.3, rng.uniform(-0.5, 0.5, (n, 3)), rng.uniform(-0.5, 0.5, 3),
                    rng.uniform(-1, 1, 3) if oriented else None)  # fmt: skip
    body = Body.serial(chain.axes, chain.points, chain.marker, chain.marker_rotation)
    assert body.layout.describe() == chain.layout.describe() == chain_layout(n, oriented).describe()
    np.testing.assert_array_equal(body.params(), chain.params())
    thetas = rng.uniform(-2, 2, (20, n))
    y, J = body.marker_position(thetas, want_jac=True)
    y_c, J_c = K.forward_and_jacobian(chain, thetas)
    np.testing.assert_array_equal(y, y_c)
    np.testing.assert_array_equal(J, J_c)
    if oriented:
        R, JR = body.marker_rotation(thetas, want_jac=True)
        R_c, JR_c = K.orientation_and_jacobian(chain, thetas)
        np.testing.assert_array_equal(R, R_c)
        np.testing.assert_array_equal(JR, JR_c)
    axes, points = body.joint_frames(thetas[3])
    axes_c, points_c = K.joint_frames(chain, thetas[3])
    np.testing.assert_allclose(axes, axes_c, atol=1e-15)
    np.testing.assert_allclose(points, points_c, atol=1e-15)


# --- trees: forward kinematics and Jacobians --------------------------------------------------------


def test_each_marker_follows_only_its_own_path():
    """Turning the left arm's joint moves the left marker and leaves the right one; turning the torso
    moves both; each marker's Jacobian is zero outside its own path's blocks."""
    body = humanoid(np.random.default_rng(1))
    q = np.random.default_rng(2).uniform(-1, 1, body.n_joints)
    moved = q.copy()
    moved[body.joint_names.index("l2")] += 0.3
    np.testing.assert_array_equal(body.marker_position(moved, "right"), body.marker_position(q, "right"))
    assert np.linalg.norm(body.marker_position(moved, "left") - body.marker_position(q, "left")) > 1e-3
    torso = q.copy()
    torso[0] += 0.3
    for name in ("right", "left"):
        assert np.linalg.norm(body.marker_position(torso, name) - body.marker_position(q, name)) > 1e-3
    _, J = body.marker_position(q, "left", want_jac=True)
    layout = body.layout
    touched = {b.name for b in layout.blocks if np.abs(J[:, b.slice]).max() > 0}
    assert touched == {"t1", "t2", "t3", "l1", "l2", "l3", "l4", "left"}


def test_tree_jacobians_match_central_differences():
    """Marker positions, a marker frame's orientation, the head camera's pose and the marker seen in the
    camera's frame, in every parameter (joint twists, markers, the marker rotation, the mount)."""
    body = humanoid(np.random.default_rng(3))
    x = body.params()
    for q in np.random.default_rng(4).uniform(-1.5, 1.5, (3, body.n_joints)):
        for name in ("right", "left"):
            _, J = body.marker_position(q, name, want_jac=True)
            num = _fd(lambda v, name=name: body.with_params(v).marker_position(q, name), x)
            assert np.abs(J - num).max() < 1e-7 * np.abs(J).max()
        _, JR = body.marker_rotation(q, "right", want_jac=True)
        num = _rotation_fd(lambda v: body.with_params(v).marker_rotation(q, "right"), x)
        assert np.abs(JR - num).max() < 1e-7 * np.abs(JR).max()
        R, t, d_omega, d_t = body.camera_pose(q, "eye", want_jac=True)
        np.testing.assert_allclose(d_t, _fd(lambda v: body.with_params(v).camera_pose(q, "eye")[1], x), atol=1e-8)
        np.testing.assert_allclose(d_omega, _rotation_fd(lambda v: body.with_params(v).camera_pose(q, "eye")[0], x),
                                   atol=1e-8)  # fmt: skip
        for name in ("right", "left"):
            p, Jc = body.marker_in_camera(q, "eye", name, want_jac=True)
            np.testing.assert_allclose(p, R.T @ (body.marker_position(q, name) - t), atol=1e-15)
            num = _fd(lambda v, name=name: body.with_params(v).marker_in_camera(q, "eye", name), x)
            assert np.abs(Jc - num).max() < 1e-7 * np.abs(Jc).max()


def test_joints_shared_by_the_camera_and_the_marker_cancel_in_the_cameras_frame():
    """The torso carries head and arms: turning it moves the marker in the base frame but not in the
    head camera's, and the camera-frame Jacobian has no torso columns."""
    body = humanoid(np.random.default_rng(5))
    q = np.random.default_rng(6).uniform(-1, 1, body.n_joints)
    turned = q.copy()
    turned[:3] += [0.4, -0.3, 0.5]
    np.testing.assert_allclose(body.marker_in_camera(turned, "eye", "right"), body.marker_in_camera(q, "eye", "right"),
                               atol=1e-14)  # fmt: skip
    _, J = body.marker_in_camera(q, "eye", "right", want_jac=True)
    for name in ("t1", "t2", "t3"):
        assert np.abs(J[:, body.layout.block(name).slice]).max() < 1e-14


def test_coupled_joints_are_the_tree_at_the_coupled_angles():
    """A parallelogram whose third joint is −(q2 + q3), and a mimic joint θ = 2 q1 + 0.1: the body of the
    actuated coordinates is the uncoupled body at θ = C q + d."""
    rng = np.random.default_rng(7)
    free = Body.serial(_unit(rng, 5), rng.uniform(-0.4, 0.4, (5, 3)), rng.uniform(-0.5, 0.5, 3))
    C = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, -1, -1, 0], [2, 0, 0, 0]], dtype=float)
    d = np.array([0, 0, 0, 0, 0.1])
    coupled = Body(free.joint_names, free.parents, free.axes, free.points, free.markers, coupling=C,
                   coupling_offset=d, actuated=("joint1", "joint2", "joint3", "joint5q"))  # fmt: skip
    assert coupled.n_actuated == 4 and coupled.layout.describe() == free.layout.describe()
    q = rng.uniform(-1, 1, (10, 4))
    theta = q @ C.T + d
    np.testing.assert_allclose(theta[:, 3], -(q[:, 1] + q[:, 2]))
    np.testing.assert_array_equal(coupled.marker_position(q), free.marker_position(theta))
    np.testing.assert_array_equal(coupled.marker_position(q, want_jac=True)[1],
                                  free.marker_position(theta, want_jac=True)[1])  # fmt: skip
    with pytest.raises(ValueError, match=r"q has shape \(10, 5\), expected \(\.\.\., 4\)"):
        coupled.marker_position(theta)


def test_the_body_validates_its_structure_by_name():
    rng = np.random.default_rng(8)
    ok = dict(joint_names=("a", "b"), parents=(BASE, 0), axes=_unit(rng, 2), points=np.zeros((2, 3)),
              markers=(Marker("m", 1, np.zeros(3)),))  # fmt: skip
    Body(**ok)
    with pytest.raises(ValueError, match="joint 'a': parent 1 must be a joint before it"):
        Body(**{**ok, "parents": (1, BASE)})
    with pytest.raises(ValueError, match="joint name 'a' is used twice"):
        Body(**{**ok, "joint_names": ("a", "a")})
    with pytest.raises(ValueError, match="marker 'm': joint 2 is not a joint of the body"):
        Body(**{**ok, "markers": (Marker("m", 2, np.zeros(3)),)})
    with pytest.raises(ValueError, match="the axis of joint 'b' has zero length"):
        Body(**{**ok, "axes": np.array([[1.0, 0, 0], [0, 0, 0]])})
    with pytest.raises(ValueError, match="marker 'm' position must be 3 finite numbers"):
        Marker("m", 0, [0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match="parameter layout: block name 'a' is used twice"):
        Body(**{**ok, "markers": (Marker("a", 1, np.zeros(3)),)})
    with pytest.raises(ValueError, match="no block named 'head' to fix"):
        Body(**ok, fixed=("head",))


def test_params_round_trip_and_canonical_form():
    body = humanoid(np.random.default_rng(9))
    back = body.with_params(body.params())
    np.testing.assert_array_equal(back.params(), body.params())
    again = Body.from_dict(body.to_dict())
    np.testing.assert_array_equal(again.params(), body.params())
    assert again.layout.describe() == body.layout.describe()
    # scaling axes and sliding points along them changes no prediction; canonical picks one
    rng = np.random.default_rng(10)
    moved = body._replace(axes=body.axes * rng.uniform(0.5, 2, (body.n_joints, 1)),
                          points=body.points + rng.uniform(-1, 1, (body.n_joints, 1)) * body.axes)  # fmt: skip
    q = rng.uniform(-1, 1, (5, body.n_joints))
    canon = moved.canonical()
    np.testing.assert_allclose(np.linalg.norm(canon.axes, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(np.sum(canon.points * canon.axes, axis=1), 0.0, atol=1e-12)
    for name in ("right", "left"):
        np.testing.assert_allclose(canon.marker_position(q, name), body.marker_position(q, name), atol=1e-12)
    np.testing.assert_allclose(canon.marker_in_camera(q, "eye", "left"), body.marker_in_camera(q, "eye", "left"),
                               atol=1e-12)  # fmt: skip


# --- the layout and what the sensors identify ------------------------------------------------------


def test_layout_blocks_offsets_and_fixed_blocks():
    body = humanoid(np.random.default_rng(11)).with_fixed(["h1", "h2", "eye.mount"])
    layout = body.layout
    assert layout.size == 13 * 6 + 3 + 3 + 3 + 6
    assert layout.reduced_size == 11 * 4 + 3 + 3 + 3  # two twists and the mount are known
    assert layout.block("right.rotation").kind == "marker_rotation"
    assert layout.block("eye.mount").offset == 13 * 6 + 9 and layout.block("eye.mount").fixed
    U = body.observable_basis()
    assert U.shape == (layout.size, layout.reduced_size)
    np.testing.assert_allclose(U.T @ U, np.eye(layout.reduced_size), atol=1e-14)  # orthonormal columns
    assert np.abs(U[layout.fixed_mask()]).max() == 0.0
    # U never moves an axis along itself: its axis columns are normal to the axis
    for b in layout.of_kind("twist"):
        w = body.axes[body.joint_names.index(b.name)]
        assert np.abs(w @ U[b.axis]).max() < 1e-14 and np.abs(w @ U[b.point]).max() < 1e-14
    var = layout.prior_variance({"twist": (0.1, 0.2), "marker": 0.3, "marker_rotation": 0.4, "mount": 0.5})
    assert var[layout.block("t1").axis].tolist() == [0.1] * 3 and var[layout.block("t1").point].tolist() == [0.2] * 3
    assert var[layout.block("h1").slice].tolist() == [1e-12] * 6  # fixed: the floor
    with pytest.raises(ValueError, match="no value for the mount block 'eye.mount'"):
        layout.prior_variance({"twist": 1.0, "marker": 1.0, "marker_rotation": 1.0})


def _point_jacobian(body, markers):
    """Stacked base-frame position Jacobians of ``markers`` (a fixed 3-D tracker)."""
    return lambda q: np.concatenate([body.marker_position(q, m, want_jac=True)[1] for m in markers], axis=1
                                    ).reshape(-1, body.n_params)  # fmt: skip


def _camera_jacobian(body, camera, markers, sensor=None):
    """Stacked Jacobians of the markers seen by a camera on the body: the 3-D point in its frame
    (``sensor`` None: a stereo pair's triangulation) or its pixels."""

    def stacked(q):
        rows = []
        for m in markers:
            p, J = body.marker_in_camera(q, camera, m, want_jac=True)
            if sensor is not None:
                _, A, _ = sensor.project(p)
                J = A @ J
            rows.append(J.reshape(-1, body.n_params))
        return np.vstack(rows)

    return stacked


def test_identifiable_rank_of_a_two_branch_tree_with_a_fixed_tracker():
    """Torso 3 + arms 4 + 4 joints, both hands tracked in the base frame: every reduced coordinate is
    identified, 4 (3 + 4 + 4) + 3 + 3 (only the gauge of each twist is lost); one hand alone leaves
    the other arm and its marker undetermined, 4 · 4 + 3 fewer."""
    rng = np.random.default_rng(12)
    full = humanoid(rng, oriented=False)
    keep = [0, 1, 2, 5, 6, 7, 8, 9, 10, 11, 12]  # drop the head
    names = tuple(full.joint_names[i] for i in keep)
    parents = (BASE, 0, 1, 2, 3, 4, 5, 2, 7, 8, 9)
    body = Body(names, parents, full.axes[keep], full.points[keep],
                (Marker("right", 6, full.markers[0].position), Marker("left", 10, full.markers[1].position)))  # fmt: skip
    U = body.observable_basis()
    q = rng.uniform(-1.5, 1.5, (60, body.n_joints))
    assert U.shape[1] == 4 * 11 + 6
    assert identifiable_rank(_point_jacobian(body, ["right", "left"]), U, q, 6) == 4 * 11 + 6
    assert identifiable_rank(_point_jacobian(body, ["right"]), U, q, 3) == 4 * 11 + 6 - (4 * 4 + 3)


def test_identifiable_rank_with_a_head_camera_loses_the_torso_and_the_world_frame():
    """A camera on the head (torso 3, head 2) sees the right arm's marker (arm 4). In the camera's frame
    the torso cancels (4 · 3 directions) and, with every sensor on the body, the base frame is a gauge
    (6): a stereo pair's 3-D point identifies the chain camera → head → arm, 4 (2 + 4) + 3; one camera
    loses the scale too, 4 (2 + 4) + 2. The left arm is not seen: its 4 · 4 + 3 stay undetermined."""
    rng = np.random.default_rng(13)
    body = humanoid(rng, oriented=False)
    U = body.observable_basis()
    r = U.shape[1]
    assert r == 4 * 13 + 3 + 3 + 6
    q = rng.uniform(-0.6, 0.6, (120, body.n_joints))
    unseen_left = 4 * 4 + 3
    stereo = identifiable_rank(_camera_jacobian(body, "eye", ["right"]), U, q, 3)
    assert stereo == 4 * (2 + 4) + 3 == r - 4 * 3 - 6 - unseen_left
    # pixels: put the camera where it sees the marker, so the projection is generic
    mount = body.mounts[0]
    p = body.marker_in_camera(q, "eye", "right")
    pinhole = CameraSensor([Pinhole(500.0, 500.0, 320.0, 240.0, 10**6, 10**6, margin_px=0.0, min_depth_m=-10**9)])
    shift = np.array([0.0, 0.0, 2.0 - p[:, 2].min()])  # every marker in front of the camera
    seen = body._replace(mounts=(Mount("eye", mount.joint, mount.rotation,
                                       mount.translation - K.rotvec_to_matrix(mount.rotation) @ shift),))  # fmt: skip
    assert (seen.marker_in_camera(q, "eye", "right")[:, 2] > 1.0).all()
    single = identifiable_rank(_camera_jacobian(seen, "eye", ["right"], pinhole), U, q, 2)
    assert single == 4 * (2 + 4) + 2
    both = identifiable_rank(_camera_jacobian(seen, "eye", ["right", "left"], pinhole), U, q, 4)
    assert both == r - 4 * 3 - 6 - 1  # both arms seen: only the torso, the gauge and the scale are lost


def test_identifiable_rank_refuses_too_few_configurations():
    body = humanoid(np.random.default_rng(14))
    U = body.observable_basis()
    with pytest.raises(ValueError, match=r"identifiable rank: 5 configurations, need at least 67 \(3 × 67 coordinates / 3 rows each\)"):
        identifiable_rank(_point_jacobian(body, ["right"]), U, np.zeros((5, body.n_joints)), 3)


def test_layout_refuses_unknown_kinds_and_misplaced_blocks():
    with pytest.raises(ValueError, match="block 'x' has unknown kind 'spring'"):
        Layout.of([("x", "spring")])
    with pytest.raises(KeyError, match="no block 'nope'"):
        chain_layout(2).block("nope")
    with pytest.raises(ValueError, match="block 'marker' is a marker block, not a twist block"):
        _ = chain_layout(2).block("marker").axis


# --- URDF trees against Pinocchio -------------------------------------------------------------------

URDF_TREES = {
    # robot: (file, base link, markers {name: (link, xyz)}, cameras {name: (link, xyz, rpy)})
    "icub": ("icub_description/robots/icub_reduced.urdf", "root_link",
             {"r_hand": ("r_hand", (0.05, 0.01, -0.02)), "l_hand": ("l_hand", (0.05, -0.01, 0.02))},
             {"left_eye": ("head", (0.06, 0.034, 0.1), (-1.2, 0.1, 1.5))}),
    "talos": ("talos_data/robots/talos_full_v2.urdf", "base_link",
              {"right": ("arm_right_7_link", (0.0, 0.0, -0.2)), "left": ("arm_left_7_link", (0.0, 0.0, -0.2)),
               "finger": ("gripper_left_fingertip_3_link", (0.01, 0.02, 0.0))},
              {"rgbd": ("rgbd_optical_frame", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))}),
    "baxter": ("baxter_description/urdf/baxter.urdf", "base",
               {"right": ("right_hand_link", (0.0, 0.0, 0.05)), "left": ("left_hand_link", (0.0, 0.0, 0.05))},
               {"head_camera": ("head_camera_link", (0.0, 0.0, 0.0), (0.1, 0.2, 0.3))}),
}  # fmt: skip


def _mimic_rules(path: Path) -> dict:
    """{joint: (followed joint, multiplier, offset)} of a URDF's <mimic> elements, read here with lxml."""
    from lxml import etree

    rules = {}
    for joint in etree.parse(str(path)).getroot().iter("joint"):
        mimic = joint.find("mimic")
        if mimic is not None and joint.get("type") != "fixed":
            rules[joint.get("name")] = (mimic.get("joint"), float(mimic.get("multiplier", 1.0)),
                                        float(mimic.get("offset", 0.0)))  # fmt: skip
    return rules


def _pinocchio_q(pin, model, body, q_actuated, mimic):
    """Pinocchio's configuration vector for our actuated coordinates (by joint name; continuous joints as
    cos, sin; a mimic joint at multiplier × its joint + offset; everything else neutral)."""
    q = pin.neutral(model)
    values = dict(zip(body.actuated, q_actuated))
    values.update({name: a * values[src] + b for name, (src, a, b) in mimic.items() if src in values})
    for name, value in values.items():
        joint = model.joints[model.getJointId(name)]
        if joint.nq == 2:
            q[joint.idx_q : joint.idx_q + 2] = math.cos(value), math.sin(value)
        else:
            q[joint.idx_q] = value
    return q


@pytest.mark.parametrize("robot", sorted(URDF_TREES))
def test_urdf_trees_match_pinocchio(robot):
    """Every marker and camera frame of the humanoid and dual-arm URDFs, imported as a tree (Talos with
    its mimic gripper joints), equals Pinocchio's forward kinematics to 1e-10 at random configurations
    within the limits."""
    pin = pytest.importorskip("pinocchio")
    from bodyschema.urdf import _rotation_rpy, body_from_urdf

    file, base, markers, cameras = URDF_TREES[robot]
    path = _example_robot_data() / file
    body, lower, upper, _ = body_from_urdf(path, base, markers, cameras, oriented=(next(iter(markers)),))
    model = pin.buildModelFromUrdf(str(path))  # mimic joints as free joints, set by the URDF's rule below
    mimic = _mimic_rules(path)
    data = model.createData()
    base_id = model.getFrameId(base)
    assert len(body.actuated) == len(lower) == len(upper) and np.all(lower <= upper)
    if robot == "talos":  # the fingertip follows the gripper motor through mimic joints
        assert "gripper_left_joint" in body.actuated and body.n_joints > body.n_actuated
    rng = np.random.default_rng(15)
    for _ in range(5):
        q = rng.uniform(np.maximum(lower, -math.pi), np.minimum(upper, math.pi))
        pin.framesForwardKinematics(model, data, _pinocchio_q(pin, model, body, q, mimic))
        base_inv = data.oMf[base_id].inverse()
        for name, (link, xyz) in markers.items():
            link_pose = base_inv * data.oMf[model.getFrameId(link)]
            expected = link_pose.rotation @ np.asarray(xyz) + link_pose.translation
            assert np.abs(body.marker_position(q, name) - expected).max() < 1e-10, (robot, name)
        oriented = next(iter(markers))
        link_pose = base_inv * data.oMf[model.getFrameId(markers[oriented][0])]
        assert np.abs(body.marker_rotation(q, oriented) - link_pose.rotation).max() < 1e-10
        for name, (link, xyz, rpy) in cameras.items():
            link_pose = base_inv * data.oMf[model.getFrameId(link)]
            R, t = body.camera_pose(q, name)
            assert np.abs(R - link_pose.rotation @ _rotation_rpy(rpy)).max() < 1e-10, (robot, name)
            assert np.abs(t - (link_pose.rotation @ np.asarray(xyz) + link_pose.translation)).max() < 1e-10


def test_urdf_tree_import_names_what_is_wrong():
    from bodyschema.urdf import body_from_urdf

    path = _example_robot_data() / URDF_TREES["icub"][0]
    with pytest.raises(ValueError, match="marker 'hand' names link 'r_palm', which robot 'iCub' does not define"):
        body_from_urdf(path, "root_link", {"hand": ("r_palm", (0, 0, 0))})
    with pytest.raises(ValueError, match="oriented names 'head', which is not a marker"):
        body_from_urdf(path, "root_link", {"hand": ("r_hand", (0, 0, 0))}, oriented=("head",))
    with pytest.raises(ValueError, match="marker 'hand': the offset must be 3 finite numbers"):
        body_from_urdf(path, "root_link", {"hand": ("r_hand", (0, 0))})
    with pytest.raises(ValueError, match="is not below base_link 'r_hand'"):
        body_from_urdf(path, "r_hand", {"head": ("head", (0, 0, 0))})


# --- robots that are trees: files, the built-in dual arm, the pipeline -------------------------------


def _docs_example() -> dict:
    import re

    import yaml

    text = (Path(__file__).resolve().parents[1] / "docs" / "body.md").read_text()
    block = re.search(r"```yaml\n(name: my_torso_and_arms.*?)```", text, re.S).group(1)
    return yaml.safe_load(block)


def test_the_documented_tree_file_reads_and_round_trips_exactly():
    """docs/body.md's YAML example is a valid robot: its coupling, markers, camera and known block are
    read as written, and writing it back reads back the same robot to the last bit."""
    from bodyschema import robots

    robot = robots.robot_from_dict(_docs_example(), "docs/body.md")
    body = robot.chain
    assert robot.joint_names == ("torso_yaw", "r_shoulder", "l_shoulder")  # r_follow is coupled
    assert body.joint_names[3] == "r_follow" and body.coupling[3].tolist() == [0.0, -1.0, 0.0]
    assert body.parents == (BASE, 0, 0, 1)
    assert body.layout.block("eye.mount").fixed and body.marker("left_hand").oriented
    q = np.array([0.3, -0.5, 0.2])
    back = robots.robot_from_dict(__import__("yaml").safe_load(robots.to_yaml_text(robot)), "round trip")
    np.testing.assert_array_equal(back.chain.params(), body.params())
    np.testing.assert_array_equal(back.chain.coupling, body.coupling)
    np.testing.assert_array_equal(back.lower, robot.lower)
    np.testing.assert_array_equal(back.chain.marker_points(q), body.marker_points(q))
    assert back.chain.fixed == ("eye.mount",)


@pytest.mark.parametrize("change, message", [
    (lambda d: d["joints"][1].update(parent="l_shoulder"), "key 'parent': 'l_shoulder' is not a joint listed before it"),
    (lambda d: d["joints"][3]["coupling"].update(q9=1.0), "key 'coupling' names 'q9', which is no actuated joint"),
    (lambda d: d["markers"][0].update(joint="wrist"), "marker 'right_hand': key 'joint': 'wrist' is not a joint"),
    (lambda d: d["cameras"][0].pop("orientation"), "camera 'eye': missing key 'orientation'"),
    (lambda d: d["joints"][0].pop("lower"), "joint 'torso_yaw': missing key 'lower'"),
    (lambda d: d["joints"][0].update(colour="red"), "joint 'torso_yaw': unknown key 'colour'"),
    (lambda d: d["markers"][1].update(orientation=[1, 1, 0, 0]), "the quaternion has norm 1.41421, not 1"),
    (lambda d: d.update(known=["hand"]), "no block named 'hand' to fix"),
])  # fmt: skip
def test_a_bad_tree_file_names_the_entry_and_the_key(change, message):
    from bodyschema import robots

    doc = _docs_example()
    change(doc)
    with pytest.raises(ValueError, match=message):
        robots.robot_from_dict(doc, "my.yaml")


def test_the_dual_arm_shares_its_torso_between_two_hands():
    from bodyschema import robots

    robot = robots.load("dual_arm")
    body = robot.chain
    assert robot.is_tree and robot.n_joints == 17 and body.marker_names == ("right_hand", "left_hand")
    assert body.path(body.joint_names.index("left_wrist_deviation"))[:3] == (0, 1, 2)
    assert body.path(body.joint_names.index("right_wrist_deviation"))[:4] == (0, 1, 2, 3)
    np.testing.assert_allclose(body.marker_points(np.zeros(17)), [[0.35, -0.2, 0.15], [0.35, 0.2, 0.15]])
    # the mirror image in y = 0: a joint about y keeps its angle, one about x or z (or the other wrist's
    # −y) turns the other way, and the arms swap
    rng = np.random.default_rng(16)
    q = rng.uniform(-0.6, 0.6, 17)
    sign = np.array([1, -1, -1, 1, -1, -1, -1])
    mirrored = np.r_[-q[0], q[1], -q[2], sign * q[10:17], sign * q[3:10]]
    right, left = body.marker_points(q)
    np.testing.assert_allclose(body.marker_points(mirrored)[0], left * [1, -1, 1], atol=1e-12)
    assert np.linalg.norm(right - left) > 0.1


def _left_arm_blocks(body) -> list[str]:
    return [n for n in body.joint_names if n.startswith("left_")] + ["left_hand"]


@pytest.mark.parametrize("estimator", ["rls", "robust", "ukf", "batch"])
def test_a_marker_not_seen_is_absent_not_zero(estimator):
    """dual_arm observed with the left hand hidden (NaN) in every row: the left arm's blocks never move
    from the prior (they are uncorrelated with everything seen), the right arm learns; a NaN read as 0
    would drag the left arm towards the origin."""
    from bodyschema import robots
    from bodyschema.estimators.batch import BatchMAP
    from bodyschema.estimators.rls import RLS
    from bodyschema.estimators.robust import RobustFilter
    from bodyschema.estimators.ukf import UKF
    from bodyschema.observations import NoiseModel
    from bodyschema.sensors import POINT

    truth = robots.load("dual_arm")
    sensor = POINT.for_markers(truth.chain.marker_names)
    rng = np.random.default_rng(17)
    prior = robots.perturb(truth.chain, rng, math.radians(5), 0.02)
    var = robots.box_variances(math.radians(5), 0.02, "uniform")
    prior_var = prior.layout.prior_variance({"twist": var, "marker": var[1]})
    est = {"rls": RLS, "robust": lambda: RobustFilter(seed=0), "ukf": UKF, "batch": lambda: BatchMAP(refit_every=5)}
    est = est[estimator]().start(prior, prior_var, NoiseModel(1e-6), sensor)
    for q in truth.sample(rng, 40):
        y = sensor.predict(truth.chain, q) + 1e-3 * rng.standard_normal(6)
        y[3:] = np.nan
        est.update(q, y)
    learned, layout = est.chain, prior.layout
    for name in _left_arm_blocks(prior):
        b = layout.block(name)
        np.testing.assert_allclose(learned.params()[b.slice], prior.params()[b.slice], atol=1e-9, err_msg=name)
    from bodyschema import metrics

    right = [j for j, n in enumerate(prior.joint_names) if not n.startswith("left_")]
    err = lambda body: metrics._axis_errors_deg(truth.chain, body)[right].mean()  # noqa: E731
    assert err(learned) < 0.5 * err(prior)  # the seen arm and the torso learned


def test_noise_free_observations_of_both_hands_recover_the_tree():
    """Batch MAP from a 5° / 2 cm prior on 60 noise-free observations of both hands recovers dual_arm to
    round-off (every reduced coordinate is identified by a fixed tracker)."""
    from bodyschema import metrics, robots
    from bodyschema.estimators.batch import map_fit
    from bodyschema.sensors import POINT

    truth = robots.load("dual_arm")
    sensor = POINT.for_markers(truth.chain.marker_names)
    rng = np.random.default_rng(18)
    prior = robots.perturb(truth.chain, rng, math.radians(5), 0.02)
    thetas = truth.sample(rng, 60)
    fit = map_fit(prior.params(), thetas, sensor.predict(truth.chain, thetas), 1e-3, prior,
                  np.full(prior.n_params, 100.0), 500, sensor=sensor)  # fmt: skip
    learned = prior.with_params(fit.x).canonical()
    assert metrics.axis_error_deg(truth.chain, learned) < 1e-6
    assert metrics.location_error_m(truth.chain, learned) < 1e-8
    assert metrics.marker_error_m(truth.chain, learned) < 1e-8


# --- cameras on the body: compiled measurement, gains, the head servo --------------------------------


def _humanoid_robot(head: str = "free"):
    from bodyschema import robots
    from bodyschema.config import HeadConfig, load_sensor_preset

    robot = robots.load("baltazar_humanoid")
    sensor = load_sensor_preset("head_stereo").build(robot.chain, robot)
    return HeadConfig(name=head).attach(robot.with_sensor(sensor))


@pytest.mark.parametrize("robot_name, preset", [("baltazar_humanoid", "head_stereo"), ("dual_arm", "point"),
                                                ("dual_arm", "stereo")])  # fmt: skip
def test_the_compiled_tree_measures_what_the_numpy_body_does(robot_name, preset):
    """Points or pixels, their Jacobian in every parameter and what is seen, at random configurations of
    a perturbed tree: the compiled kernel equals the numpy reference (itself checked by differences)."""
    from bodyschema import robots
    from bodyschema.config import load_sensor_preset
    from bodyschema.sensors.tree import CompiledTree

    robot = robots.load(robot_name)
    config = load_sensor_preset(preset)
    robot = config.place(robot)
    sensor = config.build(robot.chain, robot)
    body = robots.perturb(robot.chain, np.random.default_rng(19), math.radians(10), 0.03)
    tree = CompiledTree.for_sensor(body, sensor)
    for q in robot.sample(np.random.default_rng(20), 12):
        z, H, seen = tree.measure(q)
        z0, H0 = sensor.measure(body, q)
        np.testing.assert_allclose(z, z0, rtol=0, atol=1e-9 * max(1.0, np.abs(z0).max()))
        np.testing.assert_allclose(H, H0, rtol=0, atol=1e-9 * np.abs(H0).max())
        np.testing.assert_array_equal(seen, sensor.sees_markers(body, q))


@pytest.mark.parametrize("criterion", ["a_opt", "a_opt_weighted", "d_opt", "v_opt"])  # every criterion
def test_a_trees_compiled_gain_equals_the_masked_numpy_gain(criterion):
    """The criterion's gain of a tree, compiled, against the numpy form that zeroes the rows of the markers
    not seen (and is 0 where none is), on the humanoid's moving stereo head."""
    from bodyschema import criteria, robots
    from bodyschema.observations import NoiseModel

    robot = _humanoid_robot()
    body = robots.perturb(robot.chain, np.random.default_rng(21), math.radians(5), 0.02)
    rng = np.random.default_rng(22)
    A = rng.standard_normal((body.n_params, body.n_params))
    P = A @ A.T * 3e-7  # predicted pixel sd: about 9 px (median), as early in learning
    R = np.diag(robot.sensor.sd(NoiseModel(1e-4)) ** 2)
    prepared = criteria.get(criterion).prepare(body, P, R, robot.with_chain(body), rng)
    assert prepared._tree is not None and prepared._view_sd == criteria.VIEW_CONFIDENCE_SD == 2.0
    thetas = robot.sample(rng, 120)
    fast = prepared.gains(thetas)
    slow = prepared._gains_numpy(thetas)
    np.testing.assert_allclose(fast, slow, rtol=1e-9, atol=1e-12)
    assert 0.2 < np.mean(fast != 0) < 0.9  # some configurations are out of view, some in
    # without the confidence band more configurations count; the ones dropped have a pixel within 2 sd of
    # the image band's edge (sd from P, computed here from the sensor's Jacobian)
    prepared._view_sd = 0.0
    loose = prepared.gains(thetas)
    np.testing.assert_allclose(loose, prepared._gains_numpy(thetas), rtol=1e-9, atol=1e-12)
    dropped = (fast == 0) & (loose != 0)
    assert 1 <= dropped.sum() <= 0.5 * (loose != 0).sum()
    z, H = robot.sensor.measure(body, thetas[dropped])
    sd = np.sqrt(np.einsum("mdi,ij,mdj->md", H, P, H))
    lo, hi = robot.sensor.pixel_band()
    assert np.all(np.any((z - 2 * sd < lo) | (z + 2 * sd > hi), axis=1))


def test_the_servo_centres_the_true_marker_within_the_head_limits():
    """From home, the head (neck pan, tilt, both eyes) turns until the hand sits at the image centre of
    both cameras, where the limits allow; where they do not, it stops at a limit."""
    robot = _humanoid_robot("servo")
    head = robot.servo.joints.tolist()
    assert [robot.joint_names[j] for j in head] == ["neck_pan", "neck_tilt", "left_eye", "right_eye"]
    rng = np.random.default_rng(23)
    q = robot.sample(rng, 40)
    q[:, head] = 0.0
    reached = robot.complete(robot.chain, q)
    np.testing.assert_array_equal(reached[:, robot.free_joints], q[:, robot.free_joints])  # the arm never moves
    assert np.all(reached[:, head] >= robot.lower[head] - 1e-12) and np.all(reached[:, head] <= robot.upper[head] + 1e-12)
    pixels = robot.sensor.predict(robot.chain, reached)
    error = np.abs(pixels - [320.0, 240.0, 320.0, 240.0]).max(axis=1)
    at_limit = np.any(np.isclose(reached[:, head], robot.lower[head]) | np.isclose(reached[:, head], robot.upper[head]),
                      axis=1)  # fmt: skip
    assert np.all(error[~at_limit] < 0.1), error[~at_limit].max()  # measured: 0.018 px at worst of 400 (6 steps)
    assert (~at_limit).mean() > 0.8
    start = robot.sensor.predict(robot.chain, q)
    assert np.median(np.abs(start - [320.0, 240.0, 320.0, 240.0]).max(axis=1)) > 30  # there was work to do


def test_head_servo_needs_cameras_on_the_body_and_names_what_is_wrong():
    from bodyschema import robots
    from bodyschema.config import ConfigError, HeadConfig

    with pytest.raises(ConfigError, match="head=servo needs cameras carried by the body"):
        HeadConfig(name="servo").attach(robots.load("dual_arm"))
    robot = _humanoid_robot()
    with pytest.raises(ConfigError, match="head.marker 'foot' is not a marker of robot 'baltazar_humanoid'"):
        HeadConfig(name="servo", marker="foot").attach(robot)
    with pytest.raises(ConfigError, match="head 'wobble' is not one of free, servo"):
        HeadConfig(name="wobble").attach(robot)


@pytest.mark.parametrize("robot_name", ["dual_arm", "baltazar_humanoid"])
def test_a_learned_tree_exports_to_urdf_and_reimports_to_the_same_kinematics(robot_name, tmp_path):
    """model.urdf of a (perturbed, non-aligned) tree: one link per joint, markers and cameras as fixed links;
    importing it with those links gives every marker and camera frame back to 1e-12."""
    from bodyschema import robots, urdf

    robot = robots.load(robot_name)
    body = robots.perturb(robot.chain, np.random.default_rng(24), math.radians(8), 0.03)
    path = tmp_path / "model.urdf"
    path.write_text(urdf.to_urdf_text(robot.with_chain(body)))
    markers = {m.name: (m.name, (0.0, 0.0, 0.0)) for m in body.markers}
    cameras = {c.name: (c.name, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)) for c in body.mounts}
    back, lower, upper, _ = urdf.body_from_urdf(path, "base_link", markers, cameras)
    assert back.actuated == robot.joint_names
    np.testing.assert_allclose(lower, robot.lower) and np.testing.assert_allclose(upper, robot.upper)
    q = robot.sample(np.random.default_rng(25), 20)
    np.testing.assert_allclose(back.marker_points(q), body.marker_points(q), rtol=0, atol=1e-12)
    for c in body.mounts:
        for got, want in zip(back.camera_pose(q, c.name), body.camera_pose(q, c.name)):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_what_trees_cannot_do_yet_is_refused_by_name():
    """A camera mount on a chain: a one-line refusal."""
    from bodyschema import robots
    from bodyschema.config import ConfigError, load_sensor_preset

    with pytest.raises(ConfigError, match="sensor.mounts names cameras carried by the body; robot 'baltazar' is a "
                                          "serial chain"):  # fmt: skip
        load_sensor_preset("head_stereo").build(None, robots.load("baltazar"))


@pytest.mark.parametrize("args, expected", [
    (["robot=dual_arm", "world=dataset", "world.path={chain_data}"],  # a serial arm's q1 … q6 file
     "bodyschema-run: error: {chain_data}: missing column 'right_hand.x' (header: q1, q2, q3, q4, q5, q6, x, y, z)"),
    (["robot=dual_arm", "sensor=pose", "selector=direct", "selector.max_evals=100", "steps=3", "n_heldout=10"], None),
])  # fmt: skip
def test_tree_command_lines_run_or_are_refused_in_one_line(args, expected, tmp_path):
    import subprocess
    import sys

    from bodyschema import robots
    from bodyschema.datasets import write_dataset
    from bodyschema.observations import NoiseModel

    chain_data = tmp_path / "arm.csv"
    write_dataset(chain_data, robots.load("baltazar"), NoiseModel(1e-4), 20, np.random.default_rng(0))
    args = [a.format(chain_data=chain_data) for a in args]
    expected = None if expected is None else expected.format(chain_data=chain_data)
    bin_dir = Path(sys.executable).parent
    res = subprocess.run([str(bin_dir / "bodyschema-run"), *args, f"hydra.run.dir={tmp_path / 'out'}", "progress=false"],
                         cwd=Path(__file__).resolve().parents[1], capture_output=True, text=True, timeout=300)  # fmt: skip
    if expected is None:
        assert res.returncode == 0, res.stderr[-1500:]
        import pandas as pd

        last = pd.read_csv(tmp_path / "out" / "metrics.csv").iloc[-1]
        assert {"pred_orient_err_deg", "marker_orient_err_deg", "pred_err_m_left_hand"} <= set(last.index)
        assert 0 < last["pred_orient_err_deg"] < 30
    else:
        assert res.returncode == 2 and res.stderr.strip().splitlines() == [res.stderr.strip()], res.stderr
        assert res.stderr.startswith(expected)
