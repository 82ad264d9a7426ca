"""Baselines and better estimators: Hersch, SGD, batch MAP/LM and UKF against independent truth."""

import math

import numpy as np
import pandas as pd
import pytest
from hydra import compose, initialize_config_module

from bodyschema import metrics, robots
from bodyschema.body.kinematics import canonicalize
from bodyschema.config import ConfigError, RunConfig
from bodyschema.estimators.batch import BatchMAP
from bodyschema.estimators.hersch import Hersch, chain_from_links, links_from_chain
from bodyschema.estimators.rls import RLS, rls_update
from bodyschema.estimators.sgd import SGD
from bodyschema.estimators.ukf import UKF, sigma_weights, ukf_update
from bodyschema.observations import NoiseModel, SimulatedWorld
from bodyschema.runner import SUMMARY_COLUMNS, run


def _start(estimator, robot, seed, angle_deg, length_m, noise):
    rng = np.random.default_rng(seed)
    angle = math.radians(angle_deg)
    prior = robots.perturb(robot.chain, rng, angle, length_m)
    estimator.start(prior, robots.prior_variance(robot.n_joints, angle, length_m, "uniform"), noise)
    return estimator, SimulatedWorld(robot, noise, rng), rng


@pytest.mark.parametrize("name", sorted(n for n in robots.BUILTIN if not robots.load(n).is_tree))
def test_hersch_parameterisation_round_trip_and_same_kinematics(name):
    rng = np.random.default_rng(0)
    robot = robots.load(name)
    chain = robots.perturb(robot.chain, rng, 0.4, 0.2)
    axes, links = links_from_chain(chain)
    assert links.shape == (robot.n_joints + 1, 3)
    back = chain_from_links(axes, links)
    np.testing.assert_allclose(back.params(), chain.params(), rtol=0, atol=1e-15)
    thetas = robot.sample(rng, 50)
    # Hersch's nested form written out directly: ŷ = l_0 + R_0 (l_1 + R_1 (… + R_(n−1) l_n)),
    # each axis a_k expressed in the frame left by the joints before it (base frame at θ = 0).
    from bodyschema.body.kinematics import rotation_matrix

    for theta in thetas[:10]:
        y, cum = links[0].copy(), np.eye(3)
        for k in range(robot.n_joints):
            cum = cum @ rotation_matrix(axes[k], theta[k])
            y += cum @ links[k + 1]
        np.testing.assert_allclose(y, chain.forward(theta), atol=1e-12)
    np.testing.assert_allclose(back.forward(thetas), chain.forward(thetas), atol=1e-15)


def _errors(robot, est, T, Y):
    return metrics.prediction_error_m(est.chain, T, Y).mean()


def _learned_fraction(est, world, robot, rng, n):
    """The held-out prediction error after ``n`` random observations, as a fraction of the error before."""
    T = robot.sample(rng, 100)
    before = _errors(robot, est, T, robot.chain.forward(T))
    for _ in range(n):
        theta = robot.sample(rng)
        est.update(theta, world.observe(theta))
    return _errors(robot, est, T, robot.chain.forward(T)) / before


def test_hersch_converges_but_needs_more_observations_than_rls():
    robot = robots.load("baltazar")
    noise = NoiseModel(1e-10, 0.0)
    checkpoints = [0, 150, 300, 450, 600]
    curves = []
    rls_to_reach = []
    for seed in range(5):
        est, _, rng = _start(Hersch(), robot, seed, 5.0, 0.02, noise)
        T = robot.sample(rng, 200)
        Y = robot.chain.forward(T)
        curve = [_errors(robot, est, T, Y)]
        for step in range(1, checkpoints[-1] + 1):
            theta = robot.sample(rng)
            est.update(theta, robot.chain.forward(theta))
            if step in checkpoints:
                curve.append(_errors(robot, est, T, Y))
        curves.append(curve)
        rls, _, rng2 = _start(RLS(), robot, seed, 5.0, 0.02, NoiseModel(1e-10, 1e-8))
        for step in range(1, checkpoints[-1] + 1):  # noqa: B007 (step is read after the loop)
            theta = robot.sample(rng2)
            rls.update(theta, robot.chain.forward(theta))
            if _errors(robot, rls, T, Y) <= curve[-1]:
                break
        rls_to_reach.append(step)
    mean_curve = np.mean(curves, axis=0)
    assert np.all(np.diff(mean_curve) < 0), mean_curve  # falls monotonically on average
    # and as fast as Hersch's rule makes it, not merely slower than RLS: 600 samples take the mean error
    # to 0.231 of its start here (per seed: 0.18–0.37 of each one's start), one step per sample to 0.285
    ratio = np.mean([c[-1] / c[0] for c in curves])
    assert 0.20 < ratio < 0.26, ratio
    # RLS reaches Hersch's 600-sample error in far fewer observations
    assert max(rls_to_reach) * 4 <= checkpoints[-1], rls_to_reach


