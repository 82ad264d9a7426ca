"""Benchmark: speed and quality of choosing the next configuration (issue 3 targets).

Filter states are taken from real RLS runs (ten steps from 5 to 300 of three random-exploration
runs, seeds 0-2, from the sim initial error: 30 states), so the criterion sees realistic covariances. For baltazar and arm12
it prints, in one run:
  - criterion evaluations per second: compiled single call (nlopt's path) and batch (pool), next
    to a plain numpy closed form and the Joseph-form oracle (tests/oracles.py);
  - DIRECT-L selection time at budgets 500, 1000 (default) and 2000; pool of 10,000; BO;
  - quality: gain of the chosen configuration / best gain among 100,000 random candidates.
Times are medians over the states (and repeats); quality is the median and the minimum.
"""

from __future__ import annotations

import copy
import math
import statistics
import sys
import time
from pathlib import Path

import bodyschema  # noqa: F401  first, before numpy: the numeric kernels every run pins (bodyschema.numerics)

# isort: split
import numpy as np

from bodyschema import criteria, robots
from bodyschema.body.kinematics import forward_and_jacobian, transform_chain
from bodyschema.config import load_sensor_preset
from bodyschema.estimators.rls import RLS
from bodyschema.observations import NoiseModel, SimulatedWorld
from bodyschema.selectors.bayesopt import BayesOptSelector
from bodyschema.selectors.direct import DirectSelector
from bodyschema.selectors.pool import PoolSelector

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the test oracle, not part of the package
from oracles import reference_gain  # noqa: E402

STATE_STEPS = (5, 10, 20, 30, 50, 75, 100, 150, 200, 300)
RUN_SEEDS = (0, 1, 2)


def filter_states(robot, seed=0):
    rng = np.random.default_rng(seed)
    noise = NoiseModel(1e-4, 1e-8)
    angle = math.radians(30)
    est = RLS().start(robots.perturb(robot.chain, rng, angle, 0.15),
                      robots.prior_variance(robot.n_joints, angle, 0.15, "uniform"), noise)  # fmt: skip
    world = SimulatedWorld(robot, noise, rng)
    states = []
    for step in range(1, max(STATE_STEPS) + 1):
        theta = robot.sample(rng)
        est.update(theta, world.observe(theta))
        if step in STATE_STEPS:
            snapshot = RLS().start(est.chain, np.ones(est.chain.n_params), noise)
            snapshot.P = est.P.copy()
            states.append(snapshot)
    return states


