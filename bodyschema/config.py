"""Typed configuration of one learning run, validated from Hydra's composed config.

Hydra composes ``conf/`` into a DictConfig; :meth:`RunConfig.from_dictconfig`
turns it into these dataclasses (types checked by OmegaConf, ranges checked
here) so that no code below the runner reads raw dictionaries. Estimator and
selector nodes stay open (``_target_`` plus their own hyperparameters) and
are built by :func:`build_component`.
"""

from __future__ import annotations

import copy
import fnmatch
import functools
import hashlib
import math
from dataclasses import dataclass, field, replace
from typing import Any

import hydra.utils
import numpy as np
from omegaconf import Container, DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from bodyschema import robots, sensors, urdf
from bodyschema.alignment import ALIGN_MODES
from bodyschema.body.layout import Layout, chain_layout
from bodyschema.camera import Camera
from bodyschema.datasets import UNITS
from bodyschema.motion import Motion
from bodyschema.observations import NoiseModel
from bodyschema.servo import Servo

__all__ = [
    "ConfigError", "RobotConfig", "NoiseConfig", "InitConfig", "CameraConfig", "SensorConfig", "PointSensorConfig",
    "PoseSensorConfig", "CameraSensorConfig", "sensor_config", "WorldConfig",
    "ConvergedConfig", "RunConfig", "build_component", "load_sensor_preset",
]


#: Keys that control how a run is carried out, not what it computes: left out of the config digest.
RUN_CONTROL_KEYS = ("resume:", "progress:", "progress_every_s:", "strict:", "checkpoint_every:", "overwrite:")
#: keys added after runs were made, left out of the digest at their default so that those runs still resume
NEW_KEYS_AT_DEFAULT = ("max_robot_time_s: null",)


#: Launchers that come with an optional extra of the package:
#: launcher option -> (the plugin's launcher option it needs, the extra that installs that plugin).
LAUNCHER_EXTRAS = {"ray": ("ray", "parallel"), "slurm": ("submitit_slurm", "slurm"),
                   "submitit_local": ("submitit_local", "slurm"), "submitit_slurm": ("submitit_slurm", "slurm")}


class ConfigError(ValueError):
    """A configuration value is wrong; the message names the key and the allowed values."""


@dataclass
class RobotConfig:
    """``name``: a built-in robot; ``file`` with ``path`` to a YAML robot file; or ``urdf`` with
    ``path``, ``base_link``, ``tip_link`` and ``marker`` (in the tip link's frame, metres). ``known``:
    a tree's parameter blocks that are known (fnmatch patterns of block names, e.g. the paper's known
    head ``[neck_*, '*_eye', '*.mount']``)."""

    name: str = "baltazar"
    path: str | None = None
    base_link: str | None = None
    tip_link: str | None = None
    marker: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    known: list[str] | None = None  # a tree's parameter blocks that are known, not learned (fnmatch patterns)
    compliance_path: str | None = None  # a model.compliance.yaml: the robot bends as it says (docs/compliance.md)
    # robot time (bodyschema.motion): per entry or one for all; max_velocity null: the URDF's, else 1 rad/s
    max_velocity: Any = None  # rad/s: a number, a list (one per entry) or null
    max_acceleration: Any = 2.0  # rad/s²: a number or a list
    settle_time_s: float = 0.5  # after each move, before the measurement
    measure_time_s: float = 0.0  # the measurement itself

    #: rad/s where neither robot.max_velocity nor the URDF gives a joint's velocity limit
    DEFAULT_VELOCITY = 1.0

    def motion(self, robot: robots.Robot) -> Motion:
        """The robot's :class:`~bodyschema.motion.Motion`: these keys, one number or one per entry."""
        n = robot.n_joints
        limits = {}
        for key, value in (("max_velocity", self.max_velocity), ("max_acceleration", self.max_acceleration)):
            if value is None:  # the URDF's velocity limits where it gives them
                given = robot.max_velocity if robot.max_velocity is not None else np.full(n, np.nan)
                value = np.where(np.isfinite(given), given, self.DEFAULT_VELOCITY)
            arr = np.atleast_1d(np.asarray(value, dtype=float))
            if arr.size not in (1, n):
                raise ConfigError(f"robot.{key} has {arr.size} entries; robot '{robot.name}' has {n} "
                                  f"({', '.join(robot.joint_names)}): give one number or {n}")  # fmt: skip
            limits[key] = np.broadcast_to(arr, (n,))
        try:
            return Motion(limits["max_velocity"], limits["max_acceleration"], self.settle_time_s, self.measure_time_s)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None

    def load(self) -> robots.Robot:
        robot = self._load()
        robot = replace(robot, motion=self.motion(robot))
        if self.compliance_path:
            robot = robots.with_compliance_sidecar(robot, self.compliance_path)
        if not self.known:
            return robot
        if not robot.is_tree:
            raise ConfigError(f"robot.known fixes blocks of a tree; robot '{robot.name}' is a serial chain")
        names = robot.chain.layout.names
        fixed = [n for n in names if any(fnmatch.fnmatchcase(n, str(p)) for p in self.known)]
        unmatched = [p for p in self.known if not any(fnmatch.fnmatchcase(n, str(p)) for n in names)]
        if unmatched:
            raise ConfigError(f"robot.known: '{unmatched[0]}' matches no parameter block of robot '{robot.name}'; "
                              f"its blocks: {', '.join(names)}")  # fmt: skip
        return robot.with_chain(robot.chain.with_fixed(fixed))

    def _load(self) -> robots.Robot:
        if self.name == "file":
            if not self.path:
                raise ConfigError("robot.path must name a YAML robot file when robot=file")
            return robots.from_yaml(self.path)
        if self.name == "urdf":
            for key in ("path", "base_link", "tip_link"):
                if not getattr(self, key):
                    raise ConfigError(f"robot.{key} must be set when robot=urdf")
            return urdf.from_urdf(self.path, self.base_link, self.tip_link, self.marker)
        if self.name not in robots.BUILTIN:
            raise ConfigError(
                f"robot.name '{self.name}' is not a built-in robot; choose one of "
                f"{', '.join(sorted(robots.BUILTIN))} robot=file robot.path=... or robot=urdf robot.path=..."
            )
        return robots.load(self.name)


@dataclass
class NoiseConfig:
    """Measurement noise σ_R² (m² per axis), stabilising state noise σ_Q², simulated sensor noise."""

    name: str = "sim"
    measurement_var_m2: Any = 1e-4  # m² per coordinate, or "auto": estimated from the data (estimator=robust)
    state_noise_var: float = 0.0
    sensor_var_m2: float | None = None

    def model(self) -> NoiseModel:
        auto = self.measurement_var_m2 == "auto"
        value = self.measurement_var_m2
        if not auto and (isinstance(value, (bool, str)) or value is None):
            raise ConfigError(f"noise.measurement_var_m2 must be a variance in m² or 'auto', got {value!r}")
        try:
            # with auto the value is only the estimator's start: the simulated sensor's variance if given
            start = (self.sensor_var_m2 or 1e-2) if auto else float(value)
            return NoiseModel(start, self.state_noise_var, self.sensor_var_m2, estimate_measurement_var=auto)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None


