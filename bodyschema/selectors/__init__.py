"""Selectors choose the next configuration to observe, sharing one interface::

    theta = selector.propose(estimator, robot, rng)   # (n,) radians, within robot limits
    thetas = selector.plan(estimator, robot, rng)     # the next batch_size of them (selector.batch_size)

``robot`` is what the learner knows: names, limits, the camera (if any) and its
current guess of the chain. A new selector is one module here plus one file in
``conf/selector/`` whose ``_target_`` names its class.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from bodyschema import criteria
from bodyschema.estimators import Estimator
from bodyschema.robots import Robot

__all__ = ["Selector", "ActiveSelector", "NoVisibleConfiguration", "AsIfObserved", "build_selector", "ExpectedGain",
           "posterior_spread", "posterior_samples"]


def build_selector(node: dict) -> Selector:
    """The selector of a ``conf/selector/`` node: its ``_target_`` class built from its own keys, and
    ``batch_size``, which every selector takes (:meth:`Selector.plan`), set on it."""
    from bodyschema.config import build_component, check_positive_int

    selector = build_component({k: v for k, v in node.items() if k != "batch_size"}, "selector")
    selector.batch_size = check_positive_int(node.get("batch_size", 1), "selector.batch_size")
    return selector


class NoVisibleConfiguration(RuntimeError):
    """No candidate configuration puts the marker inside the camera's field of view."""


class AsIfObserved:
    """The estimator as a selector sees it while planning a batch (:meth:`Selector.plan`): the same
    estimate, and the covariance updated as if each configuration planned so far had been observed.

    For the linearised model the update P⁺ = P − P Hᵀ (H P Hᵀ + R)⁻¹ H P does not depend on the
    measurement y (SPEC's batches): ``observe(θ)`` applies it with H at the estimate, over the entries
    the estimate predicts seen (none outside the camera's cone), by the estimators' own update
    (:func:`~bodyschema.estimators.rls.rls_update`, with the predicted value as the measurement).
    The stabilising noise a filter may add is left out: the plan is of information, not of a filter.
    """

    def __init__(self, estimator: Estimator, robot: Robot):
        self.chain = estimator.chain
        covariance = estimator.covariance
        self.covariance = None if covariance is None else np.array(covariance)  # (p, p): the estimator's untouched
        self.measurement_cov = estimator.measurement_cov  # (d, d)
        self.n_learned = estimator.n_learned
        self._robot = robot

    def observe(self, theta: np.ndarray) -> None:
        """P ← P⁺ for an observation at ``theta`` (n,) radians (counted as learned from, so that planned
        proposals are not taken for unseen ones)."""
        from bodyschema.estimators import restrict
        from bodyschema.estimators.rls import rls_update

        self.n_learned += 1
        if self.covariance is None:
            return
        robot, sensor = self._robot, self._robot.sensor
        y_pred, H = sensor.measure(self.chain, theta)
        rows = np.repeat(np.asarray(robot.sees_markers(self.chain, theta)), sensor.marker_dim)
        if robot.camera is not None and not robot.sees(self.chain, theta):
            rows[:] = False
        rows &= np.isfinite(y_pred) & np.isfinite(H).all(axis=1)
        if rows.any():
            y, y_hat, H_seen, R_seen, _ = restrict(rows, y_pred, y_pred, H, self.measurement_cov)
            self.covariance = rls_update(self.chain.params(), self.covariance, y, y_hat, H_seen, R_seen)[1]


