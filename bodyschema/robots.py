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
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import yaml

from bodyschema.body.compliance import STANDARD_GRAVITY, Compliance, Mass
from bodyschema.body.kinematics import Chain, canonicalize, forward, matrix_to_rotvec, rotvec_to_matrix
from bodyschema.body.layout import chain_layout
from bodyschema.body.tree import BASE, Body, Marker, Mount
from bodyschema.camera import Camera
from bodyschema.motion import Motion
from bodyschema.sensors import POINT, Sensor
from bodyschema.servo import Servo

__all__ = ["Robot", "load", "from_yaml", "to_yaml", "robot_to_dict", "robot_from_dict", "perturb", "prior_variance", "BUILTIN",
           "PERTURB_MODES", "as_body", "with_compliance", "peak_moments", "compliance_sidecar_text",
           "with_compliance_sidecar"]

_DEG40 = math.radians(40.0)


@dataclass(frozen=True, eq=False)
class Robot:
    """A body model with the names and limits of its configuration's entries.

    Attributes
    ----------
    name : str
    chain : Chain or Body
        The body model: a serial :class:`Chain`, or a kinematic tree (:class:`~bodyschema.body.tree.Body`)
        with several markers, coupled joints and cameras on its links.
    joint_names : tuple of str, length n — the configuration's entries (a tree's actuated coordinates)
    lower, upper : array, shape (n,), radians
    home : array, shape (n,), radians
    camera : Camera or None
        The sensor's field of view; configurations whose marker it cannot see are never proposed.
    sensor : Sensor
        What is measured of the marker (default the 3-D point); a camera sensor's image bounds are a
        visibility rule too.
    servo : Servo or None
        ``head=servo``: the head coordinates it moves to centre marker ``servo_marker`` in the cameras
        before every observation (:mod:`bodyschema.servo`); selectors choose the other coordinates.
    masses : tuple of Mass — the links' masses at their centres of mass (a URDF's inertials), each on
        the link of a joint of the model; empty when unknown (compliance then uses unit masses)
    max_velocity : array (n,) or None — a URDF's velocity limits, rad/s (NaN where it gives none)
    motion : Motion or None — how it moves between configurations (:mod:`bodyschema.motion`): the
        robot time of each observation
    """

    name: str
    chain: Chain
    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    home: np.ndarray
    camera: Camera | None = None
    sensor: Sensor = POINT
    servo: Servo | None = None
    servo_marker: int = 0
    masses: tuple = ()
    max_velocity: np.ndarray | None = None
    motion: Motion | None = None

    def __post_init__(self) -> None:
        n = self.chain.n_actuated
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
        """Entries of a configuration (a tree's actuated coordinates)."""
        return self.chain.n_actuated

    @property
    def is_tree(self) -> bool:
        """Whether the model is a kinematic tree (several markers, couplings or cameras on the body)."""
        return not isinstance(self.chain, Chain)

    def with_chain(self, chain: Chain) -> Robot:
        """The same robot (names, limits) with another chain."""
        return replace(self, chain=chain)

    def with_camera(self, camera: Camera | None) -> Robot:
        """The same robot seen through ``camera`` (None: everything is visible)."""
        return replace(self, camera=camera)

    def with_sensor(self, sensor: Sensor) -> Robot:
        """The same robot measured by ``sensor``."""
        return replace(self, sensor=sensor)

    def with_servo(self, servo: Servo | None, marker: int = 0) -> Robot:
        """The same robot whose head servos on marker ``marker`` before every observation (None: it does not)."""
        return replace(self, servo=servo, servo_marker=marker)

    def servo_tree(self, chain):
        """The compiled tree (:class:`~bodyschema.sensors.tree.CompiledTree`) whose pixels the servo follows,
        as ``chain`` predicts them: build it once per model, call :meth:`complete` often."""
        from bodyschema.sensors.tree import CompiledTree

        return CompiledTree.for_sensor(chain, self.sensor)

    def complete(self, chain, theta: np.ndarray, tree=None) -> np.ndarray:
        """``theta`` (n,) or (m, n) with the head where the servo would take it as ``chain`` predicts (the
        learner's estimate, or in simulation the truth; ``tree``: :meth:`servo_tree` of it, reused);
        ``theta`` itself without a servo."""
        if self.servo is None:
            return theta
        return self.servo.run(self.servo_tree(chain) if tree is None else tree, theta, self.servo_marker)

    @property
    def free_joints(self) -> np.ndarray:
        """Indices of the coordinates a selector chooses: all but a servoing head's."""
        free = np.ones(self.n_joints, dtype=bool)
        if self.servo is not None:
            free[self.servo.joints] = False
        return np.flatnonzero(free)

    @property
    def view_limited(self) -> bool:
        """Whether some configurations are not seen (a camera cone, or a camera sensor's image)."""
        return self.camera is not None or self.sensor.view_limited

    def sees(self, chain: Chain, theta: np.ndarray) -> np.ndarray:
        """Whether a marker is seen at configurations ``theta`` (n,) or (m, n) as ``chain`` predicts it:
        inside the camera cone (if any) and seen by the sensor. Bool, shape () or (m,)."""
        if not self.is_tree:
            seen = self.sensor.sees(chain, theta)
            if self.camera is not None:
                seen = seen & self.camera.visible(forward(chain, theta))
            return seen
        return np.any(self.sees_markers(chain, theta), axis=-1)

    def sees_markers(self, chain, theta: np.ndarray) -> np.ndarray:
        """Whether each marker is seen at configurations ``theta``: bool (K,) or (m, K)."""
        seen = self.sensor.sees_markers(chain, theta)
        if self.camera is not None:
            seen = seen & self.camera.visible(chain.marker_points(theta))
        return seen

    def sample(self, rng: np.random.Generator, m: int | None = None) -> np.ndarray:
        """Configurations uniform in the joint box: shape (n,) or (m, n), radians."""
        size = (self.n_joints,) if m is None else (m, self.n_joints)
        return rng.uniform(self.lower, self.upper, size=size)

    def sample_completed(self, rng: np.random.Generator, chain, m: int | None = None) -> np.ndarray:
        """:meth:`sample`, and with a servoing head its coordinates where the servo takes them from home, as
        ``chain`` predicts (the same draws either way)."""
        q = self.sample(rng, m)
        if self.servo is None:
            return q
        q[..., self.servo.joints] = self.home[self.servo.joints]
        return self.complete(chain, q)

    def rank_configurations(self) -> np.ndarray:
        """Configurations (m, n) where the robot can observe, for an identifiable rank
        (:meth:`bodyschema.sensors.base.Sensor.identifiable_rank` keeps those its sensor sees): seeded
        draws of the joint box (the same every call), a servoing head where the servo takes it as the
        robot's chain predicts; 20 × the fewest a rank needs (3 r / marker_dim + 3, r = the chain's reduced size)."""
        need = 3 * self.chain.layout.reduced_size // self.sensor.marker_dim + 3
        return self.sample_completed(np.random.default_rng(0), self.chain, 20 * need)

    def embed(self, free_values: np.ndarray) -> np.ndarray:
        """A configuration (n,) from the selector's coordinates (:attr:`free_joints`), the head at home."""
        q = np.array(self.home, dtype=float, copy=True)
        q[self.free_joints] = free_values
        return q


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

