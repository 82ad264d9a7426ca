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
from bodyschema.body.kinematics import Chain, forward, marker_orientation
from bodyschema.robots import Robot

__all__ = ["NoiseModel", "SimulatedWorld", "DatasetWorld", "DATASET_METRICS", "PIXEL_METRICS"]

#: extra metric columns of a recorded data set (prediction errors against measured positions)
DATASET_METRICS = ("pred_median_m", "pred_max_m", "train_residual_m")
#: ... of a camera sensor's recorded pixels (reprojection errors, pixels)
PIXEL_METRICS = ("pred_err_px", "pred_max_px", "train_residual_px")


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
        The ground truth, with the camera that observes it (or None) and its sensor (what is measured,
        and what it sees).
    noise : NoiseModel
    rng : numpy.random.Generator
        Stream for the measurement noise only.
    theta_heldout : array (m, n), optional
        Noise-free held-out configurations for the prediction error.
    """

    finite = False
    metric_columns: tuple[str, ...] = ()
    #: the simulated sensor measures in the truth's own frame: nothing to align
    alignment = None

    def __init__(self, robot: Robot, noise: NoiseModel, rng: np.random.Generator,
                 theta_heldout: np.ndarray | None = None):  # fmt: skip
        self.robot = robot  # its camera and sensor decide what is seen
        self.noise = noise
        self.rng = rng
        self.theta_heldout = np.zeros((0, robot.n_joints)) if theta_heldout is None else theta_heldout
        self.y_heldout = robot.chain.forward(self.theta_heldout) if len(self.theta_heldout) else np.zeros((0, 3))
        self.pixels = robot.sensor.unit == "px"
        if robot.is_tree:  # each marker's held-out error, and the relative orientation of its path's joints
            names = robot.chain.marker_names
            self.metric_columns = tuple(f"pred_err_m_{n}" for n in names) + tuple(f"orient_err_deg_{n}" for n in names)
        if self.pixels:  # the held-out reprojection error against the noise-free pixels the truth shows
            self.metric_columns = self.metric_columns + ("pred_err_px",)
            self.z_heldout = robot.sensor.predict(robot.chain, self.theta_heldout) if len(self.theta_heldout) else None
            if self.z_heldout is not None:
                seen = robot.sees_markers(robot.chain, self.theta_heldout)
                self.z_heldout = robot.sensor.hide_unseen(self.z_heldout, seen)
        mounts = [c.mount for c in getattr(robot.sensor, "cameras", ()) if c.mount is not None]
        self.head_camera = mounts[0] if mounts else None
        if self.head_camera is not None:  # the held-out markers in the (first) head camera's frame
            self.metric_columns = self.metric_columns + ("pred_err_cam_m",)
            self.cam_heldout = robot.chain.markers_in_camera(self.theta_heldout, self.head_camera)
        self.oriented = robot.sensor.oriented
        if self.oriented:
            self.metric_columns = self.metric_columns + metrics.POSE_METRICS
            self.R_heldout = (robot.chain.marker_rotations(self.theta_heldout) if robot.is_tree
                              else marker_orientation(robot.chain, self.theta_heldout))  # fmt: skip

    def evaluate(self, est: Chain) -> dict:
        """docs/model.md errors of ``est`` against the truth and on the noise-free held-out set."""
        out = metrics.evaluate(self.robot.chain, est, self.theta_heldout, self.y_heldout)
        if self.pixels:
            out["pred_err_px"] = metrics.reprojection_error_px(self.robot.sensor, est, self.theta_heldout,
                                                               self.z_heldout)  # fmt: skip
        if self.head_camera is not None:
            out["pred_err_cam_m"] = metrics.camera_frame_error_m(est, self.theta_heldout, self.head_camera,
                                                                 self.cam_heldout)  # fmt: skip
        if self.oriented:
            out.update(metrics.pose_errors(self.robot.chain, est, self.theta_heldout, self.R_heldout))
        return out

    def joint_errors(self, est: Chain) -> metrics.JointErrors | None:
        return metrics.joint_errors(self.robot.chain, est)

    def measure(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(the configuration reached, :meth:`observe` there): a servoing head first centres the marker on
        what the true cameras see, starting from ``theta``'s head angles (the learner's prediction)."""
        reached = self.robot.complete(self.robot.chain, theta)
        return reached, self.observe(reached)

    def observe(self, theta: np.ndarray) -> np.ndarray | None:
        """The sensor's noisy measurement (d,) at configuration ``theta`` (n,); None if the camera or the
        sensor cannot see the marker (the noise is drawn either way: the noise stream stays aligned)."""
        y = self.robot.sensor.simulate(self.robot.chain, theta, self.rng, self.noise)
        if self.robot.camera is None or y is None:
            return y
        if not self.robot.is_tree:
            return y if self.robot.camera.visible(forward(self.robot.chain, theta)) else None
        seen = self.robot.sees_markers(self.robot.chain, theta)  # the cone hides markers too
        return self.robot.sensor.hide_unseen(y, seen) if seen.any() else None


