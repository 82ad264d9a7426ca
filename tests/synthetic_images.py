"""Images of a flat, textured square seen by a pinhole camera, drawn exactly: the test truth for
marker detection and camera calibration.

A texture (a marker, a ChArUco board) lies in the plane z = 0 of its own frame, ``px_per_m`` texture
pixels per metre from its top-left edge; a camera K at pose (R, t) (texture frame → camera frame)
sees it through the homography K [r₁ r₂ t]. The image is warped at ``supersample`` times the
resolution and area-averaged down, as a camera's pixels integrate light (a plain bilinear warp aliases
the edges by up to 0.15 px). Pixel centres are integer coordinates (OpenCV's convention).
"""

from __future__ import annotations

import cv2
import numpy as np


def texture_homography(K: np.ndarray, R: np.ndarray, t: np.ndarray, px_per_m: float) -> np.ndarray:
    """(3, 3): texture pixel (u, v, 1) → image pixel, for a texture whose pixel (u, v) covers the
    square [u − ½, u + ½] × [v − ½, v + ½] / px_per_m metres of the plane."""
    to_plane = np.array([[1 / px_per_m, 0, 0.5 / px_per_m], [0, 1 / px_per_m, 0.5 / px_per_m], [0, 0, 1]])
    return K @ np.column_stack([R[:, 0], R[:, 1], t]) @ to_plane


def project_plane(K, R, t, points_m: np.ndarray) -> np.ndarray:
    """Image pixels (m, 2) of plane points (m, 2) in metres."""
    p = (K @ (R[:, :2] @ points_m.T + t[:, None])).T
    return p[:, :2] / p[:, 2:]


def render_plane(texture: np.ndarray, px_per_m: float, K, R, t, size=(640, 480), supersample: int = 4,
                 background: int = 128) -> np.ndarray:  # fmt: skip
    """The camera's grey image (h, w) uint8 of ``texture`` on the plane."""
    S = supersample
    fine = np.array([[S, 0, (S - 1) / 2], [0, S, (S - 1) / 2], [0, 0, 1]])  # image pixel → fine pixel
    H = fine @ texture_homography(K, R, t, px_per_m)
    big = cv2.warpPerspective(texture, H, (size[0] * S, size[1] * S), flags=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=background)  # fmt: skip
    return cv2.resize(big, size, interpolation=cv2.INTER_AREA)


def look_from(rng: np.random.Generator, centre_m: np.ndarray, distance_m: tuple[float, float],
              tilt_deg: float) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """A random camera pose (R, t) looking at ``centre_m`` (a plane point, (2,)) from ``distance_m``
    (low, high), tilted up to ``tilt_deg`` from the plane's normal and turned about its axis."""
    from scipy.spatial.transform import Rotation

    tilt = Rotation.from_rotvec(np.r_[rng.normal(size=2), 0.0] / np.sqrt(2) * np.radians(tilt_deg) * rng.uniform())
    spin = Rotation.from_rotvec([0, 0, rng.uniform(-np.pi, np.pi)])
    R = (tilt * spin).as_matrix()  # plane → camera: the camera's z looks along the plane's normal (z)
    d = rng.uniform(*distance_m)
    t = np.array([0, 0, d]) - R @ np.r_[centre_m, 0.0]
    return R, t
