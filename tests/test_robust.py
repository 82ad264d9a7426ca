"""The robust learner: its consistency test against the χ² law on a linear Gaussian model, detection of and
recovery from a constructed local solution, multi-start where one start fails, recovery of a known robot,
the noise estimate against the true noise, determinism, and exact save/restore through the Learner."""

import copy
import math

import numpy as np
import pytest
from scipy.spatial.distance import mahalanobis

from bodyschema import Learner, metrics, robots
from bodyschema.body.kinematics import forward_and_jacobian
from bodyschema.estimators.batch import map_fit
from bodyschema.estimators.rls import rls_update
from bodyschema.estimators.robust import (
    PlanningView,
    RobustFilter,
    box_starts,
    chi2_quantile,
    matched_noise_sample,
    multistart_map,
    nis,
    nis_upper_bound,
)
from bodyschema.observations import NoiseModel


def test_nis_is_the_squared_mahalanobis_distance():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((3, 3))
    S = A @ A.T + np.eye(3)
    nu = rng.standard_normal(3)
    assert nis(nu, S) == pytest.approx(mahalanobis(nu, np.zeros(3), np.linalg.inv(S)) ** 2, rel=1e-12)


def test_nis_bounds_are_the_chi2_quantiles():
    # docs/estimators.md quotes the two-sided 95 % bounds of the mean NIS for d = 3: N = 10 -> 4.70, N = 50 -> 3.72
    assert nis_upper_bound(10, 3, 0.025) == pytest.approx(4.70, abs=0.01)
    assert nis_upper_bound(50, 3, 0.025) == pytest.approx(3.72, abs=0.01)
    assert nis_upper_bound(1, 2, 0.025) == pytest.approx(7.38, abs=0.01)


def test_mean_nis_and_false_alarm_rate_on_a_linear_gaussian_model():
    """A consistent (linear, Gaussian, correctly specified) filter: mean NIS = d, and the windowed test
    at level α raises an alarm in a fraction α of the windows."""
    rng = np.random.default_rng(1)
    p, d, window, alpha = 6, 3, 20, 0.05
    bound = nis_upper_bound(window, d, alpha)
    values, alarms, windows = [], 0, 0
    for _ in range(60):  # independent filters
        P0 = np.diag(rng.uniform(0.5, 2.0, p))
        truth = rng.multivariate_normal(np.zeros(p), P0)
        x, P, R = np.zeros(p), P0.copy(), 0.3 * np.eye(d)
        run = []
        for _ in range(200):
            H = rng.standard_normal((d, p))
            y = H @ truth + rng.multivariate_normal(np.zeros(d), R)
            x, P, innovation, S, _ = rls_update(x, P, y, H @ x, H, R)
            run.append(nis(innovation, S))
        values += run
        for k in range(0, len(run), window):  # non-overlapping windows: independent tests
            alarms += np.mean(run[k : k + window]) > bound
            windows += 1
    # 12,000 values of χ²(3): the mean has sd √(6/12000) = 0.022; 600 windows: the rate has sd 0.009
    assert np.mean(values) == pytest.approx(d, abs=0.09)
    assert 0.025 <= alarms / windows <= 0.08


def test_covariance_matching_sample_is_unbiased_on_a_linear_gaussian_model():
    """E[(‖e‖² + tr(H P⁺ Hᵀ)) / d] = σ² for a consistent filter, early (P large) as late."""
    rng = np.random.default_rng(4)
    p, d, sigma2 = 6, 3, 0.3
    early, late = [], []
    for _ in range(400):
        P0 = np.diag(rng.uniform(0.5, 2.0, p))
        truth = rng.multivariate_normal(np.zeros(p), P0)
        x, P, R = np.zeros(p), P0.copy(), sigma2 * np.eye(d)
        for step in range(30):
            H = rng.standard_normal((d, p))
            y = H @ truth + rng.multivariate_normal(np.zeros(d), R)
            x, P, *_ = rls_update(x, P, y, H @ x, H, R)
            (early if step < 3 else late).append(matched_noise_sample(y - H @ x, H, P))
    # 1200 early and 10,800 late samples, each with a relative sd of about 0.8: margins of ~3 sd
    assert np.mean(early) == pytest.approx(sigma2, rel=0.07)  # measured 1.00 σ²; without tr(H P⁺ Hᵀ): 0.23 σ²
    assert np.mean(late) == pytest.approx(sigma2, rel=0.03)  # measured 1.004 σ²


def _local_solution_case():
    """baltazar4 with 100 noisy observations, a start that LM takes to a local solution, and the truth."""
    truth = robots.load("baltazar4")
    rng = np.random.default_rng(5)
    thetas = truth.sample(rng, 100)
    sigma = 0.01
    ys = truth.chain.forward(thetas) + sigma * rng.standard_normal((100, 3))
    x_true = truth.chain.params()
    prior_sd = np.r_[np.tile([1.0, 1.0, 1.0, 0.8, 0.8, 0.8], 4), [0.8, 0.8, 0.8]]  # the doubled error's box
    starts = box_starts(truth.chain, prior_sd, 40, np.random.default_rng(9))
    fits = [map_fit(s, thetas, ys, sigma, truth.chain, prior_sd, 100) for s in starts]
    costs = np.array([f.cost for f in fits])
    local_ids = np.flatnonzero(costs > 5 * costs.min())  # stationary points far above the optimum
    assert local_ids.size, "the seeded case has no local solution"
    local = fits[int(local_ids[np.argmin(costs[local_ids])])]
    return truth, thetas, ys, sigma, x_true, prior_sd, local, costs.min()