@dataclass
class InitConfig:
    """Initial error of the learner's prior: ``mode`` uniform|exact, tilt angle, offset length.

    In simulation the true robot is perturbed by this error; on recorded data the given robot
    is the prior and only its covariance follows from the box. ``axis_sd`` (per axis component)
    and ``point_sd_m`` (per point coordinate, metres) override the prior standard deviations.
    ``blocks`` gives blocks of a tree their own box: ``{pattern: [angle_deg, length_m]}``, the first
    fnmatch pattern that matches a block's name (``neck_*``, ``*.mount``) wins.
    """

    name: str = "sim"
    mode: str = "uniform"
    angle_deg: float = 30.0
    length_m: float = 0.15
    axis_sd: float | None = None
    point_sd_m: float | None = None
    orientation_sd_deg: float = 10.0  # the marker orientation's initial error and prior sd (sensor=pose)
    blocks: dict | None = None  # {block name pattern: [angle_deg, length_m]}: a block's own error box (trees)

    @property
    def angle_rad(self) -> float:
        return math.radians(self.angle_deg)

    def error_of(self, block: str) -> tuple[float, float]:
        """(angle_rad, length_m) of a block's initial-error box: the first ``blocks`` pattern (fnmatch) that
        matches its name, else ``angle_deg`` and ``length_m``."""
        for pattern, box in (self.blocks or {}).items():
            if fnmatch.fnmatchcase(block, str(pattern)):
                if not (isinstance(box, (list, tuple)) and len(box) == 2
                        and all(isinstance(v, (int, float)) and not isinstance(v, bool) and v >= 0 for v in box)):
                    raise ConfigError(f"init.blocks.{pattern} must be [angle_deg, length_m], two numbers >= 0, "
                                      f"got {box!r}")  # fmt: skip
                return math.radians(float(box[0])), float(box[1])
        return self.angle_rad, self.length_m

    def variances(self, angle_rad: float | None = None, length_m: float | None = None) -> dict:
        """The prior variance of each kind of parameter block (:meth:`Layout.prior_variance`): the box's
        (:func:`robots.box_variances`, of ``angle_rad`` / ``length_m``, default the config's), with
        ``axis_sd`` / ``point_sd_m`` overriding it."""
        angle = self.angle_rad if angle_rad is None else angle_rad
        length = self.length_m if length_m is None else length_m
        axis_var, point_var = robots.box_variances(angle, length, self.mode)
        marker_var = point_var
        if self.axis_sd is not None:
            axis_var = self.axis_sd**2
        if self.point_sd_m is not None:
            point_var = marker_var = self.point_sd_m**2
        return {"twist": (axis_var, point_var), "marker": marker_var,
                "marker_rotation": math.radians(self.orientation_sd_deg) ** 2,
                "mount": robots.mount_variances(angle, length, self.mode),
                # set by ComplianceConfig.prior_variance from the robot's torques (NaN until then)
                "joint_compliance": math.nan, "lateral_compliance": math.nan, "gravity": math.nan}  # fmt: skip

    def prior_variance(self, n_joints: int) -> np.ndarray:
        """Diagonal prior covariance (p,) of an ``n_joints`` chain's flat parameters (no marker orientation)."""
        return chain_layout(n_joints).prior_variance(self.variances())

    def prior_variance_for(self, chain) -> np.ndarray:
        """Diagonal prior covariance (p,) of ``chain``'s layout (with the marker orientation's when oriented);
        each block by its own box when ``blocks`` gives one."""
        layout = chain.layout
        var = layout.prior_variance(self.variances())
        for b in layout.blocks:
            box = self.error_of(b.name)
            if box != (self.angle_rad, self.length_m) and not b.fixed:
                var[b.slice] = Layout.of([(b.name, b.kind)]).prior_variance(self.variances(*box))
        return var

    def perturb(self, chain, rng: np.random.Generator):
        """The learner's initial guess in simulation: ``chain`` perturbed by the box (:func:`robots.perturb`;
        a tree's blocks each by their own box)."""
        if isinstance(chain, robots.Chain):
            return robots.perturb(chain, rng, self.angle_rad, self.length_m, self.mode)
        return robots.perturb_body(chain, rng, self.angle_rad, self.length_m, self.mode, self.error_of)


@dataclass
class HeadConfig:
    """``free``: the selector chooses every coordinate; ``servo``: the head centres ``marker`` (default the
    first) in the cameras carried by the body, ``iterations`` Gauss–Newton steps, before every observation
    (docs/body.md)."""

    name: str = "free"
    iterations: int = 6
    marker: str | None = None

    def attach(self, robot: robots.Robot) -> robots.Robot:
        """``robot`` with its head servo (``servo``) or without (``free``); a one-line error where it cannot."""
        if self.name == "free":
            return robot
        if self.name != "servo":
            raise ConfigError(f"head '{self.name}' is not one of free, servo")
        sensor = robot.sensor
        mounts = [c.mount for c in getattr(sensor, "cameras", ()) if c.mount is not None]
        if not robot.is_tree or not mounts:
            raise ConfigError("head=servo needs cameras carried by the body: a tree robot with sensor.mounts "
                              "(e.g. robot=baltazar_humanoid sensor=head_stereo)")  # fmt: skip
        body = robot.chain
        names = body.marker_names
        marker = self.marker if self.marker is not None else names[0]
        if marker not in names:
            raise ConfigError(f"head.marker '{marker}' is not a marker of robot '{robot.name}'; its markers: "
                              f"{', '.join(names)}")  # fmt: skip
        check_positive_int(self.iterations, "head.iterations")
        joints = head_coordinates(body, mounts, body.marker(marker).joint)
        if joints.size == 0:
            raise ConfigError(f"head=servo: no coordinate of robot '{robot.name}' moves its cameras without "
                              f"moving marker '{marker}'")  # fmt: skip
        target = np.concatenate([[c.cx, c.cy] for c in sensor.cameras])
        servo = Servo(joints, robot.lower[joints], robot.upper[joints], target, self.iterations)
        return robot.with_servo(servo, names.index(marker))


