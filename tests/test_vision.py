"""Images → observations: marker detection against exactly drawn images, camera files both ways,
ChArUco calibration recovering a known camera, and ``bodyschema-detect`` / ``-calibrate-camera``."""

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest
from synthetic_images import look_from, project_plane, render_plane

from bodyschema.config import ConfigError, load_sensor_preset
from bodyschema.vision.calibrate import BoardSpec, board_image, calibrate_camera
from bodyschema.vision.camera_files import CameraIntrinsics, read_camera_file, write_camera_file
from bodyschema.vision.markers import (
    MarkerSpec,
    cells_across,
    detect_dataset,
    detect_marker,
    diagonal_centre,
    fit_is_plausible,
    marker_image,
    refine_by_edges,
)

BIN = Path(sys.executable).parent
K = np.array([[520.0, 0.0, 318.0], [0.0, 515.0, 243.0], [0.0, 0.0, 1.0]])
SIDE_M = 0.05  # the marker's black square
BORDER_CELLS = 1  # white cells around it on its texture


def _marker_texture(spec, cell_px=40):
    """(texture, px_per_m, the black square's corners in plane metres (4, 2), clockwise from top-left)."""
    cells = cells_across(spec.dictionary)
    side_px = cells * cell_px
    texture = marker_image(spec, side_px, BORDER_CELLS * cell_px)
    px_per_m = side_px / SIDE_M
    a, b = BORDER_CELLS * cell_px / px_per_m, (BORDER_CELLS * cell_px + side_px) / px_per_m
    return texture, px_per_m, np.array([[a, a], [b, a], [b, b], [a, b]])


def _views(spec, n, seed, distance=(0.25, 0.6), tilt_deg=50.0):
    texture, ppm, square = _marker_texture(spec)
    rng = np.random.default_rng(seed)
    for _ in range(n):
        R, t = look_from(rng, square.mean(axis=0) + rng.uniform(-0.01, 0.01, 2), distance, tilt_deg)
        t = t + np.r_[rng.uniform(-0.12, 0.12), rng.uniform(-0.08, 0.08), 0.0]  # off the optical axis
        truth = project_plane(K, R, t, square)
        yield render_plane(texture, ppm, K, R, t), truth, project_plane(K, R, t, square.mean(axis=0)[None])[0]


@pytest.mark.parametrize("dictionary", ["4X4_50", "APRILTAG_36H11"])
def test_detected_corners_and_centre_are_the_projected_ones_to_a_tenth_of_a_pixel(dictionary):
    """60 views, up to 50° tilt: markers whose shortest side is ≥ 40 px, measured median 0.005 px and max
    0.07 px (seeds 5, 11, 21, both dictionaries); shorter sides (a 30 px edge seen at 55°) up to 1 px."""
    spec = MarkerSpec(dictionary, 3)
    corner_err, centre_err, small_err = [], [], []
    for image, corners, centre in _views(spec, 60, seed=11):
        found = detect_marker(image, spec)
        large = np.linalg.norm(corners - np.roll(corners, 1, axis=0), axis=1).min() >= 40
        in_view = corners.min() > 0 and corners[:, 0].max() < 640 and corners[:, 1].max() < 480
        assert found.seen or not (large and in_view), found.reason
        if not found.seen:
            continue
        error = np.linalg.norm(found.corners - corners, axis=1)
        if large:
            corner_err.append(error)
            centre_err.append(np.linalg.norm(found.centre - centre))
        else:
            small_err.append(error)
    corner_err = np.concatenate(corner_err)
    assert len(corner_err) >= 4 * 45 and np.median(corner_err) < 0.02 and corner_err.max() < 0.1
    assert np.max(centre_err) < 0.1 and (not small_err or np.concatenate(small_err).max() < 1.0)
    # OpenCV's own refinements leave ~0.2 px (median): the edge fit is what reaches this
    for refine in ("none", "subpix", "contour", "apriltag"):  # measured 0.63, 0.20, 0.66, 0.60 px
        plain = MarkerSpec(dictionary, 3, refine=refine)
        errors = [np.linalg.norm(detect_marker(im, plain).corners - c, axis=1) for im, c, _ in _views(plain, 5, seed=11)]
        assert np.median(np.concatenate(errors)) > 0.05


