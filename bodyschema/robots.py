"""Robot models: a chain plus joint names, limits and home configuration (docs/reference.md).

Built-in robots (metres, base frame x forward, y left, z up): ``baltazar``
(6 joints), ``baltazar4`` (its first four joints, wrist held at 0) and
``arm12`` (12-joint humanoid arm). Users describe their own robot in a YAML file::

    joints:
      - {name: shoulder, axis: [0, 1, 0], point: [0, 0, 0], lower: -0.7, upper: 0.7}
    marker: [0.35, 0, -0.25]

lengths in metres, angles in radians, everything in the measurement frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from bodyschema.camera import Camera
from bodyschema.kinematics import Chain, canonicalize, forward
from bodyschema.sensors import POINT, Sensor

__all__ = ["Robot", "load", "from_yaml", "to_yaml", "robot_to_dict", "robot_from_dict", "from_urdf", "to_urdf", "load_any", "perturb", "prior_variance", "BUILTIN", "PERTURB_MODES"]

_DEG40 = math.radians(40.0)


@dataclass(frozen=True, eq=False)
class Robot:
    """A kinematic chain with joint names and limits.

    Attributes
    ----------
    name : str
    chain : Chain
    joint_names : tuple of str, length n
    lower, upper : array, shape (n,), radians
    home : array, shape (n,), radians
    camera : Camera or None
        The sensor's field of view; configurations whose marker it cannot see are never proposed.
    sensor : Sensor
        What is measured of the marker (default the 3-D point); a camera sensor's image bounds are a
        visibility rule too.
    """

    name: str
    chain: Chain
    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    home: np.ndarray
    camera: Camera | None = None
    sensor: Sensor = POINT

    def __post_init__(self) -> None:
        n = self.chain.n_joints
        object.__setattr__(self, "joint_names", tuple(self.joint_names))
        for key in ("lower", "upper", "home"):
            arr = np.array(getattr(self, key), dtype=float, copy=True)
            if arr.shape != (n,):
                raise ValueError(f"robot '{self.name}': {key} has shape {arr.shape}, expected ({n},)")
            arr.setflags(write=False)
            object.__setattr__(self, key, arr)
        if len(self.joint_names) != n:
            raise ValueError(f"robot '{self.name}': {len(self.joint_names)} joint names for {n} joints")
        bad = np.flatnonzero(self.lower > self.upper)
        if bad.size:
            j = int(bad[0])
            raise ValueError(
                f"robot '{self.name}': joint '{self.joint_names[j]}' has lower {self.lower[j]} > upper {self.upper[j]}"
            )

    @property
    def n_joints(self) -> int:
        return self.chain.n_joints

    def with_chain(self, chain: Chain) -> Robot:
        """The same robot (names, limits) with another chain."""
        return Robot(self.name, chain, self.joint_names, self.lower, self.upper, self.home, self.camera, self.sensor)

    def with_camera(self, camera: Camera | None) -> Robot:
        """The same robot seen through ``camera`` (None: everything is visible)."""
        return Robot(self.name, self.chain, self.joint_names, self.lower, self.upper, self.home, camera, self.sensor)

    def with_sensor(self, sensor: Sensor) -> Robot:
        """The same robot measured by ``sensor``."""
        return Robot(self.name, self.chain, self.joint_names, self.lower, self.upper, self.home, self.camera, sensor)

    @property
    def view_limited(self) -> bool:
        """Whether some configurations are not seen (a camera cone, or a camera sensor's image)."""
        return self.camera is not None or self.sensor.view_limited

    def sees(self, chain: Chain, theta: np.ndarray) -> np.ndarray:
        """Whether the marker is seen at configurations ``theta`` (n,) or (m, n) as ``chain`` predicts it:
        inside the camera cone (if any) and seen by the sensor. Bool, shape () or (m,)."""
        seen = self.sensor.sees(chain, theta)
        if self.camera is not None:
            seen = seen & self.camera.visible(forward(chain, theta))
        return seen

    def sample(self, rng: np.random.Generator, m: int | None = None) -> np.ndarray:
        """Configurations uniform in the joint box: shape (n,) or (m, n), radians."""
        size = (self.n_joints,) if m is None else (m, self.n_joints)
        return rng.uniform(self.lower, self.upper, size=size)


def _builtin(name: str, rows: list[tuple[str, tuple, tuple]], marker: tuple) -> Robot:
    names = [r[0] for r in rows]
    chain = Chain([r[1] for r in rows], [r[2] for r in rows], marker)
    n = len(rows)
    return Robot(name, chain, tuple(names), np.full(n, -_DEG40), np.full(n, _DEG40), np.zeros(n))


_BALTAZAR_ROWS = [
    ("shoulder_flexion", (0, 1, 0), (0, 0, 0)),
    ("shoulder_abduction", (1, 0, 0), (0, 0, 0)),
    ("humeral_rotation", (0, 0, 1), (0, 0, 0)),
    ("elbow", (0, 1, 0), (0, 0, -0.30)),
    ("forearm_rotation", (1, 0, 0), (0, 0, -0.30)),
    ("wrist_flexion", (0, 0, 1), (0.25, 0, -0.30)),
]
_BALTAZAR_MARKER = (0.35, 0, -0.25)

_ARM12_ROWS = [
    ("torso_yaw", (0, 0, 1), (0, 0, 0)),
    ("torso_pitch", (0, 1, 0), (0, 0, 0.05)),
    ("torso_roll", (1, 0, 0), (0, 0, 0.05)),
    ("girdle_elevation", (1, 0, 0), (0, -0.05, 0.40)),
    ("girdle_protraction", (0, 0, 1), (0, -0.05, 0.40)),
    ("shoulder_flexion", (0, 1, 0), (0, -0.20, 0.40)),
    ("shoulder_abduction", (1, 0, 0), (0, -0.20, 0.40)),
    ("humeral_rotation", (0, 0, 1), (0, -0.20, 0.40)),
    ("elbow", (0, 1, 0), (0, -0.20, 0.10)),
    ("forearm_rotation", (1, 0, 0), (0, -0.20, 0.10)),
    ("wrist_flexion", (0, 0, 1), (0.25, -0.20, 0.10)),
    ("wrist_deviation", (0, 1, 0), (0.25, -0.20, 0.10)),
]
_ARM12_MARKER = (0.35, -0.20, 0.15)

BUILTIN = {
    "baltazar": lambda: _builtin("baltazar", _BALTAZAR_ROWS, _BALTAZAR_MARKER),
    # The real-robot setting: joints 5-6 held at 0 leave the marker fixed to joint 4.
    "baltazar4": lambda: _builtin("baltazar4", _BALTAZAR_ROWS[:4], _BALTAZAR_MARKER),
    "arm12": lambda: _builtin("arm12", _ARM12_ROWS, _ARM12_MARKER),
}


def load(name: str) -> Robot:
    """A built-in robot by name (``baltazar``, ``baltazar4``, ``arm12``)."""
    try:
        return BUILTIN[name]()
    except KeyError:
        raise ValueError(f"unknown robot '{name}'; choose one of {', '.join(sorted(BUILTIN))}") from None


# --- YAML file format --------------------------------------------------------------------------


def to_yaml(robot: Robot, path: str | Path) -> None:
    """Write ``robot`` in the YAML robot format; floats are written exactly (repr)."""
    Path(path).write_text(to_yaml_text(robot))


def to_yaml_text(robot: Robot) -> str:
    """The YAML robot document of ``robot`` (see :func:`robot_to_dict`)."""
    return yaml.safe_dump(robot_to_dict(robot), sort_keys=False, default_flow_style=None)


def robot_to_dict(robot: Robot) -> dict:
    """The YAML robot document as plain data; the inverse of :func:`robot_from_dict`."""
    doc = {
        "name": robot.name,
        "joints": [
            {
                "name": name,
                "axis": [float(a) for a in robot.chain.axes[i]],
                "point": [float(p) for p in robot.chain.points[i]],
                "lower": float(robot.lower[i]),
                "upper": float(robot.upper[i]),
            }
            for i, name in enumerate(robot.joint_names)
        ],
        "marker": [float(m) for m in robot.chain.marker],
    }
    if robot.chain.oriented:
        from bodyschema.sensors import rotvec_to_quaternion

        doc["marker_orientation"] = [float(q) for q in rotvec_to_quaternion(robot.chain.marker_rotation)[0]]
    if np.any(robot.home != 0.0):
        doc["home"] = [float(h) for h in robot.home]
    return doc


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{where}: expected a number, got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise ValueError(f"{where}: value {value!r} is not finite")
    return out


MAX_ABS_LENGTH_M = 100.0  # beyond this a length is surely in the wrong unit (mm for m)
MAX_ABS_ANGLE_RAD = 4 * math.pi  # beyond this a limit is surely in degrees


def _vector(value, where: str, max_abs: float | None = None) -> list[float]:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise ValueError(f"{where}: expected a list of 3 numbers, got {value!r}")
    out = [_number(v, where) for v in value]
    if max_abs is not None and max(abs(v) for v in out) > max_abs:
        raise ValueError(f"{where}: {value!r} is beyond ±{max_abs:g} m; lengths are in metres")
    return out


def _angle(value, where: str) -> float:
    out = _number(value, where)
    if abs(out) > MAX_ABS_ANGLE_RAD:
        raise ValueError(f"{where}: {value!r} is beyond ±4π; angles are in radians")
    return out


def from_yaml(path: str | Path) -> Robot:
    """Read a robot from the YAML robot format; ``ValueError`` names file, joint and key."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ValueError(f"{path}: cannot read robot file ({exc.strerror})") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}, column {mark.column + 1}:" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ValueError(f"{path}:{where} not valid YAML ({problem})") from None
    return robot_from_dict(doc, str(path), default_name=path.stem)


def load_any(spec: str | Path, base_link: str | None = None, tip_link: str | None = None,
             marker=(0.0, 0.0, 0.0)) -> Robot:  # fmt: skip
    """A robot from a built-in name, a YAML robot file or (``.urdf``, with ``base_link`` and ``tip_link``)
    a URDF — what the command-line tools accept for ``--robot``; one-line errors that list the choices."""
    spec = str(spec)
    if spec in BUILTIN:
        return load(spec)
    path = Path(spec)
    if path.suffix.lower() == ".urdf":
        if not (base_link and tip_link):
            raise ValueError(f"{spec}: a URDF needs --base-link and --tip-link (and --marker, in the tip frame)")
        return from_urdf(path, base_link, tip_link, marker)
    if not path.exists():
        raise ValueError(f"{spec}: neither a built-in robot ({', '.join(sorted(BUILTIN))}) nor an existing "
                         "YAML or URDF file")  # fmt: skip
    return from_yaml(path)


def robot_from_dict(doc, source: str, default_name: str = "robot") -> Robot:
    """Validate and build a robot from the parsed YAML document ``doc``."""
    if not isinstance(doc, dict):
        raise ValueError(f"{source}: expected a mapping with keys 'joints' and 'marker'")
    for key in ("joints", "marker"):
        if key not in doc:
            raise ValueError(f"{source}: missing key '{key}'")
    joints = doc["joints"]
    if not isinstance(joints, list) or not joints:
        raise ValueError(f"{source}: 'joints' must be a non-empty list")
    names, axes, points, lower, upper = [], [], [], [], []
    for k, joint in enumerate(joints):
        label = f"joint {k + 1}"
        if isinstance(joint, dict) and isinstance(joint.get("name"), str):
            label = f"joint '{joint['name']}'"
        if not isinstance(joint, dict):
            raise ValueError(f"{source}: {label}: expected a mapping")
        for key in ("name", "axis", "point", "lower", "upper"):
            if key not in joint:
                raise ValueError(f"{source}: {label}: missing key '{key}'")
        if not isinstance(joint["name"], str) or not joint["name"]:
            raise ValueError(f"{source}: {label}: key 'name' must be a non-empty string")
        axis = _vector(joint["axis"], f"{source}: {label}: key 'axis'")
        if math.hypot(*axis) == 0.0:
            raise ValueError(f"{source}: {label}: key 'axis' has zero length")
        lo = _angle(joint["lower"], f"{source}: {label}: key 'lower'")
        hi = _angle(joint["upper"], f"{source}: {label}: key 'upper'")
        if lo > hi:
            raise ValueError(f"{source}: {label}: key 'lower' ({lo}) is greater than 'upper' ({hi})")
        names.append(joint["name"])
        axes.append(axis)
        points.append(_vector(joint["point"], f"{source}: {label}: key 'point'", MAX_ABS_LENGTH_M))
        lower.append(lo)
        upper.append(hi)
    if len(set(names)) != len(names):
        raise ValueError(f"{source}: joint names are not unique")
    marker = _vector(doc["marker"], f"{source}: key 'marker'", MAX_ABS_LENGTH_M)
    n = len(names)
    home = [0.0] * n
    if "home" in doc:
        home = doc["home"]
        if not isinstance(home, list) or len(home) != n:
            raise ValueError(f"{source}: key 'home' must be a list of {n} numbers")
        home = [_number(h, f"{source}: key 'home'") for h in home]
    name = doc.get("name", default_name)
    if not isinstance(name, str):
        raise ValueError(f"{source}: key 'name' must be a string")
    rotation = None
    if "marker_orientation" in doc:  # unit quaternion [w, x, y, z] of the marker frame at θ = 0
        from bodyschema.sensors import QUATERNION_TOLERANCE, quaternion_to_rotvec

        q = doc["marker_orientation"]
        where = f"{source}: key 'marker_orientation'"
        if not isinstance(q, list) or len(q) != 4:
            raise ValueError(f"{where}: expected a unit quaternion [w, x, y, z], got {q!r}")
        q = np.array([_number(v, where) for v in q])
        if abs(np.linalg.norm(q) - 1.0) > QUATERNION_TOLERANCE:
            raise ValueError(f"{where}: the quaternion has norm {np.linalg.norm(q):.6g}, not 1")
        rotation = quaternion_to_rotvec(q[None])[0]
    return Robot(name, Chain(axes, points, marker, rotation), tuple(names), lower, upper, home)


# --- initial error (docs/experiments.md) -------------------------------------------------------------------

PERTURB_MODES = ("uniform", "exact")


def _tilt(axis: np.ndarray, angle: float, rng: np.random.Generator) -> np.ndarray:
    """``axis`` (unit) tilted by ``angle`` radians towards a random perpendicular direction."""
    while True:
        d = rng.normal(size=3)
        d -= axis * (d @ axis)
        nrm = np.linalg.norm(d)
        if nrm > 1e-9:
            break
    return np.cos(angle) * axis + np.sin(angle) * d / nrm


def perturb(
    chain: Chain, rng: np.random.Generator, angle_rad: float, length_m: float, mode: str = "uniform"
) -> Chain:
    """A perturbed copy of ``chain``: the initial estimate of a learning run.

    ``uniform``: every axis tilted by an angle uniform in [0, angle_rad], every
    coordinate of every point and of the marker offset uniformly in ±length_m.
    ``exact``: every axis tilted by exactly ``angle_rad``, every coordinate offset
    by exactly ±length_m with random sign. The tilt direction is random.
    The result is canonicalised (unit axes, points nearest the origin).
    """
    if mode not in PERTURB_MODES:
        raise ValueError(f"unknown initial-error mode '{mode}'; choose one of {', '.join(PERTURB_MODES)}")
    if angle_rad < 0 or length_m < 0:
        raise ValueError(f"initial error must be non-negative, got angle {angle_rad} rad, length {length_m} m")
    unit = chain.axes / np.linalg.norm(chain.axes, axis=1, keepdims=True)
    n = chain.n_joints
    if mode == "uniform":
        angles = rng.uniform(0.0, angle_rad, size=n)
        offsets = rng.uniform(-length_m, length_m, size=(n + 1, 3))
    else:
        angles = np.full(n, angle_rad)
        offsets = length_m * rng.choice([-1.0, 1.0], size=(n + 1, 3))
    axes = np.array([_tilt(unit[i], angles[i], rng) for i in range(n)])
    return canonicalize(Chain(axes, chain.points + offsets[:n], chain.marker + offsets[n]))


def prior_variance(n_joints: int, angle_rad: float, length_m: float, mode: str) -> np.ndarray:
    """Diagonal prior covariance (6 n + 3,) that matches the initial-error box.

    A uniform error of half-width a has variance a²/3; an error of exactly ±a has
    variance a². An axis tilted by angle α moves by the chord 2 sin(α/2), spread
    over two perpendicular components.
    """
    chord = 2.0 * math.sin(min(angle_rad, math.pi) / 2.0)
    if mode == "uniform":
        axis_var, point_var = chord**2 / 3.0, length_m**2 / 3.0
    else:
        axis_var, point_var = chord**2 / 2.0, length_m**2
    per_joint = [axis_var] * 3 + [point_var] * 3
    # A floor keeps P positive definite when a setting asks for zero initial error.
    return np.maximum(np.array(per_joint * n_joints + [point_var] * 3), 1e-12)


def from_urdf(path, base_link: str, tip_link: str, marker=(0.0, 0.0, 0.0), name: str | None = None) -> Robot:
    """A robot from a URDF file: the joints from ``base_link`` to ``tip_link`` (see :mod:`bodyschema.urdf`)."""
    from bodyschema import urdf

    return urdf.from_urdf(path, base_link, tip_link, marker, name)


def to_urdf(robot: Robot, path) -> None:
    """Write ``robot`` as URDF (see :func:`bodyschema.urdf.to_urdf`)."""
    from bodyschema import urdf

    urdf.to_urdf(robot, path)
