"""Visibility of the marker: a field-of-view cone with an optional depth range.

The paper's cameras saw only part of the workspace; configurations whose marker
falls outside the cone give no observation and are never proposed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Camera"]


@dataclass(frozen=True, eq=False)
class Camera:
    """Field-of-view cone in the measurement frame.

    Parameters
    ----------
    position : array, shape (3,), metres — apex of the cone (optical centre)
    direction : array, shape (3,) — viewing direction (normalised here)
    half_angle_deg : float — half-angle of the cone, degrees, in (0, 180)
    near_m, far_m : float — visible distance range from ``position``, metres
    """

    position: np.ndarray
    direction: np.ndarray
    half_angle_deg: float
    near_m: float = 0.0
    far_m: float = math.inf

    def __post_init__(self) -> None:
        position = np.array(self.position, dtype=float).reshape(3)
        direction = np.array(self.direction, dtype=float).reshape(3)
        norm = np.linalg.norm(direction)
        if norm == 0.0:
            raise ValueError("camera.direction has zero length")
        if not 0.0 < self.half_angle_deg < 180.0:
            raise ValueError(f"camera.half_angle_deg must be in (0, 180), got {self.half_angle_deg}")
        if not 0.0 <= self.near_m < self.far_m:
            raise ValueError(f"camera needs 0 <= near_m < far_m, got near {self.near_m}, far {self.far_m}")
        object.__setattr__(self, "position", position)
        object.__setattr__(self, "direction", direction / norm)

    @property
    def cos_half_angle(self) -> float:
        return math.cos(math.radians(self.half_angle_deg))

    def visible(self, points: np.ndarray) -> np.ndarray:
        """Whether each marker position (m, 3) or (3,) is inside the cone and the depth range."""
        rel = np.asarray(points, dtype=float) - self.position
        dist = np.linalg.norm(rel, axis=-1)
        along = rel @ self.direction
        return (along >= self.cos_half_angle * dist) & (dist >= self.near_m) & (dist <= self.far_m)

    def as_array(self) -> np.ndarray:
        """Packed parameters (9,) for the compiled criterion: position, direction, cos, near, far."""
        return np.r_[self.position, self.direction, self.cos_half_angle, self.near_m, self.far_m]
