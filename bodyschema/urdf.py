"""URDF import and export of robots, through ROS's reference Python parser (``urdf_parser_py``).

Import walks the joints from ``base_link`` to ``tip_link`` at the zero configuration:
each joint's origin transform is composed in the ``base_link`` frame, fixed joints
only move the frame, and a revolute or continuous joint becomes a twist whose axis
is its URDF axis rotated into the base frame and whose point is its frame origin.
The marker is given in the ``tip_link`` frame.

Export writes one revolute joint per axis with frames aligned to the base frame at
θ = 0 (origin = the axis point relative to the previous one) and the marker as a
fixed tip link, so importing the export reproduces the forward kinematics exactly.

``urdf_parser_py`` rejects some files over visual details (a ``<texture>`` without a
file, unknown material attributes); geometry-only elements (visual, collision,
material, gazebo, transmission) are dropped before parsing, since kinematics never
needs them.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np
from lxml import etree

from bodyschema import robots
from bodyschema.body.compliance import Mass
from bodyschema.body.kinematics import Chain, matrix_to_rotvec, rotvec_to_matrix
from bodyschema.body.tree import BASE, Body, Marker, mount_from_matrix
from bodyschema.robots import Robot

__all__ = ["from_urdf", "body_from_urdf", "load_any", "UrdfBody", "to_urdf", "to_urdf_text", "calibrated_urdf_text", "MARKER_LINK",
           "MEASUREMENT_LINK"]

#: the link :func:`calibrated_urdf_text` adds for the marker (a fixed child of the tip link)
MARKER_LINK = "bodyschema_marker"
#: ... and for the measurement frame (a fixed child of the base link), when it is not the base frame
MEASUREMENT_LINK = "bodyschema_measurement_frame"

_GEOMETRY_ONLY = ("visual", "collision", "material", "gazebo", "transmission")
_SUPPORTED = ("revolute", "continuous", "fixed")


def _parse(path: Path):
    from urdf_parser_py import urdf as urdf_model
    from urdf_parser_py.xml_reflection import core as xml_core

    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ValueError(f"{path}: cannot read URDF file ({exc.strerror})") from None
    try:
        root = etree.fromstring(data)
    except etree.XMLSyntaxError as exc:
        raise ValueError(f"{path}: not valid XML ({exc})") from None
    for tag in _GEOMETRY_ONLY:
        for element in list(root.iter(tag)):
            element.getparent().remove(element)
    quiet, xml_core.on_error = xml_core.on_error, lambda message: None  # unknown attributes are harmless here
    try:
        return urdf_model.URDF.from_xml_string(etree.tostring(root))
    except Exception as exc:  # urdf_parser_py raises ParseError and plain exceptions alike
        raise ValueError(f"{path}: not a valid URDF ({str(exc).splitlines()[0]})") from None
    finally:
        xml_core.on_error = quiet


def _rotation_rpy(rpy) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])  # fmt: skip


def _rpy(R: np.ndarray) -> list[float]:
    """URDF roll, pitch, yaw of a rotation matrix (fixed axes: R = Rz(yaw) Ry(pitch) Rx(roll))."""
    from scipy.spatial.transform import Rotation

    return [float(a) for a in Rotation.from_matrix(np.array(R, dtype=float)).as_euler("xyz")]


def _origin(joint) -> np.ndarray:
    T = np.eye(4)
    if joint.origin is not None:  # the parser fills a missing xyz or rpy with zeros
        T[:3, :3] = _rotation_rpy(joint.origin.rpy)
        T[:3, 3] = joint.origin.xyz
    return T


def _limits(joint, path: Path) -> tuple[float, float]:
    """(lower, upper) radians of a moving URDF joint: its <limit>, ±π for a continuous joint or one without
    (a revolute joint without <limit> is warned about)."""
    if joint.type == "revolute" and joint.limit is None:
        print(f"warning: {path}: revolute joint '{joint.name}' has no <limit>; its range is taken as ±π",
              file=sys.stderr)  # fmt: skip
    if joint.type == "continuous" or joint.limit is None:
        return -math.pi, math.pi
    return float(joint.limit.lower or 0.0), float(joint.limit.upper or 0.0)


def _path(model, base_link: str, tip_link: str, path: Path) -> list:
    """The URDF joints from ``base_link`` down to ``tip_link``, in order."""
    joint_to = {joint.child: joint for joint in model.joints}
    chain_joints = []
    link = tip_link
    while link != base_link:
        if link not in joint_to:
            raise ValueError(f"{path}: tip_link '{tip_link}' is not below base_link '{base_link}'")
        joint = joint_to[link]
        chain_joints.append(joint)
        link = joint.parent
    return chain_joints[::-1]


def from_urdf(path: str | Path, base_link: str, tip_link: str, marker=(0.0, 0.0, 0.0), name: str | None = None) -> Robot:
    """The chain of joints from ``base_link`` to ``tip_link`` of a URDF file, as a Robot.

    Parameters
    ----------
    path : URDF file
    base_link : link whose frame is the measurement frame
    tip_link : link that carries the marker
    marker : array (3,), metres — the marker in the ``tip_link`` frame
    name : robot name (default: the URDF's)

    Limits come from the URDF (continuous joints: ±π). Prismatic, floating or planar
    joints in the chain, a missing link, or a tip not below the base raise ``ValueError``.
    """
    path = Path(path)
    model = _parse(path)
    links = {link.name for link in model.links}
    for joint in model.joints:
        for role in ("parent", "child"):
            if getattr(joint, role) not in links:
                raise ValueError(f"{path}: joint '{joint.name}' names {role} link '{getattr(joint, role)}', which "
                                 f"robot '{model.name}' does not define")  # fmt: skip
    for key, link in (("base_link", base_link), ("tip_link", tip_link)):
        if link not in links:
            raise ValueError(f"{path}: {key} '{link}' is not a link of robot '{model.name}'; its links: "
                             f"{', '.join(sorted(links))}")  # fmt: skip
    chain_joints = _path(model, base_link, tip_link, path)
    marker = np.asarray(marker, dtype=float)
    if marker.shape != (3,) or not np.all(np.isfinite(marker)):
        raise ValueError(f"{path}: marker must be 3 finite numbers in the '{tip_link}' frame, got {marker.tolist()}")

    T = np.eye(4)
    axes, points, names, lower, upper, velocity = [], [], [], [], [], []
    for joint in chain_joints:
        if joint.type not in _SUPPORTED:
            raise ValueError(f"{path}: joint '{joint.name}' is {joint.type}; only revolute, continuous and fixed "
                             "joints can be learned")  # fmt: skip
        T = T @ _origin(joint)
        if joint.type == "fixed":
            continue
        axis = np.asarray(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0), dtype=float)
        if np.linalg.norm(axis) == 0.0:
            raise ValueError(f"{path}: joint '{joint.name}' has a zero-length axis")
        axes.append(T[:3, :3] @ (axis / np.linalg.norm(axis)))
        points.append(T[:3, 3].copy())
        names.append(joint.name)
        lo, hi = _limits(joint, path)
        lower.append(lo)
        upper.append(hi)
        velocity.append(joint.limit.velocity if joint.limit is not None and (joint.limit.velocity or 0) > 0 else np.nan)
    if not names:
        raise ValueError(f"{path}: no revolute or continuous joint between '{base_link}' and '{tip_link}'")
    p0 = T[:3, :3] @ marker + T[:3, 3]
    home = np.clip(0.0, lower, upper)
    return Robot(name or model.name, Chain(axes, points, p0), tuple(names), lower, upper, home,
                 masses=link_masses(model, base_link, names), max_velocity=np.array(velocity, dtype=float))  # fmt: skip


def link_masses(model, base_link: str, joint_names) -> tuple[Mass, ...]:
    """The URDF's link masses below ``base_link`` as lumped masses at their centres of mass (base frame at
    q = 0), each on the link of its nearest moving ancestor among ``joint_names`` (a link below none of
    them loads no joint and is left out; joints off the body count as rigid at 0)."""
    index = {name: k for k, name in enumerate(joint_names)}
    by_link = {link.name: link for link in model.links}
    children: dict[str, list] = {}
    for joint in model.joints:
        children.setdefault(joint.parent, []).append(joint)
    out, stack = [], [(base_link, np.eye(4), BASE)]
    while stack:
        link, T, moving = stack.pop()
        inertial = by_link[link].inertial
        if moving != BASE and inertial is not None and inertial.mass:
            out.append(Mass(moving, tuple(map(float, (T @ _origin(inertial))[:3, 3])), float(inertial.mass)))
        for joint in children.get(link, ()):
            stack.append((joint.child, T @ _origin(joint), index.get(joint.name, moving)))
    return tuple(sorted(out, key=lambda m: (m.joint, m.position)))


class UrdfBody(NamedTuple):
    """What :func:`body_from_urdf` reads: the tree, each actuated coordinate's limits (k,) radians, and the
    links' masses (:func:`link_masses`)."""

    body: Body
    lower: np.ndarray
    upper: np.ndarray
    masses: tuple = ()