def test_a_sharpened_images_halos_do_not_move_the_corners():
    """Cameras sharpen (an unsharp mask): each edge gets a bright halo outside and a dark one inside. The
    edge profile's fraction is clipped to [0, 1], so a halo counts as plain white or black: measured median
    0.019 px, max 0.16 px over 20 views (0.28 px median if it may count up to twice white)."""
    spec = MarkerSpec("4X4_50", 3)
    errors = []
    for image, corners, _ in _views(spec, 20, seed=11):
        grey = image.astype(np.float32) * 0.6 + 40  # white at 193: room for the halo above it
        sharp = np.clip(2.0 * grey - cv2.GaussianBlur(grey, (0, 0), 1.5), 0, 255).astype(np.uint8)
        found = detect_marker(sharp, spec)
        if found.seen:
            errors.append(np.linalg.norm(found.corners - corners, axis=1))
    errors = np.concatenate(errors)
    assert len(errors) == 80 and np.median(errors) < 0.05 and errors.max() < 0.25


def test_a_colour_image_is_detected_as_its_grey_one():
    spec = MarkerSpec()
    image, corners, _ = next(_views(spec, 1, seed=4))
    colour = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    colour[..., 0] = np.clip(colour[..., 0].astype(int) + 9, 0, 255)  # a blue tint: OpenCV's grey weighs it 0.114
    grey, found = detect_marker(cv2.cvtColor(colour, cv2.COLOR_BGR2GRAY), spec), detect_marker(colour, spec)
    assert found.seen and np.array_equal(found.corners, grey.corners)
    assert np.abs(found.corners - corners).max() < 0.1


def test_the_diagonal_centre_is_the_perspective_image_of_the_centre_not_the_corner_mean():
    spec = MarkerSpec()
    _, corners, centre = next(_views(spec, 1, seed=2, tilt_deg=60.0))
    assert np.linalg.norm(diagonal_centre(corners) - centre) < 1e-9
    assert np.linalg.norm(corners.mean(axis=0) - centre) > 0.2  # the mean is biased under perspective


def test_the_edge_fit_corrects_a_quad_off_by_more_than_a_pixel_on_a_large_marker():
    """OpenCV's unrefined quad is off by a few pixels on a large aliased marker: the fit may move a corner
    by up to half a cell (here 36 px cells, so 18 px), not only by the 1.5 px floor."""
    spec = MarkerSpec("4X4_50", 3)
    texture, ppm, square = _marker_texture(spec)
    # centred on the image's diagonal u = v (pixel 240, 240): a cell measured along the wrong axis would be 0
    R, t = np.eye(3), np.r_[-square.mean(axis=0) + 0.12 * (np.r_[240.0, 240.0] - K[:2, 2]) / K[[0, 1], [0, 1]], 0.12]
    image, truth = render_plane(texture, ppm, K, R, t), project_plane(K, R, t, square)
    assert np.abs(diagonal_centre(truth) - 240.0).max() < 1e-9
    quad = truth + np.array([[2.0, -1.5], [-2.0, 1.8], [1.7, 2.0], [-1.9, -2.0]])
    refined = refine_by_edges(image, quad, cells_across(spec.dictionary))
    assert np.abs(refined - truth).max() < 0.05  # measured 0.006 px


