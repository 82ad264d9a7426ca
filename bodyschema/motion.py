"""Robot time: how long the robot takes to move to a configuration, settle and measure.

Active learning exists to save the robot's time, which is mostly motion. Each joint moves a distance
Δ (rad) on a trapezoidal velocity profile with velocity limit v (rad/s) and acceleration limit a
(rad/s²): ``t = 2 √(Δ / a)`` when it never reaches v (Δ ≤ v² / a), else ``Δ / v + v / a``. A change of
configuration takes its slowest joint's time (the joints move together); then the arm settles
(``settle_time_s``) and the sensor measures (``measure_time_s``). The simulated clock of a run is the sum
over its observations (``robot_time_s`` in metrics.csv), from the robot's home configuration.

Pure functions over a small immutable type; the limits come from the URDF's ``<limit velocity>`` or
``robot.max_velocity`` (:class:`bodyschema.config.RobotConfig`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Motion", "trapezoid_time_s", "trapezoid_reach_rad"]


def trapezoid_time_s(distance_rad: np.ndarray, max_velocity: np.ndarray, max_acceleration: np.ndarray) -> np.ndarray:
    """Time (s) of a rest-to-rest move over ``distance_rad`` (any shape, absolute values taken) with a
    trapezoidal (or, when the velocity limit is not reached, triangular) velocity profile."""
    d = np.abs(np.asarray(distance_rad, dtype=float))
    v, a = np.asarray(max_velocity, dtype=float), np.asarray(max_acceleration, dtype=float)
    triangular = d <= v * v / a
    return np.where(triangular, 2.0 * np.sqrt(d / a), d / v + v / a)


def trapezoid_reach_rad(time_s: np.ndarray, max_velocity: np.ndarray, max_acceleration: np.ndarray) -> np.ndarray:
    """The distance (rad) a rest-to-rest trapezoidal move covers in ``time_s`` (s): the inverse of
    :func:`trapezoid_time_s`, ``a t² / 4`` while t ≤ 2 v / a (triangular), else ``v (t − v / a)``."""
    t = np.maximum(np.asarray(time_s, dtype=float), 0.0)
    v, a = np.asarray(max_velocity, dtype=float), np.asarray(max_acceleration, dtype=float)
    return np.where(t <= 2.0 * v / a, 0.25 * a * t * t, v * (t - v / a))


@dataclass(frozen=True)
class Motion:
    """A robot's motion limits.

    max_velocity : array (n,) — rad/s per configuration entry
    max_acceleration : array (n,) — rad/s² per entry
    settle_time_s : float — after a move, before the measurement
    measure_time_s : float — the measurement itself
    """

    max_velocity: np.ndarray
    max_acceleration: np.ndarray
    settle_time_s: float = 0.0
    measure_time_s: float = 0.0

    def __post_init__(self) -> None:
        for key in ("max_velocity", "max_acceleration"):
            arr = np.array(getattr(self, key), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, key, arr)
            if not np.all(np.isfinite(arr) & (arr > 0)):
                raise ValueError(f"robot.{key}: every entry must be a positive number, got {arr.tolist()}")
        if self.max_velocity.shape != self.max_acceleration.shape:
            raise ValueError(f"robot.max_velocity has {self.max_velocity.size} entries, robot.max_acceleration "
                             f"{self.max_acceleration.size}")  # fmt: skip
        for key in ("settle_time_s", "measure_time_s"):
            if not getattr(self, key) >= 0:
                raise ValueError(f"robot.{key} must be >= 0, got {getattr(self, key)}")

    def move_time_s(self, start: np.ndarray, goals: np.ndarray) -> np.ndarray | float:
        """Time (s) from configuration ``start`` (n,) to ``goals`` (n,) or (m, n): the slowest joint's."""
        times = trapezoid_time_s(np.asarray(goals, dtype=float) - start, self.max_velocity, self.max_acceleration)
        out = times.max(axis=-1)
        return float(out) if out.ndim == 0 else out

    def step_time_s(self, start: np.ndarray, goals: np.ndarray) -> np.ndarray | float:
        """One observation's robot time: the move, then the settle and measure times."""
        return self.move_time_s(start, goals) + self.settle_time_s + self.measure_time_s