def _frame(spec, where: str) -> np.ndarray:
    """4 × 4 pose of a ``(link, xyz)`` or ``(link, xyz, rpy)`` spec's offset in its link's frame."""
    T = np.eye(4)
    xyz = np.asarray(spec[1] if len(spec) > 1 else (0.0, 0.0, 0.0), dtype=float)
    if xyz.shape != (3,) or not np.all(np.isfinite(xyz)):
        raise ValueError(f"{where}: the offset must be 3 finite numbers in the link frame, got {list(spec[1])}")
    T[:3, 3] = xyz
    if len(spec) > 2 and spec[2] is not None:
        T[:3, :3] = _rotation_rpy(spec[2])
    return T


def body_from_urdf(path: str | Path, base_link: str, markers: dict, cameras: dict | None = None,
                   oriented: tuple[str, ...] = ()) -> UrdfBody:  # fmt: skip
    """The kinematic tree of a URDF that carries the named markers and cameras, in ``base_link``'s frame.

    Parameters
    ----------
    path : URDF file
    base_link : the link whose frame is the body's base frame
    markers : {name: (link, xyz) or (link, xyz, rpy)} — each marker on a link, offset in that link's frame
    cameras : {name: (link, xyz, rpy)} — camera frames (x right, y down, z along the view) on links
    oriented : names of markers whose frame orientation is modelled too

    The joints are those on the paths from ``base_link`` to every marker's and camera's link, parents
    first; fixed joints only move frames. A ``<mimic>`` joint is coupled to the joint it follows
    (θ = multiplier q + offset), which becomes an actuated coordinate even when it is off every path.
    Limits come from the URDF (continuous joints: ±π).
    """
    path = Path(path)
    model = _parse(path)
    links = {link.name for link in model.links}
    cameras = cameras or {}
    targets = [("marker", name, spec) for name, spec in markers.items()] + [
        ("camera", name, spec) for name, spec in cameras.items()]  # fmt: skip
    if not markers:
        raise ValueError(f"{path}: name at least one marker (name: link and offset)")
    for link, where in [(base_link, "base_link")] + [(spec[0], f"{kind} '{name}'") for kind, name, spec in targets]:
        if link not in links:
            raise ValueError(f"{path}: {where} names link '{link}', which robot '{model.name}' does not define")
    unknown = sorted(set(oriented) - set(markers))
    if unknown:
        raise ValueError(f"{path}: oriented names '{unknown[0]}', which is not a marker")
    joints, seen = [], set()
    for _, _, spec in targets:
        for joint in _path(model, base_link, spec[0], path):
            if joint.name not in seen:
                seen.add(joint.name)
                joints.append(joint)
    by_name = {j.name: j for j in model.joints}
    world: dict[str, np.ndarray] = {base_link: np.eye(4)}  # each link's pose at q = 0
    moving_of: dict[str, int] = {base_link: BASE}  # each link's nearest moving joint (index in the body)
    names, parents, axes, points, mimic = [], [], [], [], {}
    for joint in joints:
        if joint.type not in _SUPPORTED:
            raise ValueError(f"{path}: joint '{joint.name}' is {joint.type}; only revolute, continuous and fixed "
                             "joints can be learned")  # fmt: skip
        T = world[joint.parent] @ _origin(joint)
        world[joint.child] = T
        if joint.type == "fixed":
            moving_of[joint.child] = moving_of[joint.parent]
            continue
        axis = np.asarray(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0), dtype=float)
        if np.linalg.norm(axis) == 0.0:
            raise ValueError(f"{path}: joint '{joint.name}' has a zero-length axis")
        parents.append(moving_of[joint.parent])
        moving_of[joint.child] = len(names)
        names.append(joint.name)
        axes.append(T[:3, :3] @ (axis / np.linalg.norm(axis)))
        points.append(T[:3, 3].copy())
        if joint.mimic is not None:
            mimic[joint.name] = (joint.mimic.joint, float(joint.mimic.multiplier or 1.0),
                                 float(joint.mimic.offset or 0.0))  # fmt: skip
    if not names:
        raise ValueError(f"{path}: no revolute or continuous joint between '{base_link}' and the markers' links")
    actuated = [n for n in names if n not in mimic]
    actuated += sorted({m[0] for m in mimic.values()} - set(actuated))
    C = np.zeros((len(names), len(actuated)))
    offset = np.zeros(len(names))
    for k, name in enumerate(names):
        if name in mimic:
            source, multiplier, offset[k] = mimic[name]
            C[k, actuated.index(source)] = multiplier
        else:
            C[k, actuated.index(name)] = 1.0
    body_markers = []
    for name, spec in markers.items():
        T = world[spec[0]] @ _frame(spec, f"{path}: marker '{name}'")
        rotation = matrix_to_rotvec(T[:3, :3]) if name in oriented else None
        body_markers.append(Marker(name, moving_of[spec[0]], T[:3, 3], rotation))
    mounts = [mount_from_matrix(name, moving_of[spec[0]], world[spec[0]] @ _frame(spec, f"{path}: camera '{name}'"))
              for name, spec in cameras.items()]  # fmt: skip
    lower, upper = np.array([_limits(by_name[name], path) for name in actuated]).reshape(-1, 2).T
    body = Body(tuple(names), tuple(parents), np.array(axes), np.array(points), tuple(body_markers), tuple(mounts),
                coupling=C, coupling_offset=offset, actuated=tuple(actuated))  # fmt: skip
    return UrdfBody(body, lower, upper, link_masses(model, base_link, names))


