"""Search methods: limits, exact budgets, determinism, a constructed known optimum, visibility,
and the paper's behaviour (active beats random)."""

import math

import numpy as np
import pandas as pd
import pytest
from hydra import compose, initialize_config_module

from bodyschema import robots
from bodyschema.camera import Camera
from bodyschema.config import RunConfig
from bodyschema.estimators.rls import RLS
from bodyschema.observations import NoiseModel
from bodyschema.runner import run
from bodyschema.selectors import NoVisibleConfiguration
from bodyschema.selectors.bayesopt import BayesOptSelector
from bodyschema.selectors.direct import ALGORITHMS, DirectSelector
from bodyschema.selectors.pool import PoolSelector
from bodyschema.selectors.random import RandomSelector

NOISE = NoiseModel(1e-4, 0.0)


def _estimator(robot, seed=0, angle=0.3, length=0.1):
    rng = np.random.default_rng(seed)
    prior = robots.perturb(robot.chain, rng, angle, length)
    return RLS().start(prior, robots.prior_variance(robot.n_joints, angle, length, "uniform"), NOISE)


@pytest.mark.parametrize("algorithm", ALGORITHMS)  # the ORIG variants overrun nlopt's maxeval: stopped by hand
def test_direct_stays_in_limits_spends_exact_budget_and_is_deterministic(algorithm):
    robot = robots.load("baltazar")
    est = _estimator(robot)
    proposals = []
    for _ in range(2):
        sel = DirectSelector(max_evals=317, algorithm=algorithm)
        theta = sel.propose(est, robot, np.random.default_rng(5))
        assert sel.last_evals_ == 317
        assert np.all(theta >= robot.lower) and np.all(theta <= robot.upper)
        proposals.append(theta)
    np.testing.assert_array_equal(proposals[0], proposals[1])


def test_bad_selector_settings_are_refused():
    with pytest.raises(ValueError, match="selector.algorithm 'GN_CRS2'"):
        DirectSelector(algorithm="GN_CRS2")
    with pytest.raises(ValueError, match="selector.max_evals must be a positive integer"):
        DirectSelector(max_evals=0)
    with pytest.raises(ValueError, match="selector.box_map .warped. is not one of cosine, linear"):
        DirectSelector(box_map="warped")
    with pytest.raises(ValueError, match="n_candidates"):
        PoolSelector(n_candidates=0)


def _one_uncertain_axis():
    """Two-link planar arm (z axes); only the tilt of joint 1's axis is uncertain.

    Tilting axis 1 moves the marker out of the plane by about sin(θ1) × (distance of the
    marker from axis 1), so the gain is largest with the arm stretched (θ2 = 0) and θ1 at
    a limit: the marker farthest from the uncertain axis.
    """
    robot = robots.robot_from_dict(
        {
            "joints": [
                {"name": "j1", "axis": [0, 0, 1], "point": [0, 0, 0], "lower": -1.2, "upper": 1.2},
                {"name": "j2", "axis": [0, 0, 1], "point": [0.3, 0, 0], "lower": -1.2, "upper": 1.2},
            ],
            "marker": [0.55, 0, 0],
        },
        "two_link",
    )
    prior_var = np.full(robot.chain.n_params, 1e-10)
    prior_var[[0, 1]] = 1e-2  # x, y components of joint 1's axis
    return robot, RLS(canonical=False).start(robot.chain, prior_var, NOISE)


@pytest.mark.parametrize(
    "selector",
    [DirectSelector(max_evals=300), PoolSelector(n_candidates=2000), BayesOptSelector(max_evals=40, n_initial=15)],
    ids=["direct", "pool", "bayesopt"],
)
def test_known_optimum_is_found(selector):
    robot, est = _one_uncertain_axis()
    grid = np.stack(np.meshgrid(np.linspace(-1.2, 1.2, 241), np.linspace(-1.2, 1.2, 241)), -1).reshape(-1, 2)
    prep = selector.prepared(est, robot, np.random.default_rng(0))
    gains = prep.gains(grid)
    best = grid[np.argmax(gains)]
    assert abs(best[1]) < 0.02 and abs(abs(best[0]) - 1.2) < 0.02  # the closed-form reasoning holds
    theta = selector.propose(est, robot, np.random.default_rng(1))
    assert abs(theta[1]) < 0.15, theta
    assert prep.gain(theta) >= 0.95 * gains.max()


CAMERA = Camera([0.05, 0.0, 0.35], [0.30, 0.0, -0.60], 17.5, 0.1, 2.0)


@pytest.mark.parametrize(
    "selector",
    [RandomSelector(), PoolSelector(n_candidates=500), DirectSelector(max_evals=200),
     BayesOptSelector(max_evals=20, n_initial=10)],
    ids=["random", "pool", "direct", "bayesopt"],
)  # fmt: skip
def test_no_proposal_puts_the_marker_outside_the_camera(selector):
    robot = robots.load("baltazar4").with_camera(CAMERA)
    est = _estimator(robot, seed=2)
    rng = np.random.default_rng(3)
    for _ in range(8):
        theta = selector.propose(est, robot, rng)
        assert CAMERA.visible(est.predict(theta))
        assert np.all(theta >= robot.lower) and np.all(theta <= robot.upper)


