"""Two arms share a torso: learning the tree from both hands against each arm's chain alone.

``robot=dual_arm`` (a 3-joint torso, two 7-joint arms) is observed by a fixed 3-D tracker at random
configurations, both hands in every row (σ = 1 mm by default). From the same rows and the same prior
(``init=sim``'s box scaled by ``--init-scale``), the batch MAP fit learns (a) the tree from both hands
and (b) each arm's chain — torso + arm, one hand — from that hand's columns alone. The table gives,
per seed, the torso joints' median axis and location errors of the tree and of each chain, and each
hand's mean held-out error (500 noise-free configurations) for both.

    python scripts/measure_shared_torso.py --seeds 100-119 --rows 200 --out outputs/shared_torso.csv
"""

from __future__ import annotations

import argparse
import math

import bodyschema  # noqa: F401  first, before numpy: the numeric kernels every run pins (bodyschema.numerics)

# isort: split
import numpy as np
import pandas as pd

from bodyschema import metrics, robots
from bodyschema.body.kinematics import Chain
from bodyschema.estimators.batch import map_fit
from bodyschema.sensors import POINT

TORSO = 3


def _chain_of(body, marker: str) -> Chain:
    """One hand's path through the tree as a serial chain (torso + arm, that marker)."""
    m = body.marker(marker)
    path = list(body.path(m.joint))
    return Chain(body.axes[path], body.points[path], m.position)


def _joint_errors(true: Chain, est: Chain) -> tuple[np.ndarray, np.ndarray]:
    errors = metrics.joint_errors(true, est)
    return errors.axis_err_deg, errors.loc_err_m


def measure(seed: int, rows: int, sigma_m: float, init_scale: float) -> dict:
    truth = robots.load("dual_arm")
    body = truth.chain
    rng = np.random.default_rng(seed)
    angle, length = math.radians(30.0) * init_scale, 0.15 * init_scale
    prior = robots.perturb(body, rng, angle, length)
    axis_var, point_var = robots.box_variances(angle, length, "uniform")
    sensor = POINT.for_markers(body.marker_names)
    thetas = truth.sample(rng, rows)
    ys = sensor.predict(body, thetas) + sigma_m * rng.standard_normal((rows, sensor.dim))
    heldout = truth.sample(rng, 500)
    var = prior.layout.prior_variance({"twist": (axis_var, point_var), "marker": point_var})
    fit = map_fit(prior.params(), thetas, ys, sigma_m, prior, np.sqrt(var), 200, sensor=sensor)
    tree = prior.with_params(fit.x).canonical()
    out = {"seed": seed, "rows": rows}
    torso_tree = [_joint_errors(_chain_of(body, "right_hand"), _chain_of(tree, "right_hand"))]
    for k, hand in enumerate(body.marker_names):
        true_chain, prior_chain = _chain_of(body, hand), _chain_of(prior, hand)
        columns = thetas[:, [j for j in range(truth.n_joints) if j in body.path(body.marker(hand).joint)]]
        chain_var = prior_chain.layout.prior_variance({"twist": (axis_var, point_var), "marker": point_var})
        chain_fit = map_fit(prior_chain.params(), columns, ys[:, 3 * k : 3 * k + 3], sigma_m, prior_chain,
                            np.sqrt(chain_var), 200)  # fmt: skip
        chain = prior_chain.with_params(chain_fit.x).canonical()
        axis_c, loc_c = _joint_errors(true_chain, chain)
        out[f"torso_axis_deg_{hand}_chain"] = float(np.median(axis_c[:TORSO]))
        out[f"torso_loc_mm_{hand}_chain"] = float(np.median(loc_c[:TORSO]) * 1e3)
        path = list(body.path(body.marker(hand).joint))
        held = heldout[:, path]
        out[f"pred_mm_{hand}_chain"] = float(np.mean(np.linalg.norm(chain.forward(held) - true_chain.forward(held),
                                                                    axis=1)) * 1e3)  # fmt: skip
        out[f"pred_mm_{hand}_tree"] = float(np.mean(np.linalg.norm(tree.marker_position(heldout, hand)
                                                                   - body.marker_position(heldout, hand), axis=1)) * 1e3)  # fmt: skip
    axis_t, loc_t = torso_tree[0]
    out["torso_axis_deg_tree"] = float(np.median(axis_t[:TORSO]))
    out["torso_loc_mm_tree"] = float(np.median(loc_t[:TORSO]) * 1e3)
    return out


def _seeds(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="100-119")
    parser.add_argument("--rows", type=int, default=200)
    parser.add_argument("--sigma-m", type=float, default=1e-3)
    parser.add_argument("--init-scale", type=float, default=0.2, help="the init=sim box times this (default 6 deg / 3 cm)")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    table = pd.DataFrame([measure(s, args.rows, args.sigma_m, args.init_scale) for s in _seeds(args.seeds)])
    if args.out:
        table.to_csv(args.out, index=False)
    medians = table.drop(columns=["seed", "rows"]).median()
    print(medians.to_string(float_format=lambda v: f"{v:.4g}"))
    for hand in ("right_hand", "left_hand"):
        better = (table["torso_axis_deg_tree"] < table[f"torso_axis_deg_{hand}_chain"]).mean()
        print(f"torso axis error lower with the tree than the {hand} chain in {better:.0%} of seeds")


if __name__ == "__main__":
    main()
