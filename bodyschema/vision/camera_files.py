"""Camera intrinsics files: OpenCV FileStorage YAML and ROS ``camera_info`` YAML, read and written.

Both hold the 3 × 3 camera matrix K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (pixels), the image size
and OpenCV's distortion (k1, k2, p1, p2, k3: ROS calls this model ``plumb_bob``). OpenCV's form starts
with ``%YAML:1.0`` and tags its matrices ``!!opencv-matrix`` (written by ``cv2.FileStorage``, as
OpenCV's calibration samples write it); ROS's is plain YAML (``camera_calibration_parsers``, what
``camera_calibration`` saves and ``camera_info_url`` loads). A file is recognised by its content.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

__all__ = ["CameraIntrinsics", "read_camera_file", "write_camera_file", "FORMATS"]

#: what :func:`write_camera_file` writes
FORMATS = ("opencv", "ros")

#: the names OpenCV's own tools give these nodes (calibration sample, stereo_calib, aruco samples)
_MATRIX_KEYS = ("camera_matrix", "cameraMatrix", "K")
_DISTORTION_KEYS = ("distortion_coefficients", "dist_coeffs", "distCoeffs", "D")


@dataclass(frozen=True)
class CameraIntrinsics:
    """A pinhole camera's intrinsics: focal lengths and principal point in pixels, the image size, and
    OpenCV's distortion (k1, k2, p1, p2, k3) of the normalised image coordinates."""

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    distortion: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    name: str = "camera"

    @property
    def matrix(self) -> np.ndarray:
        """K (3, 3)."""
        return np.array([[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]])

    @classmethod
    def from_matrix(cls, K, distortion, width_px: int, height_px: int, name: str = "camera",
                    source: str = "camera") -> CameraIntrinsics:  # fmt: skip
        """From K (3, 3) and OpenCV distortion (4, 5 or 8 coefficients; the rational model's k4…k6 must
        be 0: the projection model here has five). ``source`` names the file in errors."""
        K = np.asarray(K, dtype=float)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)):
            raise ValueError(f"{source}: the camera matrix must be 3 × 3 finite numbers, got shape {K.shape}")
        if abs(K[0, 1]) > 1e-9 or np.any(np.abs(K[2] - [0, 0, 1]) > 1e-9) or abs(K[1, 0]) > 1e-9:
            raise ValueError(f"{source}: the camera matrix must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] "
                             f"(no skew), got {K.tolist()}")  # fmt: skip
        if not (K[0, 0] > 0 and K[1, 1] > 0):
            raise ValueError(f"{source}: the focal lengths must be > 0, got fx={K[0, 0]}, fy={K[1, 1]}")
        d = np.asarray(distortion, dtype=float).ravel()
        if d.size not in (0, 4, 5, 8, 12, 14) or not np.all(np.isfinite(d)):
            raise ValueError(f"{source}: distortion must be 4, 5 or 8 finite OpenCV coefficients "
                             f"(k1, k2, p1, p2[, k3[, k4, k5, k6]]), got {d.size}")  # fmt: skip
        if d.size > 5 and np.any(d[5:] != 0):
            raise ValueError(f"{source}: distortion coefficients beyond k3 ({d[5:].tolist()}) are not modelled "
                             "here: calibrate with the five-coefficient model (plumb_bob)")  # fmt: skip
        d = np.concatenate([d, np.zeros(5)])[:5]
        for label, value in (("image_width", width_px), ("image_height", height_px)):
            if not (isinstance(value, (int, np.integer)) and not isinstance(value, bool) and value > 0):
                raise ValueError(f"{source}: {label} must be a positive integer, got {value!r}")
        return cls(int(width_px), int(height_px), float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]),
                   tuple(float(v) for v in d), str(name))  # fmt: skip


