"""Your robot, your data: a URDF as the nominal model, recorded measurements, learning, export.

The steps of docs/tutorial.md in Python. A simulated "real arm" (the URDF's geometry off by a few
millimetres and tenths of a degree, as a built arm is) and a tracker with 1 mm noise stand in for
your robot and your log file; with real data, start at step 2 with your own CSV.
Run: ``python examples/your_robot.py [OUT_DIR]``.
"""

import sys
from pathlib import Path

import bodyschema  # noqa: F401  first, before numpy: the numeric kernels every run pins (bodyschema.numerics)

# isort: split
import numpy as np
import pandas as pd

from bodyschema import Learner, datasets, metrics, robots, urdf
from bodyschema.observations import NoiseModel

here = Path(__file__).parent
out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("outputs/your_robot")
out.mkdir(parents=True, exist_ok=True)

# 1. The nominal model from the URDF: the chain base -> tool, the marker 3 cm / 4 cm off the tool frame.
nominal = urdf.from_urdf(here / "data" / "arm4.urdf", "base", "tool", marker=(0.03, 0.04, 0.0))
print(f"nominal model: {nominal.n_joints} joints {', '.join(nominal.joint_names)}")

# Stand-in for the real arm and its log: 400 measurements with 1 mm tracker noise.
real_arm = nominal.with_chain(robots.perturb(nominal.chain, np.random.default_rng(7), np.radians(1.0), 0.005))
datasets.write_dataset(out / "recorded.csv", real_arm, NoiseModel(1e-6), 400, np.random.default_rng(8))
log = pd.read_csv(out / "recorded.csv")
log.columns = [*nominal.joint_names, "x", "y", "z"]  # a log names its joints; bodyschema reads either form
log.to_csv(out / "recorded.csv", index=False, float_format="%.17g")

# 2. Read the recorded rows (validated: one-line errors name file, line and column) and hold out 20 %.
data = datasets.read_dataset(out / "recorded.csv", nominal.n_joints, joint_names=nominal.joint_names)
train, heldout = data.split(0.2, np.random.default_rng(0))

# 3. Learn, choosing the most informative remaining row each time (the pool criterion).
learner = Learner(nominal, estimator="rls", selector="pool", noise_var_m2=1e-6, seed=0)
remaining = list(range(len(train)))
for _ in range(120):
    k = remaining.pop(learner.choose(train.theta[remaining]))
    learner.observe(train.theta[k], train.y[k])


def heldout_mm(chain):
    return 1e3 * metrics.prediction_error_m(chain, heldout.theta, heldout.y).mean()


print(f"held-out error: nominal URDF {heldout_mm(nominal.chain):.2f} mm, learned "
      f"{heldout_mm(learner.robot.chain):.2f} mm after {learner.n_observations_} of {len(train)} rows "
      f"(tracker noise floor {1e3 * 1.6 * 1e-3:.1f} mm)")

# 4. Export: the learned robot as a URDF (and a YAML robot file); the URDF re-imports exactly.
(out / "learned.urdf").write_text(urdf.to_urdf_text(learner.robot))
robots.to_yaml(learner.robot, out / "learned.yaml")
again = urdf.from_urdf(out / "learned.urdf", "base_link", "marker")
gap = np.abs(again.chain.forward(heldout.theta) - learner.robot.chain.forward(heldout.theta)).max()
print(f"wrote {out / 'learned.urdf'} and {out / 'learned.yaml'} (re-import differs by {gap:.1e} m)")