def _tree_urdf_text(robot: Robot) -> str:
    """URDF of a tree: one revolute joint per axis, each link's frame aligned with the base frame at
    q = 0 (origin = the axis point relative to its parent's), markers and cameras as fixed links named
    after them; a joint coupled to one coordinate gets ``<mimic>``. A joint coupled to several (a
    parallelogram) has no URDF form: it is written as a joint of its own and a warning says so."""
    from urdf_parser_py import urdf as u

    body: Body = robot.chain
    model = u.URDF(name=robot.name)
    model.add_link(u.Link(name="base_link"))
    axes = body.axes / np.linalg.norm(body.axes, axis=1, keepdims=True)
    limits = dict(zip(robot.joint_names, zip(robot.lower, robot.upper)))

    def frame_of(joint: int) -> tuple[str, np.ndarray]:
        return ("base_link", np.zeros(3)) if joint == BASE else (f"{body.joint_names[joint]}_link", body.points[joint])

    for j, name in enumerate(body.joint_names):
        parent, origin = frame_of(body.parents[j])
        row = body.coupling[j]
        sources = np.flatnonzero(row)
        mimic = None
        if name in limits and len(sources) == 1 and robot.joint_names[sources[0]] == name and row[sources[0]] == 1.0:
            lo, hi = limits[name]
        else:
            lo, hi = -math.pi, math.pi
            if len(sources) == 1:
                mimic = u.JointMimic(joint_name=robot.joint_names[sources[0]], multiplier=float(row[sources[0]]),
                                     offset=float(body.coupling_offset[j]))  # fmt: skip
            else:
                print(f"warning: URDF has no form for joint '{name}' coupled to "
                      f"{', '.join(robot.joint_names[k] for k in sources)}; it is written as a joint of its own "
                      "(model.yaml keeps the coupling)", file=sys.stderr)  # fmt: skip
        model.add_link(u.Link(name=f"{name}_link"))
        joint = u.Joint(name=name, parent=parent, child=f"{name}_link", joint_type="revolute",
                        axis=[float(a) for a in axes[j]], origin=u.Pose(xyz=[float(o) for o in body.points[j] - origin]),
                        limit=u.JointLimit(effort=0.0, velocity=0.0, lower=float(lo), upper=float(hi)))  # fmt: skip
        if mimic is not None:
            joint.mimic = mimic
        model.add_joint(joint)
    for m in body.markers:
        parent, origin = frame_of(m.joint)
        rpy = [0.0, 0.0, 0.0] if m.rotation is None else _rpy(rotvec_to_matrix(m.rotation))
        model.add_link(u.Link(name=m.name))
        model.add_joint(u.Joint(name=f"{m.name}_joint", parent=parent, child=m.name, joint_type="fixed",
                                origin=u.Pose(xyz=[float(o) for o in m.position - origin], rpy=rpy)))  # fmt: skip
    for c in body.mounts:
        parent, origin = frame_of(c.joint)
        model.add_link(u.Link(name=c.name))
        model.add_joint(u.Joint(name=f"{c.name}_joint", parent=parent, child=c.name, joint_type="fixed",
                                origin=u.Pose(xyz=[float(o) for o in c.translation - origin],
                                              rpy=_rpy(rotvec_to_matrix(c.rotation)))))  # fmt: skip
    return model.to_xml_string()


