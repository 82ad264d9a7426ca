"""``bodyschema-calibrate-camera``: a camera's intrinsics from images of a ChArUco board (OpenCV).

A ChArUco board is a chessboard whose white squares hold ArUco markers: each chessboard corner is
identified by the markers around it, so partial views count. Every image's corners are detected
(``cv2.aruco.CharucoDetector``), matched to the board's 3-D points, and ``cv2.calibrateCamera`` fits
K and the five distortion coefficients; the RMS reprojection error (pixels) says how well. The
result is written as OpenCV FileStorage or ROS camera_info YAML, for ``sensor.camera_file=``.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bodyschema.vision.camera_files import FORMATS, CameraIntrinsics, write_camera_file
from bodyschema.vision.markers import MarkerSpec, read_image

__all__ = ["BoardSpec", "Calibration", "calibrate_camera", "board_image", "main"]

#: the fewest chessboard corners an image must show to count (a homography needs 4; 6 is OpenCV's habit)
MIN_CORNERS = 6
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm")


@dataclass(frozen=True)
class BoardSpec:
    """A ChArUco board: squares across and down, the square's and the marker's side in metres, and the
    ArUco dictionary of its markers."""

    squares_x: int = 7
    squares_y: int = 5
    square_m: float = 0.04
    marker_m: float = 0.03
    dictionary: str = "4X4_50"

    def __post_init__(self) -> None:
        if not (self.squares_x >= 2 and self.squares_y >= 2):
            raise ValueError(f"a ChArUco board needs at least 2 × 2 squares, got {self.squares_x} × {self.squares_y}")
        if not (0 < self.marker_m < self.square_m):
            raise ValueError(f"the marker side ({self.marker_m} m) must be > 0 and smaller than the square's "
                             f"({self.square_m} m)")  # fmt: skip
        spec = MarkerSpec(self.dictionary)  # checks the name
        object.__setattr__(self, "dictionary", spec.dictionary)

    def board(self):
        import cv2

        from bodyschema.vision.markers import aruco_dictionary

        return cv2.aruco.CharucoBoard((self.squares_x, self.squares_y), self.square_m, self.marker_m,
                                      aruco_dictionary(self.dictionary))  # fmt: skip


@dataclass(frozen=True)
class Calibration:
    """The fitted camera, the RMS reprojection error (px), and the images used and skipped (with why)."""

    camera: CameraIntrinsics
    rms_px: float
    used: tuple[str, ...]
    skipped: tuple[tuple[str, str], ...]


def board_image(spec: BoardSpec, px_per_square: int = 100, margin_px: int = 20) -> np.ndarray:
    """The board to print (grey uint8): ``px_per_square`` pixels per square, a white margin around."""
    size = (spec.squares_x * px_per_square + 2 * margin_px, spec.squares_y * px_per_square + 2 * margin_px)
    return spec.board().generateImage(size, marginSize=margin_px, borderBits=1)


def calibrate_camera(images: list[str | Path], spec: BoardSpec, name: str = "camera", fit_k3: bool = False) -> Calibration:
    """Fit K and OpenCV's distortion (k1, k2, p1, p2; k3 too with ``fit_k3``) to the board's corners in
    ``images`` (files of one camera, one size). k3 stays 0 by default, as ROS's camera_calibration keeps
    it: a sixth-order term fitted to views that do not reach the image corners overfits (k3 = 6 on
    distortion-free images here). Raises ValueError when fewer than 3 images show ≥ MIN_CORNERS corners."""
    import cv2

    board = spec.board()
    detector = cv2.aruco.CharucoDetector(board)
    object_points, image_points, used, skipped, size = [], [], [], [], None
    for path in map(Path, images):
        gray = read_image(path)
        if gray is None:
            skipped.append((str(path), "not an image OpenCV reads"))
            continue
        if size is None:
            size = gray.shape[::-1]
        elif gray.shape[::-1] != size:
            raise ValueError(f"{path}: image size {gray.shape[1]} × {gray.shape[0]} differs from the first image's "
                             f"{size[0]} × {size[1]} (one camera, one resolution)")  # fmt: skip
        corners, ids, _, _ = detector.detectBoard(gray)
        found = 0 if ids is None else len(ids)
        if found < MIN_CORNERS:
            skipped.append((str(path), f"{found} board corners found (fewer than {MIN_CORNERS})"))
            continue
        obj, img = board.matchImagePoints(corners, ids)
        object_points.append(obj.astype(np.float32))
        image_points.append(img.astype(np.float32))
        used.append(str(path))
    if len(used) < 3:
        why = "; ".join(f"{Path(p).name}: {r}" for p, r in skipped[:3])
        raise ValueError(f"the board ({spec.squares_x} × {spec.squares_y} squares, dictionary {spec.dictionary}) is "
                         f"seen in {len(used)} of {len(images)} images; calibration needs at least 3"
                         + (f" ({why})" if why else ""))  # fmt: skip
    flags = 0 if fit_k3 else cv2.CALIB_FIX_K3
    rms, K, D, _, _ = cv2.calibrateCamera(object_points, image_points, size, None, None, flags=flags)
    camera = CameraIntrinsics.from_matrix(K, D.ravel()[:5], int(size[0]), int(size[1]), name)
    return Calibration(camera, float(rms), tuple(used), tuple(skipped))


def main(argv: list[str] | None = None) -> None:
    """``bodyschema-calibrate-camera IMAGES... --out camera.yaml``."""
    parser = argparse.ArgumentParser(prog="bodyschema-calibrate-camera", description=(
        "Calibrate a camera from images of a ChArUco board (OpenCV) and write its intrinsics for "
        "sensor.camera_file="))  # fmt: skip
    parser.add_argument("images", nargs="*", help="board images, or one folder of them")
    parser.add_argument("--out", required=True, help="camera file to write (YAML)")
    parser.add_argument("--format", choices=FORMATS, default="opencv",
                        help="opencv: FileStorage YAML; ros: camera_info YAML")
    parser.add_argument("--squares", type=int, nargs=2, default=(7, 5), metavar=("X", "Y"),
                        help="squares across and down")
    parser.add_argument("--square-m", type=float, default=0.04, help="a square's side, metres")
    parser.add_argument("--marker-m", type=float, default=0.03, help="a marker's side, metres")
    parser.add_argument("--dictionary", default="4X4_50", help="the markers' ArUco dictionary")
    parser.add_argument("--name", default="camera", help="camera_name written in the file")
    parser.add_argument("--k3", action="store_true", help="fit the sixth-order radial term k3 too (wide-angle lenses)")
    parser.add_argument("--board-image", default=None,
                        help="write the board to print as this image file and stop (no images needed)")
    args = parser.parse_args(argv)
    try:
        spec = BoardSpec(args.squares[0], args.squares[1], args.square_m, args.marker_m, args.dictionary)
        if args.board_image:
            import cv2

            if not cv2.imwrite(args.board_image, board_image(spec)):
                raise ValueError(f"--board-image {args.board_image}: OpenCV cannot write this file")
            print(args.board_image)
            return
        images = _image_list(args.images)
        from bodyschema.results import check_output_file

        check_output_file(args.out, "--out")
        result = calibrate_camera(images, spec, args.name, args.k3)
    except ValueError as exc:
        print(f"bodyschema-calibrate-camera: error: {exc}", file=sys.stderr)
        sys.exit(2)
    comment = (f"bodyschema-calibrate-camera: {len(result.used)} images of a {spec.squares_x} x {spec.squares_y} "
               f"ChArUco board ({spec.dictionary}), RMS reprojection error {result.rms_px:.3f} px")  # fmt: skip
    write_camera_file(args.out, result.camera, args.format, comment)
    print(args.out)
    c = result.camera
    print(f"bodyschema-calibrate-camera: RMS reprojection error {result.rms_px:.3f} px over {len(result.used)} of "
          f"{len(images)} images; fx {c.fx_px:.2f}, fy {c.fy_px:.2f}, cx {c.cx_px:.2f}, cy {c.cy_px:.2f} px"
          + (f"; skipped {len(result.skipped)} ({result.skipped[0][0]}: {result.skipped[0][1]})"
             if result.skipped else ""), file=sys.stderr)  # fmt: skip


def _image_list(arguments: list[str]) -> list[Path]:
    if not arguments:
        raise ValueError("no images given (IMAGES... or a folder of them)")
    paths = []
    for argument in map(Path, arguments):
        if argument.is_dir():
            paths += sorted(p for p in argument.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        elif argument.is_file():
            paths.append(argument)
        else:
            raise ValueError(f"{argument}: no such image or folder")
    if not paths:
        raise ValueError(f"{arguments[0]}: no images ({', '.join(IMAGE_SUFFIXES)}) in the folder")
    return paths