def head_coordinates(body, cameras: list[str], marker_joint: int) -> np.ndarray:
    """The actuated coordinates that move a camera in ``cameras`` but not the marker on ``marker_joint``."""
    def moved(joint: int) -> np.ndarray:
        path = list(body.path(joint))
        return np.any(body.coupling[path] != 0.0, axis=0) if path else np.zeros(body.n_actuated, dtype=bool)

    camera = np.any([moved(body.mount(c).joint) for c in cameras], axis=0)
    return np.flatnonzero(camera & ~moved(marker_joint))


@dataclass
class CameraConfig:
    """Optional field-of-view cone; ``enabled: false`` sees everything."""

    name: str = "none"
    enabled: bool = False
    position: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    direction: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.0])
    half_angle_deg: float = 90.0
    near_m: float = 0.0
    far_m: float = math.inf

    def build(self) -> Camera | None:
        if not self.enabled:
            return None
        try:
            return Camera(self.position, self.direction, self.half_angle_deg, self.near_m, self.far_m)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None


SENSOR_KINDS = ("point", "pixel", "stereo", "pose")


@dataclass
class SensorConfig:
    """What is measured of the markers (docs/sensors.md): the typed node behind ``sensor=NAME``.

    Each ``conf/sensor/NAME.yaml`` names its class with ``_target_`` (a subclass of this one, in any
    module: a new sensor is its module plus its config file), and :func:`sensor_config` builds it with
    OmegaConf's type checks, so a key the class does not have is refused by name. ``kind`` says what a
    row holds: point, pose (here), pixel or stereo (:class:`CameraSensorConfig`).
    """

    name: str = "point"
    kind: str = "point"

    KINDS = ("point",)  # the kinds this class builds

    def __post_init__(self) -> None:
        if self.kind not in self.KINDS:
            # every kind has a preset of its own name (conf/sensor/KIND.yaml)
            hint = f"; for {self.kind} use sensor={self.kind}" if self.kind in SENSOR_KINDS else ""
            raise ConfigError(f"sensor.kind '{self.kind}' is not one of {', '.join(self.KINDS)} (what "
                              f"{type(self).__name__} builds, sensor={self.name}){hint}")  # fmt: skip

    @property
    def frame(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(R, t) from the robot base frame to the measurement frame, or None (the same frame)."""
        return None

    @property
    def measures_orientation(self) -> bool:
        return self.kind == "pose"

    def orient(self, robot: robots.Robot) -> robots.Robot:
        """``robot`` with the marker orientation (identity unless the robot file gives one) if and only if
        the sensor measures it."""
        chain = robot.chain
        if robot.is_tree:
            return robot.with_chain(chain.with_marker_rotations(np.zeros(3) if self.measures_orientation else None))
        if self.measures_orientation:
            chain = chain if chain.oriented else chain.with_marker_rotation(np.zeros(3))
        elif chain.oriented:
            chain = chain.with_marker_rotation(None)
        return robot.with_chain(chain)

    def place(self, robot: robots.Robot) -> robots.Robot:
        """``robot`` (base frame) :meth:`orient`-ed and expressed in the sensor's measurement frame."""
        from bodyschema.body.kinematics import transform_chain

        robot = self.orient(robot)
        if self.frame is None:
            return robot
        chain = robot.chain.transformed(*self.frame) if robot.is_tree else transform_chain(robot.chain, *self.frame)
        return robot.with_chain(chain)

    def build(self, truth=None, robot=None) -> sensors.Sensor:
        """The sensor of every marker of ``robot``'s model; ``truth`` (a Chain in the measurement frame)
        measures what only the true robot knows (``known_distance_m=true``)."""
        try:
            sensor = self._build(truth, robot)
            if robot is None or not robot.is_tree:
                return sensor
            return sensor.for_markers(robot.chain.marker_names)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None

    def check(self) -> None:
        """Refuse a value the sensor cannot be built with (before any robot is loaded)."""
        self.build()

    def _build(self, truth, robot) -> sensors.Sensor:
        return sensors.POINT


@dataclass
class PointSensorConfig(SensorConfig):
    """The marker's 3-D position, isotropic noise ``noise.measurement_var_m2`` (the paper's sensor)."""


@dataclass
class PoseSensorConfig(SensorConfig):
    """The marker's position and orientation: ``position_sd_m`` per coordinate, ``orientation_sd_deg``
    about each axis."""

    name: str = "pose"
    kind: str = "pose"
    position_sd_m: float = 0.01
    orientation_sd_deg: float = 1.0

    KINDS = ("pose",)

    def _build(self, truth, robot) -> sensors.Sensor:
        return sensors.PoseSensor(self.position_sd_m, self.orientation_sd_deg)


@dataclass
class CameraSensorConfig(SensorConfig):
    """Pinhole cameras: ``kind`` pixel (one) or stereo (two).

    Pinhole intrinsics in pixels, OpenCV distortion (k1, k2, p1, p2, k3), pixel noise, camera 1's pose
    in the robot base frame (``position_m`` looking at ``look_at_m``, image up towards +z), the second
    camera ``baseline_m`` to the right of the first (parallel axes). ``known_distance_m`` (with
    ``known_theta_a`` and ``known_theta_b``) is a length the user knows: a number, or ``true`` in
    simulation (measured on the true robot). ``mounts``: cameras carried by the body (a head's eyes),
    the names of the robot's camera frames, one per camera; the body then stays in its base frame and
    ``position_m`` / ``look_at_m`` / ``baseline_m`` do not apply. ``camera_file``: an OpenCV FileStorage or
    ROS camera_info YAML file whose intrinsics, image size and distortion replace the keys' (one file for
    both cameras of a stereo pair: they share their intrinsics here).
    """

    name: str = "pixel"
    kind: str = "pixel"
    fx_px: float = 500.0
    fy_px: float = 500.0
    cx_px: float = 320.0
    cy_px: float = 240.0
    width_px: int = 640
    height_px: int = 480
    distortion: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0, 0.0])
    pixel_sd_px: float = 1.0
    margin_px: float = 10.0
    min_depth_m: float = 0.05
    position_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    look_at_m: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.0])
    baseline_m: float = 0.07
    triangulate: bool = False
    known_distance_m: Any = None
    known_theta_a: list[float] | None = None
    known_theta_b: list[float] | None = None
    known_distance_sd_m: float = 1e-3
    mounts: list[str] | None = None  # cameras carried by the body: the robot's camera frames, camera 1 first
    camera_file: str | None = None  # OpenCV or ROS camera_info YAML: replaces fx_px … height_px and distortion

    KINDS = ("pixel", "stereo")

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.camera_file is not None:
            from bodyschema.vision.camera_files import read_camera_file

            try:
                camera = read_camera_file(self.camera_file)
            except ValueError as exc:
                raise ConfigError(f"sensor.camera_file: {exc}") from None
            self.fx_px, self.fy_px, self.cx_px, self.cy_px = camera.fx_px, camera.fy_px, camera.cx_px, camera.cy_px
            self.width_px, self.height_px, self.distortion = camera.width_px, camera.height_px, list(camera.distortion)

    @property
    def frame(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(R, t) from the robot base frame to camera 1's; None for cameras carried by the body."""
        if self.mounts:
            return None
        try:
            return sensors.look_at(self.position_m, self.look_at_m)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None

    def build(self, truth=None, robot=None) -> sensors.Sensor:
        if self.mounts and robot is not None:
            if not robot.is_tree:
                raise ConfigError(f"sensor.mounts names cameras carried by the body; robot '{robot.name}' is a "
                                  "serial chain with none (use a tree with camera frames, e.g. "
                                  "robot=baltazar_humanoid)")  # fmt: skip
            cameras = {c.name for c in robot.chain.mounts}
            missing = [m for m in self.mounts if m not in cameras]
            if missing:
                raise ConfigError(f"sensor.mounts names camera '{missing[0]}', which robot '{robot.name}' does not "
                                  f"carry; its cameras: {', '.join(sorted(cameras)) or 'none'}")  # fmt: skip
        return super().build(truth, robot)

    def check(self) -> None:
        if self.known_distance_m is not True:  # true is measured on the true robot, when the run builds it
            self.build()

    def _pinhole(self, **placement) -> sensors.Pinhole:
        return sensors.Pinhole(self.fx_px, self.fy_px, self.cx_px, self.cy_px, self.width_px, self.height_px,
                               tuple(self.distortion), margin_px=self.margin_px, min_depth_m=self.min_depth_m,
                               **placement)  # fmt: skip

    def _build(self, truth, robot) -> sensors.Sensor:
        n_cameras = 2 if self.kind == "stereo" else 1
        if self.mounts:
            if len(self.mounts) != n_cameras:
                raise ValueError(f"sensor.mounts must name {n_cameras} camera frame{'s' * (n_cameras > 1)} for "
                                 f"sensor.kind '{self.kind}', got {list(self.mounts)}")  # fmt: skip
            if self.known_distance_m is not None:
                raise ValueError("sensor.known_distance_m applies to fixed cameras; cameras on the body see the "
                                 "scale through the body's own geometry only if some of it is known")  # fmt: skip
            cameras = [self._pinhole(mount=str(name)) for name in self.mounts]
            return sensors.CameraSensor(cameras, self.pixel_sd_px, self.triangulate, None, self.name)
        cameras = [self._pinhole()]
        if n_cameras == 2:
            if not self.baseline_m > 0:
                raise ValueError(f"sensor.baseline_m must be > 0, got {self.baseline_m}")
            cameras.append(self._pinhole(rotation=np.eye(3), translation=np.array([-self.baseline_m, 0.0, 0.0])))
        return sensors.CameraSensor(cameras, self.pixel_sd_px, self.triangulate, self._known(truth, robot),
                                    self.name)  # fmt: skip

    def _known(self, truth, robot):
        if self.known_distance_m is None:
            return None
        if self.known_theta_a is None or self.known_theta_b is None:
            raise ConfigError("sensor.known_distance_m needs sensor.known_theta_a and sensor.known_theta_b "
                              "(the two configurations, radians)")  # fmt: skip
        a, b = np.array(self.known_theta_a, dtype=float), np.array(self.known_theta_b, dtype=float)
        if robot is not None and (a.shape != (robot.n_joints,) or b.shape != (robot.n_joints,)):
            raise ConfigError(f"sensor.known_theta_a and known_theta_b need {robot.n_joints} angles each, "
                              f"got {a.size} and {b.size}")  # fmt: skip
        if self.known_distance_m is True:
            if truth is None:
                raise ConfigError("sensor.known_distance_m=true measures the true robot: simulation only; "
                                  "give the length in metres")  # fmt: skip
            distance = float(np.linalg.norm(truth.forward(a) - truth.forward(b)))
        elif isinstance(self.known_distance_m, (int, float)) and not isinstance(self.known_distance_m, bool) \
                and self.known_distance_m > 0:
            distance = float(self.known_distance_m)
        else:
            raise ConfigError(f"sensor.known_distance_m must be a length > 0 in metres or true, "
                              f"got {self.known_distance_m!r}")  # fmt: skip
        return sensors.KnownDistance(a, b, distance, self.known_distance_sd_m)


def sensor_config(node: dict | None) -> SensorConfig:
    """The typed sensor config of a composed ``sensor`` node: its ``_target_`` class (a SensorConfig)
    with the node's values, checked by OmegaConf (an unknown key or a wrong type is refused by name).
    No node: the point sensor."""
    if node is None:
        return PointSensorConfig()
    node = dict(node)
    target = node.pop("_target_", None)
    if target is None:
        raise ConfigError(f"sensor '{node.get('name')}' has no _target_ (the SensorConfig class that builds it, "
                          "e.g. bodyschema.config.CameraSensorConfig)")  # fmt: skip
    try:
        cls = hydra.utils.get_class(str(target))
    except Exception as exc:  # Hydra wraps import errors
        raise ConfigError(f"sensor '{node.get('name')}': cannot import _target_ {target}: {exc.__cause__ or exc}") \
            from None  # fmt: skip
    if not (isinstance(cls, type) and issubclass(cls, SensorConfig)):
        raise ConfigError(f"sensor '{node.get('name')}': _target_ {target} is not a SensorConfig")
    try:
        return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(cls), node))
    except OmegaConfBaseException as exc:
        key = getattr(exc, "full_key", None)
        msg = str(exc).splitlines()[0]
        raise ConfigError(f"sensor={node.get('name')} ({cls.__name__}): " + (f"sensor.{key}: {msg}" if key else msg)) \
            from None  # fmt: skip