def test_the_edge_fit_reaches_a_pixel_either_side_even_on_a_tiny_marker():
    """An 11 px marker: its border cell is under 2 px, but the profile still spans a pixel either side of
    the edge, so a quad 0.6 px off is pulled to 0.11 px (a profile only as long as 0.4 of a cell: 0.31 px)."""
    spec = MarkerSpec("4X4_50", 3)
    texture, ppm, square = _marker_texture(spec)
    R, t = np.eye(3), np.r_[-square.mean(axis=0), 2.4]
    image, truth = render_plane(texture, ppm, K, R, t), project_plane(K, R, t, square)
    quad = truth + np.random.default_rng(1).uniform(-0.6, 0.6, (4, 2))
    refined = refine_by_edges(image, quad, cells_across(spec.dictionary))
    assert np.linalg.norm(truth[0] - truth[1]) < 12 and np.abs(refined - truth).max() < 0.2
    # 10-12 px markers, quads up to 0.6 px off: measured median 0.197 px of the worst corner (0.233 if the
    # dark level took a third sample, which a quad 0.6 px outside puts across the edge)
    worst = []
    for distance_m in (2.0, 2.2, 2.4, 2.6):
        t = np.r_[-square.mean(axis=0), distance_m]
        image, truth = render_plane(texture, ppm, K, R, t), project_plane(K, R, t, square)
        for seed in range(5):
            quad = truth + np.random.default_rng(seed).uniform(-0.6, 0.6, (4, 2))
            worst.append(np.abs(refine_by_edges(image, quad, cells_across(spec.dictionary)) - truth).max())
    assert 0.15 < np.median(worst) < 0.215 and max(worst) < 0.4  # max measured 0.33


def test_an_edge_fit_may_move_a_corner_by_half_a_cell_or_a_pixel_and_a_half_not_more():
    """A 60 px square of 6 cells: 10 px cells, so a move up to 5 px is a correction, one past it something else
    (half the diagonal's cell would be 7.1 px); a 12 px square's half cell is 1 px, under the 1.5 px floor."""
    for side, limit in ((60.0, 5.0), (12.0, 1.5)):
        quad = np.array([[0.0, 0.0], [side, 0.0], [side, side], [0.0, side]]) + 100.0
        for corner in range(4):
            for axis in (0, 1):
                moved = quad.copy()
                moved[corner, axis] += limit - 0.1
                assert fit_is_plausible(moved, quad, 6)
                moved[corner, axis] = quad[corner, axis] - (limit + 0.1)
                assert not fit_is_plausible(moved, quad, 6)


def test_a_marker_not_found_says_why():
    spec = MarkerSpec("4X4_50", 3)
    blank = np.full((480, 640), 200, np.uint8)
    assert detect_marker(blank, spec).reason == "no marker found"
    other = np.full((480, 640), 255, np.uint8)
    other[100:260, 100:260] = marker_image(MarkerSpec("4X4_50", 7), 120, 20)
    assert detect_marker(other, spec).reason == "marker id 3 not found (found 7)"
    twice = np.full((480, 640), 255, np.uint8)
    twice[100:260, 100:260] = twice[100:260, 400:560] = marker_image(spec, 120, 20)
    assert detect_marker(twice, spec).reason == "marker id 3 found 2 times"
    with pytest.raises(ValueError, match="marker id must be an integer in 0 … 49 for dictionary 4X4_50, got 50"):
        MarkerSpec("4X4_50", 50)
    with pytest.raises(ValueError, match="marker dictionary '5x5_51' is not one of OpenCV's: 4X4_100"):
        MarkerSpec("5x5_51")


CAMERA = CameraIntrinsics(640, 480, 510.5, 505.25, 321.1, 239.9, (0.1, -0.05, 0.001, -0.002, 0.01), "left")


@pytest.mark.parametrize("file_format", ["opencv", "ros"])
def test_camera_files_round_trip_and_set_the_sensor(tmp_path, file_format):
    path = write_camera_file(tmp_path / "cam.yaml", CAMERA, file_format, comment="calibrated\nby hand")
    text = path.read_text()
    assert text.startswith("%YAML") if file_format == "opencv" else "distortion_model: plumb_bob" in text
    assert "calibrated" in text and "by hand" in text
    assert read_camera_file(path) == CAMERA
    if file_format == "ros":  # a monocular camera's rectification and projection, as ROS's parsers expect
        import yaml

        doc = yaml.safe_load(text)
        for key, want in (("rectification_matrix", np.eye(3)), ("projection_matrix", np.hstack([CAMERA.matrix,
                                                                                                np.zeros((3, 1))]))):  # fmt: skip
            node = doc[key]
            np.testing.assert_array_equal(np.reshape(node["data"], (node["rows"], node["cols"])), want)
    sensor = load_sensor_preset("pixel", camera_file=str(path))
    assert (sensor.fx_px, sensor.fy_px, sensor.cx_px, sensor.cy_px) == (510.5, 505.25, 321.1, 239.9)
    assert sensor.distortion == list(CAMERA.distortion) and (sensor.width_px, sensor.height_px) == (640, 480)
    # the built camera projects with them: fx, fy, cx, cy, k1, k2, p1, p2, k3, width, height
    np.testing.assert_array_equal(sensor.build().intrinsics[0][:11], [510.5, 505.25, 321.1, 239.9, *CAMERA.distortion,
                                                                      640, 480])  # fmt: skip