# Two 7-joint arms on a 3-joint torso, our own geometry (docs/body.md): arm12's torso, each arm
# arm12's shoulder-to-wrist chain mirrored about the sagittal plane, a marker on each hand.
_TORSO_ROWS = _ARM12_ROWS[:3]


def _arm_rows(side: str, y: float) -> list[tuple[str, tuple, tuple]]:
    s = 1.0 if y > 0 else -1.0
    return [
        (f"{side}_shoulder_flexion", (0, 1, 0), (0, y, 0.40)),
        (f"{side}_shoulder_abduction", (1, 0, 0), (0, y, 0.40)),
        (f"{side}_humeral_rotation", (0, 0, 1), (0, y, 0.40)),
        (f"{side}_elbow", (0, 1, 0), (0, y, 0.10)),
        (f"{side}_forearm_rotation", (1, 0, 0), (0, y, 0.10)),
        (f"{side}_wrist_flexion", (0, 0, 1), (0.25, y, 0.10)),
        (f"{side}_wrist_deviation", (0, s, 0), (0.25, y, 0.10)),
    ]


def _dual_arm() -> Robot:
    rows = _TORSO_ROWS + _arm_rows("right", -0.20) + _arm_rows("left", 0.20)
    parents = (BASE, 0, 1) + (2, 3, 4, 5, 6, 7, 8) + (2, 10, 11, 12, 13, 14, 15)
    markers = (Marker("right_hand", 9, (0.35, -0.20, 0.15)), Marker("left_hand", 16, (0.35, 0.20, 0.15)))
    body = Body(tuple(r[0] for r in rows), parents, [r[1] for r in rows], [r[2] for r in rows], markers)
    n = len(rows)
    return Robot("dual_arm", body, body.actuated, np.full(n, -_DEG40), np.full(n, _DEG40), np.zeros(n))