class Selector(ABC):
    #: whether the selector needs the estimator's covariance
    needs_covariance: bool = False
    #: configurations chosen at once (``selector.batch_size``); the estimator takes them one by one after
    batch_size: int = 1
    #: whether the selector can choose among a finite set of recorded rows (:meth:`choose`)
    can_choose: bool = False
    # what it learned about its proposals: unseen ones in a row, the estimate they were made for,
    # lost-view and fallback proposals (counted in diagnostics)
    unseen_streak_: int = 0
    last_estimate_: tuple | None = None
    n_lost_: int = 0
    n_fallbacks_: int = 0

    @abstractmethod
    def propose(self, estimator: Estimator, robot: Robot, rng: np.random.Generator) -> np.ndarray:
        """Next configuration (n,) radians within ``robot.lower``/``robot.upper``."""

    #: the configuration the robot will be at when the next proposal is observed (set by :meth:`plan`; a
    #: travel-aware selector divides the gain by the time to move from there)
    at_: np.ndarray | None = None

    def plan(self, estimator: Estimator, robot: Robot, rng: np.random.Generator,
             at: np.ndarray | None = None) -> list[np.ndarray]:  # fmt: skip
        """The next ``batch_size`` configurations, greedily: each proposed against the covariance updated
        as if the ones before it had been observed (:class:`AsIfObserved`), all at the current estimate,
        and from where the one before leaves the robot (``at``: where it is now). A selector that does not
        use the covariance draws them one after another from its stream, as sequential proposals would;
        a batch of 1 is :meth:`propose`."""
        self.at_ = at
        estimator = estimator.planning
        if self.batch_size == 1:
            return [self.propose(estimator, robot, rng)]
        view = AsIfObserved(estimator, robot)
        planned = []
        for _ in range(self.batch_size):
            planned.append(self.propose(view, robot, rng))
            view.observe(planned[-1])
            self.at_ = planned[-1]
        return planned

    #: unseen proposals in a row after which the estimate's view is not trusted (see :meth:`unseen_streak`)
    LOST_AFTER = 3

    def unseen_streak(self, estimator: Estimator) -> int:
        """Proposals in a row after which the estimator learned nothing (under a camera: the true marker
        was outside the image where the estimate saw it inside); call once per proposal."""
        key = (estimator.chain.params().tobytes(), estimator.n_learned)
        streak = self.unseen_streak_ + 1 if key == self.last_estimate_ else 0
        self.unseen_streak_, self.last_estimate_ = streak, key
        return streak

    def lost_proposal(self, robot: Robot, rng: np.random.Generator) -> np.ndarray:
        """A configuration uniform in the box, whatever the estimate predicts: for an estimate whose view
        has proved wrong (the run checked that the camera sees the true arm). Counted in ``n_lost_``."""
        self.n_lost_ += 1
        return robot.sample_completed(rng, robot.chain)

    def choose(self, estimator: Estimator, robot: Robot, candidates: np.ndarray, rng: np.random.Generator) -> int:
        """Index of the next of a finite set of ``candidates`` (m, n), e.g. the rows of a recorded data set."""
        raise ValueError(
            f"selector {type(self).__name__} searches the continuous joint box and cannot choose among "
            "recorded rows; use selector=pool or selector=random"
        )


def posterior_spread(chain, P: np.ndarray, robot: Robot, rng: np.random.Generator) -> float:
    """How wide the posterior is where it matters: the predicted measurement sd √mean diag(H P Hᵀ) over
    ``ActiveSelector.SPREAD_CONFIGURATIONS`` random configurations, in the sensor's units."""
    thetas = robot.sample_completed(rng, chain, ActiveSelector.SPREAD_CONFIGURATIONS)
    H = robot.sensor.measure(chain, thetas)[1]  # (m, d, p)
    return float(np.sqrt(np.nanmean(np.einsum("mdi,ij,mdj->md", H, P, H))))


