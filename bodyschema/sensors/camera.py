"""Pinhole cameras observing the markers in pixels (``sensor=pixel``, ``stereo``; docs/sensors.md).

One or two cameras with known intrinsics and OpenCV's radial–tangential distortion. A camera is either
fixed — camera 1's frame is then the model's base frame (x right, y down, z forward) and camera 2 sits
at a known relative pose — or **mounted** on the body (a head camera): its pose is the body's forward
kinematics times its mount, both learned, and a marker is projected from ``p^c = T_c(θ)⁻¹ y``. A
stereo sensor with ``triangulate`` learns from the triangulated 3-D point instead (the paper's way,
the baseline).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from bodyschema.body.kinematics import Chain, forward_many
from bodyschema.sensors.base import KnownDistance, Sensor

__all__ = ["Pinhole", "CameraSensor", "look_at"]


#: Offsets in a packed pinhole (:meth:`Pinhole.packed`, 26 floats): the compiled kernels read these
#: (numba takes module-level integers as compile-time constants).
PACK_WIDTH, PACK_HEIGHT, PACK_MARGIN, PACK_MIN_DEPTH = 9, 10, 11, 12
PACK_ROTATION, PACK_TRANSLATION, PACK_SIZE = 13, 22, 26  # R (9, row-major), t (3), one spare


@numba.njit(cache=True)
def _project_one(cam, p, z, A):
    """Project a point ``p`` (3,) of camera 1's frame with the packed pinhole ``cam`` (26,).

    Writes the pixel ``z`` (2,) and its Jacobian ``A`` (2, 3) in ``p``; returns whether the point is
    at least ``min_depth`` in front of the camera and inside the image by ``margin`` pixels.
    """
    fx, fy, cx, cy = cam[0], cam[1], cam[2], cam[3]
    k1, k2, p1, p2, k3 = cam[4], cam[5], cam[6], cam[7], cam[8]
    R, t, near = PACK_ROTATION, PACK_TRANSLATION, cam[PACK_MIN_DEPTH]  # R row-major (3 × 3), then t (3,)
    X = cam[R] * p[0] + cam[R + 1] * p[1] + cam[R + 2] * p[2] + cam[t]
    Y = cam[R + 3] * p[0] + cam[R + 4] * p[1] + cam[R + 5] * p[2] + cam[t + 1]
    Z = cam[R + 6] * p[0] + cam[R + 7] * p[1] + cam[R + 8] * p[2] + cam[t + 2]
    in_front = Z > near
    if not in_front:  # behind the camera or too near: unseen; the values stay finite (depth clamped)
        Z = near if near > 0.0 else 1e-3
    x = X / Z
    y = Y / Z
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d radial / d r2
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    z[0] = fx * xd + cx
    z[1] = fy * yd + cy
    # d(xd, yd) / d(x, y)
    a00 = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x
    a01 = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
    a10 = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
    a11 = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x
    # d(x, y) / d(X, Y, Z) = [[1/Z, 0, -x/Z], [0, 1/Z, -y/Z]], then d(X, Y, Z) / dp = R
    inv = 1.0 / Z
    for c in range(3):
        dx = (cam[R + c] - x * cam[R + 6 + c]) * inv
        dy = (cam[R + 3 + c] - y * cam[R + 6 + c]) * inv
        A[0, c] = fx * (a00 * dx + a01 * dy)
        A[1, c] = fy * (a10 * dx + a11 * dy)
    margin = cam[PACK_MARGIN]
    return in_front and margin <= z[0] <= cam[PACK_WIDTH] - margin and margin <= z[1] <= cam[PACK_HEIGHT] - margin


@numba.njit(cache=True)
def _project_each(cams, points, z, A, seen):
    """Camera k projects points (m, k, 3) [:, k] (in its own frame, ``cams`` without extrinsics):
    z (m, 2k), A (m, 2k, 3), seen (m,)."""
    for i in range(points.shape[0]):
        ok = True
        for k in range(cams.shape[0]):
            ok &= _project_one(cams[k], points[i, k], z[i, 2 * k : 2 * k + 2], A[i, 2 * k : 2 * k + 2])
        seen[i] = ok


@numba.njit(cache=True)
def _project_many(cams, points, z, A, seen):
    """Project points (m, 3) with every camera (k, 26): z (m, 2k), A (m, 2k, 3), seen (m,)."""
    for i in range(points.shape[0]):
        ok = True
        for k in range(cams.shape[0]):
            ok &= _project_one(cams[k], points[i], z[i, 2 * k : 2 * k + 2], A[i, 2 * k : 2 * k + 2])
        seen[i] = ok


def look_at(position_m, target_m, up=(0.0, 0.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) of a camera at ``position_m`` looking at ``target_m`` (robot base frame): a base-frame
    point p is ``R p + t`` in the camera frame (x right, y down, z along the view)."""
    position, target = np.asarray(position_m, dtype=float), np.asarray(target_m, dtype=float)
    forward_dir = target - position
    if np.linalg.norm(forward_dir) == 0.0:
        raise ValueError("sensor.look_at_m equals sensor.position_m: the camera has no viewing direction")
    forward_dir /= np.linalg.norm(forward_dir)
    right = np.cross(forward_dir, np.asarray(up, dtype=float))
    if np.linalg.norm(right) < 1e-9:
        raise ValueError("sensor: the camera looks straight up or down; choose look_at_m off the vertical")
    right /= np.linalg.norm(right)
    down = np.cross(forward_dir, right)
    R = np.vstack([right, down, forward_dir])
    return R, -R @ position