def test_multistart_finds_the_optimum_where_a_single_start_fails():
    truth, thetas, ys, sigma, x_true, prior_sd, local, best_cost = _local_solution_case()
    assert local.cost > 5 * best_cost  # a genuine local solution: LM converged there from its start
    single = multistart_map(local.x[None], thetas, ys, sigma, truth.chain, prior_sd)
    assert single.cost == pytest.approx(local.cost, rel=1e-3)  # one start stays in its basin
    starts = np.vstack([local.x, box_starts(truth.chain, prior_sd, 23, np.random.default_rng(2))])
    multi = multistart_map(starts, thetas, ys, sigma, truth.chain, prior_sd)
    assert multi.cost == pytest.approx(best_cost, rel=1e-3)
    learned = truth.chain.with_params(multi.x)
    # the global MAP of 100 observations at σ = 1 cm is itself 1.34° from the truth (noise, not the search)
    assert metrics.relative_orientation_error_deg(truth.chain, learned) < 2.0
    assert metrics.relative_orientation_error_deg(truth.chain, truth.chain.with_params(local.x)) > 4.0  # measured 5.14°


def test_filter_started_in_a_local_solution_detects_it_and_recovers():
    """No scheduled re-solves: the NIS test alone must notice the wrong solution and trigger the re-solve."""
    truth, thetas, ys, sigma, x_true, prior_sd, local, _ = _local_solution_case()
    start = truth.chain.with_params(local.x)
    est = RobustFilter(resolve_at=(), polish_until_obs=0, adapt_noise=False, seed=0)
    est.start(start, prior_sd**2, NoiseModel(sigma**2, 0.0))
    _drive(est, truth, 120, np.random.default_rng(11), sigma)
    assert est.n_inconsistent_ >= 1 and est.n_resolves_ >= 1
    # measured: one alarm, one re-solve, 0.92° (the noise-limited MAP of 120 observations at σ = 1 cm)
    assert metrics.relative_orientation_error_deg(truth.chain, est.chain) < 1.5
    # the same filter with the test switched off (α → 0: no alarm) stays lost
    lost = RobustFilter(resolve_at=(), polish_until_obs=0, adapt_noise=False, nis_alpha=1e-300, seed=0)
    lost.start(start, prior_sd**2, NoiseModel(sigma**2, 0.0))
    _drive(lost, truth, 120, np.random.default_rng(11), sigma)
    assert lost.n_resolves_ == 0 and lost.n_inconsistent_ == 0  # the count starts at zero
    assert metrics.relative_orientation_error_deg(truth.chain, lost.chain) > 4.0  # 5.15°


def _drive(est, truth, n, rng, sigma):
    for _ in range(n):
        theta = truth.sample(rng)
        est.update(theta, truth.chain.forward(theta) + sigma * rng.standard_normal(3))
    return est


def test_noise_free_data_recover_the_true_robot():
    truth = robots.load("baltazar")
    rng = np.random.default_rng(3)
    prior = robots.perturb(truth.chain, rng, math.radians(30), 0.15)
    est = RobustFilter(seed=0).start(prior, robots.prior_variance(6, math.radians(30), 0.15, "uniform"), NoiseModel(1e-4, 1e-8))
    _drive(est, truth, 300, rng, 0.0)
    # measured: 2.7e-9° and 9e-12 m (the re-solves are exact on exact data); R falls to its 1 µm floor
    assert metrics.relative_orientation_error_deg(truth.chain, est.chain) < 1e-6
    assert metrics.location_error_m(truth.chain, est.chain) < 1e-9
    assert est.measurement_var_m2 == pytest.approx(1e-12, rel=1e-9, abs=0)  # approx's default abs is 1e-12


@pytest.mark.parametrize("sigma_m", [0.003, 0.03])
def test_auto_noise_estimate_finds_the_true_sensor_noise(sigma_m):
    """From the conservative 'auto' start (σ = 0.1 m), R comes to the sensor's variance."""
    truth = robots.load("baltazar4")
    rng = np.random.default_rng(7)
    prior = robots.perturb(truth.chain, rng, math.radians(20), 0.1)
    noise = NoiseModel(RobustFilter.AUTO_START_VAR_M2, 0.0, estimate_measurement_var=True)
    est = RobustFilter(seed=1).start(prior, robots.prior_variance(4, math.radians(20), 0.1, "uniform"), noise)
    assert est.measurement_var_m2 == RobustFilter.AUTO_START_VAR_M2
    _drive(est, truth, 600, rng, sigma_m)
    # measured 0.97 σ² at both noise levels; the estimate's own sd is about 12 % (a window of 50
    # observations, 150 squared residuals), so ±30 % is a 2.5 sd margin
    assert est.measurement_var_m2 == pytest.approx(sigma_m**2, rel=0.3)


def test_same_seed_same_result_other_seed_other_starts():
    truth = robots.load("baltazar4")

    def learn(seed):
        rng = np.random.default_rng(0)
        prior = robots.perturb(truth.chain, rng, math.radians(45), 0.4, "exact")
        est = RobustFilter(seed=seed).start(prior, robots.prior_variance(4, math.radians(45), 0.4, "exact"),
                                            NoiseModel(1e-2, 5e-3, 9e-4))  # fmt: skip
        return _drive(est, truth, 60, rng, 0.03)

    a, b, c = learn(0), learn(0), learn(1)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.P, b.P)
    assert a.n_resolves_ == 3  # the checkpoints at 13, 26 and 51 observations of baltazar4
    assert not np.array_equal(a.x, c.x)  # the multi-start draws come from the seed


@pytest.mark.parametrize("params, n_resolves", [(None, 3), ({"resolve_again_move": 1e-12}, 7)])
def test_learner_save_and_load_continue_exactly_with_the_robust_learner(tmp_path, params, n_resolves):
    # with resolve_again_move, the re-solve at 32 observations is due when the learner is saved at 30
    truth = robots.load("baltazar4")
    prior = truth.with_chain(robots.perturb(truth.chain, np.random.default_rng(2), 0.3, 0.1))
    rng = np.random.default_rng(3)
    learner = Learner(prior, estimator="robust", selector="direct", noise_var_m2=1e-4, seed=4, estimator_params=params)
    for _ in range(30):  # past two multi-start checkpoints
        theta = learner.suggest()
        learner.observe(theta, truth.chain.forward(theta) + 0.01 * rng.standard_normal(3))
    learner.save(tmp_path / "model.yaml")
    again = Learner.load(tmp_path / "model.yaml")
    for _ in range(30):  # past the third checkpoint: its random starts come from the restored stream
        y_noise = 0.01 * rng.standard_normal(3)
        a, b = learner.suggest(), again.suggest()
        assert np.array_equal(a, b)
        learner.observe(a, truth.chain.forward(a) + y_noise)
        again.observe(b, truth.chain.forward(b) + y_noise)
    assert learner.estimator_.n_resolves_ == again.estimator_.n_resolves_ == n_resolves
    assert np.array_equal(learner.robot.chain.params(), again.robot.chain.params())
    assert np.array_equal(learner.covariance, again.covariance)
    assert learner.estimator_.measurement_var_m2 == again.estimator_.measurement_var_m2


