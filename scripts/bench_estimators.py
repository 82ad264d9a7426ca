"""Benchmark: update cost per observation of every estimator on arm12, and per-step cost over a run.

The robust learner's cost includes its re-solves: its per-update figure is the mean over a whole
run of 1000 updates (checkpoints and polishes included), and one multi-start re-solve on baltazar4
with 200 observations is timed on its own.

The batch reference refits on all data every ``refit_every`` observations, so its cost per
observation grows with the data; it is measured after 100 and after 500 observations. The last
table runs the real runner (RLS + DIRECT-L, 1000 steps) and compares the median step time of
steps 1-100 with steps 901-1000: an online learner's step must not grow with the step count.
"""

from __future__ import annotations

import math
import statistics
import tempfile
import time

import bodyschema  # noqa: F401  first, before numpy: the numeric kernels every run pins (bodyschema.numerics)

# isort: split
import numpy as np
import pandas as pd
from hydra import compose, initialize_config_module

from bodyschema import robots
from bodyschema.config import RunConfig
from bodyschema.estimators.batch import BatchMAP
from bodyschema.estimators.hersch import Hersch
from bodyschema.estimators.rls import RLS
from bodyschema.estimators.robust import RobustFilter
from bodyschema.estimators.sgd import SGD
from bodyschema.estimators.ukf import UKF
from bodyschema.observations import NoiseModel, SimulatedWorld
from bodyschema.runner import run


def per_update(estimator, robot, n_warm: int, n_timed: int) -> float:
    rng = np.random.default_rng(0)
    noise = NoiseModel(1e-4, 1e-8)
    angle = math.radians(30)
    estimator.start(robots.perturb(robot.chain, rng, angle, 0.15),
                    robots.prior_variance(robot.n_joints, angle, 0.15, "uniform"), noise)  # fmt: skip
    world = SimulatedWorld(robot, noise, rng)
    data = [(t, world.observe(t)) for t in robot.sample(rng, n_warm + n_timed)]
    for theta, y in data[:n_warm]:
        estimator.update(theta, y)
    t0 = time.perf_counter()
    for theta, y in data[n_warm:]:
        estimator.update(theta, y)
    return (time.perf_counter() - t0) / n_timed


def main() -> None:
    robot = robots.load("arm12")
    print("arm12 (75 parameters): estimator update cost per observation")
    rows = [
        ("rls (EKF, Joseph form)", lambda: RLS(), 20, 500),
        ("robust, mean of 1000 updates with re-solves", lambda: RobustFilter(), 0, 1000),
        ("ukf (151 sigma points)", lambda: UKF(), 20, 300),
        ("hersch (4 updates per sample)", lambda: Hersch(), 20, 500),
        ("sgd", lambda: SGD(), 20, 500),
        ("batch, refit every 10, at 100 obs", lambda: BatchMAP(refit_every=10), 90, 20),
        ("batch, refit every 10, at 500 obs", lambda: BatchMAP(refit_every=10), 490, 20),
    ]
    reference = None
    for label, make, warm, timed in rows:
        t = per_update(make(), robot, warm, timed)
        reference = reference or t
        print(f"  {label:36s} {t * 1e3:9.3f} ms  {t / reference:7.1f}x rls")

    resolve_time(robots.load("baltazar4"), 200)
    mean_step = {}
    for method in ("rls_direct", "robust_direct"):
        with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
            cfg = RunConfig.from_dictconfig(compose(config_name="config", overrides=[
                f"method={method}", "robot=arm12", "steps=1000", "eval_every=100", "n_heldout=100"]))  # fmt: skip
        with tempfile.TemporaryDirectory() as out:
            run(cfg, out)
            timing = pd.read_csv(f"{out}/timing.csv")
        total = timing["select_time_s"] + timing["update_time_s"]
        mean_step[method] = total.mean()
        early = statistics.median(total[timing["step"] <= 100])
        late = statistics.median(total[timing["step"] > 900])
        print(f"\narm12 run, {method} (DIRECT-L, 1000 evaluations), time per step")
        print(f"  median, steps   1-100   {early * 1e3:8.2f} ms")
        print(f"  median, steps 901-1000  {late * 1e3:8.2f} ms   ratio {late / early:.2f} (1.0 = no growth with the step count)")
        print(f"  mean over the run       {total.mean() * 1e3:8.2f} ms (re-solves included)")
    print(f"\nrobust_direct / rls_direct mean step cost on arm12: {mean_step['robust_direct'] / mean_step['rls_direct']:.2f}x "
          "(bar: <= 3x)")


def resolve_time(robot, n_obs: int) -> None:
    """One multi-start re-solve on ``n_obs`` observations, against one RLS update measured beside it."""
    rng = np.random.default_rng(0)
    angle = math.radians(90)
    noise = NoiseModel(1e-2, 5e-3, 9e-4)
    prior_var = robots.prior_variance(robot.n_joints, angle, 0.8, "exact")
    est = RobustFilter(resolve_at=(), polish_until_obs=0).start(robots.perturb(robot.chain, rng, angle, 0.8, "exact"),
                                                                prior_var, noise)  # fmt: skip
    world = SimulatedWorld(robot, noise, rng)
    for theta in robot.sample(rng, n_obs):
        est.update(theta, world.observe(theta))
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        est.resolve(multistart=True)
        times.append(time.perf_counter() - t0)
    rls = per_update(RLS(), robot, 20, 200)
    print(f"\n{robot.name}, one multi-start re-solve ({est.n_starts} starts) on {n_obs} observations: "
          f"{statistics.median(times):.3f} s (bar: <= 2 s) = {statistics.median(times) / rls:.0f}x one RLS update "
          f"({rls * 1e3:.3f} ms)")


if __name__ == "__main__":
    main()