def test_a_ros_camera_info_file_as_ros_writes_it_is_read(tmp_path):
    """The layout of camera_calibration_parsers' output (camera_calibration's ost.yaml)."""
    (tmp_path / "ost.yaml").write_text(
        "image_width: 1280\nimage_height: 720\ncamera_name: head_camera\ncamera_matrix:\n  rows: 3\n  cols: 3\n"
        "  data: [912.3, 0, 640.5, 0, 911.8, 361.2, 0, 0, 1]\ndistortion_model: plumb_bob\n"
        "distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0.11, -0.21, 0.001, 0.0005, 0]\n"
        "rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n"
        "projection_matrix:\n  rows: 3\n  cols: 4\n  data: [912.3, 0, 640.5, 0, 0, 911.8, 361.2, 0, 0, 0, 1, 0]\n")  # fmt: skip
    camera = read_camera_file(tmp_path / "ost.yaml")
    assert camera == CameraIntrinsics(1280, 720, 912.3, 911.8, 640.5, 361.2, (0.11, -0.21, 0.001, 0.0005, 0.0),
                                      "head_camera")  # fmt: skip


@pytest.mark.parametrize("text, message", [
    ("image_width: 640\nimage_height: 480\ndistortion_coefficients: {rows: 1, cols: 5, data: [0,0,0,0,0]}\n",
     "missing key 'camera_matrix' (ROS camera_info YAML)"),
    ("image_width: 640\nimage_height: 480\ncamera_matrix: {rows: 3, cols: 3, data: [1, 0, 0, 0, 1]}\n"
     "distortion_coefficients: {rows: 1, cols: 5, data: [0,0,0,0,0]}\n", "key 'camera_matrix': data"),
    ("image_width: 640\nimage_height: 480\ncamera_matrix: {rows: 3, cols: 3, data: [500, 0, 320, 0, 500, 240, 0, 0, 1]}\n"
     "distortion_model: equidistant\ndistortion_coefficients: {rows: 1, cols: 4, data: [0,0,0,0]}\n",
     "distortion_model 'equidistant' is not modelled here"),
    ("image_width: -640\nimage_height: 480\ncamera_matrix: {rows: 3, cols: 3, data: [500, 0, 320, 0, 500, 240, 0, 0, 1]}\n"
     "distortion_coefficients: {rows: 1, cols: 5, data: [0,0,0,0,0]}\n", "image_width must be a positive integer, got -640"),
    ("image_width: 0\nimage_height: 480\ncamera_matrix: {rows: 3, cols: 3, data: [500, 0, 320, 0, 500, 240, 0, 0, 1]}\n"
     "distortion_coefficients: {rows: 1, cols: 5, data: [0,0,0,0,0]}\n", "image_width must be a positive integer, got 0"),
    ("%YAML:1.0\n---\nimage_width: 640.5\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n"
     "   dt: d\n   data: [500., 0., 320., 0., 500., 240., 0., 0., 1.]\ndistortion_coefficients: !!opencv-matrix\n"
     "   rows: 5\n   cols: 1\n   dt: d\n   data: [0., 0., 0., 0., 0.]\n", "image_width must be a positive integer, got 640.5"),
    ("image_width: 640\nimage_height: 480\ncamera_matrix: {rows: 3, cols: 3, data: [-500, 0, 320, 0, 500, 240, 0, 0, 1]}\n"
     "distortion_coefficients: {rows: 1, cols: 5, data: [0,0,0,0,0]}\n", "the focal lengths must be > 0, got fx=-500.0, fy=500.0"),
    ("image_width: 640\nimage_height: 480\ncamera_matrix: {rows: 3, cols: 3, data: [0, 0, 320, 0, 500, 240, 0, 0, 1]}\n"
     "distortion_coefficients: {rows: 1, cols: 5, data: [0,0,0,0,0]}\n", "the focal lengths must be > 0, got fx=0.0, fy=500.0"),
    ("camera_matrix: [\n", "not a YAML camera file (line 2, column 1)"),
    ("%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\n", "missing key 'camera_matrix' (or cameraMatrix, K; OpenCV"),
])  # fmt: skip
def test_a_bad_camera_file_is_one_line_naming_file_and_key(tmp_path, text, message):
    path = tmp_path / "cam.yaml"
    path.write_text(text)
    with pytest.raises(ValueError) as info:
        read_camera_file(path)
    assert str(path) in str(info.value) and message in str(info.value) and "\n" not in str(info.value)
    with pytest.raises(ConfigError, match="sensor.camera_file: "):
        load_sensor_preset("pixel", camera_file=str(path))


