"""Property-based tests (hypothesis): kinematics invariants, criteria bounds, robot YAML round trips."""

import math

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from bodyschema import criteria, robots
from bodyschema.body.kinematics import Chain, canonicalize, forward_and_jacobian, joint_frames, rotation_matrix
from bodyschema.estimators.rls import rls_update

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
finite = st.floats(-2.0, 2.0, allow_nan=False, allow_infinity=False)


@st.composite
def chains(draw, min_joints=1, max_joints=7):
    n = draw(st.integers(min_joints, max_joints))
    axes = draw(arrays(float, (n, 3), elements=finite).filter(lambda a: np.all(np.linalg.norm(a, axis=1) > 0.1)))
    points = draw(arrays(float, (n, 3), elements=finite))
    marker = draw(arrays(float, 3, elements=finite))
    return Chain(axes, points, marker)


@st.composite
def chain_and_theta(draw):
    chain = draw(chains())
    theta = draw(arrays(float, chain.n_joints, elements=st.floats(-math.pi, math.pi)))
    return chain, theta


@SETTINGS
@given(chain_and_theta(), arrays(float, 3, elements=finite), arrays(float, 3, elements=finite))
def test_forward_kinematics_commutes_with_a_rigid_transform(case, rotvec, shift):
    chain, theta = case
    angle = np.linalg.norm(rotvec)
    R = rotation_matrix(rotvec, angle) if angle > 1e-9 else np.eye(3)
    moved = Chain(chain.axes @ R.T, chain.points @ R.T + shift, R @ chain.marker + shift)
    np.testing.assert_allclose(moved.forward(theta), R @ chain.forward(theta) + shift, atol=1e-9)


@SETTINGS
@given(chain_and_theta())
def test_distances_carried_by_one_joint_are_invariant_to_theta(case):
    chain, theta = case
    # joint i rotates joint i+1's point (and, for the last joint, the marker) about a line through
    # joint i's point: their distance never changes
    _, points0 = joint_frames(chain, np.zeros(chain.n_joints))
    _, points = joint_frames(chain, theta)
    np.testing.assert_allclose(np.linalg.norm(np.diff(points, axis=0), axis=1),
                               np.linalg.norm(np.diff(points0, axis=0), axis=1), atol=1e-9)  # fmt: skip
    np.testing.assert_allclose(np.linalg.norm(chain.forward(theta) - points[-1]),
                               np.linalg.norm(chain.marker - chain.points[-1]), atol=1e-9)  # fmt: skip


@SETTINGS
@given(chains())
def test_canonicalising_twice_changes_nothing(chain):
    once = canonicalize(chain)
    np.testing.assert_allclose(canonicalize(once).params(), once.params(), atol=1e-12)


ROBOT = robots.load("baltazar4")


@SETTINGS
@given(st.integers(0, 10_000), st.sampled_from(criteria.available()))
def test_every_gain_is_between_zero_and_trace_gp(seed, name):
    rng = np.random.default_rng(seed)
    chain = robots.perturb(ROBOT.chain, rng, 0.3, 0.1)
    A = rng.normal(size=(chain.n_params, chain.n_params)) * rng.uniform(0.01, 1.0)
    P = A @ A.T + 1e-6 * np.eye(chain.n_params)
    R = rng.uniform(1e-6, 1e-1) * np.eye(3)
    prep = criteria.get(name).prepare(chain, P, R, ROBOT, rng)
    gains = prep.gains(ROBOT.sample(rng, 50))
    assert np.all(gains >= -1e-12 * max(1.0, np.trace(P)))
    if prep.G is not None:
        assert np.all(gains <= prep.max_gain * (1 + 1e-9))


@SETTINGS
@given(st.integers(0, 10_000))
def test_an_observation_never_increases_trace_p_without_state_noise(seed):
    rng = np.random.default_rng(seed)
    chain = robots.perturb(ROBOT.chain, rng, 0.3, 0.1)
    P = np.diag(rng.uniform(1e-4, 1.0, size=chain.n_params))
    R = rng.uniform(1e-8, 1.0) * np.eye(3)
    x = chain.params()
    for theta in ROBOT.sample(rng, 10):
        y, H = forward_and_jacobian(chain, theta)
        _, P_post, *_ = rls_update(x, P, y + rng.normal(size=3), y, H, R)
        assert np.trace(P_post) <= np.trace(P) * (1 + 1e-12)
        P = P_post


@st.composite
def robot_docs(draw):
    n = draw(st.integers(1, 6))
    joints = []
    for i in range(n):
        axis = draw(st.lists(finite, min_size=3, max_size=3).filter(lambda a: np.linalg.norm(a) > 0.1))
        lo = draw(st.floats(-math.pi, 0.0))
        hi = draw(st.floats(0.0, math.pi))
        joints.append({"name": f"j{i}", "axis": axis, "point": draw(st.lists(finite, min_size=3, max_size=3)),
                       "lower": lo, "upper": hi})  # fmt: skip
    return {"name": "random", "joints": joints, "marker": draw(st.lists(finite, min_size=3, max_size=3))}


@SETTINGS
@given(robot_docs())
def test_any_valid_robot_round_trips_exactly(tmp_path_factory, doc):
    path = tmp_path_factory.mktemp("rt") / "robot.yaml"
    path.write_text(yaml.safe_dump(doc))
    robot = robots.from_yaml(path)
    robots.to_yaml(robot, path)
    back = robots.from_yaml(path)
    np.testing.assert_array_equal(back.chain.params(), robot.chain.params())
    np.testing.assert_array_equal(back.lower, robot.lower)
    assert back.joint_names == robot.joint_names


CORRUPTIONS = st.sampled_from(["drop_key", "text", "none", "short_list", "nan", "huge", "inverted", "zero_axis"])


@SETTINGS
@given(robot_docs(), CORRUPTIONS, st.integers(0, 1000))
def test_corrupted_robot_files_are_rejected_with_value_error(tmp_path_factory, doc, corruption, pick):
    joint = doc["joints"][pick % len(doc["joints"])]
    key = ["axis", "point", "lower", "upper", "name"][pick % 5]
    if corruption == "drop_key":
        joint.pop(key)
    elif corruption == "text":
        joint["lower" if key == "name" else key] = "abc"
    elif corruption == "none":
        joint[key] = None
    elif corruption == "short_list":
        joint["axis" if pick % 2 else "point"] = [1.0, 2.0]
    elif corruption == "nan":
        joint["point"] = [float("nan"), 0.0, 0.0]
    elif corruption == "huge":
        doc["marker"] = [1e4, 0.0, 0.0]
    elif corruption == "inverted":
        joint["lower"], joint["upper"] = 1.0, -1.0
    else:
        joint["axis"] = [0.0, 0.0, 0.0]
    path = tmp_path_factory.mktemp("bad") / "robot.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ValueError, match="robot.yaml"):
        robots.from_yaml(path)
