"""``world=pybullet``: the true robot in PyBullet, seen through rendered camera images.

The learner gets what a real robot gets: the joint encoders and, per configuration, the pixel centre
of a fiducial marker that OpenCV finds in each camera's image (:mod:`bodyschema.vision.markers`) —
or nothing, when the marker is turned away, out of the image or too small. The robot (a serial chain,
expressed in camera 1's frame as every camera run's truth is) is written as a URDF with an inertial
per link and loaded into PyBullet (DIRECT: its CPU renderer, headless); an ArUco plate rides on the
marker link, facing camera 1 at the home configuration. With ``stiffness_nm_per_rad`` each joint is a
spring between its motor (the encoder, the commanded angle) and its link: the link settles where the
spring holds PyBullet's own gravity torque (``calculateInverseDynamics``, from the URDF's inertials),
q = q_cmd − τ_g(q) / k, found by fixed-point iteration — PyBullet's position motor would instead reach
its target exactly under gravity. Rendering is deterministic: a seed gives the same images.

The PyBullet camera is our pinhole: OpenGL's projection from K and the image size, with the renderer's
pixel convention (TinyRenderer samples at integer pixel coordinates and flips rows: cy + 1 in the
projection), checked against :meth:`CameraSensor.predict` to 0.05 px (median) by the tests.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bodyschema.observations import SimulatedWorld
from bodyschema.robots import Robot

__all__ = ["Scene", "RenderedWorld", "opengl_projection"]

NEAR_M, FAR_M = 0.02, 20.0
#: the plate carries the marker's black square and one white cell around it
BORDER_CELLS = 1


def opengl_projection(fx: float, fy: float, cx: float, cy: float, width: int, height: int) -> np.ndarray:
    """(4, 4) OpenGL projection of a pinhole camera whose image rows run down (PyBullet's renderer)."""
    n, f = NEAR_M, FAR_M
    return np.array([[2 * fx / width, 0.0, 1.0 - 2.0 * cx / width, 0.0],
                     [0.0, 2 * fy / height, 2.0 * (cy + 1.0) / height - 1.0, 0.0],
                     [0.0, 0.0, -(f + n) / (f - n), -2.0 * f * n / (f - n)],
                     [0.0, 0.0, -1.0, 0.0]])  # fmt: skip


def _urdf_with_inertials(robot: Robot, gravity_masses) -> str:
    """The chain's URDF (:func:`bodyschema.urdf.to_urdf_text`) with an ``<inertial>`` per link: the
    robot's masses where it has them, else 1 kg at the far end of each link (the next joint's point,
    the marker for the last) — what the simulated compliance assumes too."""
    import xml.etree.ElementTree as ET

    from bodyschema.urdf import to_urdf_text

    root = ET.fromstring(to_urdf_text(robot))
    chain = robot.chain
    per_link: dict[int, tuple[float, np.ndarray]] = {}  # a link's masses as one: total and centre of mass
    for joint, kg, point in gravity_masses:
        total, moment = per_link.get(joint, (0.0, np.zeros(3)))
        per_link[joint] = (total + kg, moment + kg * point)
    for joint, (kg, moment) in sorted(per_link.items()):
        point = moment / kg if kg > 0 else chain.points[joint]
        link = root.find(f"link[@name='{robot.joint_names[joint]}_link']")
        inertial = ET.SubElement(link, "inertial")
        ET.SubElement(inertial, "origin", xyz=" ".join(f"{v:.17g}" for v in point - chain.points[joint]), rpy="0 0 0")
        ET.SubElement(inertial, "mass", value=f"{kg:.17g}")
        ET.SubElement(inertial, "inertia", ixx="1e-6", ixy="0", ixz="0", iyy="1e-6", iyz="0", izz="1e-6")
    for link in root.findall("link"):  # massless links: PyBullet would give them 1 kg
        if link.find("inertial") is None:
            inertial = ET.SubElement(link, "inertial")
            ET.SubElement(inertial, "mass", value="0")
            ET.SubElement(inertial, "inertia", ixx="0", ixy="0", ixz="0", iyy="0", iyz="0", izz="0")
    return ET.tostring(root, encoding="unicode")


def link_masses(robot: Robot) -> list[tuple[int, float, np.ndarray]]:
    """(joint index, kg, centre of mass at q = 0 in the robot's frame) per link: the robot's own masses,
    else 1 kg at each link's far end."""
    if robot.masses:
        return [(m.joint, float(m.kg), np.asarray(m.position, float)) for m in robot.masses]
    chain = robot.chain
    ends = list(chain.points[1:]) + [chain.marker]
    return [(i, 1.0, np.asarray(end, float)) for i, end in enumerate(ends)]


def _pybullet():
    """The pybullet module, imported with its build-time banner kept off the console (it writes to
    the process's stderr from C on first import)."""
    import os
    import sys

    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 2)
            import pybullet
    finally:
        os.dup2(saved, 2)
        os.close(saved)
    return pybullet