def load_sensor_preset(name: str, **overrides) -> SensorConfig:
    """The ``conf/sensor/NAME.yaml`` preset as Hydra composes ``sensor=NAME`` (its ``defaults`` included),
    with ``overrides`` (key -> value) on top, as a typed SensorConfig."""
    import importlib.resources

    files = importlib.resources.files("bodyschema.conf") / "sensor"
    if not (files / f"{name}.yaml").is_file():
        options = sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".yaml"))
        raise ConfigError(f"sensor '{name}' is unknown; choose one of {', '.join(options)}")
    return sensor_config({**copy.deepcopy(_composed_sensor(name)), **overrides})


@functools.cache
def _composed_sensor(name: str) -> dict:
    """``sensor=NAME`` composed by Hydra alone (the package's presets do not change while it runs)."""
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    previous = GlobalHydra.instance().hydra  # inside a Hydra app or context: set aside, then restored
    GlobalHydra.instance().clear()
    try:
        with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
            return OmegaConf.to_container(compose(overrides=[f"+sensor={name}"]).sensor)
    finally:  # the context's exit may replace the singleton: ask for it again
        GlobalHydra.instance().clear()
        if previous is not None:
            GlobalHydra.instance().initialize(previous)


COMPLIANCE_MODELS = ("none", "joint", "lateral")
GRAVITY_MODES = ("fixed", "learned")
COMPLIANCE_MASSES = ("auto", "unit", "urdf")


