"""Fiducial markers in images → pixel observations (OpenCV's ArUco module; AprilTag families too).

:func:`detect_marker` finds one marker (its dictionary and id) in one image, refines its corners to
sub-pixel precision and returns its four corners and its centre — the intersection of the diagonals,
which is where a perspective camera images the square's centre (the corners' mean is not, under
perspective). :func:`detect_dataset` does this for a folder of images listed in a joint table and
writes a recorded data set of pixel observations (``sensor=pixel``: ``u, v``; ``sensor=stereo``:
``u1, v1, u2, v2``; ``points=corners``: the four corners as markers ``corner1`` … ``corner4``);
images whose marker is not found are listed with the reason in ``NAME.not_seen.csv`` and counted.
"""

from __future__ import annotations

import argparse
import functools
import sys
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["MarkerSpec", "Detection", "detect_marker", "detect_dataset", "marker_image", "marker_detector", "aruco_dictionary",
           "cells_across", "DICTIONARIES", "main"]

#: corner refinement methods of OpenCV's detector
REFINEMENTS = ("edges", "subpix", "contour", "apriltag", "none")
POINTS = ("centre", "corners")


@functools.cache
def _dictionaries() -> dict[str, int]:
    """OpenCV's predefined dictionary ids by name (read once: every detector and spec looks one up)."""
    import cv2

    return {name[5:]: getattr(cv2.aruco, name) for name in dir(cv2.aruco) if name.startswith("DICT_")
            and name[5:] == name[5:].upper()}  # fmt: skip


#: the predefined dictionaries by name (4X4_50 … 7X7_1000, ARUCO_ORIGINAL, APRILTAG_16H5 … 36H11)
DICTIONARIES = tuple(sorted(_dictionaries()))


@dataclass(frozen=True)
class MarkerSpec:
    """Which marker to find: OpenCV dictionary name (``4X4_50``, ``APRILTAG_36H11``, … with or without
    ``DICT_``), its id, the observed points (``centre`` or the four ``corners``) and the corner refinement:
    ``edges`` (:func:`refine_by_edges`, from OpenCV's unrefined quad), or OpenCV's own ``subpix``
    (cornerSubPix, which drifts by up to 1.6 px at the acute corners of a foreshortened marker),
    ``contour``, ``apriltag`` or ``none``."""

    dictionary: str = "4X4_50"
    marker_id: int = 0
    points: str = "centre"
    refine: str = "edges"

    def __post_init__(self) -> None:
        name = self.dictionary.upper().removeprefix("DICT_")
        if name not in DICTIONARIES:
            raise ValueError(f"marker dictionary '{self.dictionary}' is not one of OpenCV's: {', '.join(DICTIONARIES)}")
        object.__setattr__(self, "dictionary", name)
        if self.points not in POINTS:
            raise ValueError(f"marker points must be one of {', '.join(POINTS)}, got {self.points!r}")
        if self.refine not in REFINEMENTS:
            raise ValueError(f"corner refinement must be one of {', '.join(REFINEMENTS)}, got {self.refine!r}")
        size = aruco_dictionary(name).bytesList.shape[0]
        if not (isinstance(self.marker_id, (int, np.integer)) and 0 <= self.marker_id < size):
            raise ValueError(f"marker id must be an integer in 0 … {size - 1} for dictionary {name}, got {self.marker_id!r}")


@dataclass(frozen=True)
class Detection:
    """One image's result: the corners (4, 2) in OpenCV's order (top-left, top-right, bottom-right,
    bottom-left of the marker's own image) and the centre (2,), pixels; or ``reason`` why not seen."""

    corners: np.ndarray | None
    centre: np.ndarray | None
    reason: str | None = None

    @property
    def seen(self) -> bool:
        return self.corners is not None

    def points(self, spec: MarkerSpec) -> np.ndarray:
        """The observed points (k, 2): the centre, or the four corners."""
        return self.centre[None] if spec.points == "centre" else self.corners


def aruco_dictionary(name: str):
    import cv2

    return cv2.aruco.getPredefinedDictionary(_dictionaries()[name])


