"""Metrics against closed forms and their invariance to the unobservable directions."""

import math

import numpy as np
import pytest

from bodyschema import metrics, robots
from bodyschema.body.kinematics import Chain, marker_orientation, matrix_to_rotvec, rotation_matrix, rotvec_to_matrix


def test_truth_has_zero_error_even_in_unobservable_directions():
    true = robots.load("arm12").chain
    slid = Chain(3.0 * true.axes, true.points - 0.4 * true.axes, true.marker)
    rng = np.random.default_rng(0)
    theta = rng.uniform(-0.5, 0.5, size=(50, 12))
    row = metrics.evaluate(true, slid, theta, true.forward(theta))
    assert all(abs(v) < 1e-12 for v in row.values()), row


def test_one_tilted_axis_gives_known_errors():
    true = robots.load("baltazar").chain
    axes = np.array(true.axes)
    alpha = math.radians(6.0)
    axes[5] = rotation_matrix([1, 0, 0], alpha) @ axes[5]  # wrist axis z tilted towards -y by alpha
    est = Chain(axes, true.points, true.marker)
    assert abs(metrics.axis_error_deg(true, est) - 6.0 / 6) < 1e-9  # one joint of six off by 6 deg
    # pairwise angles: joint 6 against 1..5 change by alpha for the y/z axes, 0 for the x axes
    # (the tilt stays perpendicular to x): joints 1,3,4 (y, z, y) change by alpha; 2, 5 (x) do not.
    expected = 3 * 6.0 / 15
    assert abs(metrics.relative_orientation_error_deg(true, est) - expected) < 1e-9


def test_location_error_is_perpendicular_distance():
    true = robots.load("baltazar4").chain
    points = np.array(true.points)
    points[3] += [0.0, 0.5, 0.02]  # elbow axis is +y: sliding 0.5 along it is free, 2 cm across counts
    est = Chain(true.axes, points, true.marker + [0.03, 0.04, 0.0])
    assert abs(metrics.location_error_m(true, est) - 0.02 / 4) < 1e-12
    assert abs(metrics.marker_error_m(true, est) - 0.05) < 1e-12
    np.testing.assert_allclose(metrics.joint_errors(true, est).loc_err_m, [0, 0, 0, 0.02], atol=1e-12)


def test_converged_at():
    steps = np.array([0, 10, 20, 30, 40])
    assert metrics.converged_at(steps, [5, 3, 0.5, 2, 0.4], 1.0) == 40
    assert metrics.converged_at(steps, [5, 0.5, 0.4, 0.3, 0.2], 1.0) == 10
    assert metrics.converged_at(steps, [0.1, 0.1, 0.1, 0.1, 0.1], 1.0) == 0
    assert metrics.converged_at(steps, [5, 0.5, 0.4, 0.3, 2.0], 1.0) is None
    assert metrics.converged_at(steps, [5, 0.5, np.nan, 0.3, 0.2], 1.0) == 30


def test_reached_at_is_the_first_step_below_even_if_it_rises_again():
    steps = np.array([0, 10, 20, 30, 40])
    errors = np.array([5.0, 0.9, 1.5, 0.8, 0.7])
    assert metrics.reached_at(steps, errors, 1.0) == 10  # first below, though it rises at 20
    assert metrics.converged_at(steps, errors, 1.0) == 30  # stays below only from 30 on
    assert metrics.reached_at(steps, errors, 1.0 - 1e-12) == 10
    assert metrics.reached_at(steps, np.array([5.0, 1.0, 1.0, 1.0, 1.0]), 1.0) is None  # strictly below
    assert metrics.reached_at(steps, errors, 0.5) is None
    assert metrics.reached_at(steps, errors, 10.0) == 0


def test_orientation_errors_are_the_rotation_angles_between():
    """A turn of 0.2 rad about any axis between two orientations is 0.2 rad = 11.459°; the pose metrics
    of a marker orientation off by 0.1 rad are 5.730° at every configuration."""
    R_true = rotvec_to_matrix(np.array([0.3, -0.2, 0.5]))
    turned = rotvec_to_matrix(np.array([0.0, 0.2, 0.0])) @ R_true
    assert metrics.orientation_error_deg(R_true, turned) == pytest.approx(math.degrees(0.2), abs=1e-9)
    assert metrics.orientation_error_deg(R_true, R_true) == pytest.approx(0.0, abs=1e-6)
    robot = robots.load("baltazar4")
    rho = np.array([0.1, 0.2, 0.3])
    true = robot.chain.with_marker_rotation(rho)
    est = robot.chain.with_marker_rotation(matrix_to_rotvec(rotvec_to_matrix(np.array([0.0, 0.0, 0.1]))
                                                            @ rotvec_to_matrix(rho)))  # fmt: skip
    thetas = robot.sample(np.random.default_rng(0), 5)
    errors = metrics.pose_errors(true, est, thetas, marker_orientation(true, thetas))
    assert errors["marker_orient_err_deg"] == pytest.approx(math.degrees(0.1), abs=1e-9)
    assert errors["pred_orient_err_deg"] == pytest.approx(math.degrees(0.1), abs=1e-9)


def test_relative_orientation_of_a_two_joint_chain():
    """Axes z and x (90° apart) against z and x tilted 10° towards z (80°): a 10° error; one joint: 0."""
    true = Chain([[0, 0, 1], [1, 0, 0]], [[0, 0, 0], [0, 0, 0.1]], [0.2, 0, 0])
    tilted = [math.cos(math.radians(10)), 0, math.sin(math.radians(10))]
    est = Chain([[0, 0, 1], tilted], [[0, 0, 0], [0, 0, 0.1]], [0.2, 0, 0])
    assert metrics.relative_orientation_error_deg(true, est) == pytest.approx(10.0, abs=1e-9)
    one = Chain([[0, 0, 1]], [[0, 0, 0]], [0.2, 0, 0])
    assert metrics.relative_orientation_error_deg(one, Chain([[1, 0, 0]], [[0, 0, 0]], [0.2, 0, 0])) == 0.0


def test_a_flipped_axis_is_180_degrees_off_even_where_the_cosine_rounds_below_minus_one():
    # this axis's unit vector dotted with its negation rounds to −1.0000000000000002: unclipped, arccos is NaN
    a = np.array([[0.9034701816518086, 0.09401229776087457, -0.7434992493538084]])
    true = Chain(a, np.zeros((1, 3)), np.zeros(3))
    flipped = Chain(-a, np.zeros((1, 3)), np.zeros(3))
    assert metrics.axis_error_deg(true, flipped) == 180.0


def test_prediction_errors_are_one_distance_per_configuration():
    robot = robots.load("baltazar4")
    rng = np.random.default_rng(2)
    thetas = robot.sample(rng, 5)
    y = robot.chain.forward(thetas) + np.array([[0.0, 0.0, 0.0], [0.003, 0, 0], [0, -0.004, 0], [0, 0, 0.012],
                                                [0.003, 0.004, 0.0]])  # fmt: skip
    np.testing.assert_allclose(metrics.prediction_error_m(robot.chain, thetas, y), [0.0, 0.003, 0.004, 0.012, 0.005],
                               atol=1e-15)  # fmt: skip