# Baltazar's binocular head, our own geometry (the paper gives none; docs/body.md): neck pan and tilt
# above the shoulder, one vergence joint per eye, each eye's camera on its own joint 7 cm apart, looking
# at the hand's home position as the baltazar_stereo preset's cameras do.
_HEAD_ROWS = [
    ("neck_pan", (0, 0, 1), (0.05, 0.0, 0.25)),
    ("neck_tilt", (0, 1, 0), (0.05, 0.0, 0.30)),
    ("left_eye", (0, 0, 1), (0.05, 0.035, 0.35)),
    ("right_eye", (0, 0, 1), (0.05, -0.035, 0.35)),
]
_HEAD_LIMITS_DEG = (60.0, 45.0, 30.0, 30.0)


def _eye(name: str, joint: int, position: tuple) -> Mount:
    from bodyschema.sensors import look_at

    R, _ = look_at(position, _BALTAZAR_MARKER)  # rows: the camera's axes in the base frame
    return Mount(name, joint, matrix_to_rotvec(R.T), position)


def _baltazar_humanoid() -> Robot:
    rows = _BALTAZAR_ROWS + _HEAD_ROWS
    parents = (BASE, 0, 1, 2, 3, 4) + (BASE, 6, 7, 7)
    mounts = (_eye("left_eye", 8, _HEAD_ROWS[2][2]), _eye("right_eye", 9, _HEAD_ROWS[3][2]))
    body = Body(tuple(r[0] for r in rows), parents, [r[1] for r in rows], [r[2] for r in rows],
                (Marker("hand", 5, _BALTAZAR_MARKER),), mounts)  # fmt: skip
    limits = np.r_[np.full(6, _DEG40), np.radians(_HEAD_LIMITS_DEG)]
    return Robot("baltazar_humanoid", body, body.actuated, -limits, limits, np.zeros(10))


BUILTIN = {
    "baltazar": lambda: _builtin("baltazar", _BALTAZAR_ROWS, _BALTAZAR_MARKER),
    # The real-robot setting: joints 5-6 held at 0 leave the marker fixed to joint 4.
    "baltazar4": lambda: _builtin("baltazar4", _BALTAZAR_ROWS[:4], _BALTAZAR_MARKER),
    "arm12": lambda: _builtin("arm12", _ARM12_ROWS, _ARM12_MARKER),
    "dual_arm": _dual_arm,
    "baltazar_humanoid": _baltazar_humanoid,
    # iCub's upper body from its URDF (torso 3, neck 3, two 7-joint arms, a stereo pair on the head),
    # written by scripts/make_icub_upper.py; docs/body.md.
    "icub_upper": lambda: from_yaml(Path(__file__).parent / "data" / "icub_upper.yaml"),
}


def load(name: str) -> Robot:
    """A built-in robot by name (one of :data:`BUILTIN`: ``baltazar``, ``arm12``, ``icub_upper``, …)."""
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


def _quaternion(rotvec) -> list[float]:
    from bodyschema.sensors import rotvec_to_quaternion

    return [float(q) for q in rotvec_to_quaternion(np.asarray(rotvec, dtype=float))[0]]