@dataclass(frozen=True, eq=False)
class Pinhole:
    """One pinhole camera with OpenCV's radial–tangential distortion.

    Parameters
    ----------
    fx, fy, cx, cy : float, pixels — focal lengths and principal point
    width_px, height_px : int — image size
    distortion : (5,) — k1, k2, p1, p2, k3
    rotation, translation : (3, 3), (3,) metres — camera 1's frame to this camera's (identity for camera 1)
    margin_px : float — a marker closer than this to the image border counts as unseen
    min_depth_m : float — a marker nearer than this in front of the camera counts as unseen
    mount : str or None — the camera frame of the body model that carries this camera (a head camera,
        see :class:`~bodyschema.body.tree.Mount`); None: fixed, at ``rotation`` / ``translation`` from the
        measurement frame
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width_px: int
    height_px: int
    distortion: tuple = (0.0, 0.0, 0.0, 0.0, 0.0)
    rotation: np.ndarray | None = None
    translation: np.ndarray | None = None
    margin_px: float = 10.0
    min_depth_m: float = 0.05
    mount: str | None = None

    def __post_init__(self) -> None:
        for key in ("fx", "fy", "width_px", "height_px"):
            if not getattr(self, key) > 0:
                raise ValueError(f"sensor.{key} must be > 0, got {getattr(self, key)}")
        if len(self.distortion) != 5:
            raise ValueError(f"sensor.distortion must hold 5 numbers (k1, k2, p1, p2, k3), got {list(self.distortion)}")
        if not 0 <= self.margin_px < min(self.width_px, self.height_px) / 2:
            raise ValueError(f"sensor.margin_px must be in [0, half the image), got {self.margin_px}")

    def packed(self, extrinsics: bool = True) -> np.ndarray:
        """[fx, fy, cx, cy, k1, k2, p1, p2, k3, width, height, margin, min depth, R (9), t (3), 0] (26,);
        without ``extrinsics`` R = I, t = 0 (a point already in this camera's frame)."""
        R = np.eye(3) if self.rotation is None or not extrinsics else np.asarray(self.rotation, dtype=float)
        t = np.zeros(3) if self.translation is None or not extrinsics else np.asarray(self.translation, dtype=float)
        return np.r_[self.fx, self.fy, self.cx, self.cy, list(self.distortion), self.width_px, self.height_px,
                     self.margin_px, self.min_depth_m, R.ravel(), t, 0.0]  # fmt: skip



class CameraSensor(Sensor):
    """Pinhole cameras (one: ``pixel``, two: ``stereo``) observing each marker in pixels.

    Parameters
    ----------
    cameras : list of Pinhole — camera 1 first; fixed cameras: the model lives in camera 1's frame
        (identity pose); mounted cameras: each is a camera frame of the body model
    pixel_sd_px : float — noise of each pixel coordinate
    triangulate : bool — (two fixed cameras) learn from the triangulated 3-D point with isotropic noise
    known_distance : KnownDistance or None
    name : str
    """

    unit = "px"
    view_limited = True

    def __init__(self, cameras: list[Pinhole], pixel_sd_px: float = 1.0, triangulate: bool = False,
                 known_distance: KnownDistance | None = None, name: str = "camera"):  # fmt: skip
        if not cameras:
            raise ValueError("a camera sensor needs at least one camera")
        if not pixel_sd_px > 0:
            raise ValueError(f"sensor.pixel_sd_px must be > 0, got {pixel_sd_px}")
        if triangulate and len(cameras) < 2:
            raise ValueError("sensor.triangulate=true needs two cameras (a stereo sensor)")
        self.cameras = list(cameras)
        self.mounted = any(c.mount is not None for c in cameras)
        if triangulate and self.mounted:
            raise ValueError("sensor.triangulate=true needs fixed cameras; cameras on the body learn from pixels")
        self.packed = np.ascontiguousarray(np.vstack([c.packed() for c in cameras]))
        self.intrinsics = np.ascontiguousarray(np.vstack([c.packed(extrinsics=False) for c in cameras]))
        self.pixel_sd_px = float(pixel_sd_px)
        self.triangulate = bool(triangulate)
        self.known_distance = known_distance
        self.name = name
        self.n_pixels = 2 * len(cameras)
        self.marker_columns = ("u", "v") if len(cameras) == 1 else tuple(
            f"{a}{k + 1}" for k in range(len(cameras)) for a in "uv")  # fmt: skip
        self.marker_dim = 3 if triangulate else self.n_pixels
        self.unit = "m" if triangulate else "px"
        self.triangulated_sd_m: float | None = None

    # --- the projection ------------------------------------------------------------------------

    def pixel_band(self) -> tuple[np.ndarray, np.ndarray]:
        """(lowest, highest) pixel value (d,) each entry of an observation may take and be seen: the
        image inside its margin, u against the width and v against the height of its camera."""
        per_marker = [(c.margin_px, c.margin_px, c.width_px - c.margin_px, c.height_px - c.margin_px)
                      for c in self.cameras]  # fmt: skip
        lo = np.tile(np.ravel([b[:2] for b in per_marker]), self.n_markers)
        hi = np.tile(np.ravel([b[2:] for b in per_marker]), self.n_markers)
        return lo.astype(float), hi.astype(float)

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Fixed cameras: pixels (…, 2k), their Jacobian (…, 2k, 3) in the point (camera 1's frame), and
        whether every camera sees it (…)."""
        points = np.asarray(points, dtype=float)
        flat = np.ascontiguousarray(points.reshape(-1, 3))
        m = flat.shape[0]
        z, A, seen = np.empty((m, self.n_pixels)), np.empty((m, self.n_pixels, 3)), np.empty(m, dtype=np.bool_)
        _project_many(self.packed, flat, z, A, seen)
        lead = points.shape[:-1]
        return z.reshape(lead + (self.n_pixels,)), A.reshape(lead + (self.n_pixels, 3)), seen.reshape(lead)

    def project_each(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Camera k projects its own point (…, k, 3) (in its frame): pixels (…, 2k), each camera's Jacobian
        (…, 2k, 3) in its point, and whether every camera sees its point (…)."""
        points = np.asarray(points, dtype=float)
        c = len(self.cameras)
        flat = np.ascontiguousarray(points.reshape(-1, c, 3))
        m = flat.shape[0]
        z, A, seen = np.empty((m, self.n_pixels)), np.empty((m, self.n_pixels, 3)), np.empty(m, dtype=np.bool_)
        _project_each(self.intrinsics, flat, z, A, seen)
        lead = points.shape[:-2]
        return z.reshape(lead + (self.n_pixels,)), A.reshape(lead + (self.n_pixels, 3)), seen.reshape(lead)

    def camera_points(self, model, theta: np.ndarray, want_jac: bool = False):
        """Mounted cameras: every marker in every camera's frame (…, K, k, 3), and with ``want_jac`` its
        Jacobian (…, K, k, 3, p) in the model's parameters. A fixed camera among them sits at its pose
        from the base frame."""
        if want_jac:
            y, J = model.marker_points(theta, want_jac=True)
        else:
            y, J = model.marker_points(theta), None
        points, jacs = [], []
        for cam in self.cameras:
            if cam.mount is None:
                R = np.eye(3) if cam.rotation is None else np.asarray(cam.rotation, dtype=float)
                t = np.zeros(3) if cam.translation is None else np.asarray(cam.translation, dtype=float)
                points.append(y @ R.T + t)
                jacs.append(None if J is None else R @ J)
            else:
                found = model.markers_in_camera(theta, cam.mount, want_jac)
                points.append(found[0] if want_jac else found)
                jacs.append(found[1] if want_jac else None)
        P = np.stack(points, axis=-2)
        return (P, np.stack(jacs, axis=-3)) if want_jac else P

    def triangulate_pixels(self, pixels: np.ndarray, iterations: int = 10) -> np.ndarray:
        """3-D points (m, 3) in camera 1's frame from pixels (m, 2k): the linear (DLT) estimate on the
        undistorted rays, refined by Gauss–Newton on the reprojection error (no point behind a camera)."""
        pixels = np.atleast_2d(np.asarray(pixels, dtype=float))
        out = np.empty((pixels.shape[0], 3))
        for i, uv in enumerate(pixels):
            rows = []
            for k, cam in enumerate(self.cameras):
                x, y = _undistort(cam, uv[2 * k], uv[2 * k + 1])
                R = np.eye(3) if cam.rotation is None else np.asarray(cam.rotation)
                t = np.zeros(3) if cam.translation is None else np.asarray(cam.translation)
                P = np.hstack([R, t[:, None]])
                rows += [x * P[2] - P[0], y * P[2] - P[1]]
            _, _, vt = np.linalg.svd(np.array(rows))
            X = vt[-1, :3] / vt[-1, 3]
            for _ in range(iterations):
                z, A, _ = self.project(X)
                step = np.linalg.lstsq(A, uv - z, rcond=None)[0]
                X = X + step
                if np.linalg.norm(step) < 1e-12:
                    break
            out[i] = X
        return out

    # --- the measurement model -----------------------------------------------------------------

    def measure_markers(self, model, theta):
        if self.mounted:
            P, J = self.camera_points(model, theta, want_jac=True)  # (…, K, k, 3), (…, K, k, 3, p)
            z, A, _ = self.project_each(P)  # (…, K, 2k), (…, K, 2k, 3)
            k = len(self.cameras)
            A = A.reshape(A.shape[:-2] + (k, 2, 3))
            H = (A @ J).reshape(J.shape[:-3] + (self.n_pixels, J.shape[-1]))
            return z, H
        y, J = model.marker_points(theta, want_jac=True)
        if self.triangulate:
            return y, J
        z, A, _ = self.project(y)
        return z, A @ J

    def predict_markers(self, model, theta):
        if self.mounted:
            return self.project_each(self.camera_points(model, theta))[0]
        y = model.marker_points(theta)
        return y if self.triangulate else self.project(y)[0]

    def predict_params(self, model, params, theta):
        if isinstance(model, Chain) and not self.mounted:  # one compiled call for every parameter vector
            y = forward_many(model, params, theta)
            return y if self.triangulate else self.project(y)[0]
        return super().predict_params(model, params, theta)

    def sees_markers(self, model, theta):
        if self.mounted:
            return self.project_each(self.camera_points(model, theta))[2]
        return self.project(model.marker_points(theta))[2]

    def marker_sd(self, noise):
        if self.triangulate:
            if self.triangulated_sd_m is None:
                raise ValueError("a triangulating stereo sensor needs calibrated() before use")
            return np.full(3, self.triangulated_sd_m)
        return np.full(self.marker_dim, self.pixel_sd_px)

    def first_sd(self):
        return self.triangulated_sd_m if self.triangulate else self.pixel_sd_px

    def simulate(self, model, theta, rng, noise):
        if self.mounted:
            z, _, seen = self.project_each(self.camera_points(model, theta))
        else:
            z, _, seen = self.project(model.marker_points(theta))
        pixels = z + self.pixel_sd_px * rng.standard_normal(z.shape)  # (K, 2k)
        if not seen.any():
            return None
        if self.triangulate:
            pixels = np.where(seen[:, None], self.triangulate_pixels(pixels), np.nan)
        return self.hide_unseen(pixels.reshape(-1), seen)

    def parse_marker(self, values):
        values = np.asarray(values, dtype=float)
        return self.triangulate_pixels(values) if self.triangulate else values

    def calibrated(self, prior, home):
        """For ``triangulate``: the isotropic σ² is the mean variance per axis of the point triangulated
        from ``pixel_sd_px`` at the prior's (first) marker position at ``home``, σ² (AᵀA)⁻¹ with A the
        stacked projection Jacobian."""
        if not self.triangulate:
            return self
        _, A, _ = self.project(prior.marker_points(home)[0])
        cov = self.pixel_sd_px**2 * np.linalg.inv(A.T @ A)
        self.triangulated_sd_m = float(math.sqrt(np.trace(cov) / 3.0))
        return self

    def describe(self):
        out = {**super().describe(), "cameras": len(self.cameras), "pixel_sd_px": self.pixel_sd_px,
               "triangulate": self.triangulate}  # fmt: skip
        if self.mounted:
            out["mounts"] = [c.mount for c in self.cameras]
        if self.triangulated_sd_m is not None:
            out["triangulated_sd_m"] = self.triangulated_sd_m
        return out


def _undistort(cam: Pinhole, u: float, v: float, iterations: int = 20) -> tuple[float, float]:
    """Normalised image coordinates (x, y) of pixel (u, v), inverting the distortion by fixed point."""
    k1, k2, p1, p2, k3 = cam.distortion
    xd, yd = (u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy
    x, y = xd, yd
    for _ in range(iterations):
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        x, y = (xd - dx) / radial, (yd - dy) / radial
    return x, y