@dataclass
class Scene:
    """A PyBullet client holding the robot, the marker plate and the cameras.

    ``robot``: the true chain in camera 1's frame; ``cameras``: the sensor's pinholes (camera 1 at the
    identity, camera 2 at its extrinsics); ``gravity``: (3,) m/s² in camera 1's frame; ``stiffness``:
    N·m/rad per joint, or None (rigid).
    """

    robot: Robot
    cameras: tuple
    marker: object  # MarkerSpec
    marker_side_m: float
    gravity: np.ndarray
    stiffness_nm_per_rad: float | None = None

    def __post_init__(self) -> None:
        import cv2

        from bodyschema.vision.markers import marker_image

        pb = _pybullet()
        self.pb = pb
        self.client = pb.connect(pb.DIRECT)
        c = self.client
        self._folder = tempfile.TemporaryDirectory(prefix="bodyschema-pybullet-")
        folder = Path(self._folder.name)
        self.masses = link_masses(self.robot)
        (folder / "robot.urdf").write_text(_urdf_with_inertials(self.robot, self.masses))
        self.body = pb.loadURDF(str(folder / "robot.urdf"), useFixedBase=True, physicsClientId=c,
                                flags=pb.URDF_USE_INERTIA_FROM_FILE)  # fmt: skip
        self.index = {pb.getJointInfo(self.body, i, physicsClientId=c)[1].decode(): i
                      for i in range(pb.getNumJoints(self.body, physicsClientId=c))}  # fmt: skip
        self.joints = [self.index[name] for name in self.robot.joint_names]
        pb.setGravity(*map(float, self.gravity), physicsClientId=c)
        cells = self._cells()
        cell_px = 32
        texture = marker_image(self.marker, cells * cell_px, BORDER_CELLS * cell_px)
        cv2.imwrite(str(folder / "marker.png"), cv2.cvtColor(texture, cv2.COLOR_GRAY2RGB))
        half = 0.5 * self.marker_side_m * (cells + 2 * BORDER_CELLS) / cells
        (folder / "plate.obj").write_text(
            f"v {-half} {-half} 0\nv {half} {-half} 0\nv {half} {half} 0\nv {-half} {half} 0\n"
            "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\nf 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n")  # fmt: skip
        shape = pb.createVisualShape(pb.GEOM_MESH, fileName=str(folder / "plate.obj"), physicsClientId=c)
        self.plate = pb.createMultiBody(baseMass=0, baseVisualShapeIndex=shape, physicsClientId=c)
        pb.changeVisualShape(self.plate, -1, textureUniqueId=pb.loadTexture(str(folder / "marker.png"), physicsClientId=c),
                             rgbaColor=[1, 1, 1, 1], physicsClientId=c)  # fmt: skip
        self.marker_link = self.index["marker_joint"]
        # the plate faces camera 1 at home, image up along the camera's −y; it turns with the marker link
        position, R_link = self._marker_frame(np.zeros(self.robot.n_joints))
        normal = -position / np.linalg.norm(position)
        x = np.cross(np.array([0.0, -1.0, 0.0]), normal)
        x /= np.linalg.norm(x)
        self.plate_in_link = R_link.T @ np.column_stack([x, np.cross(normal, x), normal])
        flip = np.diag([1.0, -1.0, -1.0, 1.0])  # our camera frame (x right, y down, z ahead) to OpenGL's
        self.views, self.projections = [], []
        for cam in self.cameras:
            T = np.eye(4)
            if cam.rotation is not None:
                T[:3, :3], T[:3, 3] = cam.rotation, cam.translation
            self.views.append((flip @ T).T.ravel().tolist())
            self.projections.append(opengl_projection(cam.fx, cam.fy, cam.cx, cam.cy, cam.width_px,
                                                      cam.height_px).T.ravel().tolist())  # fmt: skip

    # a run's checkpoint pickles its world: the scene is rebuilt from its fields (a new PyBullet client)
    def __getstate__(self) -> dict:
        return {k: getattr(self, k) for k in ("robot", "cameras", "marker", "marker_side_m", "gravity",
                                              "stiffness_nm_per_rad")}  # fmt: skip

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.__post_init__()

    def _cells(self) -> int:
        from bodyschema.vision.markers import cells_across

        return cells_across(self.marker.dictionary)

    def _marker_frame(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pb, c = self.pb, self.client
        for j, angle in zip(self.joints, q):
            pb.resetJointState(self.body, j, float(angle), physicsClientId=c)
        position, quaternion = pb.getLinkState(self.body, self.marker_link, computeForwardKinematics=True,
                                               physicsClientId=c)[4:6]  # fmt: skip
        return np.array(position), np.array(pb.getMatrixFromQuaternion(quaternion)).reshape(3, 3)

    def gravity_torques(self, q: np.ndarray) -> np.ndarray:
        """PyBullet's torques (n,) N·m that hold the links still at ``q`` (its inverse dynamics)."""
        n = len(self.joints)
        return np.array(self.pb.calculateInverseDynamics(self.body, [float(a) for a in q], [0.0] * n, [0.0] * n,
                                                         physicsClientId=self.client))  # fmt: skip

    def settle(self, q_cmd: np.ndarray, iterations: int = 100) -> np.ndarray:
        """Where the links rest when the motors stand at ``q_cmd`` (n,): q = q_cmd − τ_g(q) / k, by fixed-point
        iteration, which contracts while k exceeds the gravity torques' stiffness ∂τ_g/∂q. Raises
        ValueError when the springs are too soft for it to settle (a real arm would fold)."""
        if self.stiffness_nm_per_rad is None:
            return np.asarray(q_cmd, float)
        q = np.asarray(q_cmd, float).copy()
        for _ in range(iterations):
            q_next = q_cmd - self.gravity_torques(q) / self.stiffness_nm_per_rad
            step = np.max(np.abs(q_next - q))
            if step < 1e-12:
                return q_next
            q = q_next
        raise ValueError(f"world.pybullet.stiffness_nm_per_rad={self.stiffness_nm_per_rad:g} is too soft to hold the "
                         f"arm against gravity: the joints still moved {step:.2g} rad after {iterations} iterations "
                         "of q = q_cmd − τ_g(q)/k; use a stiffer spring")  # fmt: skip

    def render(self, q_cmd: np.ndarray) -> list[np.ndarray]:
        """Each camera's grey image (h, w) uint8 with the motors at ``q_cmd``."""
        import cv2
        from scipy.spatial.transform import Rotation

        pb, c = self.pb, self.client
        position, R_link = self._marker_frame(self.settle(q_cmd))
        pb.resetBasePositionAndOrientation(self.plate, position.tolist(),
                                           Rotation.from_matrix(R_link @ self.plate_in_link).as_quat().tolist(),
                                           physicsClientId=c)  # fmt: skip
        images = []
        for cam, view, projection in zip(self.cameras, self.views, self.projections):
            # even light (ambient only), as a printed marker under a lab's lamps: the renderer's default
            # diffuse shading greys the white border of a plate turned from its light until OpenCV loses the
            # marker against the background (3 % of the markers in view)
            rgba = pb.getCameraImage(cam.width_px, cam.height_px, view, projection, renderer=pb.ER_TINY_RENDERER,
                                     lightAmbientCoeff=1.0, lightDiffuseCoeff=0.0, lightSpecularCoeff=0.0,
                                     shadow=0, physicsClientId=c)[2]  # fmt: skip
            rgb = np.reshape(np.asarray(rgba, np.uint8), (cam.height_px, cam.width_px, 4))[:, :, :3]
            images.append(cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY))
        return images

    def close(self) -> None:
        if self.client is not None:
            self.pb.disconnect(self.client)
            self.client = None
            self._folder.cleanup()


