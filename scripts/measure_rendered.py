"""Detection on rendered images against the truth (docs/images.md), and the example figure.

baltazar in PyBullet with the stereo pair of ``experiment=rendered``, configurations drawn from the
joint box on seeds the tests do not use (``--seeds``, default 500–519, 50 each). For every camera
image: the black square's corners and centre projected exactly (our pinhole model of the plate's
corners from PyBullet's marker link) against what :func:`detect_marker` finds. A marker is *in view*
when its four corners lie 10 px inside the image, its face is towards the camera and its shortest
side is at least 40 px. Writes ``results/rendered/detection.csv`` (one row per image) and
``results/rendered/example.png`` (a rendered image with its detection drawn, for the figure).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import bodyschema  # noqa: F401  first, before numpy: the numeric kernels every run pins (bodyschema.numerics)

# isort: split
import numpy as np
from hydra import compose, initialize_config_module

from bodyschema.assembly import RunStreams, build_world
from bodyschema.config import RunConfig
from bodyschema.observations import NoiseModel
from bodyschema.vision.markers import detect_marker


def plate_corners(scene, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The black square's corners (4, 3) and the plate's normal (3,) in camera 1's frame at ``q``."""
    position, R_link = scene._marker_frame(scene.settle(q))
    R = R_link @ scene.plate_in_link
    h = 0.5 * scene.marker_side_m
    # OpenCV's corner order on the texture: top-left, top-right, bottom-right, bottom-left; the texture's
    # v runs up the plate's y (the OBJ's vt), so its top row is at +y
    local = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]])
    return position + local @ R.T, R[:, 2]


def project(cam, points: np.ndarray) -> np.ndarray:
    p = points if cam.rotation is None else points @ cam.rotation.T + cam.translation
    return np.column_stack([cam.fx * p[:, 0] / p[:, 2] + cam.cx, cam.fy * p[:, 1] / p[:, 2] + cam.cy])


def main(argv: list[str] | None = None) -> None:
    import cv2
    import pandas as pd

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs=2, default=(500, 520), metavar=("FIRST", "END"))
    parser.add_argument("--per-seed", type=int, default=50)
    parser.add_argument("--out", default="results/rendered")
    args = parser.parse_args(argv)
    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
        cfg = RunConfig.from_dictconfig(compose(config_name="config", overrides=["experiment=rendered"]))
    streams = RunStreams.from_seed(0)
    world, _ = build_world(cfg, NoiseModel(1e-6), streams)
    scene, cams = world.scene, world.scene.cameras
    rows, example, render_s, detect_s = [], None, [], []
    for seed in range(*args.seeds):
        for q in world.robot.sample(np.random.default_rng(seed), args.per_seed):
            corners3, normal = plate_corners(scene, q)
            t0 = time.perf_counter()
            images = scene.render(q)
            render_s.append(time.perf_counter() - t0)
            for k, (cam, image) in enumerate(zip(cams, images)):
                truth = project(cam, corners3)
                centre = project(cam, corners3.mean(axis=0)[None])[0]
                eye = np.zeros(3) if cam.rotation is None else -cam.rotation.T @ cam.translation
                facing = float(normal @ (eye - corners3.mean(axis=0))) > 0
                inside = bool(np.all((truth >= 10) & (truth <= [cam.width_px - 10, cam.height_px - 10])))
                side = float(np.linalg.norm(truth - np.roll(truth, 1, axis=0), axis=1).min())
                t0 = time.perf_counter()
                found = detect_marker(image, world.scene.marker, world.detector)
                detect_s.append(time.perf_counter() - t0)
                row = {"seed": seed, "camera": k + 1, "in_view": facing and inside and side >= 40, "side_px": side,
                       "found": found.seen, "reason": found.reason or ""}  # fmt: skip
                if found.seen:
                    # the detected corners in OpenCV's order; matched to the truth's nearest for the error
                    d = np.linalg.norm(found.corners[:, None] - truth[None], axis=2)
                    row["corner_err_px"] = float(d.min(axis=1).max())
                    row["corner_err_median_px"] = float(np.median(d.min(axis=1)))
                    row["centre_err_px"] = float(np.linalg.norm(found.centre - centre))
                    if example is None and side > 50 and k == 0:
                        example = (image, found, truth)
                rows.append(row)
    table = pd.DataFrame(rows)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / "detection.csv", index=False, float_format="%.6g")
    shown = table[table["in_view"]]
    errors = shown.loc[shown["found"], "corner_err_px"]
    print(f"{len(table)} images, {len(shown)} with the marker in view: found {shown['found'].mean():.2%}; "
          f"corner error median {errors.median():.3f} px, 99th percentile {errors.quantile(0.99):.3f} px; "
          f"render {np.median(render_s) * 1e3:.1f} ms per observation ({len(cams)} images), detection "
          f"{np.median(detect_s) * 1e3:.1f} ms per image")  # fmt: skip
    image, found, truth = example
    colour = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    cv2.polylines(colour, [found.corners.round().astype(np.int32).reshape(-1, 1, 2)], True, (0, 170, 0), 2)
    cv2.drawMarker(colour, tuple(int(v) for v in found.centre.round()), (0, 0, 220), cv2.MARKER_CROSS, 16, 2)
    cv2.imwrite(str(out / "example.png"), colour)


if __name__ == "__main__":
    main()
