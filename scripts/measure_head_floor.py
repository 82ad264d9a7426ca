"""What learning the humanoid's head and eyes costs its arm, in information alone (docs/body.md).

For each seed, ``setup=humanoid`` (head and camera mounts learned) and ``setup=humanoid_known_head``:
500 configurations drawn at random from the joint box and reached by the servoing head on the true
robot (``SimulatedWorld.measure``), the Fisher information of every learned block from the sensor's
Jacobian plus the run's prior, and the arm's relative orientation error (``orient_err_deg_hand``, the
run's own metric) of 200 draws from that posterior: the median error an efficient learner would reach
on those configurations. Prints ``seed, learned, known, ratio``.

    python scripts/measure_head_floor.py --seeds 0-1
"""

from __future__ import annotations

import argparse

import bodyschema  # noqa: F401  first, before numpy: the numeric kernels every run pins (bodyschema.numerics)

# isort: split
import numpy as np
from hydra import compose, initialize_config_module

from bodyschema.assembly import fresh_state
from bodyschema.config import RunConfig


def posterior_floor_deg(setup: str, seed: int, n_obs: int = 500, n_draws: int = 200) -> float:
    """Median ``orient_err_deg_hand`` over draws from the linearised posterior after ``n_obs`` random
    configurations (the truth's Jacobians, the run's prior variances)."""
    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
        cfg = RunConfig.from_dictconfig(compose("config", overrides=[f"setup={setup}", f"seed={seed}",
                                                                     "n_heldout=200"]))  # fmt: skip
    noise = cfg.noise.model()
    state = fresh_state(cfg, noise)
    world, rng = state.world, np.random.default_rng(1000 + seed)
    truth = world.robot
    thetas = []
    while len(thetas) < n_obs:
        reached, y = world.measure(truth.sample(rng))
        if y is not None:
            thetas.append(reached)
    chain, sensor = truth.chain, truth.sensor
    _, H = sensor.measure(chain, np.array(thetas))
    seen = np.repeat(sensor.sees_markers(chain, np.array(thetas)), sensor.marker_dim, axis=-1)
    U = chain.observable_basis()  # the learned blocks' identifiable coordinates (known blocks: none)
    HU = (H @ U) * seen[..., None] / sensor.sd(noise)[None, :, None]
    information = np.einsum("mdi,mdj->ij", HU, HU) + U.T @ np.diag(1.0 / state.prior_var) @ U
    L = np.linalg.cholesky(np.linalg.inv(information))
    x = chain.params()
    errors = [world.evaluate(chain.with_params(x + U @ (L @ rng.standard_normal(L.shape[0]))))["orient_err_deg_hand"]
              for _ in range(n_draws)]  # fmt: skip
    return float(np.median(errors))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0-1", help="a range LO-HI (inclusive)")
    args = parser.parse_args()
    lo, _, hi = args.seeds.partition("-")
    print("seed,learned_deg,known_deg,ratio")
    for seed in range(int(lo), int(hi or lo) + 1):
        learned, known = posterior_floor_deg("humanoid", seed), posterior_floor_deg("humanoid_known_head", seed)
        print(f"{seed},{learned:.5f},{known:.5f},{learned / known:.3f}", flush=True)


if __name__ == "__main__":
    main()