def test_baltazar_head_camera_sees_about_half_the_box():
    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
        cfg = RunConfig.from_dictconfig(compose(config_name="config", overrides=["camera=baltazar_head"]))
    robot = robots.load("baltazar4")
    seen = cfg.camera.build().visible(robot.chain.forward(robot.sample(np.random.default_rng(0), 20000)))
    assert 0.4 < seen.mean() < 0.6


def test_active_beats_random_on_orientation_in_the_real_setting(tmp_path):
    # docs/experiments.md: baltazar4, real noise, exact 45°/0.4 m initial error; compare at 150 observations.
    wins = 0
    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
        for seed in range(5):
            final = {}
            for sel in ("random", "direct"):
                overrides = ["robot=baltazar4", "noise=real", "init=real", f"selector={sel}", "steps=150",
                             "eval_every=150", "n_heldout=50", f"seed={seed}"]  # fmt: skip
                out = tmp_path / f"{sel}{seed}"
                run(RunConfig.from_dictconfig(compose(config_name="config", overrides=overrides)), out)
                final[sel] = pd.read_csv(out / "metrics.csv")["orient_err_deg"].iloc[-1]
            wins += final["direct"] < final["random"]
    assert wins >= 4


def test_the_cosine_box_map_puts_directs_first_trisection_at_7_50_and_93_percent():
    """DIRECT samples the unit cube at the centre, then at 1/6 and 5/6 of each side; the cosine map
    θ = lower + span (1 − cos πu)/2 puts those at 6.7 %, 50 % and 93.3 % of the range (linear: 1/6, 5/6)."""
    from bodyschema.selectors.direct import maximise_in_box

    lower, upper = np.array([0.0, -2.0]), np.array([1.0, 2.0])
    for box_map, edges in (("cosine", ((1 - math.cos(math.pi / 6)) / 2, (1 - math.cos(5 * math.pi / 6)) / 2)),
                           ("linear", (1 / 6, 5 / 6))):  # fmt: skip
        seen = []
        maximise_in_box(lambda t: seen.append(t.copy()) or -float(np.sum(t**2)), lower, upper, 5, "GN_DIRECT_L", 0,
                        box_map)  # fmt: skip
        fractions = (np.array(seen) - lower) / (upper - lower)
        assert fractions[0] == pytest.approx([0.5, 0.5])
        # DIRECT-L steps along the first side first, the lower third before the upper
        expected = [[edges[0], 0.5], [edges[1], 0.5], [0.5, edges[0]], [0.5, edges[1]]]
        assert np.allclose(fractions[1:], expected, rtol=0, atol=1e-12)


def test_a_non_finite_objective_counts_as_zero_gain():
    from bodyschema.selectors.direct import maximise_in_box

    theta, value, evals = maximise_in_box(lambda t: float("nan"), np.zeros(2), np.ones(2), 30, "GN_DIRECT_L", 0)
    assert value == 0.0 and evals == 30 and theta == pytest.approx([0.5, 0.5])


def test_randomised_direct_is_seeded_from_the_run_stream():
    """GN_DIRECT_L_RAND draws from nlopt's generator, seeded from the selector's stream: the same stream
    gives the same proposal (above), another stream another; plain DIRECT-L is deterministic whatever
    the stream (A-optimality draws nothing)."""
    robot = robots.load("baltazar")
    est = _estimator(robot)
    rand = [DirectSelector(max_evals=317, algorithm="GN_DIRECT_L_RAND").propose(est, robot, np.random.default_rng(s))
            for s in (5, 6, 7)]  # fmt: skip
    assert not np.array_equal(rand[0], rand[1]) and not np.array_equal(rand[1], rand[2])
    plain = [DirectSelector(max_evals=317).propose(est, robot, np.random.default_rng(s)) for s in (5, 6)]
    np.testing.assert_array_equal(plain[0], plain[1])


def test_bayesopt_refits_the_hyperparameters_every_refit_every_points(monkeypatch):
    robot = robots.load("baltazar4")
    est = _estimator(robot)
    selector = BayesOptSelector(max_evals=27, n_initial=5, refit_every=10, ei_max_evals=40)
    calls = []
    fit = selector.gp_.fit
    monkeypatch.setattr(selector.gp_, "fit", lambda X, y, optimise: calls.append((len(X), optimise)) or fit(X, y, optimise))
    selector.propose(est, robot, np.random.default_rng(0))
    # 22 EI steps on 5, 6, …, 26 points; hyperparameters optimised at the 1st, 11th and 21st, warm-started between
    assert [n for n, _ in calls] == list(range(5, 27))
    assert [k for k, (_, optimise) in enumerate(calls) if optimise] == [0, 10, 20]


