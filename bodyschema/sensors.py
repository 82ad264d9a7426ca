"""What the sensor measures of the marker, and the measurement model the learners invert (docs/sensors.md).

A sensor turns the chain's prediction into the quantity it measures, with its Jacobian in the
chain parameters (the kinematic Jacobian composed with the sensor's own, analytic), its noise, the
rule of what it can see, and the columns of a recorded data set:

- :class:`PointSensor` (``sensor=point``): the marker's position (3,), metres, isotropic noise
  ``noise.measurement_var_m2`` (the paper's setting, and the default).
- :class:`CameraSensor` (``sensor=pixel`` or ``sensor=stereo``): pinhole projections (u, v), pixels,
  of one or two cameras with known intrinsics, radial–tangential distortion and relative pose; the
  chain is expressed in camera 1's frame (x right, y down, z forward). A stereo sensor with
  ``triangulate`` learns from the triangulated 3-D point instead (the paper's way, the baseline).
- :class:`PoseSensor` (``sensor=pose``): the marker's position and orientation, internally
  (x, y, z, rotation vector) (6,); recorded as x, y, z, qw, qx, qy, qz. The chain gains the marker
  frame's orientation at θ = 0.

Every method takes one configuration (n,) or many (m, n) and returns arrays with the same leading
shape; ``measure`` returns the prediction z (…, d) and the Jacobian H (…, d, p).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numba
import numpy as np

from bodyschema.kinematics import (
    Chain,
    chain_from_params,
    forward,
    forward_and_jacobian,
    forward_many,
    marker_orientation,
    matrix_to_rotvec,
    orientation_and_jacobian,
    rotvec_to_matrix,
)

__all__ = ["Sensor", "PointSensor", "Pinhole", "CameraSensor", "PoseSensor", "KnownDistance", "POINT", "look_at"]

@numba.njit(cache=True)
def _project_one(cam, p, z, A):
    """Project a point ``p`` (3,) of camera 1's frame with the packed pinhole ``cam`` (26,).

    Writes the pixel ``z`` (2,) and its Jacobian ``A`` (2, 3) in ``p``; returns whether the point is
    at least ``min_depth`` in front of the camera and inside the image by ``margin`` pixels.
    """
    fx, fy, cx, cy = cam[0], cam[1], cam[2], cam[3]
    k1, k2, p1, p2, k3 = cam[4], cam[5], cam[6], cam[7], cam[8]
    X = cam[13] * p[0] + cam[14] * p[1] + cam[15] * p[2] + cam[22]
    Y = cam[16] * p[0] + cam[17] * p[1] + cam[18] * p[2] + cam[23]
    Z = cam[19] * p[0] + cam[20] * p[1] + cam[21] * p[2] + cam[24]
    in_front = Z > cam[12]
    if not in_front:  # behind the camera or too near: unseen; the values stay finite (depth clamped)
        Z = cam[12] if cam[12] > 0.0 else 1e-3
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
        dx = (cam[13 + c] - x * cam[19 + c]) * inv
        dy = (cam[16 + c] - y * cam[19 + c]) * inv
        A[0, c] = fx * (a00 * dx + a01 * dy)
        A[1, c] = fy * (a10 * dx + a11 * dy)
    margin = cam[11]
    return in_front and margin <= z[0] <= cam[9] - margin and margin <= z[1] <= cam[10] - margin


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

    def __post_init__(self) -> None:
        for key in ("fx", "fy", "width_px", "height_px"):
            if not getattr(self, key) > 0:
                raise ValueError(f"sensor.{key} must be > 0, got {getattr(self, key)}")
        if len(self.distortion) != 5:
            raise ValueError(f"sensor.distortion must hold 5 numbers (k1, k2, p1, p2, k3), got {list(self.distortion)}")
        if not 0 <= self.margin_px < min(self.width_px, self.height_px) / 2:
            raise ValueError(f"sensor.margin_px must be in [0, half the image), got {self.margin_px}")

    def packed(self) -> np.ndarray:
        """[fx, fy, cx, cy, k1, k2, p1, p2, k3, width, height, margin, min depth, R (9), t (3), 0] (26,)."""
        R = np.eye(3) if self.rotation is None else np.asarray(self.rotation, dtype=float)
        t = np.zeros(3) if self.translation is None else np.asarray(self.translation, dtype=float)
        return np.r_[self.fx, self.fy, self.cx, self.cy, list(self.distortion), self.width_px, self.height_px,
                     self.margin_px, self.min_depth_m, R.ravel(), t, 0.0]  # fmt: skip


@dataclass(frozen=True)
class KnownDistance:
    """A length the user knows: the marker moves ``distance_m`` between configurations ``theta_a`` and
    ``theta_b`` (n,) radians, to within ``sd_m``. It fixes the global scale a single camera cannot see."""

    theta_a: np.ndarray
    theta_b: np.ndarray
    distance_m: float
    sd_m: float = 1e-3

    def residual_and_jacobian(self, chain: Chain) -> tuple[float, np.ndarray]:
        """(distance_m − ‖y(θ_a) − y(θ_b)‖, its Jacobian (p,) in the chain parameters)."""
        ya, Ha = forward_and_jacobian(chain, np.asarray(self.theta_a, dtype=float))
        yb, Hb = forward_and_jacobian(chain, np.asarray(self.theta_b, dtype=float))
        diff = ya - yb
        length = float(np.linalg.norm(diff))
        return self.distance_m - length, diff @ (Ha - Hb) / max(length, 1e-12)


class Sensor(ABC):
    """What is measured of the marker: dimension ``dim``, recorded ``columns``, the noise the learners
    assume, and the visibility rule. See the module docstring."""

    name: str = ""
    dim: int = 3
    #: the recorded data set's columns of one measurement
    columns: tuple[str, ...] = ("x", "y", "z")
    #: the chain must carry the marker orientation
    oriented: bool = False
    #: the residual is y − z (vector space); False for the pose's rotation part
    linear: bool = True
    #: the unit of the measurement, for messages and diagnostics
    unit: str = "m"
    #: a known length that fixes what this sensor cannot see (single camera: the scale), or None
    known_distance: KnownDistance | None = None
    #: whether some configurations are out of its view (a camera's image)
    view_limited: bool = False
    #: the recorded columns that are the marker's position in the measurement frame (metres; scaled by
    #: world.units, and what aligns the prior to the tracker's frame); none for pixels
    position_columns: tuple[str, ...] = ()

    @abstractmethod
    def measure(self, chain: Chain, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Prediction z (d,) or (m, d) and its Jacobian H (d, p) or (m, d, p) in the chain parameters."""

    def predict(self, chain: Chain, theta: np.ndarray) -> np.ndarray:
        """Prediction z (d,) or (m, d)."""
        return self.measure(chain, theta)[0]

    def predict_params(self, params: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """Predictions (k, d) of k flat parameter vectors (k, p) at one configuration (n,) (the UKF's
        sigma points)."""
        return np.array([self.predict(chain_from_params(x), theta) for x in params])

    def residual(self, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Measurement minus prediction in the coordinates H linearises, (…, d)."""
        return np.asarray(y, dtype=float) - z

    @abstractmethod
    def sd(self, noise) -> np.ndarray:
        """Standard deviation (d,) of each measured coordinate that the learners assume."""

    def sd_shape(self) -> np.ndarray:
        """Each coordinate's standard deviation relative to the first's (d,) (ones: isotropic)."""
        return np.ones(self.dim)

    def first_sd(self) -> float:
        """The first coordinate's standard deviation where the sensor fixes it (1.0 where the noise
        config does: the point sensor)."""
        return 1.0

    def simulated_sd(self, noise) -> np.ndarray:
        """Standard deviation (d,) of the simulated sensor noise."""
        return self.sd(noise)

    def sees(self, chain: Chain, theta: np.ndarray) -> np.ndarray:
        """Whether the sensor sees the marker at each configuration: bool, shape () or (m,)."""
        theta = np.asarray(theta, dtype=float)
        return np.ones(theta.shape[:-1], dtype=bool)

    def simulate(self, chain: Chain, theta: np.ndarray, rng: np.random.Generator, noise) -> np.ndarray | None:
        """One noisy measurement of the true ``chain`` at ``theta`` (n,), or None if unseen. The noise is
        drawn either way, so the stream stays aligned whatever is seen."""
        z = self.predict(chain, theta)
        y = z + self.simulated_sd(noise) * rng.standard_normal(self.dim)
        return y if bool(self.sees(chain, theta)) else None

    def observable_rank(self, n_joints: int) -> int:
        """Rank of the stacked Jacobian of generic configurations: 4 n + 3 for a 3-D point."""
        return 4 * n_joints + 3

    def parse(self, values: np.ndarray) -> np.ndarray:
        """Internal measurements (m, d) from recorded ``columns`` values (m, len(columns))."""
        return np.asarray(values, dtype=float)

    def to_columns(self, y: np.ndarray) -> np.ndarray:
        """Recorded ``columns`` values (m, len(columns)) of internal measurements (m, d)."""
        return np.asarray(y, dtype=float)

    def calibrated(self, prior: Chain, home: np.ndarray) -> Sensor:
        """The sensor a learner starting from ``prior`` uses (the triangulated stereo sets its R here)."""
        return self

    def describe(self) -> dict:
        """What diagnostics.json says about the sensor."""
        return {"name": self.name, "dim": self.dim, "unit": self.unit}


class PointSensor(Sensor):
    """The marker's 3-D position in the measurement frame, metres, isotropic noise."""

    name = "point"
    position_columns = ("x", "y", "z")

    def measure(self, chain, theta):
        return forward_and_jacobian(chain, theta)

    def predict(self, chain, theta):
        return forward(chain, theta)

    def predict_params(self, params, theta):
        return forward_many(params, theta)

    def sd(self, noise):
        return np.full(3, math.sqrt(noise.measurement_var_m2))

    def simulated_sd(self, noise):
        return np.full(3, math.sqrt(noise.simulated_var_m2))


#: the default sensor
POINT = PointSensor()


class CameraSensor(Sensor):
    """Pinhole cameras (one: ``pixel``, two: ``stereo``) observing the marker in pixels.

    Parameters
    ----------
    cameras : list of Pinhole — camera 1 first (identity pose); the chain lives in camera 1's frame
    pixel_sd_px : float — noise of each pixel coordinate
    triangulate : bool — (two cameras) learn from the triangulated 3-D point with isotropic noise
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
        self.packed = np.ascontiguousarray(np.vstack([c.packed() for c in cameras]))
        self.pixel_sd_px = float(pixel_sd_px)
        self.triangulate = bool(triangulate)
        self.known_distance = known_distance
        self.name = name
        self.n_pixels = 2 * len(cameras)
        self.columns = ("u", "v") if len(cameras) == 1 else tuple(
            f"{a}{k + 1}" for k in range(len(cameras)) for a in "uv")  # fmt: skip
        self.dim = 3 if triangulate else self.n_pixels
        self.unit = "m" if triangulate else "px"
        self.triangulated_sd_m: float | None = None

    # --- the projection ------------------------------------------------------------------------

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pixels (…, 2k), their Jacobian (…, 2k, 3) in the point, and whether every camera sees it (…)."""
        points = np.asarray(points, dtype=float)
        flat = np.ascontiguousarray(points.reshape(-1, 3))
        m = flat.shape[0]
        z, A, seen = np.empty((m, self.n_pixels)), np.empty((m, self.n_pixels, 3)), np.empty(m, dtype=np.bool_)
        _project_many(self.packed, flat, z, A, seen)
        lead = points.shape[:-1]
        return z.reshape(lead + (self.n_pixels,)), A.reshape(lead + (self.n_pixels, 3)), seen.reshape(lead)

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

    def measure(self, chain, theta):
        y, J = forward_and_jacobian(chain, theta)
        if self.triangulate:
            return y, J
        z, A, _ = self.project(y)
        return z, A @ J

    def predict(self, chain, theta):
        y = forward(chain, theta)
        return y if self.triangulate else self.project(y)[0]

    def predict_params(self, params, theta):
        y = forward_many(params, theta)
        return y if self.triangulate else self.project(y)[0]

    def sees(self, chain, theta):
        return self.project(forward(chain, theta))[2]

    def sd(self, noise):
        if self.triangulate:
            if self.triangulated_sd_m is None:
                raise ValueError("a triangulating stereo sensor needs calibrated() before use")
            return np.full(3, self.triangulated_sd_m)
        return np.full(self.dim, self.pixel_sd_px)

    def first_sd(self):
        return self.triangulated_sd_m if self.triangulate else self.pixel_sd_px

    def simulate(self, chain, theta, rng, noise):
        y = forward(chain, theta)
        z, _, seen = self.project(y)
        pixels = z + self.pixel_sd_px * rng.standard_normal(self.n_pixels)
        if not seen:
            return None
        return self.triangulate_pixels(pixels)[0] if self.triangulate else pixels

    def parse(self, values):
        values = np.asarray(values, dtype=float)
        return self.triangulate_pixels(values) if self.triangulate else values

    def observable_rank(self, n_joints):
        # one camera sees directions only: scaling the whole chain about the optical centre changes
        # no pixel, so the global scale is lost (4 n + 2), unless a known distance restores it
        if len(self.cameras) == 1 and self.known_distance is None:
            return 4 * n_joints + 2
        return 4 * n_joints + 3

    def calibrated(self, prior, home):
        """For ``triangulate``: the isotropic σ² is the mean variance per axis of the point triangulated
        from ``pixel_sd_px`` at the prior's marker position at ``home``, σ² (AᵀA)⁻¹ with A the stacked
        projection Jacobian."""
        if not self.triangulate:
            return self
        _, A, _ = self.project(forward(prior, home))
        cov = self.pixel_sd_px**2 * np.linalg.inv(A.T @ A)
        self.triangulated_sd_m = float(math.sqrt(np.trace(cov) / 3.0))
        return self

    def describe(self):
        out = {**super().describe(), "cameras": len(self.cameras), "pixel_sd_px": self.pixel_sd_px,
               "triangulate": self.triangulate}  # fmt: skip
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


#: unit-quaternion tolerance of recorded pose rows: | ‖q‖ − 1 | above this is an error, not rounding
QUATERNION_TOLERANCE = 1e-3


class PoseSensor(Sensor):
    """The marker's full pose: position (metres) and orientation (rotation vector internally).

    The orientation residual is the spatial rotation vector log(R_y R_zᵀ), which is what the
    orientation Jacobian linearises; its noise is isotropic, ``orientation_sd_deg`` per axis.
    """

    name = "pose"
    dim = 6
    columns = ("x", "y", "z", "qw", "qx", "qy", "qz")
    position_columns = ("x", "y", "z")
    oriented = True
    linear = False

    def __init__(self, position_sd_m: float = 0.01, orientation_sd_deg: float = 1.0):
        for key, value in (("position_sd_m", position_sd_m), ("orientation_sd_deg", orientation_sd_deg)):
            if not value > 0:
                raise ValueError(f"sensor.{key} must be > 0, got {value}")
        self.position_sd_m = float(position_sd_m)
        self.orientation_sd_deg = float(orientation_sd_deg)

    def measure(self, chain, theta):
        y, J = forward_and_jacobian(chain, theta)
        R, J_rot = orientation_and_jacobian(chain, theta)
        return np.concatenate([y, matrix_to_rotvec(R)], axis=-1), np.concatenate([J, J_rot], axis=-2)

    def predict(self, chain, theta):
        return np.concatenate([forward(chain, theta), matrix_to_rotvec(marker_orientation(chain, theta))], axis=-1)

    def residual(self, y, z):
        y, z = np.asarray(y, dtype=float), np.asarray(z, dtype=float)
        turn = rotvec_to_matrix(y[..., 3:]) @ np.swapaxes(rotvec_to_matrix(z[..., 3:]), -1, -2)
        return np.concatenate([y[..., :3] - z[..., :3], matrix_to_rotvec(turn)], axis=-1)

    def sd(self, noise):
        return np.r_[np.full(3, self.position_sd_m), np.full(3, math.radians(self.orientation_sd_deg))]

    def sd_shape(self):
        return np.r_[np.ones(3), np.full(3, math.radians(self.orientation_sd_deg) / self.position_sd_m)]

    def first_sd(self):
        return self.position_sd_m

    def simulate(self, chain, theta, rng, noise):
        z = self.predict(chain, theta)
        e = self.sd(noise) * rng.standard_normal(6)
        turned = rotvec_to_matrix(e[3:]) @ rotvec_to_matrix(z[3:])  # noise as a spatial turn
        return np.r_[z[:3] + e[:3], matrix_to_rotvec(turned)]

    def observable_rank(self, n_joints):
        # 6 n + 6 parameters; each joint's axis length and the position of its point along the axis
        # change no position and no orientation: 2 n unobservable directions
        return 4 * n_joints + 6

    def parse(self, values):
        values = np.atleast_2d(np.asarray(values, dtype=float))
        q = values[:, 3:7]
        return np.concatenate([values[:, :3], quaternion_to_rotvec(q)], axis=1)

    def to_columns(self, y):
        y = np.atleast_2d(np.asarray(y, dtype=float))
        return np.concatenate([y[:, :3], rotvec_to_quaternion(y[:, 3:])], axis=1)

    def describe(self):
        return {**super().describe(), "unit": "m, rad", "position_sd_m": self.position_sd_m,
                "orientation_sd_deg": self.orientation_sd_deg}  # fmt: skip


def quaternion_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vectors (m, 3) of unit quaternions (m, 4) in (w, x, y, z) order."""
    from scipy.spatial.transform import Rotation

    q = np.array(np.atleast_2d(q), dtype=float)  # a writable copy: scipy refuses read-only buffers
    return Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_rotvec()


def rotvec_to_quaternion(rotvec: np.ndarray) -> np.ndarray:
    """Unit quaternions (m, 4), (w, x, y, z), w >= 0, of rotation vectors (m, 3)."""
    from scipy.spatial.transform import Rotation

    q = Rotation.from_rotvec(np.array(np.atleast_2d(rotvec), dtype=float)).as_quat()[:, [3, 0, 1, 2]]
    return q * np.where(q[:, :1] < 0, -1.0, 1.0)
