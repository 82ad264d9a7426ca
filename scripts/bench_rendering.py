"""Benchmark: what an observation from rendered images costs (docs/images.md), beside the learner's step.

``experiment=rendered``'s world (baltazar in PyBullet, a stereo pair of 640 × 480 cameras): the median
time to render both images and detect the marker in them, against the median time of the robust
learner's update on the same observations and of DIRECT-L's selection (1000 evaluations), measured in
the same run of this script (the machine's speed cancels in the ratios).
"""

from __future__ import annotations

import argparse
import time

import bodyschema  # noqa: F401  first, before numpy: the numeric kernels every run pins (bodyschema.numerics)

# isort: split
import numpy as np
from hydra import compose, initialize_config_module

from bodyschema.assembly import fresh_state
from bodyschema.config import RunConfig


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--observations", type=int, default=60)
    args = parser.parse_args(argv)
    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
        cfg = RunConfig.from_dictconfig(compose(config_name="config", overrides=["experiment=rendered",
                                                                                 "method=robust_direct"]))  # fmt: skip
    state = fresh_state(cfg, cfg.noise.model())
    world, prior, estimator, selector = state.world, state.learner_robot, state.estimator, state.selector
    from bodyschema.vision.markers import detect_marker

    render_s, detect_s, update_s, select_s = [], [], [], []
    for q in world.robot.sample(np.random.default_rng(7), args.observations):
        t0 = time.perf_counter()
        images = world.scene.render(q)
        t1 = time.perf_counter()
        found = [detect_marker(image, world.scene.marker, world.detector) for image in images]
        t2 = time.perf_counter()
        render_s.append(t1 - t0)
        detect_s.append(t2 - t1)
        if all(f.seen for f in found):
            y = np.concatenate([f.centre for f in found])
            t3 = time.perf_counter()
            estimator.update(q, y)
            update_s.append(time.perf_counter() - t3)
    for _ in range(5):
        t0 = time.perf_counter()
        selector.propose(estimator, prior, state.streams.selector)
        select_s.append(time.perf_counter() - t0)
    ms = {k: 1e3 * float(np.median(v)) for k, v in (("render", render_s), ("detect", detect_s),
                                                     ("update", update_s[1:]), ("select", select_s))}  # fmt: skip
    per_obs = ms["render"] + ms["detect"]
    print(f"rendered observation (2 images of 640 x 480): render {ms['render']:.1f} ms + detect {ms['detect']:.1f} ms "
          f"= {per_obs:.1f} ms; robust update {ms['update']:.2f} ms ({per_obs / ms['update']:.0f}x); DIRECT-L "
          f"selection {ms['select']:.0f} ms ({per_obs / ms['select']:.2f}x)")  # fmt: skip


if __name__ == "__main__":
    main()