def test_which_selectors_need_a_covariance_and_which_can_choose_recorded_rows():
    """random: neither needs a covariance nor refuses rows; pool: needs one and chooses rows; direct and
    bayesopt: need one and search the box only (the runner refuses them on recorded data)."""
    flags = {cls.__name__: (cls.needs_covariance, cls.can_choose)
             for cls in (RandomSelector, PoolSelector, DirectSelector, BayesOptSelector)}  # fmt: skip
    assert flags == {"RandomSelector": (False, True), "PoolSelector": (True, True), "DirectSelector": (True, False),
                     "BayesOptSelector": (True, False)}  # fmt: skip
    from bodyschema.estimators.hersch import Hersch

    robot = robots.load("baltazar4")
    hersch = Hersch().start(robot.chain, np.ones(27), NOISE)
    rows = robot.sample(np.random.default_rng(0), 7)
    assert 0 <= RandomSelector().choose(hersch, robot, rows, np.random.default_rng(1)) < 7
    with pytest.raises(ValueError, match="cannot choose among recorded rows"):
        DirectSelector().choose(_estimator(robot), robot, rows, np.random.default_rng(1))
    with pytest.raises(ValueError, match="needs an estimator with a covariance"):
        PoolSelector().propose(hersch, robot, np.random.default_rng(1))


def test_bayesopt_budget_rules_and_an_unseeable_region_counts_as_no_gain(monkeypatch):
    """n_initial may equal max_evals (Latin hypercube only) but not exceed it; a candidate whose gain is not
    finite counts as 0, so the choice falls where the gain is real."""
    robot = robots.load("baltazar4")
    est = _estimator(robot)
    theta = BayesOptSelector(max_evals=8, n_initial=8).propose(est, robot, np.random.default_rng(0))
    assert np.all((robot.lower <= theta) & (theta <= robot.upper))
    with pytest.raises(ValueError, match=r"selector.n_initial \(9\) must not exceed selector.max_evals \(8\)"):
        BayesOptSelector(max_evals=8, n_initial=9)
    selector = BayesOptSelector(max_evals=14, n_initial=10, ei_max_evals=40)
    real = selector.prepared(est, robot, np.random.default_rng(0))
    middle = 0.5 * (robot.lower[0] + robot.upper[0])

    class HalfNaN:
        def gain(self, t):  # NaN over the upper half of joint 1's range, the real gain below
            return float("nan") if t[0] > middle else real.gain(t)

    monkeypatch.setattr(selector, "prepared", lambda *args: HalfNaN())
    seen = []
    fit = selector.gp_.fit
    monkeypatch.setattr(selector.gp_, "fit", lambda X, y, optimise: seen.append((X.copy(), y.copy())) or fit(X, y, optimise))
    assert selector.propose(est, robot, np.random.default_rng(1))[0] <= middle
    X, y = seen[-1]
    unseeable = robot.lower[0] + X[:, 0] * (robot.upper[0] - robot.lower[0]) > middle
    assert unseeable.any() and np.all(y[unseeable] == 0.0) and np.all(y[~unseeable] > 0)  # the surrogate sees 0


def test_pool_never_takes_an_invisible_or_failed_candidate_even_over_no_gain(monkeypatch):
    """Every real gain 0 (nothing to learn) is still better than a candidate the camera cannot see or whose
    gain is not finite; none visible at all is an error."""
    robot = robots.load("baltazar4").with_camera(Camera([0.05, 0, 0.35], [0.3, 0, -0.6], 17.5))
    est = _estimator(robot)
    candidates = robot.sample(np.random.default_rng(0), 40)
    visible = robot.sees(est.chain, candidates)
    first_visible, first_hidden = int(np.flatnonzero(visible)[0]), int(np.flatnonzero(~visible)[0])
    selector = PoolSelector()

    def with_gains(gains):
        monkeypatch.setattr(selector, "prepared", lambda *args: type("G", (), {"gains": lambda self, t: gains})())
        return selector.choose(est, robot, candidates, np.random.default_rng(1))

    hidden_best = np.zeros(40)
    hidden_best[first_hidden] = 1.0
    assert with_gains(hidden_best) == first_visible  # the largest gain, but unseen
    failed = np.zeros(40)
    failed[: first_visible + 1] = np.nan  # the first visible one failed: the next visible one, at gain 0
    assert with_gains(failed) == int(np.flatnonzero(visible)[1])
    open_robot = robots.load("baltazar4")
    nan_first = np.r_[np.nan, np.zeros(39)]
    monkeypatch.setattr(selector, "prepared", lambda *args: type("G", (), {"gains": lambda self, t: nan_first})())
    assert selector.choose(est, open_robot, candidates, np.random.default_rng(1)) == 1
    with pytest.raises(NoVisibleConfiguration, match="no candidate is visible"):
        selector.choose(est, robot, candidates[~visible], np.random.default_rng(1))
