"""Benchmark: what learning compliance costs per step (docs/compliance.md).

The same bending truth (setup=bending_dual_arm, setup=bending_arm12) learned by the robust learner with
DIRECT-L, as a rigid tree (compliance=none), with joint compliance and with joint + lateral compliance:
the mean step time (selection + update, re-solves included) over the same steps of one run, the least of
``--repeats`` runs taken in turn (a shared machine's noise only ever adds time), as a ratio to the rigid
tree's measured in the same run of this script (bar: joint <= 1.5x).
"""

from __future__ import annotations

import argparse
import tempfile

import bodyschema  # noqa: F401  first, before numpy: the numeric kernels every run pins (bodyschema.numerics)

# isort: split
import pandas as pd
from hydra import compose, initialize_config_module

from bodyschema.config import RunConfig
from bodyschema.runner import run


def mean_step_s(overrides: list[str]) -> float:
    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
        cfg = RunConfig.from_dictconfig(compose(config_name="config", overrides=overrides))
    with tempfile.TemporaryDirectory() as out:
        run(cfg, out)
        timing = pd.read_csv(f"{out}/timing.csv")
    steps = timing[timing["step"] > 1]  # step 1 includes compiling the kernels once
    return float((steps["select_time_s"] + steps["update_time_s"]).mean())


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=150)
    parser.add_argument("--repeats", type=int, default=3, help="runs of each model, in turn; the least counts")
    args = parser.parse_args(argv)
    if args.steps < 2 or args.repeats < 1:
        parser.error(f"--steps must be >= 2 and --repeats >= 1, got {args.steps} and {args.repeats}")
    models = ("none", "joint", "lateral")
    for setup in ("bending_dual_arm", "bending_arm12"):
        base = [f"setup={setup}", "selector=direct", f"steps={args.steps}", "eval_every=50", "n_heldout=50",
                "progress=false", "seed=0"]  # fmt: skip
        times: dict[str, list[float]] = {model: [] for model in models}
        for _ in range(args.repeats):
            for model in models:
                times[model].append(mean_step_s([*base, f"compliance={model}"]))
        rigid = min(times["none"])
        print(f"{setup}: mean step (DIRECT-L + robust), {args.steps} steps, least of {args.repeats} runs")
        print(f"  rigid tree                 {rigid * 1e3:8.2f} ms   1.00x")
        for model in models[1:]:
            t = min(times[model])
            bar = " (bar: <= 1.5x)" if model == "joint" else ""
            print(f"  compliance={model:8s}      {t * 1e3:8.2f} ms   {t / rigid:.2f}x{bar}")


if __name__ == "__main__":
    main()
