"""Recorded data in a tracker's frame: the default learner against a batch fit of the same rows.

For each arm (UR5, Panda, xArm7 from example-robot-data) a data set is written by
``bodyschema-dataset`` (σ = 0.5 mm, a build error of 1° / 5 mm against the URDF, so the prior is the
URDF and not the truth), and its positions are expressed in random tracker frames: any rotation
(uniform on SO(3)) and offsets up to 3 m; the UR5 also in the frame rotated 30° about z and shifted
(1.5, 0.5, 0.3) m. Each case is learned with ``steps=all`` by the default learner and by
``estimator=batch``; the table gives both held-out errors, their ratio and the frame found.

    python scripts/measure_tracker_frames.py --frames 20 --out outputs/tracker_frames.csv
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

import bodyschema  # noqa: F401  first, before numpy: the numeric kernels every run pins (bodyschema.numerics)

# isort: split
import numpy as np
import pandas as pd
from hydra import compose, initialize_config_module
from scipy.spatial.transform import Rotation

from bodyschema.config import RunConfig
from bodyschema.datasets import main as dataset_main
from bodyschema.runner import run

ROBOTS_DIR = next(Path(sys.prefix).glob("lib/python3*/site-packages/cmeel.prefix/share/example-robot-data/robots"))
ARMS = {  # name: (URDF, base link, tip link, marker in the tip frame)
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "base_link", "tool0", (0.05, 0.03, 0.1)),
    "panda": ("panda_description/urdf/panda.urdf", "panda_link0", "panda_hand", (0.03, -0.02, 0.1)),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", "link_base", "link7", (0.04, 0.02, 0.08)),
}
SIGMA_M = 5e-4


def _learn(arm: str, data: Path, out: Path, estimator: str) -> dict:
    urdf, base, tip, marker = ARMS[arm]
    overrides = ["robot=urdf", f"robot.path={ROBOTS_DIR / urdf}", f"robot.base_link={base}", f"robot.tip_link={tip}",
                 f"robot.marker=[{','.join(map(str, marker))}]", "world=dataset", f"world.path={data}", "steps=all",
                 f"noise.measurement_var_m2={SIGMA_M**2}", f"estimator={estimator}", "progress=false"]  # fmt: skip
    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
        cfg = RunConfig.from_dictconfig(compose(config_name="config", overrides=overrides))
    run(cfg, out)
    summary = pd.read_csv(out / "summary.csv").iloc[0]
    diagnostics = json.loads((out / "diagnostics.json").read_text())
    return {"pred_err_m": float(summary["final_pred_err_m"]), "diagnostics": diagnostics}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=20, help="random tracker frames per arm")
    parser.add_argument("--seed", type=int, default=1000, help="seeds the frames (not a seed the tests use)")
    parser.add_argument("--arms", nargs="+", default=list(ARMS))
    parser.add_argument("--out", type=Path, default=Path("outputs/tracker_frames.csv"))
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for arm in args.arms:
            urdf, base, tip, marker = ARMS[arm]
            base_csv = tmp / f"{arm}.csv"
            dataset_main(["--robot", str(ROBOTS_DIR / urdf), "--base-link", base, "--tip-link", tip, "--marker",
                          *map(str, marker), "--rows", "500", "--sensor-var-m2", str(SIGMA_M**2),
                          "--build-error-deg", "1", "--build-error-m", "0.005", "--seed", str(args.seed),
                          "--out", str(base_csv)])  # fmt: skip
            table = pd.read_csv(base_csv)
            frames = [("issue: 30° about z, (1.5, 0.5, 0.3) m", Rotation.from_euler("z", 30, degrees=True),
                       np.array([1.5, 0.5, 0.3]))] if arm == "ur5" else []  # fmt: skip
            frames += [(f"random {k}", Rotation.random(random_state=rng), rng.uniform(-3.0, 3.0, 3))
                       for k in range(args.frames)]  # fmt: skip
            for label, rotation, shift in frames:
                moved = table.copy()
                moved[["x", "y", "z"]] = rotation.apply(table[["x", "y", "z"]].to_numpy()) + shift
                data = tmp / f"{arm}_frame.csv"
                moved.to_csv(data, index=False, float_format="%.17g")
                default = _learn(arm, data, tmp / "default", "robust")
                batch = _learn(arm, data, tmp / "batch", "batch")
                found = default["diagnostics"]["frame_alignment"]
                row = {"arm": arm, "frame": label, "rotation_deg": math.degrees(rotation.magnitude()),
                       "offset_m": float(np.linalg.norm(shift)), "found_rotation_deg": found["rotation_deg"],
                       "applied": found["applied"], "default_pred_err_mm": default["pred_err_m"] * 1e3,
                       "batch_pred_err_mm": batch["pred_err_m"] * 1e3,
                       "ratio": default["pred_err_m"] / batch["pred_err_m"],
                       "warnings": len(default["diagnostics"]["warnings"])}  # fmt: skip
                rows.append(row)
                print(", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()),
                      flush=True)  # fmt: skip
    result = pd.DataFrame(rows)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    result.to_csv(args.out, index=False)
    print(f"{args.out}: {len(result)} cases; ratio default/batch: max {result['ratio'].max():.4f}, median "
          f"{result['ratio'].median():.4f}; within 5 %: {(result['ratio'] <= 1.05).sum()} of {len(result)}")  # fmt: skip


if __name__ == "__main__":
    main()