def _tree_to_dict(robot: Robot) -> dict:
    """A tree's YAML document (docs/body.md): joints with parents (and couplings), markers, cameras."""
    body: Body = robot.chain
    limits = dict(zip(robot.joint_names, zip(robot.lower, robot.upper)))
    joints = []
    for j, name in enumerate(body.joint_names):
        entry = {"name": name, "parent": None if body.parents[j] == BASE else body.joint_names[body.parents[j]],
                 "axis": [float(a) for a in body.axes[j]], "point": [float(p) for p in body.points[j]]}  # fmt: skip
        row = body.coupling[j]
        own = name in limits and row[robot.joint_names.index(name)] == 1.0 and np.count_nonzero(row) == 1
        if own and body.coupling_offset[j] == 0.0:
            entry["lower"], entry["upper"] = (float(v) for v in limits[name])
        else:
            entry["coupling"] = {robot.joint_names[k]: float(row[k]) for k in np.flatnonzero(row)}
            entry["offset"] = float(body.coupling_offset[j])
        joints.append(entry)
    own_joints = {e["name"] for e in joints if "lower" in e}
    doc = {"name": robot.name, "joints": joints}
    extra = [{"name": n, "lower": float(lo), "upper": float(hi)}
             for n, lo, hi in zip(robot.joint_names, robot.lower, robot.upper) if n not in own_joints]  # fmt: skip
    if extra:
        doc["coordinates"] = extra
    doc["markers"] = []
    for m in body.markers:
        entry = {"name": m.name, "joint": None if m.joint == BASE else body.joint_names[m.joint],
                 "position": [float(v) for v in m.position]}  # fmt: skip
        if m.oriented:
            entry["orientation"] = _quaternion(m.rotation)
        doc["markers"].append(entry)
    if body.mounts:
        doc["cameras"] = [{"name": c.name, "joint": None if c.joint == BASE else body.joint_names[c.joint],
                           "position": [float(v) for v in c.translation], "orientation": _quaternion(c.rotation)}
                          for c in body.mounts]  # fmt: skip
    if body.fixed:
        doc["known"] = list(body.fixed)
    if np.any(robot.home != 0.0):
        doc["home"] = [float(h) for h in robot.home]
    if body.compliance is not None:
        doc["compliance"] = _compliance_to_dict(body)
    return doc


#: what model.yaml says its compliance numbers mean (docs/compliance.md)
COMPLIANCE_MEANING = (
    "joints: each joint's sag in rad per N·m of gravity torque about its axis (the torque from the masses "
    "beyond it, kg, with gravity in m/s²; unit masses: per kg·m of load); lateral: its turns about the two "
    "axes perpendicular to it, rad per N·m of moment; gravity: g0 in the model's frame, m/s², turned by tilt "
    "(rad, about x then y); torque_reference: the geometry the torques are computed from"
)


def _compliance_to_dict(body: Body) -> dict:
    c = body.compliance

    def joint(k: int):
        return None if k == BASE else body.joint_names[k]

    return {"meaning": COMPLIANCE_MEANING,
            "joints": {n: float(v) for n, v in zip(c.joints, c.joint_coeffs)},
            "lateral": {n: [float(a) for a in v] for n, v in zip(c.lateral, c.lateral_coeffs)},
            "gravity": [float(g) for g in c.gravity], "tilt": [float(t) for t in c.tilt],
            "learn_gravity": bool(c.learn_gravity), "unit_masses": bool(c.unit),
            "masses": [{"joint": joint(m.joint), "position": list(m.position), "kg": m.kg} for m in c.masses],
            "torque_reference": [{"joint": n, "axis": [float(a) for a in ax], "point": [float(p) for p in pt]}
                                 for n, ax, pt in zip(body.joint_names, c.ref_axes, c.ref_points)]}  # fmt: skip


def compliance_sidecar_text(robot: Robot) -> str:
    """The sidecar YAML of a bending robot's URDF (a URDF has no field for compliance): the ``compliance``
    section of its robot file, with the joint names it refers to."""
    body = robot.chain
    doc = {"robot": robot.name, "joint_names": list(body.joint_names), "compliance": _compliance_to_dict(body)}
    return yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)


