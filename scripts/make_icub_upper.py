"""Write bodyschema/data/icub_upper.yaml, the ``robot=icub_upper`` preset, from iCub's URDF.

The kinematics are the iCub URDF's as example-robot-data ships it (robotology's icub-models), read by
:func:`bodyschema.urdf.body_from_urdf` in ``root_link``'s frame: torso 3, neck 3 and two 7-joint arms,
20 joints. What the URDF does not have is ours (docs/body.md):

- a marker on each hand, 5 cm along the fingers from the wrist and 3 cm towards the midline;
- a stereo pair on the head link, 68 mm apart like iCub's eyes, 6 cm in front of and 3 cm above the
  neck's last axis, both looking at the midpoint of the hands in the home posture;
- the home posture (arms raised in front of the eyes, the head looking down at them) and a box around it
  inside the URDF's limits, in which the head cameras see both hands most of the time.

    python scripts/make_icub_upper.py [icub.urdf]

``tests/test_body.py`` regenerates the file and checks it is the committed one, byte for byte.
"""

from __future__ import annotations

import sys
from pathlib import Path

import bodyschema  # noqa: F401  first, before numpy: the numeric kernels every run pins (bodyschema.numerics)

# isort: split
import numpy as np

from bodyschema.robots import Robot, to_yaml_text
from bodyschema.sensors import look_at
from bodyschema.urdf import _rpy, body_from_urdf

OUT = Path(__file__).resolve().parents[1] / "bodyschema" / "data" / "icub_upper.yaml"

# The home posture, degrees (every other joint 0), and the joint box's half-width around it, degrees,
# inside the URDF's limits: the workspace in front of the eyes. (Over the URDF's whole box the hands are
# mostly behind the head or out of view, and the held-out set would judge motions no camera sees.)
HOME_DEG = {"shoulder_pitch": -45.0, "shoulder_roll": 25.0, "shoulder_yaw": 15.0, "elbow": 60.0,
            "neck_pitch": -25.0}  # fmt: skip
HALF_WIDTH_DEG = {"torso": 15.0, "shoulder": 25.0, "elbow": 25.0, "wrist": 30.0, "neck": 15.0}
# Each hand frame's x runs along the fingers; its z is mirrored between the hands. The markers sit 5 cm
# along the fingers and 3 cm towards the body's midline, off every wrist axis (3 to 6 cm).
MARKERS_M = {"r_hand": (0.05, 0.0, 0.03), "l_hand": (0.05, 0.0, -0.03)}
EYE_BASELINE_M = 0.068
EYE_FORWARD_M, EYE_UP_M = 0.06, 0.03


def default_urdf() -> Path:
    """example-robot-data's icub.urdf (the test extra), wherever its cmeel prefix is installed."""
    for root in map(Path, sys.path):
        path = root / "cmeel.prefix/share/example-robot-data/robots/icub_description/robots/icub.urdf"
        if path.is_file():
            return path
    raise FileNotFoundError("no icub.urdf found: pip install example-robot-data, or name the file")


def _degrees_for(names, table) -> np.ndarray:
    out = np.zeros(len(names))
    for i, name in enumerate(names):
        for key, value in table.items():
            if key in name:
                out[i] = value
    return np.radians(out)


def build(urdf: Path) -> Robot:
    hands = {"right_hand": ("r_hand", MARKERS_M["r_hand"]), "left_hand": ("l_hand", MARKERS_M["l_hand"])}
    probe = body_from_urdf(urdf, "root_link", hands, {"head": ("head", (0, 0, 0), (0, 0, 0))})
    names = probe.body.actuated
    home = np.clip(_degrees_for(names, HOME_DEG), probe.lower, probe.upper)
    # The eyes at home, in root_link's frame (x backward, y to the right, z up): in front of the head.
    R_head, t_head = probe.body.camera_pose(home, "head")
    target = 0.5 * (probe.body.marker_position(home, "right_hand") + probe.body.marker_position(home, "left_hand"))
    cameras = {}
    for name, side in (("left_eye", -1.0), ("right_eye", 1.0)):
        eye_at_zero = np.array([-EYE_FORWARD_M, side * EYE_BASELINE_M / 2, EYE_UP_M])
        head0_R, head0_t = probe.body.camera_pose(np.zeros(len(names)), "head")
        in_head = head0_R.T @ eye_at_zero  # the eye's offset in the head link's frame, fixed from q = 0
        position = R_head @ in_head + t_head
        R_view, _ = look_at(position, target)  # rows: the camera's axes in root_link's frame
        cameras[name] = ("head", tuple(in_head), tuple(_rpy(R_head.T @ R_view.T)))
    body, lower, upper, _ = body_from_urdf(urdf, "root_link", hands, cameras)
    half = _degrees_for(names, HALF_WIDTH_DEG)
    lo, hi = np.maximum(lower, home - half), np.minimum(upper, home + half)
    return Robot("icub_upper", body, body.actuated, lo, hi, home)


def header(urdf_name: str) -> str:
    return ("# robot=icub_upper: iCub's upper body from its URDF (robotology icub-models, CC BY-SA 4.0, as\n"
            f"# example-robot-data ships it: {urdf_name}); the hand markers, the head's stereo pair, the home\n"
            "# posture and the joint box are ours (docs/body.md). Written by scripts/make_icub_upper.py.\n")  # fmt: skip


def main(argv: list[str]) -> None:
    urdf = Path(argv[0]) if argv else default_urdf()
    OUT.write_text(header(urdf.name) + to_yaml_text(build(urdf)))
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main(sys.argv[1:])