def test_camera_intrinsics_are_immutable_and_hashable():
    from dataclasses import FrozenInstanceError

    camera = CameraIntrinsics(640, 480, 500.0, 500.0, 320.0, 240.0)
    with pytest.raises(FrozenInstanceError):
        camera.fx_px = 400.0
    assert hash(camera) == hash(CameraIntrinsics(640, 480, 500.0, 500.0, 320.0, 240.0))


def test_a_missing_or_unreadable_camera_file_says_which():
    missing = Path("/nonexistent/cam.yaml")
    with pytest.raises(ValueError) as info:
        read_camera_file(missing)
    assert str(info.value) == "/nonexistent/cam.yaml: no such camera file"
    with pytest.raises(ValueError, match=r"^/: cannot read camera file \(\[Errno 21\] Is a directory"):
        read_camera_file("/")


def _board_images(folder, n, seed, camera=K):
    spec = BoardSpec()
    texture, ppm = board_image(spec, 100, 20), 100 / spec.square_m
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True, exist_ok=True)
    for k in range(n):
        centre = np.array(texture.shape[::-1]) / 2 / ppm
        R, t = look_from(rng, centre, (0.35, 0.55), 35.0)
        cv2.imwrite(str(folder / f"board{k:02d}.png"), render_plane(texture, ppm, camera, R, t))
    return spec


def test_charuco_calibration_recovers_the_camera_that_drew_the_images(tmp_path):
    """12 views: measured fx 520.40 (true 520), fy 515.44 (515), cx 318.04, cy 242.82 (243), RMS 0.065 px."""
    spec = _board_images(tmp_path / "board", 12, seed=3)
    (tmp_path / "board" / "notes.png").write_text("not an image")
    result = calibrate_camera(sorted((tmp_path / "board").glob("*.png")), spec)
    c = result.camera
    assert abs(c.fx_px / 520.0 - 1) < 2e-3 and abs(c.fy_px / 515.0 - 1) < 2e-3
    assert abs(c.cx_px - 318.0) < 1.0 and abs(c.cy_px - 243.0) < 1.0 and c.distortion[4] == 0.0
    assert 0.0 < result.rms_px < 0.15 and len(result.used) == 12
    assert result.skipped == ((str(tmp_path / "board" / "notes.png"), "not an image OpenCV reads"),)


