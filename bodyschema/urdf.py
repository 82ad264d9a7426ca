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
from pathlib import Path

import numpy as np
from lxml import etree

from bodyschema.kinematics import Chain
from bodyschema.robots import Robot

__all__ = ["from_urdf", "to_urdf", "to_urdf_text"]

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


def _origin(joint) -> np.ndarray:
    T = np.eye(4)
    if joint.origin is not None:  # the parser fills a missing xyz or rpy with zeros
        T[:3, :3] = _rotation_rpy(joint.origin.rpy)
        T[:3, 3] = joint.origin.xyz
    return T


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
    for key, link in (("base_link", base_link), ("tip_link", tip_link)):
        if link not in links:
            raise ValueError(f"{path}: {key} '{link}' is not a link of robot '{model.name}'; its links: "
                             f"{', '.join(sorted(links))}")  # fmt: skip
    joint_to = {joint.child: joint for joint in model.joints}
    chain_joints = []
    link = tip_link
    while link != base_link:
        if link not in joint_to:
            raise ValueError(f"{path}: tip_link '{tip_link}' is not below base_link '{base_link}'")
        joint = joint_to[link]
        chain_joints.append(joint)
        link = joint.parent
    chain_joints.reverse()
    marker = np.asarray(marker, dtype=float)
    if marker.shape != (3,) or not np.all(np.isfinite(marker)):
        raise ValueError(f"{path}: marker must be 3 finite numbers in the '{tip_link}' frame, got {marker.tolist()}")

    T = np.eye(4)
    axes, points, names, lower, upper = [], [], [], [], []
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
        if joint.type == "continuous" or joint.limit is None:
            lo, hi = -math.pi, math.pi
        else:
            lo, hi = float(joint.limit.lower or 0.0), float(joint.limit.upper or 0.0)
        lower.append(lo)
        upper.append(hi)
    if not names:
        raise ValueError(f"{path}: no revolute or continuous joint between '{base_link}' and '{tip_link}'")
    p0 = T[:3, :3] @ marker + T[:3, 3]
    home = np.clip(0.0, lower, upper)
    return Robot(name or model.name, Chain(axes, points, p0), tuple(names), lower, upper, home)


def to_urdf_text(robot: Robot) -> str:
    """URDF of ``robot``: base link, one revolute joint per axis, the marker as fixed link 'marker'."""
    from urdf_parser_py import urdf as u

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