def marker_detector(spec: MarkerSpec):
    import cv2

    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = {"edges": cv2.aruco.CORNER_REFINE_NONE,  # then refine_by_edges
                                     "subpix": cv2.aruco.CORNER_REFINE_SUBPIX,
                                     "contour": cv2.aruco.CORNER_REFINE_CONTOUR,
                                     "apriltag": cv2.aruco.CORNER_REFINE_APRILTAG,
                                     "none": cv2.aruco.CORNER_REFINE_NONE}[spec.refine]  # fmt: skip
    params.cornerRefinementMinAccuracy = 0.01  # px: refine until the corner moves less than this
    params.cornerRefinementMaxIterations = 100
    return cv2.aruco.ArucoDetector(aruco_dictionary(spec.dictionary), params)


def diagonal_centre(corners: np.ndarray) -> np.ndarray:
    """The intersection of the diagonals 0–2 and 1–3 of a quadrilateral (4, 2): the image of a square's
    centre under any perspective projection."""
    a, c = corners[0], corners[2]
    b, d = corners[1], corners[3]
    # a + s (c − a) = b + t (d − b)
    M = np.column_stack([c - a, b - d])
    s, _ = np.linalg.solve(M, b - a)
    return a + s * (c - a)


def refine_by_edges(gray: np.ndarray, quad: np.ndarray, bits: int) -> np.ndarray:
    """Corners (4, 2) as the intersections of the marker's four edges, each a straight line (a
    perspective image of a straight edge is straight) fitted to sub-pixel edge points: along each side's
    normal the bilinearly sampled intensity crosses halfway between the dark inside and the light
    outside. ``bits``: cells across the marker (its bits plus the black border), which bounds how far
    inside the profile may reach. OpenCV's corner refinements leave 0.2 px (median) on exactly drawn
    markers; this, 0.005 px.
    """
    import cv2

    g = np.asarray(gray, dtype=np.float32)
    lines = []
    for k in range(4):
        a, b = quad[k], quad[(k + 1) % 4]
        length = float(np.linalg.norm(b - a))
        tangent = (b - a) / length
        normal = np.array([tangent[1], -tangent[0]])  # OpenCV's corners run clockwise in the image: outwards
        # stay inside the black border cell, whose width along this normal is the adjacent sides' share
        across = min(np.linalg.norm(quad[k - 1] - a), np.linalg.norm(quad[(k + 2) % 4] - b))
        reach = max(1.0, min(3.0, 0.4 * across / bits))
        offsets = np.arange(-reach, reach + 1e-9, 0.25)
        along = np.linspace(0.12, 0.88, max(8, int(length / 2)))
        centres = a + along[:, None] * (b - a)
        grid = centres[:, None, :] + offsets[None, :, None] * normal  # (m, K, 2)
        profile = cv2.remap(g, grid[..., 0].astype(np.float32), grid[..., 1].astype(np.float32), cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_REPLICATE)  # fmt: skip
        dark, light = profile[:, :2].mean(axis=1), profile[:, -2:].mean(axis=1)
        ok = light - dark > 0.25 * np.ptp(profile)  # a clear dark-to-light step
        # the step's position from its area: ∫ (I − dark) / (light − dark) over [−reach, reach] is
        # reach − edge for any symmetric blur (a camera's, or pixels' own averaging), where the halfway
        # crossing between two samples is off by up to 0.08 px
        fraction = np.clip((profile[ok] - dark[ok, None]) / (light - dark)[ok, None], 0.0, 1.0)
        step = offsets[1] - offsets[0]
        area = step * (fraction.sum(axis=1) - 0.5 * (fraction[:, 0] + fraction[:, -1]))
        cross = offsets[-1] - area
        points = centres[ok] + cross[:, None] * normal
        if len(points) < 4:
            return quad  # too small or too blurred to fit: keep OpenCV's corners
        mean = points.mean(axis=0)
        direction = np.linalg.svd(points - mean)[2][0]
        lines.append((mean, direction))
    corners = np.empty((4, 2))
    for k in range(4):  # corner k: where side k−1 (into it) meets side k (out of it)
        (p, u), (q, w) = lines[k - 1], lines[k]
        s, _ = np.linalg.solve(np.column_stack([u, -w]), q - p)
        corners[k] = p + s * u
    return corners if fit_is_plausible(corners, quad, bits) else quad