def test_sgd_learns_and_renormalises_axes():
    robot = robots.load("baltazar4")
    est, world, rng = _start(SGD(learning_rate=0.5), robot, 0, 10.0, 0.05, NoiseModel(1e-6))
    assert _learned_fraction(est, world, robot, rng, 300) < 0.5
    np.testing.assert_allclose(np.linalg.norm(est.chain.axes, axis=1), 1.0)
    with pytest.raises(ValueError, match="learning_rate"):
        SGD(learning_rate=0)


def test_batch_recovers_true_parameters_from_noise_free_data():
    robot = robots.load("baltazar")
    est, _, rng = _start(BatchMAP(refit_every=200), robot, 1, 5.0, 0.02, NoiseModel(1e-10))
    for _ in range(200):
        theta = robot.sample(rng)
        est.update(theta, robot.chain.forward(theta))
    assert est.n_fits_ == 1
    np.testing.assert_allclose(canonicalize(est.chain).params(), canonicalize(robot.chain).params(), atol=1e-6)


def test_batch_residual_is_at_most_the_rls_residual_on_the_same_data():
    robot = robots.load("baltazar")
    noise = NoiseModel(1e-4, 1e-8)
    batch, world, rng = _start(BatchMAP(refit_every=100), robot, 2, 20.0, 0.1, noise)
    rls, _, _ = _start(RLS(), robot, 2, 20.0, 0.1, noise)
    for _ in range(300):
        theta = robot.sample(rng)
        y = world.observe(theta)
        batch.update(theta, y)
        rls.update(theta, y)
    thetas, ys = np.array(batch.thetas_), np.array(batch.ys_)
    ssr_batch = np.sum((ys - batch.chain.forward(thetas)) ** 2)
    ssr_rls = np.sum((ys - rls.chain.forward(thetas)) ** 2)
    assert ssr_batch <= ssr_rls
    # the Gauss-Newton covariance is a proper covariance
    assert np.linalg.eigvalsh(batch.covariance).min() > 0


def test_ukf_on_linear_model_equals_kalman_filter():
    rng = np.random.default_rng(3)
    p = 6
    H = rng.normal(size=(3, p))
    A = rng.normal(size=(p, p))
    P = A @ A.T + np.eye(p)
    x = rng.normal(size=p)
    R = np.diag([0.1, 0.2, 0.05])
    y = rng.normal(size=3)
    for alpha, beta, kappa in ((1.0, 0.0, 0.0), (0.5, 2.0, 0.0), (1e-2, 2.0, 1.0)):
        lam, wm, wc = sigma_weights(p, alpha, beta, kappa)
        xu, Pu, *_ = ukf_update(x, P, y, lambda X: X @ H.T, R, lam, wm, wc)
        xk, Pk, *_ = rls_update(x, P, y, H @ x, H, R)
        np.testing.assert_allclose(xu, xk, atol=1e-9)
        np.testing.assert_allclose(Pu, Pk, atol=1e-9)


def test_ukf_innovation_is_the_transforms_mean_or_the_prediction_at_the_estimate():
    """h(x) = (x₀², x₀ x₁) under N(μ, P): the unscented mean is exact for quadratics, E[x₀²] = μ₀² + P₀₀ and
    E[x₀ x₁] = μ₀ μ₁ + P₀₁, whatever α; ``innovation_at=estimate`` takes y − h(μ) and keeps S and K."""
    mu, P = np.array([0.7, -1.3]), np.array([[0.09, 0.02], [0.02, 0.04]])
    y, R = np.array([0.5, -0.8]), np.eye(2) * 0.01

    def h(X):
        return np.column_stack([X[:, 0] ** 2, X[:, 0] * X[:, 1]])

    for alpha in (1e-3, 0.5, 1.0):
        weights = sigma_weights(2, alpha, 2.0, 0.0)
        *_, at_mean, S_mean, K_mean = ukf_update(mu, P, y, h, R, *weights)
        *_, at_estimate, S_est, K_est = ukf_update(mu, P, y, h, R, *weights, innovation_at="estimate")
        np.testing.assert_allclose(at_mean, y - [mu[0] ** 2 + P[0, 0], mu[0] * mu[1] + P[0, 1]], rtol=0, atol=1e-7)
        np.testing.assert_allclose(at_estimate, y - [mu[0] ** 2, mu[0] * mu[1]], rtol=0, atol=1e-12)
        np.testing.assert_allclose(S_est, S_mean, rtol=1e-12) and np.testing.assert_allclose(K_est, K_mean, rtol=1e-12)
    with pytest.raises(ValueError, match="estimator.innovation_at must be one of sigma_mean, estimate, got 'mode'"):
        UKF(innovation_at="mode")