def posterior_samples(chain, P: np.ndarray, k: int, rng: np.random.Generator) -> list:
    """``k`` models drawn from N(x̂, P) in antithetic pairs x̂ ± L z (L L ᵀ = P, by its eigenvectors: P
    may be singular along the unobservable directions), axes renormalised."""
    w, V = np.linalg.eigh(0.5 * (P + P.T))
    L = V * np.sqrt(np.clip(w, 0.0, None))
    x = chain.params()
    z = rng.standard_normal((k // 2, x.size))
    draws = np.concatenate([x + z @ L.T, x - z @ L.T])
    return [chain.with_params(row) for row in chain.layout.unit_axes(draws)]


class ExpectedGain:
    """The criterion averaged over models of the posterior: ``gain(θ)`` and ``gains(θs)``, the mean of each
    model's (:class:`bodyschema.criteria.Prepared`)."""

    def __init__(self, prepared: list):
        self.prepared = prepared

    def gain(self, theta: np.ndarray) -> float:
        return float(np.mean([p.gain(theta) for p in self.prepared]))

    def gains(self, thetas: np.ndarray) -> np.ndarray:
        return np.mean([p.gains(thetas) for p in self.prepared], axis=0)


class ActiveSelector(Selector):
    """A selector that maximises a design criterion of the estimator's covariance (docs/selection.md).

    Parameters
    ----------
    criterion : str
        Name of a module in :mod:`bodyschema.criteria` (``a_opt``, ``a_opt_weighted``, ``v_opt``, ``d_opt``).
    criterion_params : dict, optional
        Keyword arguments of that criterion (e.g. ``length_scale_m``, ``n_reference``).
    posterior_samples : int
        0 (the paper's): the criterion at the point estimate. k > 0: while the posterior is wide, the
        criterion's expectation over the posterior, the mean of its values at the estimate and at k
        samples of N(x̂, P) in antithetic pairs (the paper's Monte Carlo alternative); the same P at each.
    handover_sd : float
        The posterior counts as wide while its predicted measurement sd (the root mean of diag(H P Hᵀ) over
        16 random configurations) exceeds this, in the sensor's units (m; px for a camera sensor); from
        then on the point estimate is used (``n_expected_`` counts the selections that averaged). Not
        relative to R: a learner that inflates R while its model is wrong (the robust one) would hand
        over at once.
    """

    needs_covariance = True
    #: configurations the posterior's width is judged at, drawn from the selector's stream
    SPREAD_CONFIGURATIONS = 16

    def __init__(self, criterion: str = "a_opt", criterion_params: dict | None = None, posterior_samples: int = 0,
                 handover_sd: float = 0.05):  # fmt: skip
        self.criterion = criterion
        self.criterion_params = criterion_params
        self.criterion_ = criteria.get(criterion, **(criterion_params or {}))
        if isinstance(posterior_samples, bool) or not isinstance(posterior_samples, int) or posterior_samples < 0 \
                or posterior_samples % 2:  # fmt: skip
            raise ValueError(f"selector.posterior_samples must be 0 or an even positive integer (antithetic pairs), "
                             f"got {posterior_samples!r}")  # fmt: skip
        if not handover_sd > 0:
            raise ValueError(f"selector.handover_sd must be > 0, got {handover_sd}")
        self.posterior_samples = posterior_samples
        self.handover_sd = float(handover_sd)
        self.n_expected_ = 0

    def prepared(self, estimator: Estimator, robot: Robot, rng: np.random.Generator):
        """The criterion at the estimator's current estimate and covariance, or (``posterior_samples`` > 0,
        the posterior wide) its expectation over the posterior (:class:`ExpectedGain`)."""
        if estimator.covariance is None:
            raise ValueError(f"selector criterion '{self.criterion}' needs an estimator with a covariance")
        chain, P, R = estimator.chain, estimator.covariance, estimator.measurement_cov
        point = self.criterion_.prepare(chain, P, R, robot, rng)
        if self.posterior_samples == 0 or posterior_spread(chain, P, robot, rng) <= self.handover_sd:
            return point
        self.n_expected_ += 1
        return ExpectedGain([point] + [self.criterion_.prepare(c, P, R, robot, rng)
                                       for c in posterior_samples(chain, P, self.posterior_samples, rng)])  # fmt: skip

    def ensure_visible(self, theta: np.ndarray, estimator: Estimator, robot: Robot, rng: np.random.Generator):
        """``theta`` if the camera or sensor sees its predicted marker, else a visible random configuration.

        A search whose every evaluation was out of view (all gains zero) must not propose
        an invisible configuration; the fallback is counted in ``n_fallbacks_``. So is a repeat: under a
        camera, the same proposal after an unseen one would not be seen again. Under a camera sensor,
        after ``LOST_AFTER`` unseen proposals in a row the estimate's view is not trusted:
        :meth:`lost_proposal`.
        """
        if not robot.view_limited:
            return theta
        streak = self.unseen_streak(estimator)
        if streak >= self.LOST_AFTER and robot.camera is None:  # a cone is a fixed rule: never overruled
            return self.lost_proposal(robot, rng)
        repeat = streak > 0 and np.array_equal(theta, self.last_theta_)
        if repeat or not robot.sees(estimator.chain, theta):
            from bodyschema.selectors.random import RandomSelector

            self.n_fallbacks_ += 1
            theta = RandomSelector().propose(estimator, robot, rng)
        self.last_theta_ = theta
        return theta