def load_any(spec: str | Path, base_link: str | None = None, tip_link: str | None = None,
             marker=(0.0, 0.0, 0.0)) -> Robot:  # fmt: skip
    """A robot from a built-in name, a YAML robot file or (``.urdf``, with ``base_link`` and ``tip_link``)
    a URDF — what the command-line tools accept for ``--robot``; one-line errors that list the choices."""
    spec = str(spec)
    if spec in robots.BUILTIN:
        return robots.load(spec)
    path = Path(spec)
    if path.suffix.lower() == ".urdf":
        if not (base_link and tip_link):
            raise ValueError(f"{spec}: a URDF needs --base-link and --tip-link (and --marker, in the tip frame)")
        return from_urdf(path, base_link, tip_link, marker)
    if not path.exists():
        raise ValueError(f"{spec}: neither a built-in robot ({', '.join(sorted(robots.BUILTIN))}) nor an existing "
                         "YAML or URDF file")  # fmt: skip
    return robots.from_yaml(path)



def to_urdf_text(robot: Robot) -> str:
    """URDF of ``robot``: base link, one revolute joint per axis, the marker as fixed link 'marker' (a tree:
    see :func:`_tree_urdf_text`)."""
    from urdf_parser_py import urdf as u

    if robot.is_tree:
        return _tree_urdf_text(robot)
    model = u.URDF(name=robot.name)
    chain = robot.chain
    axes = chain.axes / np.linalg.norm(chain.axes, axis=1, keepdims=True)
    parent = "base_link"
    model.add_link(u.Link(name=parent))
    previous = np.zeros(3)
    for i, joint_name in enumerate(robot.joint_names):
        child = f"{joint_name}_link"
        model.add_link(u.Link(name=child))
        offset = chain.points[i] - previous
        model.add_joint(u.Joint(
            name=joint_name, parent=parent, child=child, joint_type="revolute",
            axis=[float(a) for a in axes[i]], origin=u.Pose(xyz=[float(o) for o in offset]),
            limit=u.JointLimit(effort=0.0, velocity=0.0, lower=float(robot.lower[i]), upper=float(robot.upper[i])),
        ))  # fmt: skip
        parent, previous = child, chain.points[i]
    model.add_link(u.Link(name="marker"))
    model.add_joint(u.Joint(name="marker_joint", parent=parent, child="marker", joint_type="fixed",
                            origin=u.Pose(xyz=[float(o) for o in chain.marker - previous])))  # fmt: skip
    return model.to_xml_string()