def test_the_calibration_command_writes_a_camera_file_the_runner_reads(tmp_path):
    _board_images(tmp_path / "board", 6, seed=5)
    res = subprocess.run([str(BIN / "bodyschema-calibrate-camera"), str(tmp_path / "board"), "--out",
                          str(tmp_path / "cam.yaml"), "--format", "ros"], capture_output=True, text=True)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == str(tmp_path / "cam.yaml")
    rms = float(res.stderr.split("RMS reprojection error ")[1].split(" px")[0])
    assert 0.0 < rms < 0.15
    camera = read_camera_file(tmp_path / "cam.yaml")
    assert abs(camera.fx_px / 520 - 1) < 5e-3 and "RMS reprojection error" in (tmp_path / "cam.yaml").read_text()
    empty = subprocess.run([str(BIN / "bodyschema-calibrate-camera"), str(tmp_path), "--out", str(tmp_path / "c.yaml"),
                            "--squares", "9", "6"], capture_output=True, text=True)  # fmt: skip
    assert empty.returncode == 2 and empty.stderr.count("\n") == 1
    assert empty.stderr.startswith(f"bodyschema-calibrate-camera: error: {tmp_path}: no images (.png, .jpg")
    blank = tmp_path / "blank"
    blank.mkdir()
    for k in range(4):
        cv2.imwrite(str(blank / f"{k}.png"), np.full((480, 640), 128, np.uint8))
    none = subprocess.run([str(BIN / "bodyschema-calibrate-camera"), str(blank), "--out", str(tmp_path / "c.yaml")],
                          capture_output=True, text=True)  # fmt: skip
    assert none.returncode == 2 and none.stderr.count("\n") == 1
    assert "is seen in 0 of 4 images; calibration needs at least 3 (0.png: 0 board corners found" in none.stderr


def test_detect_turns_images_and_joint_angles_into_a_data_set_the_runner_reads(tmp_path):
    """Rows whose image shows the marker become (u, v) rows equal to the drawn centre to 0.1 px; the
    others are listed with their reasons (out of view, unreadable, missing) and counted."""
    from bodyschema.datasets import read_dataset

    spec = MarkerSpec("4X4_50", 5)
    texture, ppm, square = _marker_texture(spec)
    rng = np.random.default_rng(8)
    rows, truth = [], {}
    for k in range(12):
        R, t = look_from(rng, square.mean(axis=0), (0.3, 0.5), 30.0)
        t = t + np.r_[rng.uniform(-0.1, 0.1), rng.uniform(-0.07, 0.07), 0.0]
        if k == 3:
            t = t + np.array([1.0, 0.0, 0.0])  # far out of the image
        name = f"img{k:02d}.png"
        cv2.imwrite(str(tmp_path / name), render_plane(texture, ppm, K, R, t))
        truth[name] = project_plane(K, R, t, square.mean(axis=0)[None])[0]
        rows.append({"image": name, **{f"q{j + 1}": f"{rng.uniform(-0.5, 0.5):.6f}" for j in range(4)}})
    (tmp_path / "img05.png").write_text("truncated")
    rows.append({"image": "missing.png", **{f"q{j + 1}": "0.0" for j in range(4)}})
    columns = list(rows[0])  # written by hand, a space after each comma: as people type a table
    lines = [columns] + [[str(r[c]) for c in columns] for r in rows]
    (tmp_path / "joints.csv").write_text("".join(", ".join(line) + "\n" for line in lines))
    out = tmp_path / "data" / "detected" / "d.csv"  # folders that do not exist yet
    res = subprocess.run([str(BIN / "bodyschema-detect"), str(tmp_path / "joints.csv"), "--out", str(out),
                          "--marker-id", "5"], capture_output=True, text=True)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert res.stderr.strip() == (f"bodyschema-detect: marker seen in 10 of 13 rows; not seen in 3 (1 no marker found; "
                                  f"1 not an image OpenCV reads; 1 no such file; listed in {out.with_name('d.not_seen.csv')})")  # fmt: skip
    missed = pd.read_csv(out.with_name("d.not_seen.csv"))
    assert missed.columns.tolist() == ["line", "reason"] and missed["line"].tolist() == [5, 7, 14]
    assert missed["reason"].tolist() == ["image img03.png: no marker found", "image img05.png: not an image OpenCV reads",
                                         "image missing.png: no such file"]  # fmt: skip
    table = pd.read_csv(out)
    assert table.columns.tolist() == ["q1", "q2", "q3", "q4", "u", "v"]
    kept = [r for r in rows if r["image"] not in ("img03.png", "img05.png", "missing.png")]
    expected = np.array([truth[r["image"]] for r in kept])
    assert np.abs(table[["u", "v"]].to_numpy() - expected).max() < 0.1
    np.testing.assert_array_equal(table["q2"].to_numpy(), [float(r["q2"]) for r in kept])
    data = read_dataset(out, 4, sensor=load_sensor_preset("pixel").build())
    assert len(data) == 10 and np.abs(data.y - expected).max() < 0.1


