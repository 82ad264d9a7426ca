"""The tracker's frame in closed form: Kabsch, its robust variant, when it is applied, and units."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bodyschema import robots
from bodyschema.alignment import FrameAlignment, align_prior, check_units, rigid_fit, robust_rigid_fit


def _frame(seed):
    rng = np.random.default_rng(seed)
    return Rotation.random(random_state=seed).as_matrix(), rng.uniform(-3.0, 3.0, 3)


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_alignment_recovers_a_known_frame_exactly_from_noise_free_rows(seed):
    robot = robots.load("baltazar")
    rng = np.random.default_rng(seed)
    thetas = robot.sample(rng, 50)
    R, t = _frame(seed)
    found = align_prior(robot.chain, thetas, robot.chain.forward(thetas) @ R.T + t)
    np.testing.assert_allclose(found.rotation, R, rtol=0, atol=1e-12)
    np.testing.assert_allclose(found.translation, t, rtol=0, atol=1e-12)
    assert found.applied and found.median_after_m < 1e-12 < found.median_before_m
    assert found.to_dict()["rotation_deg"] == pytest.approx(math.degrees(Rotation.from_matrix(R).magnitude()))
    # the transformed prior predicts the measurements: the frame goes into the chain
    aligned = found.apply(robot.chain)
    np.testing.assert_allclose(aligned.forward(thetas), robot.chain.forward(thetas) @ R.T + t, rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", [21, 22])
def test_alignment_is_within_the_noise_from_noisy_rows(seed):
    # σ = 1 mm on 200 rows of baltazar: measured 0.04-0.06° and 0.07-0.41 mm (seeds 0-2); bounds ~2x
    robot = robots.load("baltazar")
    rng = np.random.default_rng(seed)
    thetas = robot.sample(rng, 200)
    R, t = _frame(seed)
    y = robot.chain.forward(thetas) @ R.T + t + 1e-3 * rng.standard_normal((200, 3))
    found = align_prior(robot.chain, thetas, y)
    assert math.degrees(Rotation.from_matrix(found.rotation @ R.T).magnitude()) < 0.1
    assert np.linalg.norm(found.translation - t) < 1e-3
    assert 1e-4 < found.median_after_m < 3e-3  # the noise's median distance (1.5 mm for σ = 1 mm)


def test_robust_fit_ignores_rows_the_prior_predicts_badly():
    robot = robots.load("baltazar")
    rng = np.random.default_rng(5)
    thetas = robot.sample(rng, 200)
    R, t = _frame(5)
    source = robot.chain.forward(thetas)
    target = source @ R.T + t
    bad = rng.choice(200, 60, replace=False)
    target[bad] += rng.uniform(-0.5, 0.5, (60, 3))  # 30 % of the rows half a metre off
    plain, _ = rigid_fit(source, target)
    robust, shift = robust_rigid_fit(source, target)
    assert math.degrees(Rotation.from_matrix(plain @ R.T).magnitude()) > 1.0  # least squares is pulled away
    np.testing.assert_allclose(robust, R, rtol=0, atol=1e-10)
    np.testing.assert_allclose(shift, t, rtol=0, atol=1e-10)


def test_a_reflection_is_never_a_frame():
    rng = np.random.default_rng(0)
    source = rng.standard_normal((20, 3))
    mirrored = source * np.array([1.0, 1.0, -1.0])
    R, _ = rigid_fit(source, mirrored)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)


def test_auto_applies_only_a_transform_that_halves_the_residual():
    robot = robots.load("baltazar")
    rng = np.random.default_rng(3)
    thetas = robot.sample(rng, 100)
    # a prior a few cm off in its own frame: the best rigid transform removes little of the error
    truth = robots.perturb(robot.chain, rng, math.radians(5.0), 0.03)
    found = align_prior(robot.chain, thetas, truth.forward(thetas))
    assert not found.applied and found.median_after_m > 0.5 * found.median_before_m
    assert "not applied" in found.describe()
    assert align_prior(robot.chain, thetas, truth.forward(thetas), "true").applied
    R, t = _frame(3)
    assert not align_prior(robot.chain, thetas, truth.forward(thetas) @ R.T + t, "false").applied
    with pytest.raises(ValueError, match="world.align must be one of auto, true, false, got 'yes'"):
        align_prior(robot.chain, thetas, truth.forward(thetas), "yes")


def test_positions_that_spread_too_far_or_too_little_are_another_unit():
    robot = robots.load("baltazar")
    thetas = robot.sample(np.random.default_rng(0), 20)
    predicted = robot.chain.forward(thetas)
    check_units(predicted, predicted * 3.0, "data.csv")  # a poor prior, not another unit
    with pytest.raises(ValueError) as err:
        check_units(predicted, predicted * 1000.0 + 5.0, "data.csv")
    assert str(err.value) == ("data.csv: the measured positions spread 1000x as far as the prior robot predicts for "
                              "the same configurations; did you mean millimetres? set world.units=mm")  # fmt: skip
    with pytest.raises(ValueError, match="spread only 1/1000 as far .* are they metres"):
        check_units(predicted, predicted / 1000.0, "data.csv", "mm")


def test_the_alignment_round_trips_through_its_report():
    robot = robots.load("baltazar")
    thetas = robot.sample(np.random.default_rng(0), 30)
    R, t = _frame(0)
    found = align_prior(robot.chain, thetas, robot.chain.forward(thetas) @ R.T + t)
    again = FrameAlignment.from_dict(found.to_dict())
    assert again.describe() == found.describe() and again.applied and again.n_rows == 30
    np.testing.assert_array_equal(again.rotation, found.rotation)
    assert found.describe().startswith(f"the measurement frame is the prior's base frame rotated "
                                       f"{found.angle_deg:.1f}° about (")
    with pytest.raises(ValueError, match="needs at least 6 rows, got 5"):
        align_prior(robot.chain, thetas[:5], robot.chain.forward(thetas[:5]))