def to_urdf(robot: Robot, path: str | Path) -> None:
    """Write :func:`to_urdf_text` to ``path``; import it with base_link='base_link', tip_link='marker'."""
    Path(path).write_text(to_urdf_text(robot))


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (3, 3) that turns unit vector ``a`` onto unit vector ``b``."""
    axis = np.cross(a, b)
    s, c = float(np.linalg.norm(axis)), float(a @ b)
    if s < 1e-15:
        if c > 0:
            return np.eye(3)
        perp = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])  # a half turn
        perp /= np.linalg.norm(perp)
        return 2.0 * np.outer(perp, perp) - np.eye(3)
    k = axis / s
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + s * K + (1.0 - c) * K @ K


def _set_origin(element, T: np.ndarray) -> None:
    """Write the transform T (4, 4) as the ``<origin xyz rpy>`` of a joint element, exactly (repr)."""
    origin = element.find("origin")
    if origin is None:
        origin = etree.SubElement(element, "origin")
    rpy = _rpy(T[:3, :3])
    origin.set("xyz", " ".join(repr(float(v)) for v in T[:3, 3]))
    origin.set("rpy", " ".join(repr(float(v)) for v in rpy))


def _fixed_joint(root, name: str, parent: str, child: str, T: np.ndarray) -> None:
    etree.SubElement(root, "link", name=child).tail = "\n  "
    joint = etree.SubElement(root, "joint", name=name, type="fixed")
    joint.tail = "\n"
    etree.SubElement(joint, "parent", link=parent)
    etree.SubElement(joint, "child", link=child)
    _set_origin(joint, T)


def calibrated_urdf_text(path: str | Path, base_link: str, tip_link: str, chain: Chain,
                         base_from_measurement: np.ndarray | None = None) -> str:  # fmt: skip
    """The user's own URDF with the learned ``chain`` written in place, as ROS robot_calibration does.

    ``chain`` (in the measurement frame) is taken to ``base_link``'s frame by ``base_from_measurement``
    (4, 4; None: the measurement frame is the base frame). Each revolute or continuous joint from
    ``base_link`` to ``tip_link`` gets the ``<origin>`` that puts its frame on the learned axis: the
    nominal frame turned by the smallest rotation that carries its URDF axis onto the learned one,
    moved to the learned axis line's point nearest the nominal origin; its ``<axis>`` element is kept.
    Fixed joints on the path keep their place relative to the moving frame before them. Everything
    else — other links and joints, tool frames, limits, effort and velocity, visuals, collisions,
    inertials, materials, transmissions — is kept as written. Added: the link :data:`MARKER_LINK`
    (the marker, fixed to ``tip_link``) and, when ``base_from_measurement`` is given, the link
    :data:`MEASUREMENT_LINK` (the measurement frame, fixed to ``base_link``).
    """
    path = Path(path)
    model = _parse(path)
    path_joints = _path(model, base_link, tip_link, path)
    moving = [j for j in path_joints if j.type != "fixed"]
    if len(moving) != chain.n_joints:
        raise ValueError(f"{path}: {len(moving)} joints from '{base_link}' to '{tip_link}', the learned chain has "
                         f"{chain.n_joints}")  # fmt: skip
    M = np.eye(4) if base_from_measurement is None else np.asarray(base_from_measurement, dtype=float)
    axes = chain.axes @ M[:3, :3].T
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    points = chain.points @ M[:3, :3].T + M[:3, 3]
    marker = M[:3, :3] @ chain.marker + M[:3, 3]

    nominal, calibrated = np.eye(4), np.eye(4)  # world poses (base frame) at θ = 0 of the current parent link
    last_nominal, last_calibrated = np.eye(4), np.eye(4)  # ... of the last moving joint's frame
    origins: dict[str, np.ndarray] = {}
    i = 0
    for joint in path_joints:
        T = nominal @ _origin(joint)
        if joint.type == "fixed":
            T_new = last_calibrated @ np.linalg.inv(last_nominal) @ T
        else:
            axis = np.asarray(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0), dtype=float)
            world_axis = T[:3, :3] @ (axis / np.linalg.norm(axis))
            T_new = np.eye(4)
            T_new[:3, :3] = _rotation_between(world_axis, axes[i]) @ T[:3, :3]
            T_new[:3, 3] = points[i] + axes[i] * (axes[i] @ (T[:3, 3] - points[i]))
            last_nominal, last_calibrated = T, T_new
            i += 1
        origins[joint.name] = np.linalg.inv(calibrated) @ T_new
        nominal, calibrated = T, T_new

    root = etree.fromstring(path.read_bytes())
    for element in root.iter("joint"):
        if element.get("name") in origins and element.getparent() is root:
            _set_origin(element, origins.pop(element.get("name")))
    links = {element.get("name") for element in root.iter("link")}
    marker_link = MARKER_LINK if MARKER_LINK not in links else f"{MARKER_LINK}_{len(links)}"
    tip_from_base = np.linalg.inv(calibrated)
    T_marker = np.eye(4)
    T_marker[:3, 3] = tip_from_base[:3, :3] @ marker + tip_from_base[:3, 3]
    if chain.oriented:  # the marker frame's learned orientation at θ = 0
        T_marker[:3, :3] = tip_from_base[:3, :3] @ M[:3, :3] @ rotvec_to_matrix(chain.marker_rotation)
    _fixed_joint(root, f"{marker_link}_joint", tip_link, marker_link, T_marker)
    if base_from_measurement is not None:
        _fixed_joint(root, f"{MEASUREMENT_LINK}_joint", base_link, MEASUREMENT_LINK, M)
    return etree.tostring(root, xml_declaration=True, encoding="utf-8").decode() + "\n"
