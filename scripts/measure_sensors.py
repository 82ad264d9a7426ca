"""Measure the sensor targets (docs/sensors.md) on seeds the tests do not use, and write a table.

    python scripts/measure_sensors.py --seeds 100-119 --out results/sensors/sensors.csv

Three comparisons, each over the same seeds (the same initial errors and noise streams):

- ``stereo``: baltazar4, sensor=baltazar_stereo (1 px), init=real, RLS + DIRECT-L, 300 observations:
  raw pixels against the triangulated point (``sensor.triangulate=true``); also the robust learner.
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

import pandas as pd
from hydra import compose, initialize_config_module

from bodyschema.config import RunConfig
from bodyschema.runner import run

COMPARISONS = {
    "stereo": [
        ("rls pixels", ["robot=baltazar4", "sensor=baltazar_stereo", "init=real", "noise=real", "method=rls_direct"]),
        ("rls triangulated", ["robot=baltazar4", "sensor=baltazar_stereo", "sensor.triangulate=true", "init=real",
                              "noise=real", "method=rls_direct"]),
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
STEPS = {"stereo": 300, "pose": 300, "cost": 20}


def seeds_from(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="100-119")
    parser.add_argument("--only", nargs="*", default=list(COMPARISONS), choices=list(COMPARISONS))
    parser.add_argument("--out", type=Path, default=Path("outputs/sensors.csv"))
    args = parser.parse_args(argv)
    rows = []
    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"), \
            tempfile.TemporaryDirectory() as tmp:  # fmt: skip
        for comparison in args.only:
            for label, overrides in COMPARISONS[comparison]:
                for seed in seeds_from(args.seeds):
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
                    row = {"comparison": comparison, "label": label, "seed": seed, **summary,
                           "step_time_s": float((timing.select_time_s + timing.update_time_s).mean())}  # fmt: skip
                    for _, joint in last.iterrows():
                        row[f"axis_err_deg_{joint.joint}"] = joint.axis_err_deg
                    rows.append(row)
                    print(f"{comparison} {label} seed {seed}: orientation {summary['final_orient_err_deg']:.3f}°",
                          file=sys.stderr)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows).to_csv(args.out, index=False, float_format="%.6g")
    print(args.out)


if __name__ == "__main__":
    main()