def _joints_matching(patterns, names: tuple[str, ...], key: str) -> tuple[str, ...]:
    """The joint names matching any fnmatch pattern, in the body's order; a pattern that matches none is a
    one-line error naming ``key``."""
    patterns = [str(p) for p in patterns]
    for pattern in patterns:
        if not any(fnmatch.fnmatchcase(n, pattern) for n in names):
            raise ConfigError(f"{key}: '{pattern}' matches no joint; joints are {', '.join(names)}")
    return tuple(n for n in names if any(fnmatch.fnmatchcase(n, p) for p in patterns))


@dataclass
class ComplianceConfig:
    """What the learner models of its body bending under gravity (docs/compliance.md).

    ``none``: rigid. ``joint``: each joint of ``joints`` (fnmatch patterns; None: every joint) sags by
    c_i × its gravity torque. ``lateral``: also turns about its two lateral axes (``lateral`` patterns;
    None: the same joints). ``masses``: ``urdf`` (the robot's link masses, from its URDF inertials: c is
    then a physical compliance, rad/(N·m)), ``unit`` (1 kg at each joint centre and marker: c absorbs the
    unknown masses) or ``auto`` (urdf when the robot has them). Gravity −z of the model's frame, its
    tilt learned with ``gravity=learned``. The prior sd of each coefficient is
    ``prior_deflection_deg`` of deflection at the largest torque the joint box gives that joint; the tilt's
    is ``gravity_prior_deg``. ``known`` (simulation): the truth's compliance, fixed — the reference a
    learned compliance is measured against.
    """

    name: str = "none"
    joints: list[str] | None = None
    lateral: list[str] | None = None
    masses: str = "auto"
    gravity: str = "fixed"
    prior_deflection_deg: float = 1.0
    gravity_prior_deg: float = 5.0
    known: bool = False

    @property
    def enabled(self) -> bool:
        return self.name != "none"

    def check(self) -> None:
        if self.name not in COMPLIANCE_MODELS:
            raise ConfigError(f"compliance.name '{self.name}' is not one of {', '.join(COMPLIANCE_MODELS)}")
        if self.gravity not in GRAVITY_MODES:
            raise ConfigError(f"compliance.gravity must be one of {', '.join(GRAVITY_MODES)}, got {self.gravity!r}")
        if self.masses not in COMPLIANCE_MASSES:
            raise ConfigError(f"compliance.masses must be one of {', '.join(COMPLIANCE_MASSES)}, got {self.masses!r}")
        for key in ("prior_deflection_deg", "gravity_prior_deg"):
            if not getattr(self, key) > 0:
                raise ConfigError(f"compliance.{key} must be > 0 degrees, got {getattr(self, key)}")
        if self.lateral is not None and self.name != "lateral":
            raise ConfigError(f"compliance.lateral names laterally compliant joints: it needs compliance=lateral, "
                              f"not compliance={self.name}")  # fmt: skip

    def structure(self, robot: robots.Robot) -> robots.Compliance | None:
        """The compliance this config models on ``robot`` (zero coefficients), or None (rigid)."""
        if not self.enabled:
            return None
        names = robots.as_body(robot).chain.joint_names
        joints = _joints_matching(self.joints or ["*"], names, "compliance.joints")
        lateral = () if self.name != "lateral" else \
            (joints if self.lateral is None else _joints_matching(self.lateral, names, "compliance.lateral"))
        if self.masses == "urdf" and not robot.masses:
            raise ConfigError(f"compliance.masses=urdf: robot '{robot.name}' carries no link masses (a URDF's "
                              "<inertial> elements, robot=urdf); use compliance.masses=unit")  # fmt: skip
        masses = robot.masses if self.masses != "unit" else ()
        return robots.Compliance(joints, lateral, masses, learn_gravity=self.gravity == "learned")

    def attach(self, robot: robots.Robot, truth: robots.Robot | None = None) -> robots.Robot:
        """The learner's robot: its model with this compliance (torques from its own geometry, coefficients
        zero), a tree whenever the ``truth`` (simulation) is one; ``known``: the truth's compliance, fixed.
        A robot whose file already bends (a learned ``model.yaml``) keeps its compliance: learned from its
        values with ``compliance=joint|lateral``, known (fixed) with ``compliance=none``."""
        if truth is not None and truth.is_tree:
            robot = robots.as_body(robot)
        if robot.is_tree and robot.chain.compliance is not None and not self.known:  # the robot file's own
            if self.enabled:  # its coefficients are the prior mean, learned
                return robot
            return robot.with_chain(robot.chain.with_fixed([b for b, _ in robot.chain.compliance.block_specs()]))
        if self.known:
            if truth is None or not truth.is_tree or truth.chain.compliance is None:
                raise ConfigError("compliance.known=true gives the learner the simulated truth's compliance: it needs "
                                  "world=sim with world.compliance.joint_deg or lateral_deg > 0")  # fmt: skip
            known = truth.chain.compliance
            body = robot.chain._replace(compliance=known)
            return robot.with_chain(body.with_fixed([b for b, _ in known.block_specs()]))
        return robots.with_compliance(robot, self.structure(robot))

    def prior_variance(self, robot: robots.Robot, var: np.ndarray) -> np.ndarray:
        """``var`` (p,) with the compliance blocks' prior variances (see the class docstring)."""
        body = robot.chain
        if isinstance(body, robots.Chain) or body.compliance is None:
            return var
        var = var.copy()
        layout = body.layout
        peak = robots.peak_moments(robot)
        deflection = math.radians(self.prior_deflection_deg)
        for block, j, dirs in body.compliance.coefficient_blocks(body.joint_names):
            if not layout.block(block).fixed:
                load = peak[j, dirs]  # no load: unobservable, any finite sd (1 N·m's worth)
                var[layout.block(block).slice] = (deflection / np.where(load > robots.NO_MOMENT, load, 1.0)) ** 2
        if "gravity" in layout and not layout.block("gravity").fixed:
            var[layout.block("gravity").slice] = math.radians(self.gravity_prior_deg) ** 2
        return var


