"""The robust learner: an EKF that is fast early, precise late and global when it is lost.

The parts around the RLS measurement update (docs/estimators.md, "The robust learner"):

- **Stabilising noise as a strategy.** Q decays as σ_Q² · (t0 / (t0 + t))², where t counts the
  updates since the filter was last (re)started, and only on the 4n+3 observable directions (a
  nugget on all 6n+3 grows P without bound along the invisible ones). A failed consistency test
  restarts the decay clock, so noise is injected again exactly when the filter is inconsistent. A
  re-solve leaves the Gauss–Newton covariance of every observation so far; with
  ``resolve_noise_fraction`` / ``polish_noise_fraction`` set, the noise then restarts from what that
  posterior justifies rather than from the decay clock, which after a late re-solve injects as much as the
  posterior variance in a few dozen steps and forgets what the re-solve found (docs/estimators.md).
- **Posterior track.** With ``posterior_track``, a second EKF restarts at each re-solve's MAP fit and its
  Gauss–Newton covariance and takes every observation after it with the filter's R and no stabilising
  noise: it keeps what the re-solve found, and it is the estimate reported (``chain``, ``covariance``).
  The filter itself, noise and all, goes on searching: its consistency test raises the alarms, and
  selectors plan with it (:attr:`planning`), as DIRECT-L's data are measurably better for it.
- **Consistency test.** The normalised innovation squared ε = νᵀS⁻¹ν is χ²(d) for a consistent
  filter; the mean over the last ``nis_window_obs`` updates is compared with the upper
  ``1 − nis_alpha`` quantile of χ²(N d)/N.
- **Global recovery.** At a few early checkpoints (``resolve_at`` × the observable parameters / d
  observations) and whenever the test fails, the MAP problem over all observations so far is solved
  by Levenberg–Marquardt from ``n_starts`` starts (the current estimate, the prior and random draws
  over the prior's box); the filter restarts at the lowest cost with the Gauss–Newton covariance.
  Later checkpoints (every doubling) polish from the current estimate only.
- **Noise from the data.** R = σ² I is estimated by covariance matching on the residuals after each
  update, ``e eᵀ + H P⁺ Hᵀ`` (Mohamed & Schwarz 1999), averaged with a forgetting window of
  ``noise_window_obs``, and set from the residuals of every re-solve; it starts at
  ``noise.measurement_var_m2`` (or, for ``auto``, at a conservative 0.1 m standard deviation).
- **Runaway noise.** An R estimate whose standard deviation climbs past ``runaway_ratio`` × the
  configured one means the model cannot fit the data (a wrong start, a tracker frame far from the
  prior's): R is reset to the configured noise, the prior is re-aligned to the measurement frame
  from the observations (:mod:`bodyschema.alignment`) where the sensor measures positions, and the
  MAP problem is re-solved from many starts. Counted in ``n_runaway_``.
- **Gross outliers.** A tracker glitch or a misdetection (centimetres where the noise is a millimetre)
  would pull every least-squares step towards it and inflate R. With ``outlier_alpha`` α, an
  observation whose NIS passes χ²⁻¹(1 − α; d) while the consistency window holds is skipped by the
  filter (kept for the re-solves, counted in ``n_rejected_``), and each re-solve leaves out the markers
  whose residual passes the same quantile of a robust scale (the residuals' median), refitting without
  them — unless more than ``MAX_OUTLIER_FRACTION`` of them would go: then the model, not the data, is
  what misfits. With Gaussian noise and a consistent filter either test fires once in 1/α.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import gammaincinv

from bodyschema.alignment import MIN_ALIGN_ROWS, align_prior, measures_positions
from bodyschema.body.compliance import BLOCK_KINDS
from bodyschema.body.kinematics import Chain
from bodyschema.config import check_positive_int
from bodyschema.estimators import ParameterFilter, restrict
from bodyschema.estimators.batch import map_fit
from bodyschema.estimators.rls import rls_update
from bodyschema.observations import NoiseModel
from bodyschema.sensors import POINT, Sensor

__all__ = ["RobustFilter", "nis", "nis_upper_bound", "box_starts", "multistart_map", "matched_noise_sample"]


def nis(innovation: np.ndarray, S: np.ndarray) -> float:
    """Normalised innovation squared νᵀ S⁻¹ ν (χ²(d) when the filter is consistent)."""
    return float(innovation @ np.linalg.solve(S, innovation))


def chi2_quantile(q: float, dof: int) -> float:
    """The χ²(dof) quantile at ``q``, as ``scipy.stats.chi2.ppf`` computes it (2 P⁻¹(dof/2, q), the inverse
    regularised gamma), without importing scipy.stats (about a second of every run's start-up)."""
    return float(2.0 * gammaincinv(dof / 2.0, q))


def nis_upper_bound(window: int, d: int, alpha: float) -> float:
    """Upper ``1 − alpha`` bound of the mean NIS over ``window`` steps: χ²⁻¹(1 − α; N d) / N."""
    return chi2_quantile(1.0 - alpha, window * d) / window


def matched_noise_sample(residual: np.ndarray, H: np.ndarray, P_post: np.ndarray) -> float:
    """One covariance-matching sample of σ² (m² per coordinate) from the residual after an update:
    (‖e‖² + tr(H P⁺ Hᵀ)) / d. Its expectation is σ² for a consistent filter; without the trace term
    it is biased low (the update pulls the residual towards zero), most when P is large."""
    return float(residual @ residual + np.trace(H @ P_post @ H.T)) / residual.size


def box_starts(prior: Chain, prior_sd: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` starts (n, p) drawn uniformly over the prior's box x_prior ± √3 sd (the half-width of a
    uniform error of that standard deviation), axes renormalised to unit length."""
    x_prior = prior.params()
    half = math.sqrt(3.0) * prior_sd
    return prior.layout.unit_axes(x_prior + rng.uniform(-1.0, 1.0, (n, x_prior.size)) * half)


def multistart_map(starts: np.ndarray, thetas: np.ndarray, ys: np.ndarray, sigma_m, prior: Chain,
                   prior_sd: np.ndarray, start_max_nfev: int = 12, polish_max_nfev: int = 60,
                   sensor: Sensor = POINT):  # fmt: skip
    """The MAP fit (:func:`~bodyschema.estimators.batch.map_fit`) from the best of several starts.

    Each start (k, p) is screened with ``start_max_nfev`` Levenberg–Marquardt evaluations; the one
    with the lowest cost is polished with ``polish_max_nfev``. A single start is polished directly.
    A bending body's starts are screened over the geometry only, its compliance held at the first
    start's (the current estimate's): a correction of millimetres that does not decide the basin, while
    LM's cost grows with the square of the numbers it moves. The polish moves everything.
    """
    best = starts[0]
    if len(starts) > 1:
        bends = prior.layout.free_mask(BLOCK_KINDS)
        free = ~bends if bends.any() else None
        if free is not None:
            starts = np.array(starts)
            starts[:, bends] = starts[0, bends]
        screened = [map_fit(s, thetas, ys, sigma_m, prior, prior_sd, start_max_nfev, covariance=False,
                            sensor=sensor, free=free) for s in starts]  # fmt: skip
        best = screened[int(np.argmin([f.cost for f in screened]))].x
    return map_fit(best, thetas, ys, sigma_m, prior, prior_sd, polish_max_nfev, sensor=sensor)


@dataclass(frozen=True)
class PlanningView:
    """The working filter as a selector sees it, when the robust learner reports its posterior track."""

    chain: Chain
    covariance: np.ndarray
    measurement_cov: np.ndarray
    n_learned: int

    @property
    def planning(self) -> PlanningView:
        return self


class RobustFilter(ParameterFilter):
    """Parameters
    ----------
    decay_obs : float — t0 of the stabilising-noise decay σ_Q² (t0 / (t0 + t))², in observations
    nis_window_obs : int — observations in the windowed consistency test
    nis_alpha : float — false-alarm probability of one test
    resolve_at : list of float — early multi-start checkpoints, in units of r/d observations (r: the identifiable rank)
    resolve_again_move : float or None — after an early multi-start re-solve that moved the filter's estimate
        by more than this (the mean squared move per observable direction, in the re-solve's posterior sd),
        re-solve again at the next multiple of r/d observations, up to the last ``resolve_at``; None (the default):
        only at ``resolve_at``. A filter that far from the MAP of its own data lags it (large noise, far prior)
    n_starts : int — starts of a multi-start re-solve
    start_max_nfev, polish_max_nfev : int — LM evaluations per start, and for the best start
    polish_until_obs : int — doubling checkpoints (single start, from the estimate) up to this count
    polish_spacing_obs : int or None — the longest gap between polishes: the doublings up to twice this,
        then every multiple of it (None: the doublings only)
    resolve_noise_fraction : float or None — after a multi-start re-solve of m observations, σ_Q² restarts
        at no more than this fraction of the posterior's mean variance on the observable directions per
        observation, f · tr(Uᵀ P U) / (r m), so that the m steps to the next doubling add at most about f
        of the posterior; and decays from there. None (the default): the decay clock continues from m
    polish_noise_fraction : float or None — the same after a polishing re-solve (single start, at the
        doublings): smaller, as the filter it restarts was consistent and its linearisation good
    posterior_track : bool — report the posterior track (see above; the default) instead of the filter's estimate
    polish_restarts_filter : bool — a polishing re-solve restarts the filter and the track at the MAP (the
        default); false (with ``posterior_track``): the track only, and the filter goes on as it was, its R too
    adapt_noise : bool — estimate R from the data (covariance matching)
    noise_window_obs : float — forgetting window of the R estimate, in observations
    min_noise_sd_m : float — the R estimate's floor (standard deviation, metres)
    iterations : int — measurement-update iterations (1 = EKF, more = iterated EKF)
    runaway_ratio : float — the R estimate's standard deviation above this × the configured one is an alarm
    outlier_alpha : float or None — false-alarm probability of the gross-outlier tests (see above); None: off
    seed : int — the random starts' stream

    Learned state (filterpy names as in RLS, plus): ``R`` estimated, ``nis_`` recent values,
    ``n_resolves_``, ``last_resolve_obs_``, ``n_inconsistent_``, ``n_runaway_``, ``n_realigned_``, and the
    posterior track ``track_chain_`` / ``track_P_`` (None before the first re-solve or without it),
    ``n_outliers_`` the markers the last re-solve left out, ``n_gross_`` the observations the filter skipped.
    """

    #: the R estimate's start when noise.measurement_var_m2=auto: σ = 0.1 m (conservative)
    AUTO_START_VAR_M2 = 1e-2
    #: the same for a camera sensor: σ = 10 px
    AUTO_START_VAR_PX2 = 1e2
    #: a re-solve that would leave out more of the markers seen than this keeps them all (a misfit, not outliers)
    MAX_OUTLIER_FRACTION = 0.1
    estimates_noise = True

    def __init__(self, decay_obs: float = 20.0, nis_window_obs: int = 20, nis_alpha: float = 1e-3,
                 resolve_at: tuple[float, ...] = (2.0, 4.0, 8.0), resolve_again_move: float | None = None,
                 n_starts: int = 24, start_max_nfev: int = 12,
                 polish_max_nfev: int = 60, polish_until_obs: int = 2000, polish_spacing_obs: int | None = None,
                 resolve_noise_fraction: float | None = None,
                 polish_noise_fraction: float | None = None, posterior_track: bool = True,
                 polish_restarts_filter: bool = True,
                 adapt_noise: bool = True,
                 noise_window_obs: float = 50.0, min_noise_sd_m: float = 1e-6, iterations: int = 1,
                 runaway_ratio: float = 10.0, outlier_alpha: float | None = 1e-9, seed: int = 0,
                 canonical: bool = True):  # fmt: skip
        self.decay_obs = decay_obs
        self.nis_window_obs = check_positive_int(nis_window_obs, "estimator.nis_window_obs")
        self.nis_alpha = nis_alpha
        self.resolve_at = tuple(resolve_at)
        if resolve_again_move is not None and (isinstance(resolve_again_move, bool)
                                               or not isinstance(resolve_again_move, (int, float))):
            raise ValueError(f"estimator.resolve_again_move must be a number > 0 (or null), got {resolve_again_move}")
        self.resolve_again_move = resolve_again_move
        self.n_starts = check_positive_int(n_starts, "estimator.n_starts")
        self.start_max_nfev = check_positive_int(start_max_nfev, "estimator.start_max_nfev")
        self.polish_max_nfev = check_positive_int(polish_max_nfev, "estimator.polish_max_nfev")
        self.polish_until_obs = polish_until_obs
        self.polish_spacing_obs = None if polish_spacing_obs is None else \
            check_positive_int(polish_spacing_obs, "estimator.polish_spacing_obs")  # fmt: skip
        self.resolve_noise_fraction = resolve_noise_fraction
        self.polish_noise_fraction = polish_noise_fraction
        if not isinstance(posterior_track, bool):
            raise ValueError(f"estimator.posterior_track must be true or false, got {posterior_track}")
        self.posterior_track = posterior_track
        if not isinstance(polish_restarts_filter, bool):
            raise ValueError(f"estimator.polish_restarts_filter must be true or false, got {polish_restarts_filter}")
        self.polish_restarts_filter = polish_restarts_filter
        self.adapt_noise = adapt_noise
        self.noise_window_obs = noise_window_obs
        self.min_noise_sd_m = min_noise_sd_m
        self.iterations = check_positive_int(iterations, "estimator.iterations")
        self.runaway_ratio = runaway_ratio
        if outlier_alpha is not None and (isinstance(outlier_alpha, bool) or not isinstance(outlier_alpha, (int, float))
                                          or not 0 < outlier_alpha < 1):
            raise ValueError(f"estimator.outlier_alpha must be in (0, 1) (or null), got {outlier_alpha}")
        self.outlier_alpha = outlier_alpha
        self.seed = seed
        self.canonical = canonical
        for key, ok, rule in (("decay_obs", decay_obs > 0, "> 0"), ("noise_window_obs", noise_window_obs >= 1, ">= 1"),
                              ("nis_alpha", 0 < nis_alpha < 1, "in (0, 1)"),
                              ("min_noise_sd_m", min_noise_sd_m > 0, "> 0"),
                              ("runaway_ratio", runaway_ratio > 1, "> 1"),
                              ("resolve_again_move", resolve_again_move is None or resolve_again_move > 0, "> 0 (or null)"),
                              ("resolve_noise_fraction", resolve_noise_fraction is None or resolve_noise_fraction >= 0,
                               ">= 0 (or null)"),
                              ("polish_noise_fraction", polish_noise_fraction is None or polish_noise_fraction >= 0,
                               ">= 0 (or null)")):  # fmt: skip
            if not ok:
                raise ValueError(f"estimator.{key} must be {rule}, got {getattr(self, key)}")

    def start(self, prior: Chain, prior_var: np.ndarray, noise: NoiseModel, sensor: Sensor | None = None,
              rank_configurations: np.ndarray | None = None):
        super().start(prior, prior_var, noise, sensor)
        sd = self.sensor.sd(noise)
        # R = σ² diag(shape): σ² (the first coordinate's variance) is estimated, the shape is the sensor's
        self.shape_ = (sd / sd[0]) ** 2
        # the configured σ² that a runaway estimate is judged against (none with auto: nothing is configured)
        self.configured_var_ = None if noise.estimate_measurement_var else float(sd[0]) ** 2
        if noise.estimate_measurement_var:
            start_var = self.AUTO_START_VAR_M2 if self.sensor.unit == "m" else self.AUTO_START_VAR_PX2
        else:
            start_var = self.configured_var_
        self.R = self._floored(start_var)
        self.prior_ = self.chain_  # the canonical prior the MAP fits pull towards
        self.x_prior_ = self.x.copy()
        self.prior_sd_ = np.sqrt(np.asarray(prior_var, dtype=float))
        self.q0_ = float(noise.state_noise_var)
        self.clock_ = 0.0  # updates since the filter was last (re)started: the decay's t
        self.thetas_: list[np.ndarray] = []
        self.ys_: list[np.ndarray] = []
        self.nis_: list[float] = []
        self.nis_dims_: list[int] = []  # the entries each of those observations had (markers seen × d)
        self.n_resolves_ = 0
        self.n_inconsistent_ = 0
        self.n_runaway_ = 0
        self.n_realigned_ = 0
        self.n_outliers_ = 0
        self.n_gross_ = 0  # observations the filter skipped as gross outliers (also in n_rejected_)
        self.last_resolve_obs_ = 0
        self.last_resolve_move_ = 0.0  # the last multi-start re-solve's mean squared move per observable direction
        self.extra_resolve_obs_ = 0  # an early re-solve after a large move (resolve_again_move), or 0: none due
        self.track_chain_: Chain | None = None  # the posterior track (posterior_track), from the first re-solve on
        self.track_P_: np.ndarray | None = None
        self.rng_ = np.random.default_rng(self.seed)
        # where the robot observes: generic configurations in ±π may show a head's cameras nothing (rank 0)
        self.rank_ = self.sensor.identifiable_rank(self.chain_, rank_configurations)
        self.checkpoints_ = sorted({self._checkpoint_obs(c) for c in self.resolve_at})
        # a re-solve needs more residuals than observable parameters: 2 r / d observations
        self.min_resolve_obs_ = self.checkpoints_[0] if self.checkpoints_ else self._checkpoint_obs(2)
        self.nis_bound_ = nis_upper_bound(self.nis_window_obs, self.sensor.dim, self.nis_alpha)
        return self

    # --- the measurement update ------------------------------------------------------------------

    def measurement_update(self, theta: np.ndarray, y: np.ndarray):
        sensor = self.sensor
        y_pred, H = sensor.measure(self.chain_, theta)
        rows = self._observed(y, y_pred, H)
        if rows is None:
            return None
        x_post, P_post, innovation, S, K = rls_update(self.x, self.P, *restrict(rows, y, y_pred, H, self.R,
                                                                                  self._residual(y, y_pred)))
        nis_value, entries = nis(innovation, S), int(np.count_nonzero(rows))
        if self._gross(nis_value, entries):
            # not learned from, but kept: the next re-solve judges it against every observation
            self.n_rejected_ += 1
            self.n_gross_ += 1
            self.after_update(theta, y)
            return None
        seen = slice(None) if rows.all() else rows  # every entry (the usual case): the arrays untouched
        R, y_seen = self.R[seen][:, seen], y[seen]
        for _ in range(self.iterations - 1):  # iterated EKF: the same update, linearised at the new estimate
            y_i, H_i = sensor.measure(self.chain_.with_params(x_post), theta)
            step = H_i[seen] @ (self.x - x_post)
            linear = None if sensor.linear else sensor.residual(y, y_i)[seen] - step
            x_post, P_post, *_ = rls_update(self.x, self.P, y_seen, y_i[seen] + step, H_i[seen], R, linear)
        self.nis_.append(nis_value)
        self.nis_dims_.append(entries)
        del self.nis_[: -self.nis_window_obs], self.nis_dims_[: -self.nis_window_obs]
        if self.track_chain_ is not None:
            self._track_update(theta, y, rows)
        if self.adapt_noise:  # covariance matching on the residual after the update (never negative)
            y_after, H_after = sensor.measure(self.chain_.with_params(x_post), theta)
            e = (y - y_after if sensor.linear else sensor.residual(y, y_after))[seen]
            root = np.sqrt(self.shape_[seen])  # in the first coordinate's units
            sample = matched_noise_sample(e / root, H_after[seen] / root[:, None], P_post)
            weight = 1.0 / min(len(self.ys_) + 2.0, self.noise_window_obs)
            self.R = self._floored((1.0 - weight) * self.R[0, 0] + weight * sample)
        return x_post, P_post, innovation, S, K

    def _track_update(self, theta: np.ndarray, y: np.ndarray, rows: np.ndarray) -> None:
        """The posterior track's EKF update on the entries ``rows`` seen, with the filter's R and no
        stabilising noise (an observation its prediction cannot use leaves it where it is)."""
        chain = self.track_chain_
        y_pred, H = self.sensor.measure(chain, theta)
        if not (np.all(np.isfinite(y_pred[rows])) and np.all(np.isfinite(H[rows]))):
            return
        x, P, *_ = rls_update(chain.params(), self.track_P_,
                              *restrict(rows, y, y_pred, H, self.R, self._residual(y, y_pred)))  # fmt: skip
        self._start_track(x, P)

    def _start_track(self, x: np.ndarray, P: np.ndarray) -> None:
        """Take ``x`` (p,), ``P`` (p, p) as the track's estimate, settled as the filter's own is."""
        self.track_chain_, self.track_P_ = self.settled(x, P)

    @property
    def chain(self) -> Chain:
        """The estimate: the posterior track's once a re-solve has started it (``posterior_track``), else
        the filter's."""
        return self.chain_ if self.track_chain_ is None else self.track_chain_

    @property
    def covariance(self) -> np.ndarray:
        """The covariance (p, p) of :attr:`chain`: the posterior track's, else the filter's."""
        return self.P if self.track_P_ is None else self.track_P_

    @property
    def planning(self):
        """The filter's own estimate and covariance (stabilising noise and all), also when it reports
        the posterior track's."""
        if self.track_chain_ is None:
            return self
        return PlanningView(self.chain_, self.P, self.R, self.n_learned)

    def _nis_bound(self) -> float:
        """The window's NIS bound: χ²(Σ d_k) over the entries each observation had (every marker seen:
        the bound for N d computed once)."""
        if all(d == self.sensor.dim for d in self.nis_dims_):
            return self.nis_bound_
        return chi2_quantile(1.0 - self.nis_alpha, sum(self.nis_dims_)) / len(self.nis_dims_)

    def _gross(self, nis_value: float, entries: int) -> bool:
        """Whether an observation of NIS ``nis_value`` over ``entries`` entries is a gross outlier: past the
        ``1 − outlier_alpha`` quantile of χ²(entries) while the last full consistency window holds (an
        inconsistent filter's large innovations are the model's error, and the consistency test's to see)."""
        if self.outlier_alpha is None or len(self.nis_) < self.nis_window_obs:
            return False
        return nis_value > chi2_quantile(1.0 - self.outlier_alpha, entries) and \
            float(np.mean(self.nis_)) <= self._nis_bound()

    def without_outliers(self, x: np.ndarray, thetas: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, int]:
        """``ys`` (m, d) with the markers that are gross outliers at parameters ``x`` set to NaN (not seen),
        and how many: a marker's squared residual over the sensor's σ² shape, against the ``1 − outlier_alpha``
        quantile of χ²(marker entries) times a robust scale — the median of those squares over χ²'s median,
        corrected for the r fitted parameters. ``ys`` itself (0) when none is, or when more than
        :attr:`MAX_OUTLIER_FRACTION` of the markers seen would go."""
        sensor = self.sensor
        if self.outlier_alpha is None:
            return ys, 0
        y_pred = sensor.predict(self.chain_.with_params(x), thetas)
        e = ys - y_pred if sensor.linear else sensor.residual(ys, y_pred)
        k = sensor.marker_dim
        q = (e**2 / self.shape_).reshape(len(ys), sensor.n_markers, k).sum(axis=-1)  # (m, markers)
        seen = sensor.seen_entries(ys).reshape(len(ys), sensor.n_markers, k)[..., 0]
        entries = int(seen.sum()) * k
        if entries <= 2 * self.rank_:
            return ys, 0
        # the floor: on noise-free data the median is rounding error, and every marker would look gross
        scale = max(float(np.median(q[seen])) / chi2_quantile(0.5, k) / (1.0 - self.rank_ / entries),
                    self.min_noise_sd_m**2)
        gross = seen & (q > scale * chi2_quantile(1.0 - self.outlier_alpha, k))
        n = int(gross.sum())
        if n == 0 or n > self.MAX_OUTLIER_FRACTION * seen.sum():
            return ys, 0
        out = np.array(ys, dtype=float, copy=True)
        out.reshape(len(ys), sensor.n_markers, k)[gross] = np.nan
        return out, n

    def _residual(self, y: np.ndarray, y_pred: np.ndarray) -> np.ndarray | None:
        return None if self.sensor.linear else self.sensor.residual(y, y_pred)

    def state_noise_var(self) -> float:
        """The decayed σ_Q² of the next update: q0 (t0 / (t0 + t))², t the decay clock."""
        if math.isinf(self.clock_):
            return 0.0
        return self.q0_ * (self.decay_obs / (self.decay_obs + self.clock_)) ** 2

    def add_state_noise(self, P: np.ndarray) -> np.ndarray:
        """P + the decayed σ_Q² on the observable directions of the estimate the update linearised at."""
        q = self.state_noise_var()
        if q == 0.0:
            return P
        U = self.chain_.observable_basis()
        return P + q * (U @ U.T)

    def after_update(self, theta: np.ndarray, y: np.ndarray) -> None:
        """Keep the observation, run the consistency test, and re-solve at checkpoints or on an alarm."""
        self.thetas_.append(theta)
        self.ys_.append(y)
        self.clock_ += 1.0
        m = len(self.ys_)
        inconsistent = (len(self.nis_) == self.nis_window_obs and float(np.mean(self.nis_)) > self._nis_bound()
                        and m - self.last_resolve_obs_ >= self.nis_window_obs)  # fmt: skip
        if inconsistent:
            self.n_inconsistent_ += 1
        if self.runaway(m):
            self.n_runaway_ += 1
            self.recover()
        elif m in self.checkpoints_ or m == self.extra_resolve_obs_ or (inconsistent and m >= self.min_resolve_obs_):
            self.resolve(multistart=True)
        elif inconsistent:
            self.clock_ = 0.0  # too few observations to re-solve: inject noise again instead
            self.nis_.clear()
            self.nis_dims_.clear()
        elif m > self.min_resolve_obs_ and m >= max(self.checkpoints_, default=0) and m <= self.polish_until_obs \
                and self.polishes_at(m):
            self.resolve(multistart=False)  # polish to the MAP of all data

    def polishes_at(self, m: int) -> bool:
        """Whether ``m`` observations are a polishing checkpoint (when past the multi-start ones): every
        doubling; with ``polish_spacing_obs`` K, the doublings up to 2 K and then every multiple of K, so
        that no two polishes are more than K observations apart."""
        doubling = (m & (m - 1)) == 0
        spacing = self.polish_spacing_obs
        return doubling if spacing is None else (doubling and m <= 2 * spacing) or m % spacing == 0

    # --- global recovery ---------------------------------------------------------------------------

    def runaway(self, m: int) -> bool:
        """Whether the R estimate's sd has run past ``runaway_ratio`` × the configured sd (once enough
        observations for a re-solve, and a consistency window after the last one, have passed)."""
        return (self.adapt_noise and self.configured_var_ is not None and m >= self.min_resolve_obs_
                and m - self.last_resolve_obs_ >= self.nis_window_obs
                and self.R[0, 0] > self.runaway_ratio**2 * self.configured_var_)  # fmt: skip

    def recover(self) -> RobustFilter:
        """Start again from the configured noise, with the prior re-aligned to the measurement frame
        when the observations show it elsewhere, by a multi-start re-solve over every observation."""
        self.R = self._floored(self.configured_var_ if self.configured_var_ is not None else float(self.R[0, 0]))
        tree = not isinstance(self.prior_, Chain)
        if measures_positions(self.sensor, tree) and len(self.ys_) >= MIN_ALIGN_ROWS:
            ys = np.array(self.ys_)
            ys = ys if tree else ys[:, :3]  # a tree's: every marker's point (NaN: not seen)
            alignment = align_prior(self.prior_, np.array(self.thetas_), ys, seed=self.seed)
            if alignment.applied:
                aligned = alignment.apply(self.prior_)
                self.prior_ = aligned
                self.x_prior_ = aligned.params()
                self.reference_ = np.array(aligned.points)
                self.set_estimate(self.x_prior_, self.P)
                self.n_realigned_ += 1
        return self.resolve(multistart=True)

    def resolve(self, multistart: bool = True) -> RobustFilter:
        """Re-solve the MAP problem over all observations so far; restart the filter (and the track) at the best
        solution, or the track alone for a polish with ``polish_restarts_filter`` false."""
        thetas, ys = np.array(self.thetas_), np.array(self.ys_)
        x_filter = self.x.copy()
        # a bending body's gravity torques from the current estimate, not the prior's geometry
        self.prior_ = self.prior_.with_torques_from(self.chain_)
        self.chain_ = self.chain_.with_torques_from(self.chain_)
        # a polish starts from the posterior track where there is one (the nearer the MAP); a multi-start
        # re-solve from the filter's estimate as well
        starts = [self.x if self.track_chain_ is None else self.track_chain_.params()]
        if multistart:
            if self.track_chain_ is not None:
                starts.append(self.x)
            starts += [self.x_prior_, *box_starts(self.prior_, self.prior_sd_, self.n_starts - 2, self.rng_)]
        fit = multistart_map(np.array(starts), thetas, ys, self._sigma(), self.prior_, self.prior_sd_,
                             self.start_max_nfev, self.polish_max_nfev, self.sensor)  # fmt: skip
        m = len(ys)
        ys, self.n_outliers_ = self.without_outliers(fit.x, thetas, ys)
        if self.n_outliers_:  # the MAP of the observations without them
            fit = map_fit(fit.x, thetas, ys, self._sigma(), self.prior_, self.prior_sd_, self.polish_max_nfev,
                          sensor=self.sensor)  # fmt: skip
        entries = int(self.sensor.seen_entries(ys).sum())  # every marker seen: m d
        r = self.rank_
        if not (multistart or self.polish_restarts_filter) and self.posterior_track:
            # the track alone moves to the MAP: the filter, which the selectors plan with, keeps its x, P, R
            self._start_track(fit.x, fit.P)
            self.n_resolves_ += 1
            return self
        if self.adapt_noise and entries > 2 * r:  # residual variance of the fit, per coordinate
            self.R = self._floored(fit.residual_ss_m2 / (entries - r))
            fit = map_fit(fit.x, thetas, ys, self._sigma(), self.prior_, self.prior_sd_, self.polish_max_nfev,
                          sensor=self.sensor)  # fmt: skip
        self.set_estimate(fit.x, fit.P)
        if multistart:
            self._schedule_after_move(m, x_filter)
        if self.posterior_track:
            self._start_track(self.x, self.P)
        self.clock_ = self._clock_after_resolve(m, self.resolve_noise_fraction if multistart else self.polish_noise_fraction)
        self.nis_.clear()
        self.nis_dims_.clear()
        self.n_resolves_ += 1
        self.last_resolve_obs_ = m
        return self

    def _checkpoint_obs(self, c: float) -> int:
        """The observation count of ``c`` × r/d observations, rounded up (at least 1)."""
        return max(1, math.ceil(c * self.rank_ / self.sensor.dim))

    def _schedule_after_move(self, m: int, x_filter: np.ndarray) -> None:
        """Record how far a multi-start re-solve of ``m`` observations moved the filter's estimate
        ``x_filter`` (mean squared move per observable direction, whitened by the new posterior), and with
        ``resolve_again_move`` set, schedule an early re-solve at the next multiple of r/d observations if it
        moved further."""
        U = self.chain_.observable_basis()  # (6n+3, r), orthonormal columns
        move = U.T @ (self.x - x_filter)
        self.last_resolve_move_ = float(move @ np.linalg.solve(U.T @ self.P @ U, move)) / U.shape[1]
        self.extra_resolve_obs_ = 0
        if self.rank_ == 0:  # no configuration it was given shows a marker: every checkpoint is 1
            return
        again = self._checkpoint_obs(m * self.sensor.dim // self.rank_ + 1)  # the next multiple of r/d after m
        if self.resolve_again_move is not None and self.last_resolve_move_ > self.resolve_again_move \
                and again <= max(self.checkpoints_, default=0):
            self.extra_resolve_obs_ = again

    def _clock_after_resolve(self, m: int, f: float | None) -> float:
        """The decay clock after a re-solve of ``m`` observations: at least m (the fit holds them all),
        later where the posterior justifies less noise than the schedule's, σ_Q²(t) = f v̄ / m with v̄ the
        posterior's mean variance on the observable directions (inf: none at all, for f = 0)."""
        clock = float(m)
        if f is None or self.q0_ == 0.0:
            return clock
        U = self.chain_.observable_basis()
        target = f * float(np.trace(U.T @ self.P @ U)) / (U.shape[1] * m)
        if target <= 0.0:
            return math.inf
        # q0 (t0 / (t0 + t))² = target  ⇔  t = t0 (√(q0 / target) − 1)
        return max(clock, self.decay_obs * (math.sqrt(self.q0_ / target) - 1.0))

    recovers = True

    def report(self) -> tuple[dict, list[str]]:
        """The re-solves, alarms and the noise estimate against the configured noise."""
        out = {"resolves": {"count": self.n_resolves_, "last_at_observation": self.last_resolve_obs_,
                            "inconsistency_alarms": self.n_inconsistent_, "runaway_noise_alarms": self.n_runaway_,
                            "realigned_to_measurement_frame": self.n_realigned_},
               "outliers": {"left_out_by_last_resolve": self.n_outliers_, "skipped_by_filter": self.n_gross_,
                            "alpha": self.outlier_alpha}}  # fmt: skip
        warnings = []
        if self.n_outliers_:
            seen = int(self.sensor.seen_entries(np.array(self.ys_[: self.last_resolve_obs_])).sum()) // self.sensor.marker_dim
            warnings.append(f"{self.n_outliers_} of the {seen} marker measurements of the last re-solve are gross "
                            "outliers (a tracker glitch or a misdetection?): the learner left them out "
                            f"(estimator.outlier_alpha={self.outlier_alpha:g})")  # fmt: skip
        unit = self.sensor.unit.split(",")[0]
        scale, shown = (1e3, "mm") if unit == "m" else (1.0, unit)
        if self.n_runaway_:
            warnings.append(f"the noise estimate ran away from the configured sd {self._configured_sd() * scale:.3g} "
                            f"{shown} {self.n_runaway_} time(s); the learner re-solved from many starts"
                            + (" and re-aligned its prior to the measurement frame" if self.n_realigned_ else ""))  # fmt: skip
        if self.configured_var_ is not None and self.R[0, 0] > self.runaway_ratio**2 * self.configured_var_:
            warnings.append(f"the model does not fit the data: the residual sd {math.sqrt(self.R[0, 0]) * scale:.3g} "
                            f"{shown} is over {self.runaway_ratio:g}x the configured "
                            f"{self._configured_sd() * scale:.3g} {shown}; check the robot, the marker, the joint "
                            "order and the units, or set noise.measurement_var_m2 to the sensor's real noise")  # fmt: skip
        return out, warnings

    def _configured_sd(self) -> float:
        return math.sqrt(self.configured_var_) if self.configured_var_ is not None else float("nan")

    def _floored(self, var_m2: float) -> np.ndarray:
        """σ² diag(shape) (d, d), σ never below ``min_noise_sd_m`` (no sensor is better; noise-free data
        would otherwise drive R to zero and the filter to infinite confidence)."""
        return max(var_m2, self.min_noise_sd_m**2) * np.diag(self.shape_)

    def _sigma(self):
        """The standard deviations (d,) map_fit whitens with."""
        return np.sqrt(np.diag(self.R))

    @property
    def measurement_cov(self) -> np.ndarray:
        return self.R

    @property
    def measurement_var_m2(self) -> float:
        """The current estimate of σ_R² (m² per coordinate)."""
        return float(self.R[0, 0])
