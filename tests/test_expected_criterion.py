"""The criterion under uncertainty (selector.posterior_samples): its mean over models of the posterior
while the posterior is wide, the point estimate's once it is narrow."""

import numpy as np
import pytest

from bodyschema import criteria, robots
from bodyschema.estimators.rls import RLS
from bodyschema.observations import NoiseModel
from bodyschema.selectors import ExpectedGain, posterior_samples, posterior_spread
from bodyschema.selectors.direct import DirectSelector


def _estimator(robot, angle, length, seed=0):
    prior = robots.perturb(robot.chain, np.random.default_rng(seed), angle, length)
    return RLS().start(prior, robots.prior_variance(robot.n_joints, angle, length, "uniform"), NoiseModel(1e-4, 0.0))


def test_samples_are_antithetic_draws_of_the_posterior():
    robot = robots.load("baltazar")
    est = _estimator(robot, 0.3, 0.1)
    draws = posterior_samples(est.chain, est.covariance, 2000, np.random.default_rng(3))
    x = np.array([c.params() for c in draws])
    mean = est.chain.params()
    point = est.chain.layout.block("marker").slice  # marker coordinates: not renormalised, Gaussian
    np.testing.assert_allclose(x[:1000, point] + x[1000:, point], np.tile(2 * mean[point], (1000, 1)), atol=1e-12)
    sd = np.sqrt(np.diag(est.covariance)[point])
    np.testing.assert_allclose(x[:, point].std(axis=0), sd, rtol=0.06)  # 2000 draws: sd to about 3 %
    assert np.allclose(np.linalg.norm(x[:, :3], axis=1), 1.0)  # every axis unit length


def test_the_expectation_is_the_point_criterion_for_a_narrow_posterior_and_differs_for_a_wide_one():
    robot = robots.load("baltazar")
    est = _estimator(robot, 0.3, 0.1)
    thetas = robot.sample_completed(np.random.default_rng(1), est.chain, 50)
    criterion = criteria.get("a_opt")
    R = est.measurement_cov
    for scale, expected_gap in ((1e-10, (0.0, 1e-6)), (1.0, (0.05, 10.0))):
        P = scale * est.covariance
        point = criterion.prepare(est.chain, P, R, robot, np.random.default_rng(0))
        models = posterior_samples(est.chain, P, 4, np.random.default_rng(2))
        expected = ExpectedGain([point] + [criterion.prepare(m, P, R, robot, np.random.default_rng(0)) for m in models])
        # independently: the mean of the five models' gains, each from its own criterion
        by_hand = np.mean([criterion.prepare(m, P, R, robot, np.random.default_rng(0)).gains(thetas)
                           for m in [est.chain, *models]], axis=0)  # fmt: skip
        np.testing.assert_allclose(expected.gains(thetas), by_hand, rtol=1e-12)
        assert expected.gain(thetas[7]) == pytest.approx(by_hand[7], rel=1e-12)
        gap = np.max(np.abs(expected.gains(thetas) / point.gains(thetas) - 1))
        assert expected_gap[0] <= gap <= expected_gap[1], (scale, gap)


def test_the_selector_averages_only_while_the_posterior_is_wide():
    robot = robots.load("baltazar")
    wide = _estimator(robot, 0.3, 0.1)
    spread = posterior_spread(wide.chain, wide.covariance, robot, np.random.default_rng(0))
    assert 0.05 < spread < 0.5  # metres: a 0.3 rad / 0.1 m prior predicts the marker to about a decimetre
    selector = DirectSelector(max_evals=100, posterior_samples=4, handover_sd=0.05)
    assert isinstance(selector.prepared(wide, robot, np.random.default_rng(0)), ExpectedGain)
    narrow = _estimator(robot, 0.003, 0.001)
    assert not isinstance(selector.prepared(narrow, robot, np.random.default_rng(0)), ExpectedGain)
    assert selector.n_expected_ == 1
    # the paper's point criterion draws nothing from the stream: its proposals are unchanged
    plain, rng_a, rng_b = DirectSelector(max_evals=100), np.random.default_rng(5), np.random.default_rng(5)
    np.testing.assert_array_equal(plain.propose(wide, robot, rng_a),
                                  DirectSelector(max_evals=100, posterior_samples=0).propose(wide, robot, rng_b))
    # ... not even to judge the posterior's width, wide as it is: the stream is where the criterion leaves it
    rng_a, rng_b = np.random.default_rng(6), np.random.default_rng(6)
    assert not isinstance(plain.prepared(wide, robot, rng_a), ExpectedGain) and plain.n_expected_ == 0
    criteria.get("a_opt").prepare(wide.chain, wide.covariance, wide.measurement_cov, robot, rng_b)
    assert rng_a.bit_generator.state == rng_b.bit_generator.state
    # and one configuration at a time unless batch_size says otherwise
    assert len(plain.plan(wide, robot, np.random.default_rng(7))) == 1


@pytest.mark.parametrize("kwargs, message", [
    ({"posterior_samples": 3}, "selector.posterior_samples must be 0 or an even positive integer"),
    ({"posterior_samples": -2}, "selector.posterior_samples must be 0 or an even positive integer"),
    ({"handover_sd": 0.0}, "selector.handover_sd must be > 0"),
])  # fmt: skip
def test_bad_settings_are_refused_by_name(kwargs, message):
    with pytest.raises(ValueError, match=message):
        DirectSelector(**kwargs)
