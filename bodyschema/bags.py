"""ROS 1 and ROS 2 bags → recorded data sets (the ``rosbags`` package: no ROS installation needed).

A bag holds the joints as ``sensor_msgs/JointState`` and the marker as one of: a
``geometry_msgs/PoseStamped`` (→ ``sensor=pose`` columns x, y, z, qw, qx, qy, qz), a
``geometry_msgs/PointStamped`` (→ ``sensor=point``: x, y, z), a TF frame pair on ``/tf`` and
``/tf_static`` (→ pose; the child's pose in the parent frame, through static frames in between), or an
image topic (``sensor_msgs/Image`` or ``CompressedImage``; the marker detected as ``bodyschema-detect``
does → ``sensor=pixel``: u, v). Each marker message is one row: the joint angles are interpolated
linearly to its time stamp between the joint states either side, when both are within ``tolerance_s``
of it; rows where the arm moves faster than ``max_velocity_rad_s`` (any joint) are dropped — the
marker and the encoders are not sampled at the same instant, and the arm sags and lags while it
moves — with the counts reported.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["BagTopics", "read_bag", "write_bag_dataset", "main"]

MARKER_KINDS = ("auto", "pose", "point", "tf", "image")
POSE_COLUMNS = ("x", "y", "z", "qw", "qx", "qy", "qz")


@dataclass(frozen=True)
class BagTopics:
    """What to read: the joint-state topic, the marker (a topic, or ``tf`` with ``tf_frames`` =
    (parent, child)), the joints in the data set's order (None: the first message's order),
    the matching tolerance, the standstill threshold, the stamp to use (``header`` or ``bag``:
    the time the recorder received it), and for images the marker to detect."""

    joint_topic: str = "/joint_states"
    marker_topic: str | None = None
    tf_frames: tuple[str, str] | None = None
    joints: tuple[str, ...] | None = None
    tolerance_s: float = 0.05
    max_velocity_rad_s: float = 0.02
    stamp: str = "header"
    marker: object = None  # a vision.markers.MarkerSpec for image topics (default: 4X4_50, id 0)

    def __post_init__(self) -> None:
        if (self.marker_topic is None) == (self.tf_frames is None):
            raise ValueError("give a marker topic or a TF frame pair (--tf PARENT CHILD), one of them")
        if not self.tolerance_s > 0:
            raise ValueError(f"--tolerance-s must be > 0, got {self.tolerance_s}")
        if not self.max_velocity_rad_s > 0:
            raise ValueError(f"--max-velocity must be > 0 rad/s, got {self.max_velocity_rad_s}")
        if self.stamp not in ("header", "bag"):
            raise ValueError(f"--stamp must be header or bag, got {self.stamp!r}")


@dataclass
class BagData:
    """The matched rows: joint names, angles (m, n), marker columns and values (m, d), and counts."""

    joint_names: list[str]
    theta: np.ndarray
    columns: tuple[str, ...]
    y: np.ndarray
    counts: Counter = field(default_factory=Counter)


def _stamp(msg, bag_time_ns: int, which: str) -> float:
    header = getattr(msg, "header", None)
    if which == "header" and header is not None and (header.stamp.sec or header.stamp.nanosec):
        return header.stamp.sec + header.stamp.nanosec / 1e9
    return bag_time_ns / 1e9


def _pose(p, q) -> list[float]:
    """x, y, z, qw, qx, qy, qz with qw ≥ 0 (the data sets' sign)."""
    quat = np.array([q.w, q.x, q.y, q.z], dtype=float)
    quat /= np.linalg.norm(quat)
    quat *= 1.0 if quat[0] >= 0 else -1.0
    return [p.x, p.y, p.z, *quat]


def _image_array(msg, msgtype: str) -> np.ndarray:
    import cv2

    if msgtype.endswith("CompressedImage"):
        image = cv2.imdecode(np.frombuffer(bytes(msg.data), np.uint8), cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise ValueError("a CompressedImage that OpenCV cannot decode")
        return image
    # encoding -> bytes a pixel and OpenCV's conversion to grey (None: grey already)
    encodings = {"mono8": (1, None), "8UC1": (1, None), "bgr8": (3, cv2.COLOR_BGR2GRAY), "rgb8": (3, cv2.COLOR_RGB2GRAY),
                 "bgra8": (4, cv2.COLOR_BGRA2GRAY), "rgba8": (4, cv2.COLOR_RGBA2GRAY)}  # fmt: skip
    if msg.encoding not in encodings:
        raise ValueError(f"image encoding '{msg.encoding}' is not read here (mono8, bgr8, rgb8, bgra8, rgba8)")
    channels, code = encodings[msg.encoding]
    data = np.frombuffer(bytes(msg.data), np.uint8).reshape(msg.height, msg.step)[:, : msg.width * channels]
    data = data.reshape(msg.height, msg.width, channels)
    if code is None:
        return data[..., 0]
    return cv2.cvtColor(np.ascontiguousarray(data), code)


def _compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Poses (x, y, z, qw, qx, qy, qz): a ∘ b (b expressed in a's child frame)."""
    from scipy.spatial.transform import Rotation

    rot_a = Rotation.from_quat(np.r_[a[4:], a[3]])
    x, y, z, w = (rot_a * Rotation.from_quat(np.r_[b[4:], b[3]])).as_quat()
    return np.r_[a[:3] + rot_a.apply(b[:3]), np.array([w, x, y, z]) * (1.0 if w >= 0 else -1.0)]


def read_bag(path: str | Path, topics: BagTopics) -> BagData:
    """The matched rows of the bag at ``path`` (a ROS 1 ``.bag`` file or a ROS 2 bag folder)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    if not path.exists():
        raise ValueError(f"{path}: no such bag")
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as exc:  # rosbags raises its own error types per format
        raise ValueError(f"{path}: not a ROS bag rosbags can read ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})") \
            from None  # fmt: skip
    try:
        available = {c.topic: c.msgtype for c in reader.connections}

        def need(topic: str, kinds: tuple[str, ...]) -> str:
            if topic not in available:
                raise ValueError(f"{path}: no topic '{topic}' in the bag (its topics: {', '.join(sorted(available))})")
            if not available[topic].endswith(kinds):
                raise ValueError(f"{path}: topic '{topic}' is {available[topic]}, not {' or '.join(kinds)}")
            return available[topic]

        need(topics.joint_topic, ("JointState",))
        marker_topics = ["/tf", "/tf_static"] if topics.tf_frames else [topics.marker_topic]
        if topics.tf_frames:
            need("/tf", ("TFMessage",))
            marker_type = "tf"
        else:
            msgtype = need(topics.marker_topic, ("PoseStamped", "PointStamped", "Image", "CompressedImage"))
            marker_type = ("pose" if msgtype.endswith("PoseStamped") else "point" if msgtype.endswith("PointStamped")
                           else "image")  # fmt: skip
        joint_t, joint_q, names = [], [], list(topics.joints) if topics.joints else None
        marker_t, marker_y, counts = [], [], Counter()
        static, dynamic = {}, {}  # (parent, child) -> pose; child -> list of (t, parent, pose)
        detector_spec = topics.marker
        if marker_type == "image":
            from bodyschema.vision.markers import MarkerSpec, detect_marker, marker_detector

            detector_spec = detector_spec or MarkerSpec()
            detector = marker_detector(detector_spec)
        wanted = [c for c in reader.connections if c.topic in [topics.joint_topic, *marker_topics]]
        for connection, bag_ns, raw in reader.messages(connections=wanted):
            msg = reader.deserialize(raw, connection.msgtype)
            if connection.topic == topics.joint_topic:
                if names is None:
                    names = list(msg.name)
                index = {n: i for i, n in enumerate(msg.name)}
                if any(n not in index for n in names):
                    counts["joint states without every joint"] += 1
                    continue
                joint_t.append(_stamp(msg, bag_ns, topics.stamp))
                joint_q.append([msg.position[index[n]] for n in names])
            elif marker_type == "tf":
                for tf in msg.transforms:
                    pose = np.array(_pose(tf.transform.translation, tf.transform.rotation))
                    key = (tf.header.frame_id.lstrip("/"), tf.child_frame_id.lstrip("/"))
                    if connection.topic == "/tf_static":
                        static[key] = pose
                    elif key[1] == topics.tf_frames[1].lstrip("/"):
                        dynamic.setdefault(key[1], []).append((_stamp(tf, bag_ns, topics.stamp), key[0], pose))
            else:
                t = _stamp(msg, bag_ns, topics.stamp)
                if marker_type == "pose":
                    marker_y.append(_pose(msg.pose.position, msg.pose.orientation))
                elif marker_type == "point":
                    marker_y.append([msg.point.x, msg.point.y, msg.point.z])
                else:
                    found = detect_marker(_image_array(msg, connection.msgtype), detector_spec, detector)
                    if not found.seen:
                        counts[f"images without the marker ({found.reason})"] += 1
                        continue
                    marker_y.append(list(found.centre))
                marker_t.append(t)
        if marker_type == "tf":
            marker_t, marker_y = _tf_rows(path, topics.tf_frames, static, dynamic)
        if not joint_t:
            raise ValueError(f"{path}: topic '{topics.joint_topic}' has no joint state with every joint "
                             f"({', '.join(names or [])})")  # fmt: skip
        if not marker_t:
            raise ValueError(f"{path}: no marker message on {topics.marker_topic}")  # tf: _tf_rows said why
    finally:
        reader.close()
    columns = {"pose": POSE_COLUMNS, "tf": POSE_COLUMNS, "point": ("x", "y", "z"), "image": ("u", "v")}[marker_type]
    theta, keep, why = match_joint_states(np.array(joint_t), np.array(joint_q), np.array(marker_t), topics.tolerance_s,
                                          topics.max_velocity_rad_s)  # fmt: skip
    counts.update(why)
    return BagData(names, theta[keep], columns, np.array(marker_y, dtype=float)[keep], counts)


def _tf_rows(path, frames, static, dynamic):
    """The child's pose in the parent frame at each dynamic transform of the child: its parent's
    chain of static transforms up to ``frames[0]`` composed in front."""
    parent, child = (f.lstrip("/") for f in frames)
    samples = dynamic.get(child)
    if not samples:
        raise ValueError(f"{path}: no transform on /tf with child frame '{child}'")
    up = {c: (p, pose) for (p, c), pose in static.items()}
    times, rows = [], []
    for t, frame, pose in samples:
        chain = pose
        while frame != parent:
            if frame not in up:
                raise ValueError(f"{path}: frame '{child}' is published in '{frame}', which has no static path to "
                                 f"'{parent}' (static frames: {', '.join(sorted(up)) or 'none'})")  # fmt: skip
            frame, step = up[frame]
            chain = _compose(step, chain)
        times.append(t)
        rows.append(list(chain))
    return times, rows


def match_joint_states(joint_t: np.ndarray, joint_q: np.ndarray, marker_t: np.ndarray, tolerance_s: float,
                       max_velocity_rad_s: float) -> tuple[np.ndarray, np.ndarray, Counter]:  # fmt: skip
    """Joint angles (m, n) at the marker times (m,) by linear interpolation between the joint states
    either side; ``keep`` (m,) is False where a neighbour is farther than ``tolerance_s`` or the arm's
    fastest joint moves faster than ``max_velocity_rad_s`` between them. Returns (theta, keep, reasons)."""
    order = np.argsort(joint_t, kind="stable")
    joint_t, joint_q = joint_t[order], joint_q[order]
    n = len(joint_t)
    hi = np.clip(np.searchsorted(joint_t, marker_t, side="right"), 1, n - 1) if n > 1 else np.zeros(len(marker_t), int)
    lo = np.maximum(hi - 1, 0)
    t0, t1 = joint_t[lo], joint_t[hi]
    gap = t1 - t0
    w = np.clip((marker_t - t0) / np.where(gap > 0, gap, 1.0), 0.0, 1.0)[:, None]
    theta = (1 - w) * joint_q[lo] + w * joint_q[hi]
    exact = (marker_t == t0) | (marker_t == t1)
    far = ~exact & ((np.abs(marker_t - t0) > tolerance_s) | (np.abs(t1 - marker_t) > tolerance_s))
    speed = np.abs(joint_q[hi] - joint_q[lo]).max(axis=1) / np.where(gap > 0, gap, np.inf)
    moving = ~far & (speed > max_velocity_rad_s)
    reasons = Counter({f"no joint state within {tolerance_s:g} s": int(far.sum()),
                       f"arm moving faster than {max_velocity_rad_s:g} rad/s": int(moving.sum())})  # fmt: skip
    return theta, ~(far | moving), +reasons


def write_bag_dataset(bag: str | Path, out: str | Path, topics: BagTopics, verbose: bool = True) -> BagData:
    """Read the bag and write the data set CSV (joint names, then the marker columns)."""
    import pandas as pd

    data = read_bag(bag, topics)
    if not len(data.theta):
        raise ValueError(f"{bag}: every marker message was dropped ({'; '.join(f'{n} {r}' for r, n in data.counts.items())})")
    table = pd.DataFrame(data.theta, columns=data.joint_names)
    table[list(data.columns)] = data.y
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(out, index=False, float_format="%.17g")
    if verbose:
        dropped = sum(data.counts.values())
        print(out)
        print(f"bodyschema-bag: {len(table)} rows written" + (f"; dropped {dropped} (" + "; ".join(
            f"{n} {r}" for r, n in data.counts.most_common()) + ")" if dropped else ""), file=sys.stderr)  # fmt: skip
    return data


def main(argv: list[str] | None = None) -> None:
    """``bodyschema-bag BAG --out data.csv``: a recorded data set from a ROS 1 or ROS 2 bag."""
    from bodyschema.vision.markers import MarkerSpec

    parser = argparse.ArgumentParser(prog="bodyschema-bag", description=(
        "Turn a ROS 1 (.bag) or ROS 2 (folder) bag of joint states and marker observations into a recorded data "
        "set for bodyschema-run world=dataset (rosbags; no ROS installation needed)."))  # fmt: skip
    parser.add_argument("bag", help="the bag: a ROS 1 .bag file or a ROS 2 bag folder")
    parser.add_argument("--out", required=True, help="data set CSV to write")
    parser.add_argument("--joint-topic", default=BagTopics.joint_topic, help="sensor_msgs/JointState topic")
    parser.add_argument("--marker-topic", default=None,
                        help="PoseStamped, PointStamped, Image or CompressedImage topic of the marker")
    parser.add_argument("--tf", nargs=2, default=None, metavar=("PARENT", "CHILD"),
                        help="the marker as a TF frame pair instead: CHILD's pose in PARENT")
    parser.add_argument("--joints", nargs="+", default=None, help="joint names in the data set's order")
    parser.add_argument("--tolerance-s", type=float, default=BagTopics.tolerance_s,
                        help="a joint state either side of a marker message within this many seconds")
    parser.add_argument("--max-velocity", type=float, default=BagTopics.max_velocity_rad_s,
                        help="drop rows where a joint moves faster than this (rad/s)")
    parser.add_argument("--stamp", choices=("header", "bag"), default=BagTopics.stamp,
                        help="match header stamps (default) or the times the recorder received the messages")
    parser.add_argument("--dictionary", default=MarkerSpec.dictionary, help="image topics: the marker's ArUco dictionary")
    parser.add_argument("--marker-id", type=int, default=MarkerSpec.marker_id, help="image topics: the marker's id")
    args = parser.parse_args(argv)
    try:
        from bodyschema.results import check_output_file

        topics = BagTopics(args.joint_topic, args.marker_topic, tuple(args.tf) if args.tf else None,
                           tuple(args.joints) if args.joints else None, args.tolerance_s, args.max_velocity, args.stamp,
                           MarkerSpec(args.dictionary, args.marker_id))  # fmt: skip
        check_output_file(args.out, "--out")
        write_bag_dataset(args.bag, args.out, topics)
    except ValueError as exc:
        print(f"bodyschema-bag: error: {exc}", file=sys.stderr)
        sys.exit(2)
