"""Kinematics against independent truth: finite differences, 4x4 twist exponentials, closed forms."""

import math

import numpy as np
import pytest
from scipy.linalg import expm

from bodyschema import robots
from bodyschema.body import kinematics as K

ROBOTS = sorted(n for n in robots.BUILTIN if not robots.load(n).is_tree)  # serial chains (trees: test_body)


def _hat(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def fk_twist_expm(chain, theta):
    """Independent FK: Murray-Li-Sastry product of 4x4 twist exponentials via scipy's expm.

    The twist of a revolute joint with unit axis w through point q is (v, w) with v = -w x q.
    """
    T = np.eye(4)
    for w, q, th in zip(chain.axes, chain.points, theta):
        w = w / np.linalg.norm(w)
        xi = np.zeros((4, 4))
        xi[:3, :3] = _hat(w)
        xi[:3, 3] = -np.cross(w, q)
        T = T @ expm(xi * th)
    return (T @ np.append(chain.marker, 1.0))[:3]


def random_chain(rng, n):
    return K.Chain(rng.normal(size=(n, 3)), rng.normal(scale=0.3, size=(n, 3)), rng.normal(scale=0.3, size=3))


@pytest.mark.parametrize("name", ROBOTS)
def test_forward_matches_twist_exponentials(name):
    rng = np.random.default_rng(0)
    robot = robots.load(name)
    for theta in robot.sample(rng, 20):
        np.testing.assert_allclose(robot.chain.forward(theta), fk_twist_expm(robot.chain, theta), atol=1e-12)


def test_forward_golden_values():
    # baltazar: at home the marker is p0; shoulder flexion (axis +y through the origin) by +90 deg
    # takes (0.35, 0, -0.25) to (-0.25, 0, -0.35) by the right-hand rule.
    chain = robots.load("baltazar").chain
    np.testing.assert_allclose(chain.forward(np.zeros(6)), [0.35, 0, -0.25], atol=1e-15)
    np.testing.assert_allclose(chain.forward([np.pi / 2, 0, 0, 0, 0, 0]), [-0.25, 0, -0.35], atol=1e-15)
    # elbow (axis +y through (0,0,-0.3)) by -90 deg: offset (0.35, 0, 0.05) -> (-0.05, 0, 0.35)
    np.testing.assert_allclose(chain.forward([0, 0, 0, -np.pi / 2, 0, 0]), [-0.05, 0, 0.05], atol=1e-15)


@pytest.mark.parametrize("name", ROBOTS + ["random7"])
def test_param_jacobian_matches_central_differences(name):
    rng = np.random.default_rng(1)
    if name == "random7":  # non-unit axes exercise the normalisation term
        chain, thetas = random_chain(rng, 7), rng.uniform(-2, 2, size=(5, 7))
    else:
        robot = robots.load(name)
        chain, thetas = robot.chain, robot.sample(rng, 5)
    x = chain.params()
    h = 1e-6
    for theta in thetas:
        J = chain.param_jacobian(theta)
        J_fd = np.empty_like(J)
        for k in range(x.size):
            e = np.zeros_like(x)
            e[k] = h
            J_fd[:, k] = (chain.with_params(x + e).forward(theta) - chain.with_params(x - e).forward(theta)) / (2 * h)
        rel = np.abs(J - J_fd).max() / np.abs(J).max()
        assert rel <= 1e-6, rel


def test_batch_equals_single_calls():
    rng = np.random.default_rng(2)
    chain = random_chain(rng, 12)
    thetas = rng.uniform(-1, 1, size=(50, 12))
    Y, J = K.forward_and_jacobian(chain, thetas)
    assert Y.shape == (50, 3) and J.shape == (50, 3, 75)
    for k in (0, 17, 49):
        np.testing.assert_array_equal(Y[k], chain.forward(thetas[k]))
        np.testing.assert_array_equal(J[k], chain.param_jacobian(thetas[k]))
    np.testing.assert_array_equal(K.forward(chain, thetas), Y)


@pytest.mark.parametrize("name", ROBOTS)
def test_stacked_jacobian_rank_is_4n_plus_3(name):
    robot = robots.load(name)
    J = robot.chain.param_jacobian(robot.sample(np.random.default_rng(3), 200)).reshape(-1, robot.chain.n_params)
    assert np.linalg.matrix_rank(J) == 4 * robot.n_joints + 3


def test_unobservable_directions_leave_predictions_unchanged():
    rng = np.random.default_rng(4)
    chain = random_chain(rng, 5)
    moved = K.Chain(chain.axes * rng.uniform(0.5, 2, size=(5, 1)), chain.points + 0.7 * chain.axes, chain.marker)
    thetas = rng.uniform(-1, 1, size=(30, 5))
    np.testing.assert_allclose(moved.forward(thetas), chain.forward(thetas), atol=1e-12)
    canon = K.canonicalize(moved)
    np.testing.assert_allclose(np.linalg.norm(canon.axes, axis=1), 1.0, atol=1e-15)
    # the canonical point is the foot of the perpendicular from the origin: orthogonal to the axis
    np.testing.assert_allclose(np.sum(canon.points * canon.axes, axis=1), 0.0, atol=1e-12)
    np.testing.assert_allclose(canon.forward(thetas), chain.forward(thetas), atol=1e-12)
    assert K.canonicalize(canon).allclose(canon, atol=1e-15)


def test_params_round_trip_and_validation():
    rng = np.random.default_rng(5)
    chain = random_chain(rng, 4)
    assert chain.with_params(chain.params()).allclose(chain, atol=0.0)
    oriented = chain.with_marker_rotation([0.1, -0.2, 0.3])
    assert oriented.with_params(oriented.params()).allclose(oriented, atol=0.0)
    np.testing.assert_array_equal(oriented.with_params(oriented.params()).marker_rotation, [0.1, -0.2, 0.3])
    with pytest.raises(ValueError, match=r"shape \(10,\), expected \(27,\) for a 4-joint chain"):
        chain.with_params(np.zeros(10))
    with pytest.raises(ValueError, match="expected \\(30,\\) for a 4-joint chain with the marker orientation"):
        oriented.with_params(np.zeros(27))
    with pytest.raises(ValueError, match="joint 2 has zero length"):
        K.Chain([[1, 0, 0], [0, 0, 0]], np.zeros((2, 3)), np.zeros(3))
    with pytest.raises(ValueError, match="theta has shape"):
        chain.forward(np.zeros(3))
    with pytest.raises(ValueError):  # immutable
        chain.axes[0, 0] = 2.0


def test_joint_frames_move_with_the_chain():
    rng = np.random.default_rng(6)
    robot = robots.load("arm12")
    theta = robot.sample(rng)
    axes, points = K.joint_frames(robot.chain, theta)
    # joint 1 never moves; joint i's point is where the first i-1 joints carry v_i (a one-point chain)
    np.testing.assert_allclose(points[0], robot.chain.points[0])
    for i in range(1, robot.n_joints):
        sub = K.Chain(robot.chain.axes[:i], robot.chain.points[:i], robot.chain.points[i])
        np.testing.assert_allclose(points[i], sub.forward(theta[:i]), atol=1e-12)
        tip = K.Chain(robot.chain.axes[:i], robot.chain.points[:i], robot.chain.points[i] + robot.chain.axes[i])
        np.testing.assert_allclose(axes[i], tip.forward(theta[:i]) - points[i], atol=1e-12)


def test_chain_validation_names_the_problem():
    axes, points, marker = np.eye(3), np.zeros((3, 3)), np.zeros(3)
    cases = [
        ((axes, np.zeros((2, 3)), marker), r"points has shape \(2, 3\), expected \(3, 3\) to match axes"),
        ((axes, points, np.zeros(2)), r"marker has shape \(2,\), expected \(3,\)"),
        ((np.zeros((0, 3)), np.zeros((0, 3)), marker), "a chain needs at least one joint"),
        ((np.array([[1.0, 0, 0], [0, 0, 0], [0, 1, 0]]), points, marker), "axis of joint 2 has zero length"),
    ]
    for args, message in cases:
        with pytest.raises(ValueError, match=message):
            K.Chain(*args)
    with pytest.raises(ValueError, match=r"marker_rotation has shape \(2,\), expected \(3,\)"):
        K.Chain(axes, points, marker, np.zeros(2))
    chain = K.Chain(axes, points, marker)
    with pytest.raises(ValueError, match="no marker orientation"):
        K.marker_orientation(chain, np.zeros(3))
    with pytest.raises(ValueError, match=r"joint_frames takes one configuration of shape \(n,\)"):
        K.joint_frames(chain, np.zeros((2, 3)))


def test_canonicalising_wraps_the_marker_rotation_into_the_ball_of_radius_pi():
    """A rotation vector of length 1.5π is the rotation of length 0.5π about the opposite direction."""
    robot = robots.load("baltazar4")
    u = np.array([1.0, 2.0, -2.0]) / 3.0
    chain = robot.chain.with_marker_rotation(1.5 * math.pi * u)
    canon = K.canonicalize(chain)
    np.testing.assert_allclose(canon.marker_rotation, -0.5 * math.pi * u, atol=1e-12)
    np.testing.assert_allclose(K.rotvec_to_matrix(canon.marker_rotation), K.rotvec_to_matrix(chain.marker_rotation),
                               atol=1e-12)  # fmt: skip
    small = robot.chain.with_marker_rotation(0.9 * math.pi * u)  # inside the ball: unchanged
    np.testing.assert_array_equal(K.canonicalize(small).marker_rotation, small.marker_rotation)


def test_orientation_jacobian_and_a_moved_frame_agree_with_the_pose():
    rng = np.random.default_rng(4)
    robot = robots.load("baltazar")
    chain = robot.chain.with_marker_rotation(np.array([0.3, -0.2, 0.5]))
    thetas = robot.sample(rng, 5)
    R_all, J_all = K.orientation_and_jacobian(chain, thetas)
    np.testing.assert_array_equal(K.orientation_jacobian(chain, thetas), J_all)
    np.testing.assert_array_equal(K.marker_orientation(chain, thetas), R_all)
    # the same chain seen from another frame: positions and orientations both move with it
    rotation = K.rotvec_to_matrix(np.array([0.4, 0.1, -0.7]))
    moved = K.transform_chain(chain, rotation, np.array([0.1, -0.2, 0.3]))
    np.testing.assert_allclose(moved.forward(thetas), chain.forward(thetas) @ rotation.T + [0.1, -0.2, 0.3], atol=1e-12)
    np.testing.assert_allclose(K.marker_orientation(moved, thetas), rotation @ R_all, atol=1e-12)


def test_left_jacobian_is_continuous_across_its_small_angle_branch():
    """J_l(ω) = I + (1 − cos φ)/φ² [ω]× + (φ − sin φ)/φ³ [ω]×², and its series I + [ω]×/2 + [ω]×²/6 below
    φ = 1e-6: the two agree across the switch, and at a finite angle J_l ω = ω and it matches differences."""
    u = np.array([2.0, -1.0, 2.0]) / 3.0
    below, above = K.left_jacobian(0.999999e-6 * u), K.left_jacobian(1.000001e-6 * u)
    # measured 3e-11: the closed form's 1 − cos φ cancels to a relative 1e-4 of its tiny [ω]× term there
    np.testing.assert_allclose(below, above, rtol=0, atol=1e-10)
    assert np.abs(below - np.eye(3)).max() > 1e-7  # the series' first-order term is there
    w = 0.7 * u
    np.testing.assert_allclose(K.left_jacobian(w) @ w, w, atol=1e-15)
    # d exp(ω) δ = [J_l δ]× exp(ω): by central differences
    R = K.rotvec_to_matrix(w)
    for d in np.eye(3) * 1e-6:
        dR = (K.rotvec_to_matrix(w + d) - K.rotvec_to_matrix(w - d)) / 2e-6
        np.testing.assert_allclose(dR @ R.T, _hat(K.left_jacobian(w) @ (d / 1e-6)), atol=1e-8)