def test_ukf_converges_on_baltazar_from_the_uniform_initial_error():
    robot = robots.load("baltazar")
    for seed in range(2):
        est, world, rng = _start(UKF(), robot, seed, 30.0, 0.15, NoiseModel(1e-4, 1e-8))
        start_err = metrics.relative_orientation_error_deg(robot.chain, est.chain)
        for _ in range(300):
            theta = robot.sample(rng)
            est.update(theta, world.observe(theta))
        assert metrics.relative_orientation_error_deg(robot.chain, est.chain) < min(3.0, 0.3 * start_err)
        assert metrics.location_error_m(robot.chain, est.chain) < 0.01
        assert np.linalg.eigvalsh(est.P).min() > 0


def _cfg(*overrides):
    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
        return RunConfig.from_dictconfig(compose(config_name="config", overrides=list(overrides)))


def test_summary_csv_holds_converged_at_computed_from_metrics(tmp_path):
    """Every summary column against metrics.csv, by brute force from the definitions (docs/model.md):
    converged at = the first evaluated step from which every later error is below the threshold;
    reached at = the first evaluated step below it; final = the last row."""
    cfg = _cfg("steps=120", "eval_every=10", "n_heldout=100", "converged.orient_err_deg=5",
               "converged.loc_err_m=0.02", "converged.pred_err_m=1e-9")  # fmt: skip
    run(cfg, tmp_path)
    m = pd.read_csv(tmp_path / "metrics.csv")
    s = pd.read_csv(tmp_path / "summary.csv", keep_default_na=False).iloc[0]
    assert tuple(s.index) == SUMMARY_COLUMNS

    def converged(column, threshold):
        for k, step in enumerate(m["step"]):
            if all(e < threshold for e in m[column].iloc[k:]):
                return step
        return ""

    def reached(column, threshold):
        return next((step for step, e in zip(m["step"], m[column]) if e < threshold), "")

    for key, column, threshold in (("orient", "orient_err_deg", 5), ("loc", "loc_err_m", 0.02), ("pred", "pred_err_m", 1e-9)):
        assert s[f"converged_at_{key}"] == converged(column, threshold), key
        assert s[f"reached_at_{key}"] == reached(column, threshold), key
    # the thresholds chosen so that both kinds of answer occur: a step, and "never" (empty)
    assert s["converged_at_orient"] != "" and s["converged_at_pred"] == "" and s["reached_at_pred"] == ""
    assert int(s["reached_at_loc"]) <= int(s["converged_at_loc"])
    for key in ("orient_err_deg", "axis_err_deg", "loc_err_m", "pred_err_m"):
        assert s[f"final_{key}"] == m[key].iloc[-1], key
    assert s["n_observed"] == 120 and s["steps"] == 120


@pytest.mark.parametrize("selector", ["direct", "pool", "bayesopt"])
def test_active_selectors_refuse_estimators_without_covariance(tmp_path, selector):
    with pytest.raises(ConfigError, match=f"selector '{selector}' needs a covariance"):
        run(_cfg("estimator=hersch", f"selector={selector}", "steps=2"), tmp_path)


@pytest.mark.parametrize("estimator", ["hersch", "sgd", "batch", "ukf"])
def test_every_estimator_runs_through_the_runner(tmp_path, estimator):
    run(_cfg(f"estimator={estimator}", "steps=20", "eval_every=10", "n_heldout=50"), tmp_path)
    m = pd.read_csv(tmp_path / "metrics.csv", keep_default_na=False)
    assert m["estimator"].eq(estimator).all() and len(m) == 3
    covariance_free = estimator in ("hersch", "sgd")
    assert (m["trace_p"] == "").all() == covariance_free
    assert (m["measurement_var_m2"] == "").all() == covariance_free  # the filters and batch report R
    if not covariance_free:  # the R they assume: noise=sim's σ_R² = 1e-4 (only the robust learner adapts it)
        assert m["measurement_var_m2"].astype(float).tolist() == [1e-4] * 3