def fit_is_plausible(corners: np.ndarray, quad: np.ndarray, bits: int) -> bool:
    """Whether fitted corners (4, 2) moved no corner of OpenCV's quad (4, 2) by as much as half a cell
    (the quad's shortest side over ``bits``) or 1.5 px, whichever is larger, along either image axis.
    A fit that moved a corner farther saw something else (a neighbour, the image edge); OpenCV's
    unrefined quad is off by up to a few pixels on an aliased image."""
    cell = min(np.linalg.norm(quad - np.roll(quad, 1, axis=0), axis=1)) / bits
    return bool(np.abs(corners - quad).max() < max(1.5, 0.5 * cell))


def detect_marker(image: np.ndarray, spec: MarkerSpec, detector=None) -> Detection:
    """Find ``spec``'s marker in ``image`` (grey (h, w) or BGR (h, w, 3), uint8). Not seen when no
    marker of the dictionary is found, when others are but not this id, or when the id is found twice
    (ambiguous); ``reason`` says which."""
    import cv2

    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    corners, ids, _ = (detector or marker_detector(spec)).detectMarkers(image)
    if ids is None or len(ids) == 0:
        return Detection(None, None, "no marker found")
    ids = ids.ravel()
    mine = np.flatnonzero(ids == spec.marker_id)
    if mine.size == 0:
        return Detection(None, None, f"marker id {spec.marker_id} not found (found {', '.join(map(str, sorted(set(ids))))})")
    if mine.size > 1:
        return Detection(None, None, f"marker id {spec.marker_id} found {mine.size} times")
    quad = np.asarray(corners[mine[0]], dtype=float).reshape(4, 2)
    if spec.refine == "edges":
        for _ in range(2):  # the second pass samples the profiles across the edges found by the first
            quad = refine_by_edges(image, quad, cells_across(spec.dictionary))
    return Detection(quad, diagonal_centre(quad))


def cells_across(name: str) -> int:
    """Cells across a marker of dictionary ``name``: its bits plus the one-cell black border each side."""
    return int(aruco_dictionary(name).markerSize) + 2


def marker_image(spec: MarkerSpec, side_px: int, border_px: int = 0) -> np.ndarray:
    """The marker's own image (side_px, side_px) uint8, black on white, with a white ``border_px`` around
    it (a printable or texturable marker)."""
    import cv2

    inner = cv2.aruco.generateImageMarker(aruco_dictionary(spec.dictionary), int(spec.marker_id), int(side_px))
    return cv2.copyMakeBorder(inner, border_px, border_px, border_px, border_px, cv2.BORDER_CONSTANT, value=255)


def read_image(path: Path) -> np.ndarray | None:
    """The image at ``path`` in grey, or None if OpenCV cannot read it."""
    import cv2

    return cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)


