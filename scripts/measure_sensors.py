"""Measure the sensor targets (docs/sensors.md) on seeds the tests do not use, and write a table.

    python scripts/measure_sensors.py --seeds 200-219 --only stereo --out results/sensors/stereo.csv  (pose, recorded alike)
    python scripts/measure_sensors.py --seeds 200-209 --only cost --out results/sensors/cost.csv     (a quiet machine)

Three comparisons, each over the same seeds (the same initial errors and noise streams):

- ``stereo``: baltazar4, sensor=baltazar_stereo (1 px), init=real, RLS + DIRECT-L, 300 observations:
  raw pixels against the triangulated point (``sensor.triangulate=true``), with the paper's stabilising
  noise (noise=real, σ_Q² = 0.005) and with σ_Q² = 1e-4; also the robust learner.
- ``pose``: baltazar, position noise 1 cm, orientation noise 1°, random configurations, 300
  observations: the wrist joints' axis errors with the pose sensor against the point sensor.
- ``cost``: arm12, RLS + DIRECT-L (default budget), per-step time with stereo against point.

Each run is a ``bodyschema.runner.run`` of the composed config, so the table is what
``bodyschema-run`` would write; the figure is ``bodyschema.figures.sensor_figure``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import bodyschema  # noqa: F401  first, before numpy: the numeric kernels every run pins (bodyschema.numerics)

# isort: split
import pandas as pd
from hydra import compose, initialize_config_module

from bodyschema.config import RunConfig
from bodyschema.runner import run

COMPARISONS = {
    "stereo": [
        ("rls pixels", ["robot=baltazar4", "sensor=baltazar_stereo", "init=real", "noise=real", "method=rls_direct"]),
        ("rls triangulated", ["robot=baltazar4", "sensor=baltazar_stereo", "sensor.triangulate=true", "init=real",
                              "noise=real", "method=rls_direct"]),
        ("rls pixels, q 1e-4", ["robot=baltazar4", "sensor=baltazar_stereo", "init=real", "noise=real",
                                "noise.state_noise_var=1e-4", "method=rls_direct"]),
        ("rls triangulated, q 1e-4", ["robot=baltazar4", "sensor=baltazar_stereo", "sensor.triangulate=true",
                                      "init=real", "noise=real", "noise.state_noise_var=1e-4", "method=rls_direct"]),
        ("robust pixels", ["robot=baltazar4", "sensor=baltazar_stereo", "init=real", "noise=real",
                           "method=robust_direct"]),
        ("robust triangulated", ["robot=baltazar4", "sensor=baltazar_stereo", "sensor.triangulate=true", "init=real",
                                 "noise=real", "method=robust_direct"]),
    ],
    "pose": [
        ("pose", ["robot=baltazar", "sensor=pose", "sensor.position_sd_m=0.01", "sensor.orientation_sd_deg=1.0",
                  "noise.measurement_var_m2=1e-4", "method=rls_random"]),
        ("point", ["robot=baltazar", "sensor=point", "noise.measurement_var_m2=1e-4", "method=rls_random"]),
    ],
    "cost": [
        ("stereo", ["robot=arm12", "sensor=stereo", "sensor.position_m=[0.05,-0.2,0.6]",
                    "sensor.look_at_m=[0.35,-0.2,0.15]", "method=rls_direct"]),
        ("point", ["robot=arm12", "sensor=point", "method=rls_direct"]),
    ],
}
#: recorded poses: a data set per seed (an arm built 2°/1 cm off its drawing, joints sagging 0.3° with
#: gravity: an error no chain represents), learned from 50 rows by the robust learner and by batch MAP
RECORDED = [
    ("robust", ["estimator=robust", "selector=random"]),
    ("batch MAP", ["estimator=batch", "estimator.refit_every=50", "selector=random"]),
]
STEPS = {"stereo": 300, "pose": 300, "cost": 20, "recorded": 50}


def seeds_from(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def write_rows(rows: list[dict], out: Path) -> None:
    """The measure scripts' table: one CSV row per run (6 significant digits), and its path on stdout."""
    out.parent.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows).to_csv(out, index=False, float_format="%.6g")
    print(out)


def recorded_files(tmp: Path, seed: int) -> list[str]:
    """The overrides that learn from seed's recorded pose data set (written on first use)."""
    data, prior = tmp / f"poses-{seed}.csv", tmp / f"prior-{seed}.yaml"
    if not data.exists():
        from contextlib import redirect_stdout
        from io import StringIO

        from bodyschema.datasets import main as write_data

        with redirect_stdout(StringIO()):
            write_data(["--robot", "baltazar", "--sensor", "pose", "--rows", "250", "--seed", str(seed),
                        "--build-error-deg", "2", "--build-error-m", "0.01", "--gravity-deflection-deg", "0.3",
                        "--out", str(data), "--prior-out", str(prior)])  # fmt: skip
    return ["world=dataset", f"world.path={data}", "robot=file", f"robot.path={prior}", "sensor=pose"]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="200-219")
    parser.add_argument("--only", nargs="*", default=[*COMPARISONS, "recorded"], choices=[*COMPARISONS, "recorded"])
    parser.add_argument("--out", type=Path, default=Path("outputs/sensors.csv"))
    args = parser.parse_args(argv)
    rows = []
    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"), \
            tempfile.TemporaryDirectory() as tmp:  # fmt: skip
        for comparison in args.only:
            runs = COMPARISONS.get(comparison, RECORDED)
            for label, overrides in runs:
                for seed in seeds_from(args.seeds):
                    if comparison == "recorded":
                        overrides = overrides + recorded_files(Path(tmp), seed)
                    cfg = RunConfig.from_dictconfig(compose("config", overrides + [
                        f"seed={seed}", f"steps={STEPS[comparison]}", "progress=false", "eval_every=50"]))  # fmt: skip
                    out = Path(tmp) / f"{comparison}-{label}-{seed}".replace(" ", "_")
                    try:
                        run(cfg, out)
                    except (ValueError, RuntimeError) as exc:  # a lost run is a result: counted, not hidden
                        rows.append({"comparison": comparison, "label": label, "seed": seed, "failed": str(exc)})
                        print(f"{comparison} {label} seed {seed}: failed: {exc}", file=sys.stderr)
                        continue
                    summary = pd.read_csv(out / "summary.csv").iloc[0].to_dict()
                    joints = pd.read_csv(out / "joints.csv")
                    last = joints[joints.step == joints.step.max()]
                    timing = pd.read_csv(out / "timing.csv")
                    final = pd.read_csv(out / "metrics.csv").iloc[-1]
                    for column in ("pred_err_m", "pred_orient_err_deg"):
                        summary[column] = final.get(column)
                    row = {"comparison": comparison, "label": label, "seed": seed, **summary,
                           "step_time_s": float((timing.select_time_s + timing.update_time_s).mean())}  # fmt: skip
                    for _, joint in last.iterrows():
                        row[f"axis_err_deg_{joint.joint}"] = joint.axis_err_deg
                    rows.append(row)
                    print(f"{comparison} {label} seed {seed}: orientation {summary['final_orient_err_deg']}°, "
                          f"prediction {summary['pred_err_m']} m", file=sys.stderr)  # fmt: skip
    write_rows(rows, args.out)


if __name__ == "__main__":
    main()
