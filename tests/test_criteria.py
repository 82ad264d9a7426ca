"""Each criterion against its definition computed from full matrices; fast path against the oracle."""

from pathlib import Path

import numpy as np
import pytest
from oracles import reference_gain

from bodyschema import criteria, robots
from bodyschema.body.kinematics import forward_and_jacobian
from bodyschema.camera import Camera
from bodyschema.estimators.rls import rls_update


def _state(name, seed):
    rng = np.random.default_rng(seed)
    robot = robots.load(name)
    chain = robots.perturb(robot.chain, rng, 0.3, 0.1)
    p = chain.n_params
    A = rng.normal(size=(p, p))
    P = A @ A.T / p + 0.01 * np.eye(p)
    return robot, chain, P, 1e-3 * np.eye(3), rng


def _posterior(chain, P, R, theta):
    y, H = forward_and_jacobian(chain, theta)
    return H, rls_update(chain.params(), P, y, y, H, R)[1]


@pytest.mark.parametrize("name", ["baltazar", "arm12"])
def test_a_opt_gain_is_trace_reduction_of_joseph_posterior(name):
    robot, chain, P, R, rng = _state(name, 0)
    prep = criteria.get("a_opt").prepare(chain, P, R, robot, rng)
    for theta in robot.sample(rng, 10):
        _, P_post = _posterior(chain, P, R, theta)
        assert prep.gain(theta) == pytest.approx(np.trace(P) - np.trace(P_post), rel=1e-9)


def test_a_opt_weighted_weights_axes_by_length_scale():
    robot, chain, P, R, rng = _state("baltazar", 1)
    prep = criteria.get("a_opt_weighted", length_scale_m=0.5).prepare(chain, P, R, robot, rng)
    w = np.tile([0.25] * 3 + [1.0] * 3, 6)
    G = np.diag(np.r_[w, 1, 1, 1])
    for theta in robot.sample(rng, 5):
        _, P_post = _posterior(chain, P, R, theta)
        assert prep.gain(theta) == pytest.approx(np.trace(G @ P) - np.trace(G @ P_post), rel=1e-9)


@pytest.mark.parametrize("name", ["baltazar", "arm12"])
def test_v_opt_is_mean_reduction_of_prediction_variance(name):
    robot, chain, P, R, rng = _state(name, 2)
    crit = criteria.get("v_opt", n_reference=30)
    prep = crit.prepare(chain, P, R, robot, rng)
    H_ref = chain.param_jacobian(crit.reference_)
    for theta in robot.sample(rng, 5):
        _, P_post = _posterior(chain, P, R, theta)
        expected = np.mean([np.trace(Hk @ P @ Hk.T) - np.trace(Hk @ P_post @ Hk.T) for Hk in H_ref])
        assert prep.gain(theta) == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("name", ["baltazar", "arm12"])
def test_d_opt_is_log_det_reduction(name):
    robot, chain, P, R, rng = _state(name, 3)
    prep = criteria.get("d_opt").prepare(chain, P, R, robot, rng)
    for theta in robot.sample(rng, 5):
        _, P_post = _posterior(chain, P, R, theta)
        expected = np.linalg.slogdet(P)[1] - np.linalg.slogdet(P_post)[1]
        assert prep.gain(theta) == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("criterion", criteria.available())
@pytest.mark.parametrize("name", ["baltazar4", "arm12"])
def test_fast_path_equals_oracle_single_and_batch(criterion, name):
    robot, chain, P, R, rng = _state(name, 4)
    prep = criteria.get(criterion).prepare(chain, P, R, robot, rng)
    thetas = robot.sample(rng, 40)
    oracle = np.array([reference_gain(chain, P, R, prep.G, t) for t in thetas])
    batch = prep.gains(thetas)
    np.testing.assert_allclose(batch, oracle, rtol=1e-9, atol=0)
    np.testing.assert_array_equal(batch, [prep.gain(t) for t in thetas])
    assert np.all(batch >= 0)
    if prep.G is not None:
        assert np.all(batch <= prep.max_gain)


def test_camera_gives_zero_gain_out_of_view():
    robot, chain, P, R, rng = _state("baltazar4", 5)
    camera = Camera([0.05, 0, 0.35], [0.3, 0, -0.6], 17.5, 0.1, 2.0)
    prep = criteria.get("a_opt").prepare(chain, P, R, robot.with_camera(camera), rng)
    thetas = robot.sample(rng, 500)
    seen = camera.visible(chain.forward(thetas))
    assert 0 < seen.sum() < 500
    gains = prep.gains(thetas)
    assert np.all(gains[~seen] == 0) and np.all(gains[seen] > 0)
    oracle = [reference_gain(chain, P, R, prep.G, t, camera) for t in thetas[:50]]
    np.testing.assert_allclose(gains[:50], oracle, rtol=1e-9)


def test_unknown_criterion_lists_the_choices():
    with pytest.raises(ValueError, match="'e_opt' is unknown; choose one of a_opt, a_opt_weighted, d_opt, v_opt"):
        criteria.get("e_opt")