@pytest.mark.parametrize("args, message", [
    (["--dictionary", "5X5_51"], "marker dictionary '5X5_51' is not one of OpenCV's"),
    (["--marker-id", "-1"], "marker id must be an integer in 0 … 49 for dictionary 4X4_50, got -1"),
    (["--marker-id", "9"], "the marker (dictionary 4X4_50, id 9) was seen in no row (line 2: image a.png: marker id 9 not "
                           "found (found 0))"),  # the first row that missed, not the last (line 3: no such file)
])  # fmt: skip
def test_detect_refuses_in_one_line(tmp_path, args, message):
    canvas = np.full((480, 640), 255, np.uint8)
    canvas[100:260, 100:260] = marker_image(MarkerSpec(), 120, 20)
    cv2.imwrite(str(tmp_path / "a.png"), canvas)
    (tmp_path / "j.csv").write_text("image,q1\na.png,0.1\nb.png,0.2\n")
    res = subprocess.run([str(BIN / "bodyschema-detect"), str(tmp_path / "j.csv"), "--out", str(tmp_path / "d.csv"), *args],
                         capture_output=True, text=True)  # fmt: skip
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and message in res.stderr, res.stderr
    assert not (tmp_path / "d.csv").exists()


def test_detect_finds_marker_0_of_4x4_50_unless_told(tmp_path, capsys):
    from bodyschema.vision.markers import main

    canvas = np.full((480, 640), 255, np.uint8)
    canvas[100:260, 100:260] = marker_image(MarkerSpec("4X4_50", 0), 120, 20)
    cv2.imwrite(str(tmp_path / "a.png"), canvas)
    (tmp_path / "j.csv").write_text("image,q1\na.png,0.1\n")
    main([str(tmp_path / "j.csv"), "--out", str(tmp_path / "d.csv")])
    np.testing.assert_allclose(pd.read_csv(tmp_path / "d.csv")[["u", "v"]].to_numpy(), [[179.5, 179.5]], atol=0.05)
    assert capsys.readouterr().err == "bodyschema-detect: marker seen in 1 of 1 rows\n"
    (tmp_path / "empty.csv").write_text("")
    with pytest.raises(SystemExit) as stop:
        main([str(tmp_path / "empty.csv"), "--out", str(tmp_path / "e.csv")])
    assert stop.value.code == 2
    assert capsys.readouterr().err == (f"bodyschema-detect: error: {tmp_path / 'empty.csv'}: not a CSV table (No columns to "
                                       "parse from file)\n")  # fmt: skip


def test_detect_reads_stereo_pairs_and_names_the_first_image_that_fails(tmp_path):
    spec = MarkerSpec("4X4_50", 4)
    pair = []
    for k, x in enumerate((200, 260)):  # the right camera sees it 60 px further right
        canvas = np.full((480, 640), 255, np.uint8)
        canvas[150:310, x : x + 160] = marker_image(spec, 120, 20)
        cv2.imwrite(str(tmp_path / f"r{k + 1}.png"), canvas)
        pair.append(x + 20 + 59.5)
    (tmp_path / "bad.png").write_text("not an image")
    (tmp_path / "j.csv").write_text("image1,image2,q1\nr1.png,r2.png,0.1\nmissing.png,bad.png,0.2\n,r2.png,0.3\n")
    counts = detect_dataset(tmp_path / "j.csv", None, tmp_path / "d.csv", spec, verbose=False)
    assert counts == {"rows": 3, "seen": 1, "not_seen": 2, "reasons": {"no such file": 2}}  # an empty cell names no file
    table = pd.read_csv(tmp_path / "d.csv")
    assert table.columns.tolist() == ["q1", "u1", "v1", "u2", "v2"]
    np.testing.assert_allclose(table.iloc[0][["u1", "v1", "u2", "v2"]], [pair[0], 229.5, pair[1], 229.5], atol=0.05)
    assert pd.read_csv(tmp_path / "d.not_seen.csv")["reason"].tolist() == ["image1 missing.png: no such file",
                                                                           "image1 : no such file"]  # fmt: skip
    corners = MarkerSpec("4X4_50", 4, points="corners")  # each corner a marker, its two cameras' pixels together
    detect_dataset(tmp_path / "j.csv", None, tmp_path / "c.csv", corners, verbose=False)
    table = pd.read_csv(tmp_path / "c.csv")
    assert table.columns.tolist()[:5] == ["q1", "corner1.u1", "corner1.v1", "corner1.u2", "corner1.v2"]
    np.testing.assert_allclose(table.iloc[0][["corner1.u1", "corner1.v1", "corner1.u2", "corner1.v2"]],
                               [219.5, 169.5, 279.5, 169.5], atol=0.05)  # the top-left corners: edges at pixel halves


