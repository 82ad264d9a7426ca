"""Measure the recorded-data compliance targets (docs/compliance.md) on data sets of our own, and write a table.

    python scripts/measure_compliance.py --seeds 300-309 --out results/compliance/recorded.csv

Per seed and robot (dual_arm, a tree; arm12, a chain) ``bodyschema-dataset`` writes a bending robot's
data set: every loaded joint sags by up to 0.5° (each joint's own peak in ±50 % of it), gravity tilted by
up to 3° about x and y (a tracker frame that is not level), the arm built 1° / 5 mm off its drawing,
1 mm tracker noise, 600 rows; the learner gets the drawing 5° / 2 cm off (``--prior-out``) and nothing
of the bending. It learns 200 rows with the robust learner — joint compliance with the gravity tilt
learned, chosen by ``pool`` and by ``random``; geometry only by ``pool`` — and the table records, per
run, the held-out error at every evaluated step, the final one, the worst step against the prior's,
and the online estimate's RMS whitened training residual against a batch MAP fit of the same model on
the same rows (``diagnostics.json``'s ``batch_comparison``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from contextlib import redirect_stdout
from io import StringIO
from pathlib import Path

import bodyschema  # noqa: F401  first, before numpy: the numeric kernels every run pins (bodyschema.numerics)

# isort: split
import numpy as np
import pandas as pd
from hydra import compose, initialize_config_module
from measure_sensors import seeds_from, write_rows  # scripts/ is on the path when this script runs

from bodyschema.config import RunConfig
from bodyschema.datasets import main as write_data
from bodyschema.runner import run

ROBOTS = ("dual_arm", "arm12")
#: (label, compliance model, selector)
RUNS = [("joint, pool", "joint", "pool"), ("joint, random", "joint", "random"), ("geometry only, pool", "none", "pool")]
STEPS = 200


def data_set(tmp: Path, robot: str, seed: int) -> tuple[Path, Path]:
    """The seed's bending data set and the prior the learner gets (written on first use)."""
    data, prior = tmp / f"{robot}-{seed}.csv", tmp / f"{robot}-{seed}-prior.yaml"
    if not data.exists():
        tilt = np.random.default_rng([seed, 3]).uniform(-3.0, 3.0, 2)
        with redirect_stdout(StringIO()):
            write_data(["--robot", robot, "--rows", "600", "--seed", str(seed), "--sensor-var-m2", "1e-6",
                        "--compliance-deg", "0.5", "--compliance-spread", "0.5", "--tilt-deg", *map(str, tilt),
                        "--build-error-deg", "1", "--build-error-m", "0.005", "--out", str(data),
                        "--prior-out", str(prior)])  # fmt: skip
    return data, prior


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="300-309")
    parser.add_argument("--out", type=Path, default=Path("outputs/compliance_recorded.csv"))
    args = parser.parse_args(argv)
    rows = []
    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"), \
            tempfile.TemporaryDirectory() as tmp:  # fmt: skip
        for robot in ROBOTS:
            for seed in seeds_from(args.seeds):
                data, prior = data_set(Path(tmp), robot, seed)
                for label, model, selector in RUNS:
                    overrides = ["world=dataset", f"world.path={data}", "robot=file", f"robot.path={prior}",
                                 f"compliance={model}", "compliance.gravity=learned", f"selector={selector}",
                                 "noise.measurement_var_m2=1e-6", f"steps={STEPS}", "eval_every=10", f"seed={seed}",
                                 "progress=false"]  # fmt: skip
                    cfg = RunConfig.from_dictconfig(compose("config", overrides))
                    out = Path(tmp) / f"{robot}-{seed}-{label}".replace(" ", "_").replace(",", "")
                    with redirect_stdout(StringIO()):
                        run(cfg, out)
                    metrics = pd.read_csv(out / "metrics.csv")
                    comparison = json.loads((out / "diagnostics.json").read_text())["batch_comparison"] or {}
                    errors = metrics["pred_err_m"].to_numpy(dtype=float)
                    rows.append({"robot": robot, "seed": seed, "label": label, "compliance": model,
                                 "selector": selector, "prior_err_m": errors[0], "final_err_m": errors[-1],
                                 "worst_over_prior": float(np.max(errors[1:] / errors[0])),
                                 "batch_ratio": comparison.get("ratio", math.nan),
                                 **{f"err_m_{int(s)}": e for s, e in zip(metrics["step"], errors)}})  # fmt: skip
                    print(f"{robot} seed {seed} {label}: {errors[-1] * 1e3:.3f} mm (prior {errors[0] * 1e3:.1f} mm), "
                          f"batch ratio {comparison.get('ratio', math.nan):.4f}", file=sys.stderr)  # fmt: skip
    write_rows(rows, args.out)


if __name__ == "__main__":
    main()
