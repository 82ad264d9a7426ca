"""The pose sensor (``sensor=pose``): each marker's position and orientation, internally (x, y, z,
rotation vector) (6,); recorded as x, y, z, qw, qx, qy, qz. The model carries each marker frame's
orientation at θ = 0."""

from __future__ import annotations

import math

import numpy as np

from bodyschema.body.kinematics import matrix_to_rotvec, rotvec_to_matrix
from bodyschema.sensors.base import Sensor

__all__ = ["PoseSensor", "QUATERNION_TOLERANCE", "quaternion_to_rotvec", "rotvec_to_quaternion"]

#: unit-quaternion tolerance of recorded pose rows: | ‖q‖ − 1 | above this is an error, not rounding
QUATERNION_TOLERANCE = 1e-3


class PoseSensor(Sensor):
    """The marker's full pose: position (metres) and orientation (rotation vector internally).

    The orientation residual is the spatial rotation vector log(R_y R_zᵀ), which is what the
    orientation Jacobian linearises; its noise is isotropic, ``orientation_sd_deg`` per axis.
    """

    name = "pose"
    marker_dim = 6
    marker_columns = ("x", "y", "z", "qw", "qx", "qy", "qz")
    marker_position_columns = ("x", "y", "z")
    oriented = True
    linear = False

    def __init__(self, position_sd_m: float = 0.01, orientation_sd_deg: float = 1.0):
        for key, value in (("position_sd_m", position_sd_m), ("orientation_sd_deg", orientation_sd_deg)):
            if not value > 0:
                raise ValueError(f"sensor.{key} must be > 0, got {value}")
        self.position_sd_m = float(position_sd_m)
        self.orientation_sd_deg = float(orientation_sd_deg)

    def measure_markers(self, model, theta):
        y, J = model.marker_points(theta, want_jac=True)
        R, J_rot = model.marker_rotations(theta, want_jac=True)
        return np.concatenate([y, matrix_to_rotvec(R)], axis=-1), np.concatenate([J, J_rot], axis=-2)

    def predict_markers(self, model, theta):
        return np.concatenate([model.marker_points(theta), matrix_to_rotvec(model.marker_rotations(theta))], axis=-1)

    def residual(self, y, z):
        y, z = np.asarray(y, dtype=float), np.asarray(z, dtype=float)
        ym, zm = y.reshape(y.shape[:-1] + (-1, 6)), z.reshape(z.shape[:-1] + (-1, 6))  # per marker
        there = np.all(np.isfinite(ym), axis=-1, keepdims=True)
        y_rot = np.where(there, ym[..., 3:], 0.0)  # a marker not seen stays NaN below, never a rotation of NaN
        turn = rotvec_to_matrix(y_rot) @ np.swapaxes(rotvec_to_matrix(zm[..., 3:]), -1, -2)
        out = np.concatenate([ym[..., :3] - zm[..., :3], np.where(there, matrix_to_rotvec(turn), np.nan)], axis=-1)
        return out.reshape(y.shape)

    def marker_sd(self, noise):
        return np.r_[np.full(3, self.position_sd_m), np.full(3, math.radians(self.orientation_sd_deg))]

    def sd_shape(self):
        return np.tile(np.r_[np.ones(3), np.full(3, math.radians(self.orientation_sd_deg) / self.position_sd_m)],
                       self.n_markers)  # fmt: skip

    def first_sd(self):
        return self.position_sd_m

    def simulate(self, model, theta, rng, noise):
        z = self.predict_markers(model, theta)  # (K, 6)
        e = self.marker_sd(noise) * rng.standard_normal(z.shape)
        turned = rotvec_to_matrix(e[:, 3:]) @ rotvec_to_matrix(z[:, 3:])  # noise as a spatial turn
        y = np.concatenate([z[:, :3] + e[:, :3], matrix_to_rotvec(turned)], axis=1).reshape(-1)
        seen = self.sees_markers(model, theta)
        return self.hide_unseen(y, seen) if bool(np.any(seen)) else None

    def parse_marker(self, values):
        values = np.atleast_2d(np.asarray(values, dtype=float))
        q = values[:, 3:7]
        return np.concatenate([values[:, :3], quaternion_to_rotvec(q)], axis=1)

    def marker_to_columns(self, y):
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
