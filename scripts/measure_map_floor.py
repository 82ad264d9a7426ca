"""The floor of fig5_real's error curves: the batch MAP of each run's own observations, as the run goes.

    python scripts/measure_map_floor.py --seeds 0-19 --out results/fig5_real/map_floor.csv.xz

For each seed and robust method of ``experiment=fig5_real``, the run is the runner's own loop (the same
selections, observations and estimates as ``bodyschema-run``; the reported errors are those of
``metrics.csv``). At every evaluation from ``--start`` observations on, it also fits the batch MAP
(Levenberg–Marquardt on the objective the robust learner's own re-solves minimise: its prior and its
measurement covariance at that step) to every row observed so far — from the estimate and from
the previous evaluation's MAP, keeping the lower cost — and evaluates it with the run's own metric.

No estimator of a run's data can be expected to be smoother than their MAP: the median MAP curve's rise
above its running minimum is the part of a median curve's rise that the data themselves carry (REPORT.md,
"After its re-solves"). The table has, per method, seed and step, the reported ``orient_err_deg`` and
``loc_err_m`` and the MAP's ``map_orient_err_deg`` and ``map_loc_err_m``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import bodyschema  # noqa: F401  first, before numpy: the numeric kernels every run pins (bodyschema.numerics)

# isort: split
import numpy as np
from hydra import compose, initialize_config_module
from measure_sensors import seeds_from, write_rows  # scripts/ is on the path when this script runs

from bodyschema.assembly import RunState, fresh_state
from bodyschema.config import RunConfig
from bodyschema.estimators.batch import map_fit
from bodyschema.runner import learn

METHODS = ("robust_direct", "robust_random")
MAP_MAX_NFEV = 100


class MapProbe:
    """Stands in for the run's recorder: at each evaluation, the reported errors and the MAP's."""

    def __init__(self, state: RunState, start: int):
        self.state, self.start, self.rows, self.map_x = state, start, [], None

    def evaluate(self, step: int) -> None:
        state, est = self.state, self.state.estimator
        if step < self.start:
            return
        chain = est.chain
        thetas, ys = np.array(state.observed), np.array(state.observed_y)
        # the objective the robust learner's own re-solves minimise: its (canonical) prior, and its R now
        sigma = np.sqrt(np.diag(est.measurement_cov))
        starts = [chain.params()] + ([] if self.map_x is None else [self.map_x])
        fits = [map_fit(x0, thetas, ys, sigma, est.prior_, est.prior_sd_, MAP_MAX_NFEV, covariance=False,
                        sensor=state.learner_robot.sensor) for x0 in starts]  # fmt: skip
        self.map_x = min(fits, key=lambda f: f.cost).x
        reported, best = state.world.evaluate(chain), state.world.evaluate(chain.with_params(self.map_x))
        self.rows.append({"step": step, "orient_err_deg": reported["orient_err_deg"],
                          "loc_err_m": reported["loc_err_m"], "map_orient_err_deg": best["orient_err_deg"],
                          "map_loc_err_m": best["loc_err_m"]})  # fmt: skip

    def timing(self, step: int, select_s: float, update_s: float) -> None:
        pass

    def checkpoint(self) -> None:
        pass


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0-19")
    parser.add_argument("--methods", nargs="*", default=list(METHODS), choices=METHODS)
    parser.add_argument("--start", type=int, default=200, help="first observation count with a MAP fit")
    parser.add_argument("--out", type=Path, default=Path("outputs/map_floor.csv"))
    args = parser.parse_args(argv)
    rows = []
    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
        for method in args.methods:
            for seed in seeds_from(args.seeds):
                cfg = RunConfig.from_dictconfig(compose("config", [
                    "experiment=fig5_real", f"method={method}", f"seed={seed}", "progress=false"]))  # fmt: skip
                noise = cfg.noise.model()
                state = fresh_state(cfg, noise)
                probe = MapProbe(state, args.start)
                learn(cfg, state, probe, noise)
                rows += [{"method": method, "seed": seed, **row} for row in probe.rows]
                last = probe.rows[-1]
                print(f"{method} seed {seed}: reported {last['orient_err_deg']:.3f}°, MAP "
                      f"{last['map_orient_err_deg']:.3f}° after {last['step']}", file=sys.stderr)  # fmt: skip
    write_rows(rows, args.out)


if __name__ == "__main__":
    main()