def with_compliance_sidecar(robot: Robot, path: str | Path) -> Robot:
    """``robot`` bending as the sidecar YAML at ``path`` says (:func:`compliance_sidecar_text`); its joint
    names must be the robot's (a one-line error otherwise)."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ValueError(f"{path}: cannot read compliance file ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(doc, dict) or "compliance" not in doc:
        raise ValueError(f"{path}: expected a mapping with key 'compliance' (a model.compliance.yaml)")
    body = as_body(robot).chain
    names = list(body.joint_names)
    if doc.get("joint_names", names) != names:
        raise ValueError(f"{path}: key 'joint_names' {doc.get('joint_names')} is not robot '{robot.name}''s joints {names}")
    compliance = _compliance_from_dict(doc["compliance"], names, f"{path}: compliance")
    return robot.with_chain(body._replace(compliance=compliance))


def _compliance_from_dict(doc, names: list[str], label: str) -> Compliance:
    """The compliance section of a tree's YAML document; errors name the file and the key."""
    if not isinstance(doc, dict):
        raise ValueError(f"{label}: expected a mapping (joints, lateral, gravity, masses, ...)")
    unknown = sorted(set(doc) - {"meaning", "joints", "lateral", "gravity", "tilt", "learn_gravity", "unit_masses",
                                 "masses", "torque_reference"})  # fmt: skip
    if unknown:
        raise ValueError(f"{label}: unknown key '{unknown[0]}'")

    def named(key: str) -> dict:
        value = doc.get(key) or {}
        if not isinstance(value, dict):
            raise ValueError(f"{label}: key '{key}' must map joint names to coefficients")
        for name in value:
            if name not in names:
                raise ValueError(f"{label}: key '{key}': '{name}' is not a joint; joints: {', '.join(names)}")
        return value

    joints, lateral = named("joints"), named("lateral")
    masses = []
    for k, m in enumerate(doc.get("masses") or []):
        where = f"{label}: mass {k + 1}"
        if not isinstance(m, dict) or m.get("joint") not in [None, *names]:
            raise ValueError(f"{where}: expected a mapping with 'joint' (a joint name or null), 'position', 'kg'")
        masses.append(Mass(BASE if m["joint"] is None else names.index(m["joint"]),
                           tuple(_vector(m.get("position"), f"{where}: key 'position'", MAX_ABS_LENGTH_M)),
                           _number(m.get("kg"), f"{where}: key 'kg'")))  # fmt: skip
    reference = doc.get("torque_reference")
    ref_axes = ref_points = None
    if reference is not None:
        if not isinstance(reference, list) or [r.get("joint") if isinstance(r, dict) else None
                                                for r in reference] != names:  # fmt: skip
            raise ValueError(f"{label}: key 'torque_reference' must list every joint in order, with 'axis' and 'point'")
        ref_axes = [_vector(r.get("axis"), f"{label}: torque_reference '{r['joint']}': key 'axis'") for r in reference]
        ref_points = [_vector(r.get("point"), f"{label}: torque_reference '{r['joint']}': key 'point'",
                              MAX_ABS_LENGTH_M) for r in reference]  # fmt: skip
    gravity = _vector(doc.get("gravity", [0.0, 0.0, -STANDARD_GRAVITY]), f"{label}: key 'gravity'")
    tilt = doc.get("tilt", [0.0, 0.0])
    if not isinstance(tilt, list) or len(tilt) != 2:
        raise ValueError(f"{label}: key 'tilt' must be two angles in radians, got {tilt!r}")
    for name, value in lateral.items():
        if not isinstance(value, list) or len(value) != 2:
            raise ValueError(f"{label}: key 'lateral': '{name}' must be two coefficients [κ_u, κ_v], got {value!r}")
    return Compliance(tuple(joints), tuple(lateral), tuple(masses), ref_axes, ref_points, gravity,
                      bool(doc.get("learn_gravity", False)),
                      [_number(v, f"{label}: key 'joints': '{n}'") for n, v in joints.items()],
                      [[_number(a, f"{label}: key 'lateral': '{n}'") for a in v] for n, v in lateral.items()],
                      [_angle(t, f"{label}: key 'tilt'") for t in tilt], bool(doc.get("unit_masses", False)))  # fmt: skip


def robot_to_dict(robot: Robot) -> dict:
    """The YAML robot document as plain data; the inverse of :func:`robot_from_dict`."""
    if robot.is_tree:
        return _tree_to_dict(robot)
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
        doc["marker_orientation"] = _quaternion(robot.chain.marker_rotation)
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


def _rotation_of(value, where: str) -> np.ndarray:
    """The rotation vector of a unit quaternion [w, x, y, z] in a robot file."""
    from bodyschema.sensors import QUATERNION_TOLERANCE, quaternion_to_rotvec

    if not isinstance(value, list) or len(value) != 4:
        raise ValueError(f"{where}: expected a unit quaternion [w, x, y, z], got {value!r}")
    q = np.array([_number(v, where) for v in value])
    if abs(np.linalg.norm(q) - 1.0) > QUATERNION_TOLERANCE:
        raise ValueError(f"{where}: the quaternion has norm {np.linalg.norm(q):.6g}, not 1")
    return quaternion_to_rotvec(q[None])[0]