def read_camera_file(path: str | Path) -> CameraIntrinsics:
    """The intrinsics in an OpenCV FileStorage YAML or ROS camera_info YAML file (recognised by content).

    Raises ValueError naming the file and the key for a file that is missing, unreadable, of neither
    form, or without the camera matrix, distortion or image size.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ValueError(f"{path}: no such camera file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read camera file ({exc})") from None
    if text.lstrip().startswith("%YAML"):
        return _read_opencv(path)
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        raise ValueError(f"{path}: not a YAML camera file{where}: {getattr(exc, 'problem', exc)}") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: not a camera file (expected OpenCV FileStorage YAML starting with %YAML:1.0, "
                         "or ROS camera_info YAML with camera_matrix, distortion_coefficients, image_width, "
                         "image_height)")  # fmt: skip
    return _from_ros(doc, path)


def _ros_matrix(doc: dict, key: str, path: Path, rows: int | None = None) -> np.ndarray:
    node = doc.get(key)
    if not isinstance(node, dict) or "data" not in node:
        raise ValueError(f"{path}: key '{key}' must be a mapping with rows, cols and data (ROS camera_info YAML)")
    try:
        data = np.array(node["data"], dtype=float)
        shape = (int(node.get("rows", rows or 1)), int(node.get("cols", data.size // (rows or 1))))
        return data.reshape(shape)
    except (TypeError, ValueError):
        raise ValueError(f"{path}: key '{key}': data {node.get('data')!r} do not fill rows × cols "
                         f"{node.get('rows')} × {node.get('cols')}") from None  # fmt: skip


def _from_ros(doc: dict, path: Path) -> CameraIntrinsics:
    for key in ("camera_matrix", "distortion_coefficients", "image_width", "image_height"):
        if key not in doc:
            raise ValueError(f"{path}: missing key '{key}' (ROS camera_info YAML)")
    model = doc.get("distortion_model", "plumb_bob")
    if model not in ("plumb_bob", "rational_polynomial"):
        raise ValueError(f"{path}: distortion_model '{model}' is not modelled here (plumb_bob: k1, k2, p1, p2, k3)")
    return CameraIntrinsics.from_matrix(_ros_matrix(doc, "camera_matrix", path, 3),
                                        _ros_matrix(doc, "distortion_coefficients", path, 1), doc["image_width"],
                                        doc["image_height"], str(doc.get("camera_name", "camera")), str(path))  # fmt: skip


def _read_opencv(path: Path) -> CameraIntrinsics:
    import cv2

    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    if not storage.isOpened():
        raise ValueError(f"{path}: OpenCV cannot parse this FileStorage YAML")
    try:
        def node(keys):
            for key in keys:
                found = storage.getNode(key)
                if not found.empty():
                    return key, found
            raise ValueError(f"{path}: missing key '{keys[0]}' (or {', '.join(keys[1:])}; OpenCV FileStorage YAML)")

        _, K = node(_MATRIX_KEYS)
        _, D = node(_DISTORTION_KEYS)
        size = []
        for key in ("image_width", "image_height"):
            value = storage.getNode(key)
            if value.empty():
                raise ValueError(f"{path}: missing key '{key}' (OpenCV FileStorage YAML)")
            real = value.real()
            size.append(int(real) if math.isfinite(real) and real == int(real) else real)
        name = storage.getNode("camera_name")
        return CameraIntrinsics.from_matrix(K.mat(), D.mat(), size[0], size[1],
                                            name.string() if not name.empty() else "camera", str(path))  # fmt: skip
    finally:
        storage.release()


def write_camera_file(path: str | Path, camera: CameraIntrinsics, file_format: str = "opencv",
                      comment: str | None = None) -> Path:  # fmt: skip
    """Write ``camera`` as OpenCV FileStorage YAML (``opencv``) or ROS camera_info YAML (``ros``; with
    the identity rectification and P = [K | 0], a monocular camera's). Returns the path."""
    if file_format not in FORMATS:
        raise ValueError(f"camera file format must be one of {', '.join(FORMATS)}, got {file_format!r}")
    path = Path(path)
    if file_format == "ros":
        P = np.hstack([camera.matrix, np.zeros((3, 1))])
        doc = {"image_width": camera.width_px, "image_height": camera.height_px, "camera_name": camera.name,
               "camera_matrix": {"rows": 3, "cols": 3, "data": camera.matrix.ravel().tolist()},
               "distortion_model": "plumb_bob",
               "distortion_coefficients": {"rows": 1, "cols": 5, "data": list(camera.distortion)},
               "rectification_matrix": {"rows": 3, "cols": 3, "data": np.eye(3).ravel().tolist()},
               "projection_matrix": {"rows": 3, "cols": 4, "data": P.ravel().tolist()}}  # fmt: skip
        head = "".join(f"# {line}\n" for line in (comment or "").splitlines())
        path.write_text(head + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))
        return path
    import cv2

    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    try:
        if comment:
            for line in comment.splitlines():
                storage.writeComment(line)
        storage.write("camera_name", camera.name)
        storage.write("image_width", camera.width_px)
        storage.write("image_height", camera.height_px)
        storage.write("camera_matrix", camera.matrix)
        storage.write("distortion_coefficients", np.array(camera.distortion, dtype=float).reshape(5, 1))
    finally:
        storage.release()
    return path