# --- the shared filter machinery, value by value (each test named after the bug it catches) ------------


def test_repair_covariance_leaves_a_healthy_matrix_and_floors_a_broken_one():
    from bodyschema.estimators import EIGEN_FLOOR, repair_covariance

    healthy = np.array([[2.0, 0.3], [0.3, 1.0]])
    same, repaired = repair_covariance(healthy)
    assert not repaired and np.array_equal(same, healthy)
    # eigenvalues 2 and -1 along a rotated basis: the repair keeps the basis, floors -1 at 2e-12
    c, s = math.cos(0.4), math.sin(0.4)
    V = np.array([[c, -s], [s, c]])
    fixed, repaired = repair_covariance(V @ np.diag([2.0, -1.0]) @ V.T)
    assert repaired
    assert np.allclose(fixed, V @ np.diag([2.0, 2.0 * EIGEN_FLOOR]) @ V.T, rtol=0, atol=1e-13)


def test_only_the_robust_learner_estimates_the_noise():
    from bodyschema.estimators.robust import RobustFilter

    assert [e.estimates_noise for e in (RLS(), UKF(), BatchMAP(), Hersch(), SGD(), RobustFilter())] == [
        False, False, False, False, False, True]  # fmt: skip


def test_the_update_count_counts_accepted_updates_only():
    robot = robots.load("baltazar4")
    est = RLS().start(robot.chain, np.full(27, 1e-4), NoiseModel(1e-4))
    thetas = robot.sample(np.random.default_rng(0), 5)
    for theta in thetas:
        est.update(theta, robot.chain.forward(theta))
    est.update(thetas[0], np.array([np.nan, 0.0, 0.0]))  # rejected
    assert est.n_updates_ == 5 and est.n_rejected_ == 1


def test_canonical_false_keeps_the_axes_as_they_are():
    robot = robots.load("baltazar4")
    long_axes = robot.chain.__class__(2.0 * robot.chain.axes, robot.chain.points, robot.chain.marker)
    theta = robot.sample(np.random.default_rng(1))
    kept = RLS(canonical=False).start(long_axes, np.full(27, 1e-4), NoiseModel(1e-4)).update(theta, robot.chain.forward(theta))
    unit = RLS().start(long_axes, np.full(27, 1e-4), NoiseModel(1e-4)).update(theta, robot.chain.forward(theta))
    assert np.allclose(np.linalg.norm(kept.chain.axes, axis=1), 2.0, atol=1e-3)
    assert np.allclose(np.linalg.norm(unit.chain.axes, axis=1), 1.0, atol=1e-12)


def test_saved_state_is_plain_yaml_and_restores_every_kind_of_value():
    import yaml

    robot = robots.load("baltazar4")
    est = RLS().start(robot.chain, np.full(27, 1e-4), NoiseModel(1e-4))
    est.extra_ = [np.arange(3.0), np.float64(2.5), np.int64(4), "text"]
    state = est.state()
    text = yaml.safe_dump(state)  # plain data only: numpy values would make safe_dump fail
    back = RLS().start(robot.chain, np.ones(27), NoiseModel(1e-4)).restore(yaml.safe_load(text))
    assert np.array_equal(back.P, est.P) and np.array_equal(back.x, est.x)
    assert isinstance(back.extra_[0], np.ndarray) and back.extra_[0].tolist() == [0.0, 1.0, 2.0]
    assert back.extra_[1:] == [2.5, 4, "text"] and type(state["extra_"][1]) is float


def test_sigma_weights_closed_form():
    # p = 4, α = 0.5, β = 2, κ = 1: λ = 0.25·5 − 4 = −2.75; p + λ = 1.25
    lam, wm, wc = sigma_weights(4, 0.5, 2.0, 1.0)
    assert lam == pytest.approx(-2.75)
    assert wm[0] == pytest.approx(-2.2) and wm[1:] == pytest.approx([0.4] * 8)
    assert wc[0] == pytest.approx(-2.2 + 1.0 - 0.25 + 2.0) and wc[1:] == pytest.approx([0.4] * 8)
    assert wm.sum() == pytest.approx(1.0)