def _tree_from_dict(doc: dict, source: str, default_name: str) -> Robot:
    """A tree from its YAML document (see :func:`_tree_to_dict`); errors name the file, the entry and the key."""
    joints = doc.get("joints")
    if not isinstance(joints, list) or not joints:
        raise ValueError(f"{source}: 'joints' must be a non-empty list")
    names = []
    for k, joint in enumerate(joints):
        if not isinstance(joint, dict) or not isinstance(joint.get("name"), str) or not joint["name"]:
            raise ValueError(f"{source}: joint {k + 1}: expected a mapping with a non-empty string 'name'")
        names.append(joint["name"])
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise ValueError(f"{source}: joint name '{dup}' is used twice")
    index = {n: k for k, n in enumerate(names)}

    def joint_ref(value, where: str, before: int | None = None) -> int:
        if value is None:
            return BASE
        if value not in index or (before is not None and index[value] >= before):
            whose = "a joint listed before it" if before is not None else "a joint of the robot"
            raise ValueError(f"{where}: '{value}' is not {whose}; joints: {', '.join(names)}")
        return index[value]

    parents, axes, points, own, coupled = [], [], [], [], {}
    limits: dict[str, tuple[float, float]] = {}
    for k, joint in enumerate(joints):
        label = f"{source}: joint '{joint['name']}'"
        for key in ("axis", "point"):
            if key not in joint:
                raise ValueError(f"{label}: missing key '{key}'")
        unknown = sorted(set(joint) - {"name", "parent", "axis", "point", "lower", "upper", "coupling", "offset"})
        if unknown:
            raise ValueError(f"{label}: unknown key '{unknown[0]}'")
        parents.append(joint_ref(joint.get("parent"), f"{label}: key 'parent'", before=k))
        axis = _vector(joint["axis"], f"{label}: key 'axis'")
        if math.hypot(*axis) == 0.0:
            raise ValueError(f"{label}: key 'axis' has zero length")
        axes.append(axis)
        points.append(_vector(joint["point"], f"{label}: key 'point'", MAX_ABS_LENGTH_M))
        if "coupling" in joint:
            rule = joint["coupling"]
            if not isinstance(rule, dict) or not rule:
                raise ValueError(f"{label}: key 'coupling' must map coordinates to gains, e.g. {{q2: -1.0}}")
            coupled[joint["name"]] = ({str(c): _number(g, f"{label}: key 'coupling'") for c, g in rule.items()},
                                      _number(joint.get("offset", 0.0), f"{label}: key 'offset'"))  # fmt: skip
            continue
        for key in ("lower", "upper"):
            if key not in joint:
                raise ValueError(f"{label}: missing key '{key}' (or a 'coupling' to other coordinates)")
        lo, hi = _angle(joint["lower"], f"{label}: key 'lower'"), _angle(joint["upper"], f"{label}: key 'upper'")
        if lo > hi:
            raise ValueError(f"{label}: key 'lower' ({lo}) is greater than 'upper' ({hi})")
        own.append(joint["name"])
        limits[joint["name"]] = (lo, hi)
    for k, extra in enumerate(doc.get("coordinates") or []):
        label = f"{source}: coordinate {k + 1}"
        if not isinstance(extra, dict) or not isinstance(extra.get("name"), str):
            raise ValueError(f"{label}: expected a mapping with 'name', 'lower' and 'upper'")
        lo, hi = _angle(extra.get("lower"), f"{label}: key 'lower'"), _angle(extra.get("upper"), f"{label}: key 'upper'")
        limits[extra["name"]] = (lo, hi)
    actuated = own + [n for n in limits if n not in own]
    C = np.zeros((len(names), len(actuated)))
    offset = np.zeros(len(names))
    for j, name in enumerate(names):
        if name in coupled:
            gains, offset[j] = coupled[name]
            for coordinate, gain in gains.items():
                if coordinate not in actuated:
                    raise ValueError(f"{source}: joint '{name}': key 'coupling' names '{coordinate}', which is no "
                                     f"actuated joint or coordinate; they are {', '.join(actuated)}")  # fmt: skip
                C[j, actuated.index(coordinate)] = gain
        else:
            C[j, actuated.index(name)] = 1.0

    def frames(key: str, required: bool) -> list:
        entries = doc.get(key)
        if entries is None and not required:
            return []
        if not isinstance(entries, list) or not entries:
            raise ValueError(f"{source}: '{key}' must be a non-empty list")
        out = []
        for k, entry in enumerate(entries):
            if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
                raise ValueError(f"{source}: {key} {k + 1}: expected a mapping with a string 'name'")
            label = f"{source}: {key[:-1]} '{entry['name']}'"
            if "position" not in entry:
                raise ValueError(f"{label}: missing key 'position'")
            joint = joint_ref(entry.get("joint"), f"{label}: key 'joint'")
            position = _vector(entry["position"], f"{label}: key 'position'", MAX_ABS_LENGTH_M)
            rotation = _rotation_of(entry["orientation"], f"{label}: key 'orientation'") if "orientation" in entry                 else None  # fmt: skip
            if key == "cameras" and rotation is None:
                raise ValueError(f"{label}: missing key 'orientation' (the camera frame, a quaternion [w, x, y, z])")
            out.append((entry["name"], joint, position, rotation))
        return out

    markers = tuple(Marker(*m) for m in frames("markers", True))
    mounts = tuple(Mount(n, j, r, t) for n, j, t, r in frames("cameras", False))
    name = doc.get("name", default_name)
    if not isinstance(name, str):
        raise ValueError(f"{source}: key 'name' must be a string")
    try:
        compliance = None if doc.get("compliance") is None else \
            _compliance_from_dict(doc["compliance"], names, f"{source}: compliance")  # fmt: skip
        body = Body(tuple(names), tuple(parents), axes, points, markers, mounts, C, offset, tuple(actuated),
                    tuple(doc.get("known") or ()), compliance)  # fmt: skip
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from None
    home = np.zeros(len(actuated))
    if "home" in doc:
        if not isinstance(doc["home"], list) or len(doc["home"]) != len(actuated):
            raise ValueError(f"{source}: key 'home' must be a list of {len(actuated)} numbers")
        home = np.array([_number(h, f"{source}: key 'home'") for h in doc["home"]])
    lower = [limits[n][0] for n in actuated]
    upper = [limits[n][1] for n in actuated]
    return Robot(name, body, tuple(actuated), lower, upper, home)