def test_the_cameras_depth_range_zeroes_the_compiled_gain_beyond_it():
    """A nearly all-seeing cone (170°) cut by near_m/far_m at the 30 % and 70 % quantiles of the marker's
    distance: visible is exactly the distance band, and the compiled gain is 0 outside it, the oracle's inside."""
    robot, chain, P, R, rng = _state("baltazar4", 5)
    thetas = robot.sample(rng, 400)
    position = np.array([0.05, 0.0, 0.35])
    dist = np.linalg.norm(chain.forward(thetas) - position, axis=1)
    near, far = np.quantile(dist, [0.3, 0.7])
    camera = Camera(position, [0.3, 0, -0.6], 170.0, near, far)
    in_band = (dist >= near) & (dist <= far)
    seen = camera.visible(chain.forward(thetas))
    assert seen.sum() > 100 and np.array_equal(seen, in_band & seen) and (in_band & ~seen).sum() < 20
    gains = criteria.get("a_opt").prepare(chain, P, R, robot.with_camera(camera), rng).gains(thetas)
    assert np.all(gains[~seen] == 0) and np.all(gains[seen] > 0)
    far_only = Camera(position, [0.3, 0, -0.6], 170.0, 0.0, far)  # the near limit alone moves the answer
    assert (criteria.get("a_opt").prepare(chain, P, R, robot.with_camera(far_only), rng).gains(thetas) > 0).sum() > seen.sum()


def test_a_parameter_the_criterion_does_not_take_is_named():
    with pytest.raises(ValueError, match=r"selector.criterion_params.length_scale_m=0.1: criterion 'a_opt' takes no "
                                         r"parameters"):  # fmt: skip
        criteria.get("a_opt", length_scale_m=0.1)
    with pytest.raises(ValueError, match=r"criterion_params.n_ref=5: criterion 'v_opt' takes .*n_reference"):
        criteria.get("v_opt", n_ref=5)
    assert criteria.get("v_opt", n_reference=None) is not None  # an unset (None) key is no key


_BATCH_AGAINST_SINGLE = f"""
import sys
import bodyschema, numpy as np
sys.path.insert(0, {str(Path(__file__).parent)!r})
from bodyschema import criteria
from test_criteria import _state
robot, chain, P, R, rng = _state("arm12", 4)
prep = criteria.get("a_opt").prepare(chain, P, R, robot, rng)
thetas = robot.sample(rng, 40)
print(np.array_equal(prep.gains(thetas), [prep.gain(t) for t in thetas]), prep.gains(thetas)[:3].tolist())
"""


def test_batch_gains_equal_single_gains_with_numbas_cache_cold_and_warm(tmp_path):
    # the batch kernel loaded from numba's on-disk cache rounded differently from the same kernel compiled in
    # the process (last bits, 2e-15 here): the second process, with the cache warm, saw gains() != gain()
    import os
    import subprocess
    import sys

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    outputs = [subprocess.run([sys.executable, "-c", _BATCH_AGAINST_SINGLE], env=env, capture_output=True, text=True,
                              check=True).stdout.split(" ", 1) for _ in range(2)]  # fmt: skip
    assert [equal for equal, _ in outputs] == ["True", "True"]
    assert outputs[0][1] == outputs[1][1]  # the same bytes, cold or warm
    assert any((tmp_path / "numba").rglob("*.nbi"))  # the second process did find a cache


def test_a_copied_or_unpickled_chain_reaches_the_kernel_read_only_as_the_chain_itself_does():
    """numpy unpickles and deep-copies arrays writable, and the fastmath kernel compiled for writable chain
    arrays is a second specialization, which numba's cache can hold as compiled in another context: it rounded
    differently (a copied Learner's suggestion 7e-9 rad from the learner's own; gains 1 ulp apart). A Chain is
    copied through its constructor, so a resumed run's chain and a deepcopy reach the kernel as the chain does."""
    import copy
    import pickle

    from bodyschema.criteria.kernel import _gain_one

    robot, chain, P, R, rng = _state("baltazar", 3)
    copies = [chain, copy.deepcopy(chain), pickle.loads(pickle.dumps(chain))]
    # a Chain is copied and unpickled through its constructor: read-only, equal, not the same arrays
    assert not any(c.axes.flags.writeable or c.marker.flags.writeable for c in copies)
    assert all(np.array_equal(c.params(), chain.params()) and c.axes is not chain.axes for c in copies[1:])
    thetas = robot.sample(rng, 20)
    preps = [criteria.get("a_opt").prepare(c, P, R, robot, np.random.default_rng(0)) for c in copies]
    gains = [[prep.gain(t) for t in thetas] for prep in preps]
    assert gains[0] == gains[1] == gains[2] and min(gains[0]) > 0
    assert all(not any(arg.mutable for arg in sig[:3]) for sig in _gain_one.signatures)