def test_intrinsics_defaults_and_the_camera_matrix_rules():
    """No distortion unless given; four coefficients or none are padded with zeros to OpenCV's five;
    a focal length of zero or a skewed matrix is refused; a marker spec cannot change once made."""
    import dataclasses

    assert CameraIntrinsics(640, 480, 500.0, 500.0, 320.0, 240.0).distortion == (0.0,) * 5
    K = [[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]
    assert CameraIntrinsics.from_matrix(K, [], 640, 480).distortion == (0.0,) * 5
    assert CameraIntrinsics.from_matrix(K, [0.1, -0.2, 0.01, 0.02], 640, 480).distortion == (0.1, -0.2, 0.01, 0.02, 0.0)
    with pytest.raises(ValueError, match="the focal lengths must be > 0, got fx=500.0, fy=0.0"):
        CameraIntrinsics.from_matrix([[500.0, 0.0, 320.0], [0.0, 0.0, 240.0], [0.0, 0.0, 1.0]], [], 640, 480)
    with pytest.raises(ValueError, match=r"\(no skew\)"):
        CameraIntrinsics.from_matrix([[500.0, 1e-6, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]], [], 640, 480)
    with pytest.raises(ValueError, match=r"\(no skew\)"):
        CameraIntrinsics.from_matrix([[500.0, 0.0, 320.0], [1e-6, 500.0, 240.0], [0.0, 0.0, 1.0]], [], 640, 480)
    with pytest.raises(ValueError, match=r"the camera matrix must be 3 × 3 finite numbers, got shape \(2, 3\)"):
        CameraIntrinsics.from_matrix([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0]], [], 640, 480)
    from bodyschema.vision.markers import DICTIONARIES

    assert all(d == d.upper() for d in DICTIONARIES) and "APRILTAG_36H11" in DICTIONARIES and len(DICTIONARIES) == 22
    with pytest.raises(ValueError, match="distortion must be 4, 5 or 8 finite OpenCV coefficients"):
        CameraIntrinsics.from_matrix(K, [0.1, float("nan"), 0.0, 0.0, 0.0], 640, 480)
    with pytest.raises(ValueError, match=r"distortion coefficients beyond k3 \(\[0.01, 0.0, 0.0\]\) are not modelled"):
        CameraIntrinsics.from_matrix(K, [0.1, 0.2, 0.0, 0.0, 0.3, 0.01, 0.0, 0.0], 640, 480)
    with pytest.raises(ValueError, match=r"distortion coefficients beyond k3 \(\[0.0, 0.0, -0.02\]\) are not modelled"):
        CameraIntrinsics.from_matrix(K, [0.1, 0.2, 0.0, 0.0, 0.3, 0.0, 0.0, -0.02], 640, 480)  # a negative k6 too
    # the rational model's eight coefficients are read when k4 … k6 are 0
    assert CameraIntrinsics.from_matrix(K, [0.1, 0.2, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0], 640, 480).distortion == (
        0.1, 0.2, 0.0, 0.0, 0.3)  # fmt: skip
    with pytest.raises(dataclasses.FrozenInstanceError):
        MarkerSpec().marker_id = 3
    assert marker_image(MarkerSpec(), 60).shape == (60, 60)  # no border unless asked