def robot_from_dict(doc, source: str, default_name: str = "robot") -> Robot:
    """Validate and build a robot from the parsed YAML document ``doc`` (a chain, or with ``markers`` a tree)."""
    if isinstance(doc, dict) and "markers" in doc:
        return _tree_from_dict(doc, source, default_name)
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
        rotation = _rotation_of(doc["marker_orientation"], f"{source}: key 'marker_orientation'")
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
    if not isinstance(chain, Chain):
        return perturb_body(chain, rng, angle_rad, length_m, mode)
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


def perturb_body(body: Body, rng: np.random.Generator, angle_rad: float, length_m: float, mode: str = "uniform",
                 error_of=None) -> Body:  # fmt: skip
    """:func:`perturb` of a tree: every free joint's axis tilted and point offset, every free marker
    offset, as for a chain, and every free camera mount turned by an angle (uniform in [0, angle] or
    exactly it) about a random axis and moved like a point. ``error_of(block name)`` → (angle_rad,
    length_m) gives a block its own error box (None: ``angle_rad`` and ``length_m`` everywhere). Fixed
    (known) blocks stay. Canonicalised."""
    if angle_rad < 0 or length_m < 0:
        raise ValueError(f"initial error must be non-negative, got angle {angle_rad} rad, length {length_m} m")
    layout = body.layout
    error_of = error_of or (lambda name: (angle_rad, length_m))

    def angle(limit: float) -> float:
        return float(rng.uniform(0.0, limit)) if mode == "uniform" else limit

    def offset(limit: float) -> np.ndarray:
        if mode == "uniform":
            return rng.uniform(-limit, limit, size=3)
        return limit * rng.choice([-1.0, 1.0], size=3)

    unit = body.axes / np.linalg.norm(body.axes, axis=1, keepdims=True)
    axes, points = unit.copy(), body.points.copy()
    for j, name in enumerate(body.joint_names):
        if not layout.block(name).fixed:
            a, length = error_of(name)
            axes[j] = _tilt(unit[j], angle(a), rng)
            points[j] = points[j] + offset(length)
    markers = []
    for m in body.markers:
        position = m.position if layout.block(m.name).fixed else m.position + offset(error_of(m.name)[1])
        markers.append(Marker(m.name, m.joint, position, m.rotation))
    mounts = []
    for c in body.mounts:
        name = f"{c.name}.mount"
        if layout.block(name).fixed:
            mounts.append(c)
            continue
        a, length = error_of(name)
        turn = rotvec_to_matrix(_tilt(np.array([0.0, 0.0, 1.0]), math.pi / 2, rng) * angle(a))
        mounts.append(Mount(c.name, c.joint, matrix_to_rotvec(turn @ rotvec_to_matrix(c.rotation)),
                            c.translation + offset(length)))  # fmt: skip
    return body._replace(axes=axes, points=points, markers=tuple(markers), mounts=tuple(mounts)).canonical()