def test_ukf_defaults_are_the_documented_spread():
    # α = 1e-3, κ = 0: λ = α²(k + κ) − k exactly (κ = −1 would move it by 1e-6, inside a relative tolerance)
    est = UKF().start(robots.load("baltazar4").chain, np.full(27, 1e-4), NoiseModel(1e-4))
    assert est.lam_ == pytest.approx(1e-6 * 27 - 27, rel=0, abs=1e-12)
    assert (est.alpha, est.beta, est.kappa) == (1e-3, 2.0, 0.0)


def test_ukf_in_the_observable_subspace_spreads_over_its_4n_plus_3_directions():
    """sigma_space=observable: 2 (4n + 3) + 1 sigma points, λ = α²(r + κ) − r with r = 19 on baltazar4, and it
    learns; a spread with k + λ <= 0 (κ < −k) is refused."""
    robot = robots.load("baltazar4")
    est, world, rng = _start(UKF(sigma_space="observable"), robot, 2, 10.0, 0.03, NoiseModel(1e-6, 1e-10))
    assert est.lam_ == pytest.approx(1e-6 * 19 - 19, rel=0, abs=1e-12) and len(est.wm_) == 2 * 19 + 1
    assert _learned_fraction(est, world, robot, rng, 60) < 0.1
    with pytest.raises(ValueError, match="k \\+ lambda must be > 0"):
        UKF(kappa=-30.0).start(robot.chain, np.full(27, 1e-4), NoiseModel(1e-4))
    with pytest.raises(ValueError, match="sigma_space must be 'full' or 'observable', got 'half'"):
        UKF(sigma_space="half")


def test_ukf_update_in_a_subspace_equals_the_plain_update_when_h_lives_there():
    """A linear h of the first k coordinates and a block-diagonal P: the sigma points in span(U) (k of
    them, with k's weights) give exactly the plain update, which for a linear h is the Kalman update."""
    rng = np.random.default_rng(3)
    p, k, d = 6, 3, 2
    A = rng.standard_normal((k, k))
    P = np.eye(p)
    P[:k, :k] = A @ A.T + np.eye(k)
    H = np.hstack([rng.standard_normal((d, k)), np.zeros((d, p - k))])
    x, y, R = rng.standard_normal(p), rng.standard_normal(d), 0.1 * np.eye(d)
    plain = ukf_update(x, P, y, lambda X: X @ H.T, R, *sigma_weights(p, 0.5, 2.0, 0.0))
    sub = ukf_update(x, P, y, lambda X: X @ H.T, R, *sigma_weights(k, 0.5, 2.0, 0.0), np.eye(p)[:, :k])
    for a, b in zip(plain, sub):
        assert np.allclose(a, b, rtol=1e-10, atol=1e-12)


def _hersch_loss_gradient(axes, links, theta, y, h=1e-7):
    """Central-difference gradient of ½‖y − ŷ(axes, links)‖² in the raw axes (n, 3) and links (n+1, 3)."""

    def loss(axes_, links_):
        return 0.5 * float(np.sum((y - chain_from_links(axes_, links_).forward(theta)) ** 2))

    grads = []
    for base, other, first in ((axes, links, True), (links, axes, False)):
        g = np.zeros_like(base)
        for idx in np.ndindex(base.shape):
            step = np.zeros_like(base)
            step[idx] = h
            plus = loss(base + step, other) if first else loss(other, base + step)
            minus = loss(base - step, other) if first else loss(other, base - step)
            g[idx] = (plus - minus) / (2 * h)
        grads.append(g)
    return grads


def test_one_hersch_step_is_the_normalised_steepest_descent_step():
    # Hersch et al. 2008: both blocks move a fixed length along the negative loss gradient, then the
    # axes are renormalised. The gradient here is by finite differences, not the model's Jacobian.
    robot = robots.load("baltazar")
    rng = np.random.default_rng(3)
    prior = robots.perturb(robot.chain, rng, 0.1, 0.02)
    est = Hersch(step_length_m=1e-3, step_angle_rad=0.01, repeats=1).start(prior, np.ones(robot.chain.n_params), NoiseModel(1e-6))
    axes0, links0 = est.axes_.copy(), est.links_.copy()
    theta = robot.sample(rng)
    y = robot.chain.forward(theta)
    g_axes, g_links = _hersch_loss_gradient(axes0, links0, theta, y)
    est.update(theta, y)
    np.testing.assert_allclose(est.links_, links0 - 1e-3 * g_links / np.linalg.norm(g_links), atol=1e-9)
    axes = axes0 - 0.01 * g_axes / np.linalg.norm(g_axes)
    np.testing.assert_allclose(est.axes_, axes / np.linalg.norm(axes, axis=1, keepdims=True), atol=1e-8)
    assert est.n_skipped_ == 0