class RenderedWorld(SimulatedWorld):
    """:class:`SimulatedWorld`'s truth and metrics; each observation is the marker detected in rendered
    images (the noise model's pixel sd is what the learner assumes; the images make the errors)."""

    def __init__(self, robot: Robot, scene: Scene, rng: np.random.Generator, noise,
                 theta_heldout: np.ndarray | None = None, images_dir: str | Path | None = None):  # fmt: skip
        super().__init__(robot, noise, rng, theta_heldout)
        from bodyschema.vision.markers import marker_detector

        self.scene = scene
        self.detector = marker_detector(scene.marker)
        self.not_seen: dict[str, int] = {}  # why the marker was not found, counted
        # every observation's images and encoders, as a real robot's log: bodyschema-detect reads them
        self.images_dir = None if images_dir is None else Path(images_dir)
        self.n_written = 0
        if self.images_dir is not None:
            self.images_dir.mkdir(parents=True, exist_ok=True)
            self._truncate_log()

    @property
    def _log(self) -> Path:
        return self.images_dir / "joints.csv"

    def _truncate_log(self) -> None:
        """The joint log with exactly the observations made so far (a resumed run rewrites what followed
        its checkpoint; a fresh one starts it)."""
        columns = ["image"] if len(self.scene.cameras) == 1 else [f"image{k + 1}" for k in range(len(self.scene.cameras))]
        header = ",".join(columns + [f"q{j + 1}" for j in range(self.robot.n_joints)]) + "\n"
        lines = self._log.read_text().splitlines(keepends=True)[1:] if self._log.exists() else []
        self._log.write_text(header + "".join(lines[: self.n_written]))

    def _write(self, theta: np.ndarray, images: list[np.ndarray]) -> None:
        import cv2

        names = [f"{self.n_written + 1:06d}.png"] if len(images) == 1 else [
            f"{self.n_written + 1:06d}_{k + 1}.png" for k in range(len(images))]  # fmt: skip
        for name, image in zip(names, images):
            cv2.imwrite(str(self.images_dir / name), image)
        with open(self._log, "a") as log:
            log.write(",".join(names + [repr(float(a)) for a in theta]) + "\n")
        self.n_written += 1

    def observe(self, theta: np.ndarray) -> np.ndarray | None:
        from bodyschema.vision.markers import detect_marker

        images = self.scene.render(theta)
        if self.images_dir is not None:
            self._write(theta, images)
        pixels = []
        for image in images:
            found = detect_marker(image, self.scene.marker, self.detector)
            if not found.seen:
                self.not_seen[found.reason] = self.not_seen.get(found.reason, 0) + 1
                return None
            pixels.append(found.centre)
        return np.concatenate(pixels)

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "detector"}  # OpenCV's detector: rebuilt

    def __setstate__(self, state: dict) -> None:
        from bodyschema.vision.markers import marker_detector

        self.__dict__.update(state)
        self.detector = marker_detector(self.scene.marker)
        if self.images_dir is not None:
            self._truncate_log()
