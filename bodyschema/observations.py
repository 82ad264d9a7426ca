"""Where observations come from: a simulated robot observed by a noisy 3-D sensor.

A *world* answers ``observe(theta) -> y`` with one marker position in the
measurement frame, shape (3,), metres. The simulated world adds isotropic
Gaussian noise of variance ``measurement_var_m2`` per axis to the true forward
kinematics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bodyschema.robots import Robot

__all__ = ["NoiseModel", "SimulatedWorld"]


@dataclass(frozen=True)
class NoiseModel:
    """Measurement and state noise shared by the world and the estimators.

    measurement_var_m2 : variance σ_R² of each measured coordinate (m²) that the estimators assume.
    state_noise_var : stabilising noise σ_Q² added to every parameter variance per update.
    sensor_var_m2 : variance of the simulated sensor's noise (m²); None means the same as
        ``measurement_var_m2``. The paper's real robot used a conservative σ_R² = 0.01 for a
        sensor whose error was ±5 cm in 90 % of cases (σ ≈ 3 cm), so the two can differ.
    """

    measurement_var_m2: float
    state_noise_var: float = 0.0
    sensor_var_m2: float | None = None

    def __post_init__(self) -> None:
        if not self.measurement_var_m2 > 0:
            raise ValueError(f"noise.measurement_var_m2 must be > 0, got {self.measurement_var_m2}")
        if not self.state_noise_var >= 0:
            raise ValueError(f"noise.state_noise_var must be >= 0, got {self.state_noise_var}")
        if self.sensor_var_m2 is not None and not self.sensor_var_m2 > 0:
            raise ValueError(f"noise.sensor_var_m2 must be > 0, got {self.sensor_var_m2}")

    @property
    def simulated_var_m2(self) -> float:
        """Variance of the simulated sensor noise per coordinate (m²)."""
        return self.measurement_var_m2 if self.sensor_var_m2 is None else self.sensor_var_m2


class SimulatedWorld:
    """The true robot observed with Gaussian noise.

    Parameters
    ----------
    robot : Robot
        The ground truth, with the camera that observes it (or None).
    noise : NoiseModel
    rng : numpy.random.Generator
        Stream for the measurement noise only.
    """

    def __init__(self, robot: Robot, noise: NoiseModel, rng: np.random.Generator):
        self.robot = robot  # its camera, if any, decides what is seen
        self.noise = noise
        self.rng = rng
        self._sigma = float(np.sqrt(noise.simulated_var_m2))

    def observe(self, theta: np.ndarray) -> np.ndarray | None:
        """Noisy marker position (3,) at configuration ``theta`` (n,); None if the camera cannot see it."""
        y_true = self.robot.chain.forward(theta)
        noise = self._sigma * self.rng.standard_normal(3)  # drawn either way: the noise stream stays aligned
        if self.robot.camera is not None and not self.robot.camera.visible(y_true):
            return None
        return y_true + noise
