"""RLS against closed forms (linear model), invariants (SPD covariance), and recovery of a known robot."""

import math

import numpy as np
import pytest

from bodyschema import metrics, robots
from bodyschema.estimators.rls import RLS, rls_update
from bodyschema.observations import NoiseModel, SimulatedWorld


def test_rls_on_linear_model_equals_batch_least_squares():
    # For h(x) = H x the sequential update is exact Bayesian linear regression:
    # P_post = (P0^-1 + sum H^T R^-1 H)^-1, x_post = P_post (P0^-1 x0 + sum H^T R^-1 y).
    rng = np.random.default_rng(0)
    p, m = 8, 40
    x_true = rng.normal(size=p)
    x0 = np.zeros(p)
    P0 = np.diag(rng.uniform(0.5, 2.0, size=p))
    R = np.diag([0.1, 0.2, 0.3])
    Hs = rng.normal(size=(m, 3, p))
    ys = Hs @ x_true + rng.multivariate_normal(np.zeros(3), R, size=m)
    x, P = x0.copy(), P0.copy()
    for H, y in zip(Hs, ys):
        x, P, *_ = rls_update(x, P, y, H @ x, H, R)
    Rinv = np.linalg.inv(R)
    info = np.linalg.inv(P0) + sum(H.T @ Rinv @ H for H in Hs)
    P_batch = np.linalg.inv(info)
    x_batch = P_batch @ (np.linalg.inv(P0) @ x0 + sum(H.T @ Rinv @ y for H, y in zip(Hs, ys)))
    np.testing.assert_allclose(x, x_batch, rtol=0, atol=1e-10)
    np.testing.assert_allclose(P, P_batch, rtol=0, atol=1e-12)


def test_gain_and_innovation_covariance_are_textbook():
    rng = np.random.default_rng(1)
    p = 5
    A = rng.normal(size=(p, p))
    P = A @ A.T + np.eye(p)
    H = rng.normal(size=(3, p))
    R = 0.01 * np.eye(3)
    _, _, innov, S, K = rls_update(np.zeros(p), P, np.ones(3), np.zeros(3), H, R)
    np.testing.assert_allclose(S, H @ P @ H.T + R)
    np.testing.assert_allclose(K, P @ H.T @ np.linalg.inv(S), atol=1e-12)
    np.testing.assert_array_equal(innov, np.ones(3))


def _learn(robot, seed, noise, angle_deg, length_m, steps, mode="uniform"):
    rng = np.random.default_rng(seed)
    angle = math.radians(angle_deg)
    prior = robots.perturb(robot.chain, rng, angle, length_m, mode)
    est = RLS().start(prior, robots.prior_variance(robot.n_joints, angle, length_m, mode), noise)
    world = SimulatedWorld(robot, noise, rng)
    for _ in range(steps):
        theta = robot.sample(rng)
        est.update(theta, world.observe(theta))
    return est


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_near_noise_free_recovery_of_baltazar(seed):
    # sigma_R^2 = 1e-10 with the small nugget the paper prescribes against linearisation error.
    # Measured on seeds 0-2: 0.009°, 0.042°, 0.008° and 46, 61, 20 µm; without the nugget 0.44°, 36°, 38°
    # (the bounds leave 2-3× round-off and linearisation room and fail on a missing nugget on every seed).
    robot = robots.load("baltazar")
    est = _learn(robot, seed, NoiseModel(1e-10, 1e-8), 10.0, 0.05, 300)
    assert metrics.relative_orientation_error_deg(robot.chain, est.chain) < 0.1
    assert metrics.location_error_m(robot.chain, est.chain) < 2e-4


def test_covariance_over_5000_updates_is_the_information_forms_without_repair():
    """Without stabilising noise the EKF covariance is exactly (P0⁻¹ + Σ Hₖᵀ R⁻¹ Hₖ)⁻¹ with each Hₖ taken
    where the update linearised: checked every 500 updates (measured agreement 4e-13 of max |P|; the
    bound 1e-10 leaves round-off room). A flipped or dropped term of the Joseph form breaks it, and no
    repair may have been needed (a repair hides a broken update behind a healthy-looking matrix)."""
    robot = robots.load("baltazar")
    rng = np.random.default_rng(3)
    noise = NoiseModel(1e-4, 0.0)  # no nugget: the unobservable directions keep only their prior
    angle = math.radians(30)
    est = RLS().start(robots.perturb(robot.chain, rng, angle, 0.15), robots.prior_variance(6, angle, 0.15, "uniform"), noise)
    world = SimulatedWorld(robot, noise, rng)
    info = np.linalg.inv(est.P)
    for step in range(1, 5001):
        theta = robot.sample(rng)
        _, H = est.sensor.measure(est.chain_, theta)
        est.update(theta, world.observe(theta))
        info += H.T @ H / 1e-4
        if step % 500 == 0:
            np.testing.assert_array_equal(est.P, est.P.T)
            expected = np.linalg.inv(info)
            assert np.abs(est.P - expected).max() < 1e-10 * np.abs(expected).max(), step
    assert est.n_repairs_ == 0 and est.n_updates_ == 5000


def test_start_validates_prior_variance():
    robot = robots.load("baltazar4")
    with pytest.raises(ValueError, match="prior_var has shape"):
        RLS().start(robot.chain, np.ones(3), NoiseModel(1e-4))
    with pytest.raises(ValueError, match="measurement_var_m2 must be > 0"):
        NoiseModel(0.0)