@dataclass
class WorldComplianceConfig:
    """The simulated truth bends (docs/compliance.md): every joint with a gravity load sags by up to
    ``joint_deg`` at its largest torque in the joint box (each joint's own peak drawn in
    ``[1 − spread, 1 + spread]`` × it, seeded by the run's seed), and turns by up to ``lateral_deg`` about
    each lateral axis; unit masses at the joint centres and markers. ``tilt_deg``: the base frame is not
    level — gravity turned by these angles about x, then y."""

    joint_deg: float = 0.0
    lateral_deg: float = 0.0
    spread: float = 0.5
    tilt_deg: list[float] = field(default_factory=lambda: [0.0, 0.0])

    @property
    def enabled(self) -> bool:
        return self.joint_deg > 0 or self.lateral_deg > 0 or any(t != 0 for t in self.tilt_deg)

    def check(self) -> None:
        for key in ("joint_deg", "lateral_deg"):
            if not 0 <= getattr(self, key) <= 10:
                raise ConfigError(f"world.compliance.{key} must be in [0, 10] degrees (small deflections), got "
                                  f"{getattr(self, key)}")  # fmt: skip
        if not 0 <= self.spread < 1:
            raise ConfigError(f"world.compliance.spread must be in [0, 1), got {self.spread}")
        if len(self.tilt_deg) != 2 or not all(abs(t) <= 45 for t in self.tilt_deg):
            raise ConfigError(f"world.compliance.tilt_deg must be two angles within ±45 degrees, got {self.tilt_deg}")

    def apply(self, robot: robots.Robot, seed: int) -> robots.Robot:
        """The true robot, bent (unchanged when nothing bends)."""
        if not self.enabled:
            return robot
        body = robots.as_body(robot).chain
        names = body.joint_names
        tilt = np.radians(self.tilt_deg)
        lateral = names if self.lateral_deg > 0 else ()
        shape = robots.with_compliance(robot, robots.Compliance(names, lateral, tilt=tilt))
        peak = robots.peak_moments(shape)
        rng = np.random.default_rng([seed, 11])  # the truth's own stream: no other draw of the run moves
        scale = 1.0 + self.spread * rng.uniform(-1.0, 1.0, (len(names), 3))
        loaded = peak > robots.NO_MOMENT
        coeffs = np.where(loaded, scale * np.radians([self.joint_deg, self.lateral_deg, self.lateral_deg])
                          / np.where(loaded, peak, 1.0), 0.0)  # fmt: skip
        truth = replace(shape.chain.compliance, joint_coeffs=coeffs[:, 0],
                        lateral_coeffs=coeffs[:, 1:] if lateral else np.zeros((0, 2)))  # fmt: skip
        return shape.with_chain(shape.chain._replace(compliance=truth))


#: where observations come from
WORLDS = ("sim", "dataset", "pybullet")


@dataclass
class PyBulletWorldConfig:
    """``world=pybullet`` (docs/images.md): the marker on the hand (an OpenCV dictionary, its id, the
    black square's side in metres), and the joints' stiffness against PyBullet's gravity torques
    (N·m/rad; null: rigid), gravity in m/s² along the robot base's −z; ``images_dir``: a folder to keep
    every observation's images in, with ``joints.csv`` (image names and the encoders), as a robot's log."""

    marker_dictionary: str = "4X4_50"
    marker_id: int = 0
    marker_side_m: float = 0.08
    stiffness_nm_per_rad: float | None = None
    gravity_m_s2: float = 9.81
    images_dir: str | None = None  # write every observation's images and joints.csv here (bodyschema-detect reads them)

    def check(self) -> None:
        from bodyschema.vision.markers import MarkerSpec

        try:
            MarkerSpec(self.marker_dictionary, self.marker_id)
        except ValueError as exc:
            raise ConfigError(f"world.pybullet: {exc}") from None
        if not 0 < self.marker_side_m <= 1:
            raise ConfigError(f"world.pybullet.marker_side_m must be in (0, 1] metres, got {self.marker_side_m}")
        if self.stiffness_nm_per_rad is not None and not self.stiffness_nm_per_rad > 0:
            raise ConfigError(f"world.pybullet.stiffness_nm_per_rad must be > 0 or null (rigid), got "
                              f"{self.stiffness_nm_per_rad}")  # fmt: skip
        if not self.gravity_m_s2 >= 0:
            raise ConfigError(f"world.pybullet.gravity_m_s2 must be >= 0, got {self.gravity_m_s2}")


@dataclass
class WorldConfig:
    """Where observations come from: ``sim`` (the robot config is the truth) or ``dataset``
    (recorded rows in ``path``; the robot config is the prior)."""

    name: str = "sim"
    path: str | None = None
    test_fraction: float = 0.2
    skip_bad_rows: bool = False
    align: Any = "auto"  # recorded positions: auto | true | false (the tracker frame, docs/howto.md)
    units: str = "m"  # the unit of recorded positions: m or mm
    compliance: WorldComplianceConfig = field(default_factory=WorldComplianceConfig)  # sim: the truth bends
    pybullet: PyBulletWorldConfig = field(default_factory=PyBulletWorldConfig)  # world=pybullet: images

    @property
    def align_mode(self) -> str:
        """``align`` as one of alignment.ALIGN_MODES (the command line's true/false arrive as booleans)."""
        return {True: "true", False: "false"}.get(self.align, self.align) if isinstance(self.align, bool) \
            else str(self.align)


@dataclass
class ConvergedConfig:
    """Thresholds of the converged-at metric (docs/model.md)."""

    orient_err_deg: float = 2.0
    loc_err_m: float = 0.01
    pred_err_m: float = 0.01


