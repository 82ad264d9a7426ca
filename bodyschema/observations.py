"""Where observations come from, and how a learned model is judged there.

A *world* gives marker positions in the measurement frame, shape (3,), metres,
and evaluates a learned chain:

- :class:`SimulatedWorld`: the true robot seen by a noisy 3-D sensor; any
  configuration can be measured (``observe(theta)``); errors are measured against
  the true parameters and a noise-free held-out set.
- :class:`DatasetWorld`: recorded rows, split once into training and held-out
  rows; the learner picks its next row among the unused training rows
  (``candidates()`` / ``take(k)``); errors are prediction errors on the held-out
  rows against the *measured* positions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bodyschema import metrics
from bodyschema.kinematics import Chain
from bodyschema.robots import Robot

__all__ = ["NoiseModel", "SimulatedWorld", "DatasetWorld", "DATASET_METRICS"]

#: extra metric columns of a recorded data set (prediction errors against measured positions)
DATASET_METRICS = ("pred_median_m", "pred_max_m", "train_residual_m")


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
    #: ``noise.measurement_var_m2=auto``: the estimator estimates R from the data (measurement_var_m2 is
    #: then only a start); only estimators with ``estimates_noise`` accept it
    estimate_measurement_var: bool = False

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
    theta_heldout : array (m, n), optional
        Noise-free held-out configurations for the prediction error.
    """

    finite = False
    metric_columns: tuple[str, ...] = ()

    def __init__(self, robot: Robot, noise: NoiseModel, rng: np.random.Generator,
                 theta_heldout: np.ndarray | None = None):  # fmt: skip
        self.robot = robot  # its camera, if any, decides what is seen
        self.noise = noise
        self.rng = rng
        self._sigma = float(np.sqrt(noise.simulated_var_m2))
        self.theta_heldout = np.zeros((0, robot.n_joints)) if theta_heldout is None else theta_heldout
        self.y_heldout = robot.chain.forward(self.theta_heldout) if len(self.theta_heldout) else np.zeros((0, 3))

    def evaluate(self, est: Chain) -> dict:
        """docs/model.md errors of ``est`` against the truth and on the noise-free held-out set."""
        return metrics.evaluate(self.robot.chain, est, self.theta_heldout, self.y_heldout)

    def joint_errors(self, est: Chain) -> metrics.JointErrors | None:
        return metrics.joint_errors(self.robot.chain, est)

    def observe(self, theta: np.ndarray) -> np.ndarray | None:
        """Noisy marker position (3,) at configuration ``theta`` (n,); None if the camera cannot see it."""
        y_true = self.robot.chain.forward(theta)
        noise = self._sigma * self.rng.standard_normal(3)  # drawn either way: the noise stream stays aligned
        if self.robot.camera is not None and not self.robot.camera.visible(y_true):
            return None
        return y_true + noise


class DatasetWorld:
    """Recorded measurements: ``train`` rows to learn from (each used once), ``heldout`` rows to judge.

    Parameters
    ----------
    train, heldout : Dataset (see :mod:`bodyschema.datasets`)
    """

    finite = True
    metric_columns = DATASET_METRICS

    def __init__(self, train, heldout):
        self.train, self.heldout = train, heldout
        self.remaining = list(range(len(train)))
        self.used: list[int] = []

    def candidates(self) -> np.ndarray:
        """Configurations (m, n) of the training rows not used yet."""
        return self.train.theta[self.remaining]

    def take(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Use the ``k``-th remaining training row: its configuration (n,) and measured position (3,)."""
        row = self.remaining.pop(k)
        self.used.append(row)
        return self.train.theta[row], self.train.y[row]

    def evaluate(self, est: Chain) -> dict:
        """Held-out prediction errors against the measured positions, and the training residual."""
        errors = metrics.prediction_error_m(est, self.heldout.theta, self.heldout.y)
        used = np.array(self.used, dtype=int)
        residual = metrics.prediction_error_m(est, self.train.theta[used], self.train.y[used]) if used.size else None
        none = {k: None for k in ("orient_err_deg", "axis_err_deg", "loc_err_m", "marker_err_m")}
        return {**none, "pred_err_m": float(errors.mean()), "pred_median_m": float(np.median(errors)),
                "pred_max_m": float(errors.max()),
                "train_residual_m": None if residual is None else float(residual.mean())}  # fmt: skip

    def joint_errors(self, est: Chain) -> None:
        return None  # no ground truth on recorded data