def plain_numpy_gain(chain, P, PGP, R, theta):
    """The closed form in plain numpy, one candidate at a time (what a first version would do)."""
    _, H = forward_and_jacobian(chain, theta)
    S = H @ P @ H.T + R
    return float(np.trace(np.linalg.solve(S, H @ PGP @ H.T)))


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def main() -> None:
    rng = np.random.default_rng(1)
    criterion = criteria.get("a_opt")
    print(f"selection benchmark (criterion a_opt; medians over filter states at steps {STATE_STEPS} "
          f"of runs with seeds {RUN_SEEDS})")  # fmt: skip
    for name in ("baltazar", "arm12"):
        robot = robots.load(name)
        states = [state for seed in RUN_SEEDS for state in filter_states(robot, seed)]
        prepared = [criterion.prepare(s.chain, s.P, s.measurement_cov, robot, rng) for s in states]
        best = [p.gains(robot.sample(rng, 100_000)).max() for p in prepared]
        p0 = prepared[len(prepared) // 2]
        cands = robot.sample(rng, 10_000)
        p0.gains(cands[:2])
        print(f"\n{name} ({robot.n_joints} joints, {robot.chain.n_params} parameters)")

        t_single = min(timed(lambda: [p0.gain(cands[k]) for k in range(5000)])[0] for _ in range(3)) / 5000
        t_batch = min(timed(lambda: p0.gains(cands))[0] for _ in range(3)) / len(cands)
        PGP = p0.P @ p0.P
        t_numpy = timed(lambda: [plain_numpy_gain(p0.chain, p0.P, PGP, p0.R, cands[k]) for k in range(500)])[0] / 500
        t_ref = timed(lambda: [reference_gain(p0.chain, p0.P, p0.R, p0.G, cands[k]) for k in range(200)])[0] / 200
        print("  criterion evaluations per second")
        for label, t in (("compiled, single call (nlopt path)", t_single), ("compiled, batch (pool path)", t_batch),
                         ("plain numpy closed form, per candidate", t_numpy),
                         ("Joseph-form oracle (reference.py)", t_ref)):  # fmt: skip
            print(f"    {label:42s} {1 / t:12,.0f}/s  {t * 1e6:9.2f} µs  {t_ref / t:7.1f}x oracle")
        print(f"    -> 2000 evaluations: compiled {2000 * t_single * 1e3:.1f} ms, plain numpy {2000 * t_numpy:.2f} s")
        # the same state seen by a stereo head (4 pixel rows) and by a single camera: the compiled pixel kernel
        for preset in ("pixel", "stereo"):
            cfg = load_sensor_preset(preset, position_m=[-0.6, 0.0, 0.3], look_at_m=[0.3, 0.0, 0.0])
            seen_by = robot.with_sensor(cfg.build())
            # the estimate in camera 1's frame (P kept: only the time matters here), behind the arm's base
            chain = transform_chain(p0.chain, *cfg.frame)
            pixel = criterion.prepare(chain, p0.P, np.eye(seen_by.sensor.dim), seen_by, rng)
            seen = float(seen_by.sees(chain, cands[:5000]).mean())
            pixel.gains(cands[:2])
            t_pixel = min(timed(lambda: [pixel.gain(cands[k]) for k in range(5000)])[0] for _ in range(3)) / 5000
            print(f"    {'compiled ' + preset + ', single call':42s} {1 / t_pixel:12,.0f}/s  {t_pixel * 1e6:9.2f} µs  "
                  f"{t_pixel / t_single:7.2f}x the point sensor's ({seen:.0%} of candidates seen)")  # fmt: skip

        print(f"  {'selector':30s} {'median time':>12s} {'quality median':>15s} {'min':>6s} {'>= 0.97':>9s}")
        rows = []
        for budget in (500, 1000, 2000):
            rows.append((f"DIRECT-L, {budget} evals", DirectSelector(max_evals=budget), 2))
        rows.append(("DIRECT-L, 1000, cosine map", DirectSelector(max_evals=1000, box_map="cosine"), 2))
        rows.append(("DIRECT (unbiased), 1000 evals", DirectSelector(max_evals=1000, algorithm="GN_DIRECT"), 2))
        rows.append(("pool, 10,000 candidates", PoolSelector(n_candidates=10_000), 3))
        rows.append(("BO, 60 evals (30 LHS)", BayesOptSelector(), 1))
        for label, selector, repeats in rows:
            times, quality = [], []
            selector.propose(states[0], robot, rng)  # warm-up: compile, first GP fit
            for state, prep, b in zip(states, prepared, best):
                for _ in range(repeats):
                    t, theta = timed(lambda: selector.propose(state, robot, rng))
                    times.append(t)
                quality.append(prep.gain(theta) / b)
            share = sum(q >= 0.97 for q in quality) / len(quality)
            print(f"  {label:30s} {statistics.median(times) * 1e3:9.1f} ms {statistics.median(quality):15.3f}"
                  f" {min(quality):6.3f} {share:9.0%}")  # fmt: skip


def tree_states(name: str, known: list[str], seed: int, steps=(10, 30, 60)):
    """Filter states of a tree seen by its head cameras (stereo pixels, 1 px), from a CAD-like prior
    (init=nominal: 5 deg / 3 cm) after ``steps`` random observations: (robot, states)."""
    from bodyschema.config import InitConfig, RobotConfig

    robot = RobotConfig(name=name, known=known).load()
    cfg = load_sensor_preset("head_stereo")
    robot = cfg.place(robot)
    robot = robot.with_sensor(cfg.build(robot.chain, robot))
    rng = np.random.default_rng(seed)
    init = InitConfig(angle_deg=5.0, length_m=0.03)
    prior = robots.perturb_body(robot.chain, rng, init.angle_rad, init.length_m)
    noise = NoiseModel(1.0, 1e-8)  # one pixel²
    est = RLS().start(prior, init.prior_variance_for(prior), noise, robot.sensor)
    world = SimulatedWorld(robot, noise, rng)
    states = []
    for step in range(1, max(steps) + 1):
        theta = robot.sample(rng)
        y = world.observe(theta)
        if y is not None:
            est.update(theta, y)
        if step in steps:
            states.append(copy.deepcopy(est))
    return robot, states


def whole_body() -> None:
    """A DIRECT-L selection (1000 evaluations) over iCub's upper body — 20 joints, two hands, the head's
    stereo pair — against the same selection over arm12 with a point sensor, in this run."""
    rng = np.random.default_rng(2)
    arm12 = robots.load("arm12")
    arm_states = [filter_states(arm12, seed)[k] for seed in RUN_SEEDS for k in (1, 3, 5)]
    icub, icub_states = None, []
    for seed in RUN_SEEDS:
        icub, found = tree_states("icub_upper", ["*.mount"], seed)
        icub_states += found
    selector = DirectSelector(max_evals=1000)
    print("\nwhole body: DIRECT-L, 1000 evaluations (median over filter states; ratio to arm12 in this run)")
    times = {}
    for label, robot, states in (("arm12, point sensor", arm12, arm_states),
                                 ("icub_upper, head stereo, 2 hands", icub, icub_states)):  # fmt: skip
        selector.propose(states[0], robot, rng)  # warm-up: compile
        times[label] = statistics.median(timed(lambda: selector.propose(s, robot, rng))[0] for s in states for _ in range(2))
    reference = times["arm12, point sensor"]
    for label, t in times.items():
        print(f"  {label:34s} {t * 1e3:9.1f} ms  {t / reference:6.2f}x arm12")


if __name__ == "__main__":
    main()
    whole_body()