def test_hersch_applies_each_sample_four_times_and_skips_outliers():
    robot = robots.load("baltazar4")
    rng = np.random.default_rng(4)
    prior = robots.perturb(robot.chain, rng, 0.1, 0.02)
    theta = robot.sample(rng)
    y = robot.chain.forward(theta)
    default = Hersch().start(prior, np.ones(robot.chain.n_params), NoiseModel(1e-6)).update(theta, y)
    single = Hersch(repeats=1).start(prior, np.ones(robot.chain.n_params), NoiseModel(1e-6))
    for _ in range(4):
        single.update(theta, y)
    np.testing.assert_allclose(default.chain.params(), single.chain.params(), atol=1e-15)
    single.update(theta, y)  # a fifth step moves it further: four is not a no-op count
    assert not np.allclose(default.chain.params(), single.chain.params(), atol=1e-9)
    # a sample farther than outlier_m from the prediction is skipped and counted, once per sample
    far = y + np.array([0.0, 0.0, 0.51])
    skipping = Hersch(outlier_m=0.5).start(prior, np.ones(robot.chain.n_params), NoiseModel(1e-6))
    skipping.update(theta, far).update(theta, far)
    assert skipping.n_skipped_ == 2
    np.testing.assert_allclose(skipping.chain.params(), prior.params(), rtol=0, atol=1e-15)
    near = robot.chain.forward(theta) + np.array([0.0, 0.0, 0.3])
    assert Hersch(outlier_m=0.5).start(prior, np.ones(robot.chain.n_params), NoiseModel(1e-6)).update(theta, near).n_skipped_ == 0


@pytest.mark.parametrize("estimator", [RLS(), UKF(), BatchMAP(refit_every=10), SGD()], ids=lambda e: type(e).__name__)
def test_each_learned_axis_point_is_the_point_of_its_line_nearest_the_priors(estimator):
    """A point can slide along its axis without changing any prediction; the learners report the one
    nearest the prior's point (docs/model.md), so (p̂ − p_prior) ⟂ ŵ, and not the one nearest the origin."""
    robot = robots.load("baltazar")
    est, world, rng = _start(estimator, robot, 0, 5.0, 0.05, NoiseModel(1e-6, 1e-10))
    prior_points = est.chain.points.copy()
    for _ in range(30):
        theta = robot.sample(rng)
        est.update(theta, world.observe(theta))
    chain = est.chain
    axes = chain.axes / np.linalg.norm(chain.axes, axis=1, keepdims=True)
    assert np.abs(np.sum((chain.points - prior_points) * axes, axis=1)).max() < 1e-12
    assert np.abs(chain.points - prior_points).max() > 1e-4  # it did move
    assert np.abs(np.sum(chain.points * axes, axis=1)).max() > 1e-3  # so the origin is not the reference


def test_one_sgd_step_is_the_gradient_step_of_the_documented_rate():
    """x ← x + η Hᵀ(y − ŷ) with η = 0.5 (conf/estimator/sgd.yaml), H by central differences here; a sample
    exactly at outlier_m is used (only those above it are skipped), as in Hersch's rule."""

    robot = robots.load("baltazar4")
    rng = np.random.default_rng(6)
    prior = robots.perturb(robot.chain, rng, 0.05, 0.01)
    theta = robot.sample(rng)
    y = robot.chain.forward(theta)
    x = prior.params()
    H = np.column_stack([(prior.with_params(x + d).forward(theta) - prior.with_params(x - d).forward(theta)) / 2e-7
                         for d in np.eye(x.size) * 1e-7])  # fmt: skip
    step = SGD().start(prior, np.ones(x.size), NoiseModel(1e-6)).update(theta, y)
    expected = canonicalize(prior.with_params(x + 0.5 * H.T @ (y - prior.forward(theta))), prior.points)
    np.testing.assert_allclose(step.chain.params(), expected.params(), atol=1e-8)
    at_bound = float(np.linalg.norm(y - prior.forward(theta)))
    for est in (SGD(outlier_m=at_bound), Hersch(outlier_m=at_bound)):
        est.start(prior, np.ones(x.size), NoiseModel(1e-6)).update(theta, y)
        assert not np.allclose(est.chain.params(), prior.params(), atol=1e-12), type(est).__name__
    assert Hersch(outlier_m=at_bound).start(prior, np.ones(x.size), NoiseModel(1e-6)).update(theta, y).n_skipped_ == 0