def test_auto_noise_is_refused_by_an_estimator_that_cannot_estimate_it(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    res = subprocess.run([str(Path(sys.executable).with_name("bodyschema-run")), "estimator=rls",
                          "noise.measurement_var_m2=auto", "noise.sensor_var_m2=1e-4", f"hydra.run.dir={tmp_path}"],
                         capture_output=True, text=True, check=False)  # fmt: skip
    assert res.returncode == 2
    assert res.stderr.strip().startswith("bodyschema-run: error: noise.measurement_var_m2=auto needs an estimator")


@pytest.mark.parametrize("key, value, rule", [("decay_obs", 0.0, "> 0"), ("nis_alpha", 1.5, "in \\(0, 1\\)"),
                                              ("noise_window_obs", 0.5, ">= 1"), ("min_noise_sd_m", 0.0, "> 0"),
                                              ("posterior_track", "yes", "true or false"),
                                              ("polish_spacing_obs", 0, "a positive integer"),
                                              ("resolve_again_move", 0.0, "> 0 \\(or null\\)"),
                                              ("polish_restarts_filter", "yes", "true or false"),
                                              ("resolve_again_move", "abc", "a number > 0 \\(or null\\)"),
                                              ("outlier_alpha", 0.0, "in \\(0, 1\\) \\(or null\\)"),
                                              ("outlier_alpha", 1.0, "in \\(0, 1\\) \\(or null\\)"),
                                              ("outlier_alpha", True, "in \\(0, 1\\) \\(or null\\)")])
def test_out_of_range_hyperparameters_name_the_key(key, value, rule):
    with pytest.raises(ValueError, match=rf"^estimator\.{key} must be {rule}, got {value}$"):
        RobustFilter(**{key: value})


def test_box_starts_fill_the_prior_box_on_both_sides_with_unit_axes():
    # uniform over x ± √3 sd: the half-width of a uniform error of that standard deviation
    robot = robots.load("baltazar4")
    x, sd = robot.chain.params(), np.full(robot.chain.n_params, 0.01)
    starts = box_starts(robot.chain, sd, 4000, np.random.default_rng(0))
    points = np.r_[np.concatenate([np.arange(6 * j + 3, 6 * j + 6) for j in range(4)]), np.arange(24, 27)]
    offset = (starts[:, points] - x[points]) / (math.sqrt(3.0) * 0.01)
    assert offset.min() >= -1.0 and offset.max() <= 1.0
    assert offset.min() < -0.99 and offset.max() > 0.99  # both ends reached, so no side is cut
    assert abs(offset.mean()) < 0.02 and offset.std() == pytest.approx(1 / math.sqrt(3.0), rel=0.02)
    axes = starts[:, : 24].reshape(-1, 4, 6)[:, :, :3]
    np.testing.assert_allclose(np.linalg.norm(axes, axis=2), 1.0, atol=1e-12)


def test_a_link_bent_after_many_consistent_observations_raises_the_alarm():
    """An arm that changes mid-run (a bent link, a new tool): the NIS test must fire long after the last
    re-solve, not only in the first window. (The re-solve then fits old and new data together: the
    learner keeps every observation, so a changed arm is a new run, docs/robust.md.)"""
    truth = robots.load("baltazar")
    rng = np.random.default_rng(21)
    sigma = 0.005
    prior = robots.perturb(truth.chain, rng, math.radians(1.0), 0.005)
    est = RobustFilter(resolve_at=(), polish_until_obs=0, adapt_noise=False, seed=0)
    est.start(prior, np.full(truth.chain.n_params, 0.02**2), NoiseModel(sigma**2, 0.0))
    _drive(est, truth, 200, rng, sigma)
    alarms_before = est.n_inconsistent_
    assert alarms_before <= 1  # a consistent filter: at most a rare false alarm (α per window)
    bent = truth.with_chain(robots.perturb(truth.chain, rng, math.radians(8.0), 0.04))
    _drive(est, bent, 100, rng, sigma)
    assert est.n_inconsistent_ > alarms_before and est.n_resolves_ >= 1


def test_the_iterated_update_converges_to_the_one_observation_map():
    """With `iterations` > 1 the update is Gauss–Newton on ½‖(y − h(x))/σ‖² + ½‖(x − x0)/sd‖² (Bell & Cathey
    1993): from a prior 10° / 5 cm off, 30 iterations land on scipy's least-squares MAP of that one
    observation, and one iteration (the EKF) does not."""
    truth = robots.load("baltazar4")
    rng = np.random.default_rng(8)
    prior = robots.perturb(truth.chain, rng, math.radians(10), 0.05)
    prior_sd = np.full(truth.chain.n_params, 0.1)
    theta = truth.sample(rng)
    y = truth.chain.forward(theta)
    sigma = 0.01
    fit = map_fit(prior.params(), theta[None], y[None], sigma, prior, prior_sd, max_nfev=200, tol=1e-14)

    def one_update(iterations):
        est = RobustFilter(resolve_at=(), polish_until_obs=0, adapt_noise=False, iterations=iterations, canonical=False)
        est.start(prior, prior_sd**2, NoiseModel(sigma**2, 0.0))
        return est.update(theta, y).x

    unit_axes = prior.layout.unit_axes
    # the fit reports unit axes (predictions depend only on their directions): compare the same way
    assert np.abs(unit_axes(one_update(30)) - fit.x).max() < 1e-8
    assert np.abs(unit_axes(one_update(1)) - fit.x).max() > 2e-5  # measured 6.9e-5: the EKF stops short


def test_an_alarm_before_a_re_solve_is_possible_injects_the_noise_again():
    """Inconsistent but with too few observations to re-solve: the stabilising noise restarts (its clock
    goes back to 0) and the window is cleared, no re-solve."""
    truth = robots.load("baltazar4")
    rng = np.random.default_rng(9)
    prior = robots.perturb(truth.chain, rng, math.radians(20), 0.1)
    est = RobustFilter(nis_window_obs=4, resolve_at=(), polish_until_obs=0, adapt_noise=False)
    est.start(prior, np.full(truth.chain.n_params, 1e-6), NoiseModel(1e-6, 1e-4))  # overconfident prior
    assert est.min_resolve_obs_ == math.ceil(2 * 19 / 3) == 13
    _drive(est, truth, 8, rng, 1e-3)
    assert est.n_inconsistent_ >= 1 and est.n_resolves_ == 0
    assert est.clock_ < 8 and len(est.nis_) < 4


def test_the_stabilising_noise_is_the_decayed_nugget_on_the_observable_directions():
    # P + q0 (t0 / (t0 + t))² U Uᵀ, t the updates since the last (re)start: exactly, and nothing when q0 = 0
    robot = robots.load("baltazar4")
    est = RobustFilter(decay_obs=20.0).start(robot.chain, np.full(robot.chain.n_params, 1e-4), NoiseModel(1e-4, 0.005))
    est.clock_ = 30.0
    P = np.eye(robot.chain.n_params) * 1e-6
    U = est.chain_.observable_basis()
    np.testing.assert_allclose(est.add_state_noise(P.copy()), P + 0.005 * (20.0 / 50.0) ** 2 * (U @ U.T), rtol=0,
                               atol=1e-15)  # fmt: skip
    quiet = RobustFilter().start(robot.chain, np.full(robot.chain.n_params, 1e-4), NoiseModel(1e-4, 0.0))
    np.testing.assert_array_equal(quiet.add_state_noise(P.copy()), P)


@pytest.mark.parametrize("fractions", [(None, None), (1.0, 0.1), (0.0, 0.0)])
def test_after_a_re_solve_the_noise_restarts_from_what_the_posterior_justifies(fractions):
    # resolve_noise_fraction / polish_noise_fraction f: σ_Q² after a re-solve of m observations is at most
    # f · tr(Uᵀ P U) / (r m) (P the re-solve's posterior), never more than the decay clock's q0 (t0/(t0+m))²;
    # None keeps the clock (the default); f = 0 switches the noise off until an alarm restarts it
    resolve_f, polish_f = fractions
    truth = robots.load("baltazar4")
    rng = np.random.default_rng(12)
    prior = robots.perturb(truth.chain, rng, 0.1, 0.03)
    est = RobustFilter(resolve_noise_fraction=resolve_f, polish_noise_fraction=polish_f).start(
        prior, robots.prior_variance(4, 0.1, 0.03, "uniform"), NoiseModel(1e-6, 0.005))
    for m, multistart in ((13, True), (64, False)):  # the first checkpoint (multi-start) and a doubling (polish)
        _drive(est, truth, m - len(est.ys_), rng, 1e-3)
        assert est.last_resolve_obs_ == m
        U = est.chain_.observable_basis()
        justified = (resolve_f if multistart else polish_f)
        clock_q = 0.005 * (20.0 / (20.0 + m)) ** 2
        q = est.state_noise_var()
        if justified is None:
            assert q == pytest.approx(clock_q, rel=1e-12)
        else:
            cap = justified * np.trace(U.T @ est.P @ U) / (U.shape[1] * m)
            assert q == pytest.approx(min(clock_q, cap), rel=1e-9, abs=0.0)
            if justified > 0:
                assert q < 0.5 * clock_q  # the posterior justifies far less than the clock would inject


def _real_setting(seed, **kwargs):
    """baltazar4 in the paper's real-robot setting (45° and 0.4 m off, σ_Q² = 0.005, a 3 cm sensor)."""
    truth = robots.load("baltazar4")
    rng = np.random.default_rng(seed)
    prior = robots.perturb(truth.chain, rng, math.radians(45), 0.4, "exact")
    var = robots.prior_variance(4, math.radians(45), 0.4, "exact")
    return truth, rng, RobustFilter(seed=seed, **kwargs).start(prior, var, NoiseModel(1e-2, 5e-3, 9e-4))


@pytest.mark.parametrize("seed", [5, 6, 7])
def test_the_posterior_track_is_the_map_of_all_data_where_the_noisy_filter_is_not(seed):
    # posterior_track: at a re-solve the track is the MAP fit (to rounding), the next update is the EKF update
    # without stabilising noise; 44 updates after the re-solve at 256 observations it is still the MAP of all 300 (whitened by the MAP's posterior on the observable
    # directions: measured 0.49-1.99), where the filter, with its stabilising noise, has moved 11-16 away
    truth, rng, est = _real_setting(seed, posterior_track=True)
    thetas, ys = [], []
    for m in range(1, 301):
        theta = truth.sample(rng)
        y = truth.chain.forward(theta) + 0.03 * rng.standard_normal(3)
        if m == 257:  # the update after a polish: the EKF update of the track with the filter's R, no noise
            y_pred, H = forward_and_jacobian(est.chain, theta)
            x_one, P_one, *_ = rls_update(est.chain.params(), est.covariance, y, y_pred, H, est.R)
        est.update(theta, y)
        if m == 257:
            one = est.chain_.with_params(x_one).canonical(est.reference_)
            np.testing.assert_allclose(est.chain.params(), one.params(), rtol=0, atol=1e-12)
            np.testing.assert_allclose(est.covariance, P_one, rtol=1e-9, atol=1e-18)
        thetas.append(theta)
        ys.append(y)
        if m == 12:
            assert est.chain is est.chain_ and est.planning is est  # no re-solve yet: no track
        if m in (128, 256):  # a polish
            np.testing.assert_allclose(est.chain.params(), est.chain_.params(), rtol=0, atol=1e-15)
            np.testing.assert_array_equal(est.covariance, est.P)
    assert est.last_resolve_obs_ == 256
    fit = map_fit(est.chain.params(), np.array(thetas), np.array(ys), est._sigma(), est.prior_, est.prior_sd_, 100)
    best = est.chain_.with_params(fit.x).canonical(est.reference_)
    U = best.observable_basis()
    inverse = np.linalg.inv(U.T @ fit.P @ U)

    def whitened(chain):
        return mahalanobis(U.T @ chain.params(), U.T @ best.params(), inverse)

    assert whitened(est.chain) < 3.0
    assert whitened(est.chain_) > 8.0
    # what a selector plans with is the filter's own estimate and covariance, noise and all
    view = est.planning
    assert view.chain is est.chain_ and view.covariance is est.P and view.measurement_cov is est.R
    assert view.n_learned == est.n_learned == 300
    assert not np.array_equal(est.covariance, est.P)


def test_learner_save_and_load_continue_exactly_with_the_posterior_track(tmp_path):
    truth = robots.load("baltazar4")
    prior = truth.with_chain(robots.perturb(truth.chain, np.random.default_rng(2), 0.3, 0.1))
    rng = np.random.default_rng(3)
    learner = Learner(prior, estimator="robust", selector="direct", noise_var_m2=1e-4, seed=4,
                      estimator_params={"posterior_track": True})  # fmt: skip
    for _ in range(30):
        theta = learner.suggest()
        learner.observe(theta, truth.chain.forward(theta) + 0.01 * rng.standard_normal(3))
    assert learner.estimator_.track_chain_ is not None
    # the Learner suggests what its selector proposes for the filter (planning), not for the track
    rngs = [copy.deepcopy(learner.rng_) for _ in range(2)]
    for_filter = learner.selector_.propose(learner.estimator_.planning, learner.robot, rngs[0])
    for_track = learner.selector_.propose(learner.estimator_, learner.robot, rngs[1])
    assert not np.array_equal(for_filter, for_track)  # 8e-6 rad apart here: the track is near the filter
    probe = copy.deepcopy(learner)
    np.testing.assert_array_equal(probe.suggest(), for_filter)
    learner.save(tmp_path / "model.yaml")
    again = Learner.load(tmp_path / "model.yaml")
    for _ in range(30):
        y_noise = 0.01 * rng.standard_normal(3)
        a, b = learner.suggest(), again.suggest()
        assert np.array_equal(a, b)
        learner.observe(a, truth.chain.forward(a) + y_noise)
        again.observe(b, truth.chain.forward(b) + y_noise)
    assert np.array_equal(learner.robot.chain.params(), again.robot.chain.params())
    assert np.array_equal(learner.covariance, again.covariance)
    assert np.array_equal(learner.estimator_.P, again.estimator_.P)


@pytest.mark.parametrize("batch_size", [1, 3])
def test_selectors_plan_with_the_filter_and_report_the_track(batch_size):
    # a selector's plan (a batch too) is what it proposes for the filter's estimate and noisy covariance
    # (est.planning), not for the reported posterior track, whose far smaller covariance moves DIRECT-L elsewhere
    from bodyschema.selectors.direct import DirectSelector

    truth, rng, est = _real_setting(6)
    for _ in range(70):
        theta = truth.sample(rng)
        est.update(theta, truth.chain.forward(theta) + 0.03 * rng.standard_normal(3))
    U = est.chain_.observable_basis()
    observable = [np.trace(U.T @ P @ U) for P in (est.P, est.track_P_)]
    assert est.track_chain_ is not None and observable[0] > 1.3 * observable[1]  # measured 1.50, 6 after 64
    selector = DirectSelector(max_evals=200)
    selector.batch_size = batch_size
    robot = truth.with_chain(est.chain_)

    def planned(estimator):
        return np.array(selector.plan(estimator, robot, np.random.default_rng(9)))

    np.testing.assert_array_equal(planned(est), planned(est.planning))
    track = PlanningView(est.chain, est.covariance, est.R, est.n_learned)
    assert np.abs(planned(est) - planned(track)).max() > 0.1  # rad: another configuration


def test_the_runner_chooses_recorded_rows_with_the_filter_and_reports_the_track(tmp_path, monkeypatch):
    # on a recorded data set (world=dataset) the pool selector is handed est.planning: the filter's own
    # estimate and noisy covariance, while the run's metrics come from the posterior track
    from hydra import compose, initialize_config_module

    from bodyschema.config import RunConfig
    from bodyschema.datasets import write_dataset
    from bodyschema.runner import run
    from bodyschema.selectors.pool import PoolSelector

    data = tmp_path / "data.csv"
    write_dataset(data, robots.load("baltazar4"), NoiseModel(9e-4), 60, np.random.default_rng(11))
    filters, seen = [], []
    update, choose = RobustFilter.update, PoolSelector.choose

    def spy_update(self, theta, y):
        filters.append(self)
        return update(self, theta, y)

    def spy_choose(self, estimator, robot, candidates, rng):
        if filters:  # what it was handed, against the estimator's filter and track at that moment
            est = filters[-1]
            seen.append((type(estimator), estimator.chain, estimator.covariance, est.chain_, est.P, est.covariance))
        return choose(self, estimator, robot, candidates, rng)

    monkeypatch.setattr(RobustFilter, "update", spy_update)
    monkeypatch.setattr(PoolSelector, "choose", spy_choose)
    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
        cfg = RunConfig.from_dictconfig(compose("config", [
            "robot=baltazar4", "world=dataset", f"world.path={data}", "estimator=robust", "selector=pool",
            "noise=real", "steps=40", "eval_every=10", "n_heldout=30", "seed=5",
            "progress=false"]))  # fmt: skip
    run(cfg, tmp_path / "run")
    assert len(seen) == 39 and len({id(f) for f in filters}) == 1
    # handed the filter's estimate and covariance at every row, before the first re-solve and after it
    assert all(chain is chain_ and cov is P for _, chain, cov, chain_, P, _ in seen)
    # after the first re-solve the track and the filter part, and the selector is not handed the track
    parted = [(kind, cov, reported) for kind, _, cov, _, _, reported in seen if reported is not cov]
    assert all(kind is PlanningView for kind, _, _ in parted)
    # equal right after each of the two re-solves (at 13 and 26 rows), then the filter's stabilising noise
    # widens it: the selector saw a covariance 9e-4 to 0.016 (max entry) wider than the reported one
    parting = np.array([np.abs(cov - reported).max() for _, cov, reported in parted])
    assert len(parted) == 27 and np.count_nonzero(parting == 0.0) == 2
    assert np.sort(parting)[2] > 5e-4


@pytest.mark.parametrize("spacing, polished", [(None, [64, 128]), (32, [64, 96, 128, 160]), (48, [64, 96, 144])])
def test_polishes_come_at_the_doublings_and_then_at_most_polish_spacing_obs_apart(monkeypatch, spacing, polished):
    # baltazar4: multi-start re-solves at 13, 26 and 51 observations; polishes after them at the doublings,
    # and with polish_spacing_obs K at the doublings up to 2 K, then at every multiple of K (48: 64, then 96, 144)
    est = RobustFilter(polish_spacing_obs=spacing)
    assert [m for m in range(1, 2049) if est.polishes_at(m)][:3] == [1, 2, 4]
    # 512: a 2000-observation run polishes once more than the doublings (the default), at 1536
    assert [m for m in range(600, 2049) if RobustFilter(polish_spacing_obs=512).polishes_at(m)] == [1024, 1536, 2048]
    assert [m for m in range(600, 2049) if RobustFilter().polishes_at(m)] == [1024, 2048]
    truth, rng = robots.load("baltazar4"), np.random.default_rng(8)
    prior = robots.perturb(truth.chain, rng, 0.2, 0.05)
    est.start(prior, robots.prior_variance(4, 0.2, 0.05, "uniform"), NoiseModel(1e-4))
    calls, resolve = [], RobustFilter.resolve

    def spy(self, multistart):
        calls.append((self.n_learned, multistart))
        return resolve(self, multistart=multistart)

    monkeypatch.setattr(RobustFilter, "resolve", spy)
    _drive(est, truth, 170, rng, 0.01)
    assert calls == [(13, True), (26, True), (51, True)] + [(m, False) for m in polished]


_RESOLVE = RobustFilter.resolve  # unpatched: each run below spies on it afresh


def _early_resolves(monkeypatch, noise_sd_m, error_rad, error_m, **params):
    """A baltazar4 run of 60 observations: [(observations, the re-solve's move)] of its multi-start
    re-solves, with the move recomputed from the estimates before and after and the new posterior."""
    truth, rng = robots.load("baltazar4"), np.random.default_rng(4)
    prior = robots.perturb(truth.chain, rng, error_rad, error_m, "exact")
    est = RobustFilter(seed=0, **params).start(prior, robots.prior_variance(4, error_rad, error_m, "exact"),
                                                NoiseModel(noise_sd_m**2, 5e-3 if noise_sd_m > 0.01 else 1e-8))  # fmt: skip
    seen = []

    def spy(self, multistart):
        before = self.x.copy()
        _RESOLVE(self, multistart=multistart)
        if multistart:
            U = self.chain_.observable_basis()
            step = np.linalg.lstsq(U, self.x - before, rcond=None)[0]  # coordinates on the observable directions
            seen.append((self.n_learned, float(step @ np.linalg.solve(U.T @ self.P @ U, step)) / U.shape[1],
                         self.last_resolve_move_))  # fmt: skip
        return self

    monkeypatch.setattr(RobustFilter, "resolve", spy)
    _drive(est, truth, 60, rng, noise_sd_m)
    return est, seen


def test_a_re_solve_that_moved_the_filter_far_brings_the_next_one_forward(monkeypatch):
    # fig5_real's regime (3 cm noise, 45 deg and 0.4 m off): the filter lags the MAP of its own data, the
    # re-solves move it by 1-10 posterior sd per direction, and each large move brings a re-solve forward
    # to the next multiple of 19/3 observations (13, 19, 26, 32, ...); resolve_at's 13, 26, 51 always come
    est, seen = _early_resolves(monkeypatch, 0.03, math.radians(45), 0.4, resolve_again_move=1.0)
    at = [m for m, _, _ in seen]
    assert {13, 26, 51} <= set(at) and len(at) >= 5
    for (m, recomputed, move), nxt in zip(seen, at[1:] + [None]):
        assert move == pytest.approx(recomputed, rel=1e-9)
        grid = [g for g in (19, 26, 32, 38, 45, 51) if g > m]
        # the next re-solve: the next multiple of r/d after a large move, else the next resolve_at checkpoint
        assert nxt == (grid[0] if move > 1.0 else next(g for g in (26, 51) if g > m)) if grid else nxt is None
    moves = np.array([move for _, _, move in seen])
    assert moves.max() > 3.0 and np.count_nonzero(moves > 1.0) >= 5  # measured: 1.4 to 9.0, all seven above 1
    # thresholds at the two ends: never again (resolve_at alone) and always (every multiple of r/d)
    _, never = _early_resolves(monkeypatch, 0.03, math.radians(45), 0.4, resolve_again_move=1e9)
    assert [m for m, _, _ in never] == [13, 26, 51]
    always, every = _early_resolves(monkeypatch, 0.03, math.radians(45), 0.4, resolve_again_move=1e-12)
    dense, grid = _early_resolves(monkeypatch, 0.03, math.radians(45), 0.4, resolve_at=(2, 3, 4, 5, 6, 7, 8))
    assert [m for m, _, _ in every] == [m for m, _, _ in grid] == [13, 19, 26, 32, 38, 45, 51]
    assert np.array_equal(always.x, dense.x) and np.array_equal(always.P, dense.P)  # the same run


def test_in_simulation_the_re_solves_barely_move_the_filter_and_come_only_at_resolve_at(monkeypatch):
    # 1 mm noise and a prior 5 deg / 2 cm off: the EKF sits on the MAP of its data between re-solves
    est, seen = _early_resolves(monkeypatch, 0.001, math.radians(5), 0.02, resolve_again_move=1.0)
    assert [m for m, _, _ in seen] == [13, 26, 51]
    assert max(move for _, _, move in seen) < 1.0  # measured: 0.87 at 13 observations, then 0.02 and 0.06
    assert est.extra_resolve_obs_ == 0


@pytest.mark.parametrize("restarts_filter", [True, False])
def test_a_track_only_polish_moves_the_track_to_the_map_and_leaves_the_filter(monkeypatch, restarts_filter):
    truth, rng = robots.load("baltazar4"), np.random.default_rng(6)
    prior = robots.perturb(truth.chain, rng, math.radians(20), 0.1, "exact")
    est = RobustFilter(seed=0, polish_restarts_filter=restarts_filter).start(
        prior, robots.prior_variance(4, math.radians(20), 0.1, "exact"), NoiseModel(4e-4, 5e-3))  # fmt: skip
    _drive(est, truth, 63, rng, 0.02)
    before = copy.deepcopy(est)
    _drive(est, truth, 1, rng, 0.02)  # the 64th observation: a polish (the first doubling after 51)
    assert est.n_resolves_ == before.n_resolves_ + 1
    # the MAP of the 64 rows from the track, with the learner's R before the polish and its prior
    step = copy.deepcopy(before)
    step.polish_until_obs = 0
    step.update(est.thetas_[-1], est.ys_[-1])  # the same update without the polish
    assert step.n_resolves_ == before.n_resolves_
    fit = map_fit(step.track_chain_.params(), np.array(est.thetas_), np.array(est.ys_), step._sigma(), step.prior_,
                  step.prior_sd_, step.polish_max_nfev)  # fmt: skip
    if restarts_filter:  # both restart: at a refit with the R of the fit's residuals, so near the MAP, not at it
        assert not np.array_equal(est.x, step.x) and np.allclose(est.track_chain_.params(), est.x, atol=1e-9)
        assert 1e-4 < np.abs(est.x - fit.x).max() < 5e-3  # measured 1.7e-3
        assert est.nis_ == [] and len(step.nis_) > 0 and est.last_resolve_obs_ == 64  # its test window restarts
    else:  # the filter, its covariance, noise clock, R and consistency window exactly as without the polish
        assert np.array_equal(est.x, step.x) and np.array_equal(est.P, step.P) and np.array_equal(est.R, step.R)
        assert est.clock_ == step.clock_ and est.nis_ == step.nis_ and est.last_resolve_obs_ == step.last_resolve_obs_
        settled, _ = est.settled(fit.x, fit.P)
        np.testing.assert_allclose(est.track_chain_.params(), settled.params(), atol=1e-6)  # measured 7e-8
        assert np.abs(est.track_chain_.params() - step.track_chain_.params()).max() > 1e-6  # it did move


def _servoing_humanoid_state(seed: int, *extra: str):
    from hydra import compose, initialize_config_module

    from bodyschema.assembly import fresh_state
    from bodyschema.config import RunConfig

    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
        cfg = RunConfig.from_dictconfig(compose("config", [
            "robot=baltazar_humanoid", "sensor=head_stereo", "head=servo", "selector=random", "n_heldout=20",
            f"seed={seed}", "progress=false", *extra]))  # fmt: skip
    return cfg, fresh_state(cfg, cfg.noise.model())


@pytest.mark.parametrize("seed", [0, 1])
def test_the_rank_of_a_servoing_head_is_measured_where_the_robot_observes(seed):
    # robot=baltazar_humanoid sensor=head_stereo head=servo: the head's 55 reduced coordinates less the base
    # frame (6) and the global scale (1) that cameras on the body cannot see (as setup=humanoid: 48). The
    # generic configurations of the sensor (uniform in ±π, no servo) show the hand to the cameras with seed 0
    # in none (rank 0: every re-solve at observation 1), with seed 1 in enough; the robot's own (its joint
    # box, the head servoed) in both.
    _, state = _servoing_humanoid_state(seed)
    est, robot = state.estimator, state.learner_robot
    assert robot.chain.layout.reduced_size == 55 and est.rank_ == 55 - 7
    assert est.sensor.identifiable_rank(robot.chain) == (0 if seed == 0 else 48)
    d = est.sensor.dim
    assert est.checkpoints_ == [math.ceil(c * 48 / d) for c in (2, 4, 8)]


def test_an_estimator_given_no_configuration_that_sees_a_marker_still_re_solves():
    # rank 0 (the sensor's generic configurations, seed 0 above): every re-solve checkpoint is observation 1.
    # The move test after that re-solve divided by the rank (ZeroDivisionError); it schedules nothing extra.
    _, state = _servoing_humanoid_state(0, "estimator.resolve_again_move=1.0")
    est, robot, world = state.estimator, state.learner_robot, state.world
    est.start(robot.chain, state.prior_var, est.noise_, robot.sensor)
    assert est.rank_ == 0 and est.checkpoints_ == [1]
    rng = np.random.default_rng(3)
    for q in robot.sample_completed(rng, robot.chain, 6):
        est.update(*world.measure(q))
    # re-solves: the multi-start one at observation 1, then the polishes at the doublings 2 and 4
    assert len(est.thetas_) == 6 and est.n_resolves_ == 3 and est.extra_resolve_obs_ == 0


def _glitchy_log(n_obs: int, glitch_rows: np.ndarray, glitch_m: float, seed: int):
    """baltazar 2° / 1 cm off its prior, measured by a 1 mm tracker whose rows ``glitch_rows`` are off by
    ``glitch_m`` in a random direction (a tracker glitch): truth, prior, prior variance, thetas, ys."""
    truth = robots.load("baltazar")
    rng = np.random.default_rng(seed)
    prior = robots.perturb(truth.chain, rng, math.radians(2), 0.01)
    thetas = truth.sample(rng, n_obs)
    ys = truth.chain.forward(thetas) + 1e-3 * rng.standard_normal((n_obs, 3))
    away = rng.standard_normal((len(glitch_rows), 3))
    ys[glitch_rows] += glitch_m * away / np.linalg.norm(away, axis=1, keepdims=True)
    return truth, prior, robots.prior_variance(6, math.radians(2), 0.01, "uniform"), thetas, ys


def _learn(prior, var, thetas, ys, **params):
    est = RobustFilter(seed=0, **params).start(prior, var, NoiseModel(1e-4, 1e-8))
    for theta, y in zip(thetas, ys):
        est.update(theta, y)
    return est


def _prediction_error_m(truth, chain):
    theta = truth.sample(np.random.default_rng(99), 2000)
    return float(np.linalg.norm(chain.forward(theta) - truth.chain.forward(theta), axis=1).mean())


@pytest.mark.parametrize("seed", [1, 2])
def test_gross_outliers_are_left_out_and_the_model_is_the_one_without_them(seed):
    """Six 5 cm glitches among 300 rows of a 1 mm tracker: the last re-solve (the polish at 256) leaves out
    the five before it, the test at the end finds all six and no other row, and the learned model is as
    good as from the clean rows; without the tests the glitches cost it four-fold."""
    glitches = np.array([40, 77, 130, 181, 222, 290])
    truth, prior, var, thetas, ys = _glitchy_log(300, glitches, 0.05, seed)
    clean = ys.copy()
    clean[glitches] = truth.chain.forward(thetas[glitches])  # the same rows, measured right (noise-free)
    with_test, without_test, clean_run = _learn(prior, var, thetas, ys), \
        _learn(prior, var, thetas, ys, outlier_alpha=None), _learn(prior, var, thetas, clean)  # fmt: skip
    left_out = np.flatnonzero(np.isnan(with_test.without_outliers(with_test.x, thetas, ys)[0][:, 0]))
    assert with_test.last_resolve_obs_ == 256 and with_test.n_outliers_ == 5
    assert left_out.tolist() == glitches.tolist()
    assert 1 <= with_test.n_gross_ <= 6  # measured 3: the filter skips those that come while its window holds
    assert without_test.n_outliers_ == 0 and without_test.n_gross_ == 0
    err, err_off, err_clean = (_prediction_error_m(truth, e.chain) for e in (with_test, without_test, clean_run))
    # measured (seeds 1, 2): 0.278 / 0.288 mm with the tests, 0.275 / 0.285 clean, 1.19 / 1.25 without
    assert err == pytest.approx(err_clean, rel=0.1)
    assert err_off > 3 * err_clean
    # R comes to the tracker's (1 mm)² only with the glitches left out (measured 0.89 / 0.99 against 15.5 / 15.4)
    assert with_test.measurement_var_m2 == pytest.approx(1e-6, rel=0.25)
    assert without_test.measurement_var_m2 > 8e-6
    report, warnings = with_test.report()
    assert report["outliers"] == {"left_out_by_last_resolve": 5, "skipped_by_filter": with_test.n_gross_, "alpha": 1e-9}
    assert any(w.startswith("5 of the 256 marker measurements of the last re-solve are gross outliers") for w in warnings)


def test_with_gaussian_noise_the_outlier_tests_never_fire_even_while_the_filter_is_lost():
    """The paper's real setting (45° / 0.4 m off: the filter is inconsistent for its first dozens of
    observations): with and without the outlier tests, the same bytes."""
    runs = []
    for alpha in (1e-9, None):
        truth, rng, est = _real_setting(4, outlier_alpha=alpha)
        runs.append(_drive(est, truth, 260, rng, 0.03))
    assert runs[0].n_rejected_ == runs[0].n_gross_ == runs[0].n_outliers_ == 0
    assert runs[0].n_resolves_ == runs[1].n_resolves_ >= 4
    assert np.array_equal(runs[0].x, runs[1].x) and np.array_equal(runs[0].P, runs[1].P)
    assert runs[0].report()[1] == runs[1].report()[1]


@pytest.mark.parametrize("n_bad, left_out", [(12, 12), (45, 0)])
def test_a_misfit_is_not_taken_for_outliers(n_bad, left_out):
    """Up to a tenth of the rows can be outliers; when more would go (here 45 of 300, 15 %: a wrong model
    for them), the re-solve keeps them all, for the consistency test and the noise estimate to see."""
    bad = np.arange(0, 300, 300 // n_bad)[:n_bad]
    truth, prior, var, thetas, ys = _glitchy_log(300, bad, 0.05, 3)
    est = _learn(prior, var, thetas[:0], ys[:0])
    kept, n = est.without_outliers(truth.chain.params(), thetas, ys)
    assert n == left_out
    assert np.isnan(kept).any(axis=1).sum() == left_out
    assert np.array_equal(np.isnan(kept[:, 0]), np.isin(np.arange(300), bad) if left_out else np.zeros(300, bool))


def test_the_re_solve_leaves_out_a_marker_past_the_chi2_quantile_of_its_entries_times_the_robust_scale():
    """Residuals built to the threshold: 298 markers with ‖e‖² = 1 mm², one at 0.98 and one at 1.02 × the
    threshold s · χ²⁻¹(1 − α; 3), s = median ‖e‖² / χ²⁻¹(½; 3) / (1 − r / 3m) with r = 27 and m = 300."""
    truth, prior, var, thetas, _ = _glitchy_log(300, np.array([], dtype=int), 0.0, 4)
    est = _learn(prior, var, thetas[:0], np.zeros((0, 3)))
    rng = np.random.default_rng(5)
    away = rng.standard_normal((300, 3))
    away /= np.linalg.norm(away, axis=1, keepdims=True)
    scale = 1e-6 / chi2_quantile(0.5, 3) / (1.0 - 27 / 900)
    threshold = scale * chi2_quantile(1.0 - 1e-9, 3)
    sq = np.full(300, 1e-6)
    sq[[10, 20]] = [0.98 * threshold, 1.02 * threshold]
    ys = truth.chain.forward(thetas) + away * np.sqrt(sq)[:, None]
    kept, n = est.without_outliers(truth.chain.params(), thetas, ys)
    assert n == 1 and np.flatnonzero(np.isnan(kept[:, 0])).tolist() == [20]
    assert np.array_equal(kept[~np.isnan(kept[:, 0])], np.delete(ys, 20, axis=0))