class DatasetWorld:
    """Recorded measurements: ``train`` rows to learn from (each used once), ``heldout`` rows to judge.

    Parameters
    ----------
    train, heldout : Dataset (see :mod:`bodyschema.datasets`)
    sensor : Sensor — what the rows measure; pixels are judged in pixels (``pred_err_px``), a pose's
        orientation in degrees (``pred_orient_err_deg``)
    alignment : FrameAlignment or None — the tracker's frame found before learning (see
        :mod:`bodyschema.alignment`), reported in diagnostics.json
    """

    finite = True

    def __init__(self, train, heldout, sensor=None, alignment=None):
        from bodyschema.sensors import POINT

        self.train, self.heldout = train, heldout
        self.alignment = alignment
        self.sensor = POINT if sensor is None else sensor
        self.remaining = list(range(len(train)))
        self.used: list[int] = []
        self.pixels = self.sensor.unit == "px"
        self.tree = self.sensor.n_markers > 1
        if self.pixels:
            self.metric_columns = PIXEL_METRICS
        elif self.sensor.oriented and not self.tree:
            self.metric_columns = DATASET_METRICS + ("pred_orient_err_deg",)
        else:
            self.metric_columns = DATASET_METRICS
        if self.tree:  # each marker's held-out error over the rows that see it
            unit = "px" if self.pixels else "m"
            self.metric_columns = self.metric_columns + tuple(f"pred_err_{unit}_{m}" for m in self.sensor.markers)

    def candidates(self) -> np.ndarray:
        """Configurations (m, n) of the training rows not used yet."""
        return self.train.theta[self.remaining]

    def take(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Use the ``k``-th remaining training row: its configuration (n,) and measurement (d,)."""
        row = self.remaining.pop(k)
        self.used.append(row)
        return self.train.theta[row], self.train.y[row]

    def _errors(self, est: Chain, theta: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Per-row prediction errors: pixel distances, or the position part's distances in metres; several
        markers: (rows, K) per marker (pixels: the mean over the cameras), NaN where a marker was not seen."""
        if self.tree:
            return self._marker_errors(est, theta, y)
        if self.pixels:
            return np.linalg.norm(self.sensor.predict(est, theta) - y, axis=1)
        return metrics.prediction_error_m(est, theta, y[:, :3])

    def _marker_errors(self, est, theta: np.ndarray, y: np.ndarray) -> np.ndarray:
        K, width = self.sensor.n_markers, self.sensor.marker_dim
        predicted = self.sensor.predict(est, theta).reshape(len(theta), K, -1)
        measured = np.asarray(y, dtype=float).reshape(len(theta), K, width)
        if self.pixels:  # (rows, K, cameras): the distance in each camera, averaged
            distances = np.linalg.norm((predicted - measured).reshape(len(theta), K, -1, 2), axis=-1)
            return distances.mean(axis=-1)
        return np.linalg.norm(predicted[..., :3] - measured[..., :3], axis=-1)

    def evaluate(self, est: Chain) -> dict:
        """Held-out prediction errors against the measured values, and the training residual."""
        errors = self._errors(est, self.heldout.theta, self.heldout.y)
        used = np.array(self.used, dtype=int)
        residual = self._errors(est, self.train.theta[used], self.train.y[used]) if used.size else None
        if self.tree:  # over every marker seen; and each marker's own mean
            unit = "px" if self.pixels else "m"
            per_marker = {f"pred_err_{unit}_{m}": _nan_mean(errors[:, k]) for k, m in enumerate(self.sensor.markers)}
            errors = errors[np.isfinite(errors)]
            residual = None if residual is None else residual[np.isfinite(residual)]
            return {**self._summary(est, errors, residual), **per_marker}
        return self._summary(est, errors, residual)

    def _summary(self, est, errors: np.ndarray, residual: np.ndarray | None) -> dict:
        none = {k: None for k in ("orient_err_deg", "axis_err_deg", "loc_err_m", "marker_err_m")}
        if self.pixels:
            return {**none, "pred_err_m": None, "pred_err_px": float(errors.mean()),
                    "pred_max_px": float(errors.max()),
                    "train_residual_px": None if residual is None else float(residual.mean())}  # fmt: skip
        out = {**none, "pred_err_m": float(errors.mean()), "pred_median_m": float(np.median(errors)),
               "pred_max_m": float(errors.max()),
               "train_residual_m": None if residual is None else float(residual.mean())}  # fmt: skip
        if self.sensor.oriented and not self.tree:
            from bodyschema.body.kinematics import rotvec_to_matrix

            measured = rotvec_to_matrix(self.heldout.y[:, 3:])
            out.update(pred_orient_err_deg=metrics.pose_errors(None, est, self.heldout.theta, measured)[
                "pred_orient_err_deg"])  # fmt: skip
        return out

    def joint_errors(self, est: Chain) -> None:
        return None  # no ground truth on recorded data


def _nan_mean(values: np.ndarray) -> float | None:
    """The mean of the finite values, None if there is none (a marker no held-out row sees)."""
    values = values[np.isfinite(values)]
    return float(values.mean()) if values.size else None
