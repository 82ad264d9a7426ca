"""Built-in robots against docs/reference.md, the YAML format, and the initial-error generator."""

import math

import numpy as np
import pytest
import yaml

from bodyschema import robots


def test_baltazar_marker_travel_matches_spec():
    # docs/reference.md: marker travel per joint over ±40 deg with the others at 0 (chord of the arc).
    # docs/reference.md rounds these figures (the chords are 0.553/0.321/0.450/0.455/0.064/0.129 m).
    robot = robots.load("baltazar")
    expected = [0.55, 0.33, 0.46, 0.47, 0.065, 0.13]
    for j, travel in enumerate(expected):
        lo, hi = np.zeros(6), np.zeros(6)
        lo[j], hi[j] = robot.lower[j], robot.upper[j]
        chord = np.linalg.norm(robot.chain.forward(hi) - robot.chain.forward(lo))
        assert chord == pytest.approx(travel, rel=0.05), (j, chord)


def test_builtin_shapes_and_limits():
    for name, n in (("baltazar", 6), ("baltazar4", 4), ("arm12", 12)):
        robot = robots.load(name)
        assert robot.n_joints == n and len(robot.joint_names) == n
        np.testing.assert_allclose(robot.upper, math.radians(40))
        np.testing.assert_allclose(robot.lower, -math.radians(40))
        np.testing.assert_array_equal(robot.home, 0.0)
    # baltazar4 is baltazar with the wrist held at zero
    b6, b4 = robots.load("baltazar"), robots.load("baltazar4")
    theta = b4.sample(np.random.default_rng(0))
    np.testing.assert_allclose(b4.chain.forward(theta), b6.chain.forward(np.r_[theta, 0, 0]), atol=1e-15)
    np.testing.assert_allclose(robots.load("arm12").chain.forward(np.zeros(12)), [0.35, -0.20, 0.15])
    with pytest.raises(ValueError, match="unknown robot 'r2d2'"):
        robots.load("r2d2")


def test_yaml_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(1)
    robot = robots.load("arm12")
    robot = robot.with_chain(robots.perturb(robot.chain, rng, 0.3, 0.1))
    path = tmp_path / "arm.yaml"
    robots.to_yaml(robot, path)
    back = robots.from_yaml(path)
    assert back.joint_names == robot.joint_names and back.name == robot.name
    np.testing.assert_array_equal(back.chain.params(), robot.chain.params())
    np.testing.assert_array_equal(back.lower, robot.lower)
    np.testing.assert_array_equal(back.upper, robot.upper)


def _write(tmp_path, doc):
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(doc) if not isinstance(doc, str) else doc)
    return path


def _valid():
    return {
        "joints": [
            {"name": "shoulder", "axis": [0, 1, 0], "point": [0, 0, 0], "lower": -0.5, "upper": 0.5},
            {"name": "elbow", "axis": [0, 1, 0], "point": [0, 0, -0.3], "lower": -0.5, "upper": 0.5},
        ],
        "marker": [0.3, 0, -0.3],
    }


@pytest.mark.parametrize(
    "corrupt, message",
    [
        (lambda d: d.pop("marker"), "missing key 'marker'"),
        (lambda d: d["joints"][1].pop("axis"), "joint 'elbow': missing key 'axis'"),
        (lambda d: d["joints"][0].__setitem__("axis", [0, 0, 0]), "joint 'shoulder': key 'axis' has zero length"),
        (lambda d: d["joints"][1].__setitem__("point", [0, 0]), "joint 'elbow': key 'point': expected a list of 3"),
        (lambda d: d["joints"][1].__setitem__("lower", 1.0), "joint 'elbow': key 'lower' \\(1.0\\) is greater"),
        (lambda d: d["joints"][0].__setitem__("upper", "wide"), "joint 'shoulder': key 'upper': expected a number"),
        (lambda d: d.__setitem__("marker", [0, "x", 0]), "key 'marker': expected a number"),
        (lambda d: d.__setitem__("marker", [300, 0, -300]), "key 'marker': .* is beyond ±100 m; lengths are in metres"),
        (lambda d: d["joints"][0].__setitem__("upper", 90), "joint 'shoulder': key 'upper': 90 is beyond ±4π"),
        (lambda d: d["joints"][1].__setitem__("point", [0, float("nan"), 0]), "joint 'elbow': key 'point': value nan"),
    ],
)
def test_invalid_yaml_names_file_joint_and_key(tmp_path, corrupt, message):
    doc = _valid()
    corrupt(doc)
    path = _write(tmp_path, doc)
    with pytest.raises(ValueError, match=message) as info:
        robots.from_yaml(path)
    assert str(path) in str(info.value)


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(ValueError, match="cannot read robot file"):
        robots.from_yaml(tmp_path / "missing.yaml")
    with pytest.raises(ValueError, match="not valid YAML"):
        robots.from_yaml(_write(tmp_path, "joints: [\n"))


def test_perturb_exact_mode_has_exact_errors():
    rng = np.random.default_rng(2)
    chain = robots.load("baltazar4").chain
    angle, length = math.radians(45), 0.4
    p = robots.perturb(chain, rng, angle, length, "exact")
    cos = np.sum(p.axes * chain.axes, axis=1)
    np.testing.assert_allclose(np.arccos(cos), angle, atol=1e-12)
    np.testing.assert_allclose(np.abs(p.marker - chain.marker), length, atol=1e-12)
    # points are canonicalised along the (perturbed) axis, so compare the offset across the axis:
    # the true point moved by (±l, ±l, ±l) lies on the perturbed axis line.
    for i in range(chain.n_joints):
        d = chain.points[i] - p.points[i]
        offset_line = np.linalg.norm(np.abs(d - p.axes[i] * (d @ p.axes[i])))
        assert offset_line <= math.sqrt(3) * length + 1e-12


def test_perturb_uniform_mode_stays_in_the_box():
    rng = np.random.default_rng(3)
    chain = robots.load("arm12").chain
    for _ in range(20):
        p = robots.perturb(chain, rng, math.radians(30), 0.15, "uniform")
        assert np.all(np.degrees(np.arccos(np.clip(np.sum(p.axes * chain.axes, axis=1), -1, 1))) <= 30 + 1e-9)
        assert np.all(np.abs(p.marker - chain.marker) <= 0.15)
    with pytest.raises(ValueError, match="unknown initial-error mode"):
        robots.perturb(chain, rng, 0.1, 0.1, "gaussian")


def test_prior_variance_matches_the_box():
    pv = robots.prior_variance(2, math.radians(60), 0.3, "uniform")
    chord = 2 * math.sin(math.radians(30))
    np.testing.assert_allclose(pv[:3], chord**2 / 3)
    np.testing.assert_allclose(pv[3:6], 0.09 / 3)
    np.testing.assert_allclose(robots.prior_variance(1, 0.0, 0.4, "exact")[3:], 0.16)