def mount_variances(angle_rad: float, length_m: float, mode: str) -> np.ndarray:
    """Variance (6,) of a mount's rotation vector and translation under :func:`perturb_body`'s error: a
    turn by an angle uniform in [0, a] (E θ² = a²/3) about a random axis puts a²/9 on each component
    (exactly a: a²/3), the translation as a point (:func:`box_variances`)."""
    rotation = angle_rad**2 / 9.0 if mode == "uniform" else angle_rad**2 / 3.0
    return np.r_[np.full(3, rotation), np.full(3, box_variances(angle_rad, length_m, mode)[1])]


def box_variances(angle_rad: float, length_m: float, mode: str) -> tuple[float, float]:
    """(axis component variance, length variance m²) that match the initial-error box.

    A uniform error of half-width a has variance a²/3; an error of exactly ±a has
    variance a². An axis tilted by angle α moves by the chord 2 sin(α/2), spread
    over two perpendicular components.
    """
    chord = 2.0 * math.sin(min(angle_rad, math.pi) / 2.0)
    if mode == "uniform":
        return chord**2 / 3.0, length_m**2 / 3.0
    return chord**2 / 2.0, length_m**2


def prior_variance(n_joints: int, angle_rad: float, length_m: float, mode: str) -> np.ndarray:
    """Diagonal prior covariance (p,) of an ``n_joints`` chain's layout that matches the initial-error
    box (:func:`box_variances`): axis components, axis points and the marker."""
    axis_var, point_var = box_variances(angle_rad, length_m, mode)
    return chain_layout(n_joints).prior_variance({"twist": (axis_var, point_var), "marker": point_var})


# --- compliance: a body that bends under gravity (docs/compliance.md) ---------------------------

#: configurations (seeded, not a run's streams) over which a joint's largest gravity moment is found
PEAK_SAMPLES = 2000

#: a moment below this (N·m) counts as none: the joint carries no gravity load (a vertical axis)
NO_MOMENT = 1e-9


def as_body(robot: Robot) -> Robot:
    """The robot with its model as a tree (:class:`Body`): a serial chain becomes the one-branch tree of
    the same joints and its marker (``marker``); a tree is returned as it is."""
    chain = robot.chain
    if not isinstance(chain, Chain):
        return robot
    body = Body.serial(chain.axes, chain.points, chain.marker, chain.marker_rotation, robot.joint_names)
    return robot.with_chain(body)


def with_compliance(robot: Robot, compliance: Compliance | None) -> Robot:
    """The robot whose model bends by ``compliance`` (None: rigid)."""
    body = as_body(robot).chain if compliance is not None else robot.chain
    if isinstance(body, Chain):
        return robot
    return robot.with_chain(body._replace(compliance=compliance))


def peak_moments(robot: Robot, samples: int = PEAK_SAMPLES) -> np.ndarray:
    """The largest |gravity moment| (n, 3) of every joint over configurations drawn in the joint box
    (seeded): about its axis and its two lateral axes, N·m with the model's masses."""
    body = robot.chain
    thetas = body.joint_angles(robot.sample(np.random.default_rng(0), samples))
    return np.abs(body.compliance.torques(body, thetas)).max(axis=0)