def detect_dataset(joints_csv: str | Path, images_dir: str | Path | None, out_csv: str | Path, spec: MarkerSpec,
                   verbose: bool = True) -> dict:  # fmt: skip
    """Detect ``spec``'s marker in every image the joint table lists and write the data set.

    ``joints_csv``: a column ``image`` (one camera) or ``image1`` and ``image2`` (a stereo pair), each a
    path relative to ``images_dir`` (default: the table's folder), and the joint columns (``q1 … qn`` or
    joint names), copied as they are. A row is written when its marker is seen in every image of the row;
    the others go to ``OUT.not_seen.csv`` with the reason. Returns the counts (rows, seen, reasons).
    """
    import pandas as pd

    joints_csv, out_csv = Path(joints_csv), Path(out_csv)
    images_dir = Path(images_dir) if images_dir is not None else joints_csv.parent
    try:
        table = pd.read_csv(joints_csv, dtype=str, keep_default_na=False, skipinitialspace=True)
    except FileNotFoundError:
        raise ValueError(f"{joints_csv}: no such joint table") from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise ValueError(f"{joints_csv}: not a CSV table ({str(exc).strip().splitlines()[0]})") from None
    image_columns = ["image"] if "image" in table.columns else [c for c in ("image1", "image2") if c in table.columns]
    if image_columns not in (["image"], ["image1", "image2"]):
        raise ValueError(f"{joints_csv}: needs a column 'image' (one camera) or 'image1' and 'image2' (stereo); "
                         f"header: {', '.join(table.columns)}")  # fmt: skip
    joint_columns = [c for c in table.columns if c not in image_columns]
    if not joint_columns:
        raise ValueError(f"{joints_csv}: no joint columns beside {', '.join(image_columns)}")
    if table.empty:
        raise ValueError(f"{joints_csv}: no rows")
    detector = marker_detector(spec)
    cameras = [""] if len(image_columns) == 1 else ["1", "2"]
    names = [None] if spec.points == "centre" else [f"corner{k}" for k in range(1, 5)]
    columns = [f"{a}{cam}" if name is None else f"{name}.{a}{cam}" for name in names for cam in cameras for a in "uv"]
    rows, missed = [], []
    for index, row in table.iterrows():
        points, reason = [], None
        for column in image_columns:
            path = images_dir / row[column]
            image = read_image(path) if path.is_file() else None
            if image is None:
                reason = f"{column} {row[column]}: " + ("no such file" if not path.is_file() else "not an image OpenCV reads")
                break
            found = detect_marker(image, spec, detector)
            if not found.seen:
                reason = f"{column} {row[column]}: {found.reason}"
                break
            points.append(found.points(spec))
        if reason is not None:
            missed.append({"line": index + 2, "reason": reason})
            continue
        pixels = np.stack(points, axis=1)  # (k points, cameras, 2)
        rows.append([row[c] for c in joint_columns] + [repr(float(v)) for v in pixels.reshape(-1)])
    if not rows:
        first = missed[0]["reason"] if missed else "no rows"
        raise ValueError(f"{joints_csv}: the marker (dictionary {spec.dictionary}, id {spec.marker_id}) was seen in no "
                         f"row (line {missed[0]['line']}: {first})")  # fmt: skip
    out_csv.parent.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows, columns=joint_columns + columns).to_csv(out_csv, index=False)
    not_seen = out_csv.with_name(out_csv.stem + ".not_seen.csv")
    if missed:
        pd.DataFrame(missed).to_csv(not_seen, index=False)
    elif not_seen.exists():
        not_seen.unlink()
    reasons = Counter(m["reason"].split(": ", 1)[1] for m in missed)
    counts = {"rows": len(table), "seen": len(rows), "not_seen": len(missed), "reasons": dict(reasons)}
    if verbose:
        print(out_csv)
        summary = "; ".join(f"{n} {r}" for r, n in reasons.most_common())
        print(f"bodyschema-detect: marker seen in {len(rows)} of {len(table)} rows" +
              (f"; not seen in {len(missed)} ({summary}; listed in {not_seen})" if missed else ""), file=sys.stderr)  # fmt: skip
    return counts


def main(argv: list[str] | None = None) -> None:
    """``bodyschema-detect``: images + joint table → recorded data set of pixel observations."""
    parser = argparse.ArgumentParser(prog="bodyschema-detect", description=(
        "Detect an ArUco/AprilTag marker in the images a joint table lists and write a recorded data set "
        "(sensor=pixel columns u, v; stereo u1, v1, u2, v2) for bodyschema-run world=dataset."))  # fmt: skip
    parser.add_argument("joints", help="CSV: column image (or image1, image2 for stereo) and the joint columns")
    parser.add_argument("--images", default=None, help="folder the image paths are relative to (default: the table's)")
    parser.add_argument("--out", required=True, help="data set CSV to write")
    parser.add_argument("--dictionary", default=MarkerSpec.dictionary,
                        help="OpenCV dictionary, e.g. 4X4_50, 6X6_250, APRILTAG_36H11")
    parser.add_argument("--marker-id", type=int, default=MarkerSpec.marker_id)
    parser.add_argument("--points", choices=POINTS, default=MarkerSpec.points,
                        help="observe the marker's centre, or its four corners (markers corner1 … corner4)")
    parser.add_argument("--refine", choices=REFINEMENTS, default=MarkerSpec.refine,
                        help="corner refinement: edges (straight-edge fit, default) or OpenCV's subpix, contour, apriltag, none")
    args = parser.parse_args(argv)
    try:
        spec = MarkerSpec(args.dictionary, args.marker_id, args.points, args.refine)
        from bodyschema.results import check_output_file

        check_output_file(args.out, "--out")
        detect_dataset(args.joints, args.images, args.out, spec)
    except ValueError as exc:
        print(f"bodyschema-detect: error: {exc}", file=sys.stderr)
        sys.exit(2)