@dataclass
class RunConfig:
    """One learning run: robot, noise, initial error, estimator, selector, length and seed."""

    seed: int = 0
    steps: Any = 200  # a positive integer, or "all" (every training row of a recorded data set)
    max_robot_time_s: Any = None  # stop after the first step whose robot clock reaches this (s); steps is the cap
    eval_every: int = 10
    n_heldout: int = 500
    robot: RobotConfig = field(default_factory=RobotConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    init: InitConfig = field(default_factory=InitConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)  # built by sensor_config from its _target_
    head: HeadConfig = field(default_factory=HeadConfig)
    converged: ConvergedConfig = field(default_factory=ConvergedConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    compliance: ComplianceConfig = field(default_factory=ComplianceConfig)
    estimator: Any = None
    selector: Any = None
    resume: bool = True  # run control, not part of the experiment: excluded from config_digest
    progress: bool = True
    progress_every_s: float = 10.0  # off a terminal, a progress line every this many seconds
    strict: bool = False  # a finished run with warnings exits with code 4
    checkpoint_every: int = 50  # steps between checkpoints of the run's state (resume continues from the last)
    overwrite: bool = False  # replace a finished run of another config in the same folder

    def config_digest(self) -> str:
        """SHA-256 of everything that determines the results (not resume/progress)."""
        doc = OmegaConf.to_yaml(OmegaConf.structured(self))
        doc = "\n".join(line for line in doc.splitlines()
                         if not line.startswith(RUN_CONTROL_KEYS) and line not in NEW_KEYS_AT_DEFAULT)
        return hashlib.sha256(doc.encode()).hexdigest()

    def __post_init__(self) -> None:
        if self.steps == "all":
            if self.world.name != "dataset":
                raise ConfigError("steps=all means every row of a recorded data set; it needs world=dataset")
        elif isinstance(self.steps, bool) or not isinstance(self.steps, int):
            raise ConfigError(f"steps must be a positive integer or 'all', got {self.steps!r}")
        for key in ("steps", "eval_every", "n_heldout", "checkpoint_every"):
            value = getattr(self, key)
            if value != "all" and value <= 0:
                raise ConfigError(f"{key} must be a positive integer, got {value}")
        budget = self.max_robot_time_s
        if budget is not None and (isinstance(budget, bool) or not isinstance(budget, (int, float)) or not budget > 0):
            raise ConfigError(f"max_robot_time_s must be a positive number of seconds or null, got {budget!r}")
        if not self.progress_every_s >= 0:
            raise ConfigError(f"progress_every_s must be >= 0 seconds, got {self.progress_every_s}")
        if self.seed < 0:
            raise ConfigError(f"seed must be a non-negative integer, got {self.seed}")
        if self.init.mode not in robots.PERTURB_MODES:
            raise ConfigError(f"init.mode '{self.init.mode}' is not one of {', '.join(robots.PERTURB_MODES)}")
        for key in ("axis_sd", "point_sd_m"):
            value = getattr(self.init, key)
            if value is not None and not value > 0:
                raise ConfigError(f"init.{key} must be > 0, got {value}")
        if self.init.angle_deg < 0 or self.init.length_m < 0:
            raise ConfigError(
                f"init.angle_deg and init.length_m must be >= 0, got {self.init.angle_deg}, {self.init.length_m}"
            )
        for key in ("estimator", "selector"):
            node = getattr(self, key)
            if not isinstance(node, dict) or "_target_" not in node or "name" not in node:
                raise ConfigError(f"{key} must be a config node with 'name' and '_target_'")
        for key in ("orient_err_deg", "loc_err_m", "pred_err_m"):
            if not getattr(self.converged, key) > 0:
                raise ConfigError(f"converged.{key} must be > 0, got {getattr(self.converged, key)}")
        if self.world.name not in WORLDS:
            raise ConfigError(f"world.name '{self.world.name}' is not one of {', '.join(WORLDS)}")
        if self.world.name == "pybullet":
            self._check_pybullet()
        if self.world.name == "dataset":
            if not self.world.path:
                raise ConfigError("world.path must name a data CSV when world=dataset")
            if not 0.0 < self.world.test_fraction < 1.0:
                raise ConfigError(f"world.test_fraction must be in (0, 1), got {self.world.test_fraction}")
        if self.world.align_mode not in ALIGN_MODES:
            raise ConfigError(f"world.align must be one of {', '.join(ALIGN_MODES)}, got {self.world.align!r}")
        if self.world.units not in UNITS:
            raise ConfigError(f"world.units must be one of {', '.join(UNITS)}, got {self.world.units!r}")
        self.noise.model()  # validates the variances
        self.camera.build()
        if self.camera.enabled and self.sensor.kind in ("pixel", "stereo"):
            raise ConfigError(f"camera={self.camera.name} is the field-of-view cone of a 3-D sensor; a camera sensor "
                              f"(sensor={self.sensor.name}) sees what its image shows: use camera=none")  # fmt: skip
        self.sensor.check()
        self.compliance.check()
        self.world.compliance.check()
        if self.world.name == "dataset" and self.world.compliance.enabled:
            raise ConfigError("world.compliance bends the simulated truth: world=sim only (a recorded robot bends "
                              "as it does; model it with compliance=joint)")  # fmt: skip
        if not 0 < self.init.orientation_sd_deg <= 180:
            raise ConfigError(f"init.orientation_sd_deg must be in (0, 180], got {self.init.orientation_sd_deg}")

    def _check_pybullet(self) -> None:
        """What ``world=pybullet`` renders: a serial chain's marker in fixed cameras' images."""
        self.world.pybullet.check()
        if self.sensor.kind not in ("pixel", "stereo") or getattr(self.sensor, "triangulate", False):
            raise ConfigError(f"world=pybullet renders camera images: use sensor=pixel or sensor=stereo (pixels), "
                              f"not sensor={self.sensor.name}")  # fmt: skip
        if any(d != 0 for d in self.sensor.distortion):
            raise ConfigError(f"world=pybullet renders an undistorted pinhole: sensor.distortion must be zeros, got "
                              f"{list(self.sensor.distortion)}")  # fmt: skip
        if getattr(self.sensor, "mounts", None):
            raise ConfigError("world=pybullet renders fixed cameras only; sensor.mounts (cameras on the body) is "
                              "not supported there yet")  # fmt: skip
        if self.world.compliance.enabled:
            raise ConfigError("world=pybullet bends the robot through PyBullet's gravity torques: set "
                              "world.pybullet.stiffness_nm_per_rad, not world.compliance")  # fmt: skip
        if self.head.name != "free":
            raise ConfigError("world=pybullet has no servoing head (head=free)")
        import importlib.util

        if importlib.util.find_spec("pybullet") is None:
            raise ConfigError("world=pybullet needs PyBullet: pip install pybullet (or the checkout's "
                              "pip install -e '.[test]')")

    @classmethod
    def from_dictconfig(cls, cfg: DictConfig) -> RunConfig:
        """Validate a composed config; extra top-level keys (hydra, experiment) are ignored."""
        keys = {f for f in cls.__dataclass_fields__}
        # each of its own keys resolved where it sits (interpolations reach the whole config), the hydra
        # node never: outside a running job its runtime keys are unset
        plain = {k: OmegaConf.to_container(v, resolve=True) if isinstance(v, Container) else v
                 for k, v in ((k, cfg[k]) for k in cfg if k in keys)}  # fmt: skip
        plain["sensor"] = sensor_config(plain.get("sensor"))
        try:
            typed = OmegaConf.merge(OmegaConf.structured(cls), plain)
            return OmegaConf.to_object(typed)
        except OmegaConfBaseException as exc:
            msg = str(exc).splitlines()[0]
            key = getattr(exc, "full_key", None)
            raise ConfigError(f"{key}: {msg}" if key else msg) from None


def build_component(node: dict, kind: str, **kwargs):
    """Instantiate an estimator or selector node (its ``_target_`` class, minus ``name``)."""
    params = {k: v for k, v in node.items() if k != "name"}
    try:
        return hydra.utils.instantiate(params, **kwargs)
    except Exception as exc:  # Hydra wraps import and argument errors alike
        cause = exc.__cause__ or exc
        raise ConfigError(f"{kind} '{node.get('name')}': cannot build {node['_target_']}: {cause}") from None


def check_group_choices(args: list[str]) -> None:
    """Refuse an unknown option of a config group on the command line, sweeps included.

    Hydra would stop with a multi-line message and exit code 1 while composing; this names the
    group, the value and the choices in one line first. The choices come from Hydra's own config
    loader, so launcher plugins (joblib, submitit, ray) are listed when installed.
    """
    from hydra import initialize_config_module
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import OverrideParseException

    for arg in args:
        if not arg.startswith("-") and "=" not in arg:
            raise ConfigError(f"'{arg}' is not an override: write key=value (e.g. {arg}=...); bodyschema-run --help "
                              "lists the groups and keys")  # fmt: skip
    candidates = [a for a in args if "=" in a and not a.startswith("-")]
    for arg in candidates:
        key, _, value = arg.partition("=")
        if key.lstrip("+~") in ("hydra.run.dir", "hydra.sweep.dir"):
            from bodyschema.results import check_output_dir

            try:
                check_output_dir(value, key.lstrip("+~"))
            except ValueError as exc:
                raise ConfigError(str(exc)) from None
    try:
        overrides = OverridesParser.create().parse_overrides(candidates)
    except OverrideParseException as exc:
        raise ConfigError(f"cannot parse the command line: {str(exc).splitlines()[0]}") from None
    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
        loader = GlobalHydra.instance().config_loader()
        # one lookup per override (walking every group, Hydra's own included, took 0.3 s of each start)
        is_group = loader.repository.group_exists
        for override in overrides:
            group = override.key_or_group
            if override.is_delete() or not is_group(group):
                continue
            options = loader.get_group_options(group)
            values = list(override.sweep_string_iterator()) if override.is_sweep_override() else [
                override.get_value_element_as_str()]  # fmt: skip
            for value in values:
                if group == "hydra/launcher" and value in LAUNCHER_EXTRAS and LAUNCHER_EXTRAS[value][0] not in options:
                    extra = LAUNCHER_EXTRAS[value][1]
                    raise ConfigError(f"hydra/launcher={value} needs the '{extra}' extra: "
                                      f"in the bodyschema checkout, pip install -e '.[{extra}]' (the extra is not on a package index)")  # fmt: skip
                if value not in options and value != "null":
                    raise ConfigError(f"{group}={value}: no such {group}; choose one of {', '.join(options)}")
        # Compose every sweep value once (the other sweeps at their first value), so that any other
        # composition error, e.g. a key the chosen selector does not have, is one line too.
        from hydra import compose

        kept = [(o, t) for o, t in zip(overrides, candidates) if not o.key_or_group.startswith("hydra")]
        choices = [
            [f"{o.get_key_element()}={v}" for v in o.sweep_string_iterator()] if o.is_sweep_override() else [t]
            for o, t in kept
        ]
        first = [values[0] for values in choices]
        # (the override changed, its value as Hydra parses it, the overrides of the variant)
        variants = [(None, None, first)] + [
            (o, typed, first[:i] + [value] + first[i + 1 :])
            for i, ((o, _), values) in enumerate(zip(kept, choices))
            for value, typed in _spread(list(zip(values, o.sweep_iterator() if o.is_sweep_override() else
                                                 [o.value()]))[1:], is_group(o.key_or_group))  # fmt: skip
        ]  # fmt: skip
        base = None
        for changed, typed, variant in variants:
            if base is not None and not is_group(changed.key_or_group) and not changed.is_add():
                # a plain key's other value (seed=range(0,20)): set on the first composition, which is what
                # Hydra's own composition gives, without composing again (20 values: 1.4 s instead of 4.9)
                composed = base.copy()
                try:
                    OmegaConf.update(composed, changed.key_or_group, typed, merge=True)
                except OmegaConfBaseException as exc:
                    raise ConfigError(f"{changed.key_or_group}={typed}: {str(exc).splitlines()[0]}") from None
            else:
                try:
                    composed = compose(config_name="config", overrides=variant)
                except Exception as exc:  # Hydra's composition errors have no common base class
                    raise ConfigError(_composition_error(exc, variant, compose)) from None
                base = composed if base is None else base
            # every sweep value is checked here, once, before any worker starts
            RunConfig.from_dictconfig(composed)


#: a plain key's sweep values checked before the workers start: all of a short list, this many spread
#: over a long one (seed=range(0,400): checking each took 0.3 s, two minutes of a resumed sweep's start;
#: a bad value among the others stops its own job with the same one line)
MAX_CHECKED_VALUES = 20


def _spread(values: list, group: bool) -> list:
    """The sweep values to check: every group option, up to ``MAX_CHECKED_VALUES`` of a plain key's
    (evenly spread, the last included)."""
    if group or len(values) <= MAX_CHECKED_VALUES:
        return values
    picks = np.unique(np.linspace(0, len(values) - 1, MAX_CHECKED_VALUES).round().astype(int))
    return [values[i] for i in picks]


def _composition_error(exc: Exception, overrides: list[str], compose) -> str:
    """One line for a Hydra composition error; a key that is not in its node lists that node's keys
    and the nearest one ("selector has no key 'max_eval'; did you mean 'max_evals'?")."""
    import difflib
    import re

    text = f"{exc}\n{exc.__cause__ or ''}"
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    override = re.search(r"Could not override '([^']+)'", text) or re.search(r"Could not append to config\. An item is "
                                                                            r"already at '([^']+)'", text)  # fmt: skip
    missing = re.search(r"Key '([^']+)' is not in struct", text)
    if override and missing:
        full_key = override.group(1)
        node_key, _, key = full_key.rpartition(".")
        try:
            node = compose(config_name="config", overrides=[o for o in overrides if not o.startswith(full_key + "=")])
            for part in filter(None, node_key.split(".")):
                node = node[part]
            valid = sorted(str(k) for k in node.keys())
        except Exception:  # the node itself is not there: fall back to Hydra's words
            valid = []
        if valid:
            near = difflib.get_close_matches(key, valid, n=1)
            hint = f"did you mean '{near[0]}'? " if near else ""
            where = node_key or "the config"
            return f"{where} has no key '{key}'; {hint}its keys: {', '.join(valid)}"
    detail = next((line for line in lines[1:] if line.startswith(("Key", "Could not find"))), "")
    return " ".join(filter(None, [lines[0] if lines else repr(exc), detail]))


def check_positive_int(value, key: str) -> int:
    """``value`` as an int if it is a positive integer, else a ConfigError naming ``key``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError(f"{key} must be a positive integer, got {value!r}")
    return value
