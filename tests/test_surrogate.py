"""The Bayesian-optimisation surrogate: the compiled EI against the closed form on the GP's own
posterior, interpolation of the data, and a marginal-likelihood fit that finds a known length scale."""

import numpy as np

from bodyschema.surrogate import GaussianProcess, expected_improvement


def test_compiled_expected_improvement_equals_the_closed_form():
    rng = np.random.default_rng(0)
    X = rng.uniform(size=(25, 3))
    y = np.sin(4 * X[:, 0]) + X[:, 1] ** 2 - X[:, 2]
    gp = GaussianProcess().fit(X, y)
    U = rng.uniform(size=(50, 3))
    mu, sigma = gp.predict(U)
    best = y.max()
    compiled = np.array([gp.expected_improvement(u, best) for u in U])
    np.testing.assert_allclose(compiled, expected_improvement(mu, sigma, best), rtol=1e-7, atol=1e-12)
    assert np.all(compiled >= 0)


def test_gp_interpolates_its_data_and_fits_a_length_scale():
    rng = np.random.default_rng(1)
    X = rng.uniform(size=(40, 2))
    y = np.sin(6 * X[:, 0])  # varies along x only
    gp = GaussianProcess().fit(X, y)
    mu, sigma = gp.predict(X)
    np.testing.assert_allclose(mu, y, atol=1e-2)
    assert np.all(sigma < 0.05)
    assert gp.length_scales_[1] > 2 * gp.length_scales_[0]  # the irrelevant input gets the longer scale
