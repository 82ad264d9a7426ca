"""ROS bags → data sets: bags written here with rosbags (ROS 1 and ROS 2) from known joint and marker
streams at different rates with jitter, read back to the rows they were made from."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from bodyschema import robots
from bodyschema.bags import BagTopics, match_joint_states, read_bag

BIN = Path(sys.executable).parent
ROBOT = robots.load("baltazar4")
NAMES = list(ROBOT.joint_names)
HOLD_S, MOVE_S = 1.0, 0.6
CAMERA_IN_WORLD = Rotation.from_euler("zx", [30.0, -20.0], degrees=True)  # the TF bags' static camera frame  # each configuration held, then a straight move to the next


def _schedule(n_holds, seed):
    """Held configurations (n, 4) and the joint angles at any time (a hold, then a linear move)."""
    held = ROBOT.sample(np.random.default_rng(seed), n_holds)

    def q_at(t):
        k, s = divmod(t, HOLD_S + MOVE_S)
        k = min(int(k), n_holds - 1)
        if s <= HOLD_S or k == n_holds - 1:
            return held[k], k
        w = (s - HOLD_S) / MOVE_S
        return (1 - w) * held[k] + w * held[k + 1], None
    return held, q_at


def _stamp(typestore, t):
    Time = typestore.types["builtin_interfaces/msg/Time"]
    return Time(sec=int(t), nanosec=int(round((t - int(t)) * 1e9)))


def _header(typestore, t, frame, ros1):
    Header = typestore.types["std_msgs/msg/Header"]
    return Header(seq=0, stamp=_stamp(typestore, t), frame_id=frame) if ros1 else Header(stamp=_stamp(typestore, t),
                                                                                          frame_id=frame)  # fmt: skip


def write_bag(path, ros1, marker="pose", n_holds=6, seed=0, joint_hz=100.0, marker_hz=15.0, jitter_s=0.003):
    """A bag of /joint_states (joint_hz) and the marker (marker_hz), stamps jittered; the bag's own times
    are the stamps plus a 2 ms transport delay. Returns (held configurations, what each hold shows)."""
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in typestore.types:  # ROS 1's store has no tf2_msgs
        from rosbags.typesys import get_types_from_msg

        typestore.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    T = typestore.types
    held, q_at = _schedule(n_holds, seed)
    rng = np.random.default_rng(seed + 1)
    duration = n_holds * (HOLD_S + MOVE_S) - MOVE_S
    if ros1:
        from rosbags.rosbag1 import Writer

        writer, serialize = Writer(path), typestore.serialize_ros1
    else:
        from rosbags.rosbag2 import Writer

        writer, serialize = Writer(path, version=8), typestore.serialize_cdr
    kinds = {"pose": "geometry_msgs/msg/PoseStamped", "point": "geometry_msgs/msg/PointStamped",
             "tf": "tf2_msgs/msg/TFMessage"}  # fmt: skip
    shown = {}
    with writer:
        joints = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=typestore)
        topic = "/tf" if marker == "tf" else "/marker"
        markers = writer.add_connection(topic, kinds[marker], typestore=typestore)
        static = writer.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=typestore) if marker == "tf" else None
        events = [(t, "j") for t in np.arange(0.0, duration, 1 / joint_hz)]
        events += [(t, "m") for t in np.arange(0.03, duration, 1 / marker_hz)]
        if static is not None:
            events.append((0.0, "s"))
        for t0, kind in sorted(events):
            t = max(0.0, t0 + rng.uniform(-jitter_s, jitter_s))
            bag_ns = int(round((t + 0.002) * 1e9)) + 10**9
            t += 1.0  # stamps from 1 s
            q, hold = q_at(t - 1.0)
            if kind == "j":
                msg = T["sensor_msgs/msg/JointState"](header=_header(typestore, t, "", ros1), name=NAMES,
                                                      position=np.asarray(q, float), velocity=np.zeros(0),
                                                      effort=np.zeros(0))  # fmt: skip
                writer.write(joints, bag_ns, serialize(msg, "sensor_msgs/msg/JointState"))
                continue
            Vector3, Quaternion = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
            if kind == "s":  # the camera's frame in the world, a static transform: 0.1 m along x, turned about z
                sx, sy, sz, sw = CAMERA_IN_WORLD.as_quat()
                tf = T["geometry_msgs/msg/TransformStamped"](header=_header(typestore, t, "world", ros1),
                                                             child_frame_id="camera",
                                                             transform=T["geometry_msgs/msg/Transform"](
                                                                 translation=Vector3(x=0.1, y=0.0, z=0.0),
                                                                 rotation=Quaternion(x=sx, y=sy, z=sz, w=sw)))  # fmt: skip
                writer.write(static, bag_ns, serialize(T["tf2_msgs/msg/TFMessage"](transforms=[tf]), kinds["tf"]))
                continue
            p = ROBOT.chain.forward(np.asarray(q)[None])[0]
            quat = Rotation.from_rotvec(np.asarray(q)[:3]).as_quat()  # some orientation that moves with q
            if hold is not None:
                shown.setdefault(hold, []).append(np.r_[p, quat[3], quat[:3]])
            Point = T["geometry_msgs/msg/Point"]
            if marker == "point":
                msg = T["geometry_msgs/msg/PointStamped"](header=_header(typestore, t, "world", ros1),
                                                          point=Point(x=p[0], y=p[1], z=p[2]))  # fmt: skip
            elif marker == "pose":
                msg = T["geometry_msgs/msg/PoseStamped"](header=_header(typestore, t, "world", ros1),
                                                         pose=T["geometry_msgs/msg/Pose"](
                                                             position=Point(x=p[0], y=p[1], z=p[2]),
                                                             orientation=Quaternion(x=quat[0], y=quat[1], z=quat[2],
                                                                                    w=quat[3])))  # fmt: skip
            else:  # the marker in the camera frame
                inv = CAMERA_IN_WORLD.inv()
                pc = inv.apply(p - np.array([0.1, 0.0, 0.0]))
                qc = (inv * Rotation.from_quat(quat)).as_quat()
                tf = T["geometry_msgs/msg/TransformStamped"](header=_header(typestore, t, "camera", ros1),
                                                             child_frame_id="marker",
                                                             transform=T["geometry_msgs/msg/Transform"](
                                                                 translation=Vector3(x=pc[0], y=pc[1], z=pc[2]),
                                                                 rotation=Quaternion(x=qc[0], y=qc[1], z=qc[2],
                                                                                     w=qc[3])))  # fmt: skip
                msg = T["tf2_msgs/msg/TFMessage"](transforms=[tf])
            writer.write(markers, bag_ns, serialize(msg, kinds[marker]))
    return held, shown


def _sign(rows):
    rows = np.array(rows, float)
    rows[:, 3:] *= np.where(rows[:, 3:4] < 0, -1.0, 1.0)
    return rows


@pytest.mark.parametrize("ros1, marker", [(False, "pose"), (True, "pose"), (False, "point"), (True, "tf")],
                         ids=["ros2-pose", "ros1-pose", "ros2-point", "ros1-tf"])  # fmt: skip
def test_a_bag_round_trips_to_the_rows_it_was_made_from(tmp_path, ros1, marker):
    """Every marker message during a hold is a row with the held angles (the interpolation between equal
    neighbours is exact) and the marker as sent; every one during a move is dropped and counted."""
    bag = tmp_path / ("run.bag" if ros1 else "run")
    held, shown = write_bag(bag, ros1, marker)
    topics = BagTopics(marker_topic=None if marker == "tf" else "/marker",
                       tf_frames=("world", "marker") if marker == "tf" else None)  # fmt: skip
    data = read_bag(bag, topics)
    assert data.joint_names == NAMES
    expected_theta = np.vstack([np.repeat(held[k][None], len(v), axis=0) for k, v in sorted(shown.items())])
    expected_y = _sign(np.vstack([v for _, v in sorted(shown.items())]))
    # holds begin and end with the move either side: a message within a jitter of its edge may be dropped
    assert len(expected_y) - 6 <= len(data.theta) <= len(expected_y)
    for theta, y in zip(data.theta, data.y):
        k = int(np.argmin(np.abs(held - theta).max(axis=1)))
        np.testing.assert_allclose(theta, held[k], rtol=0, atol=1e-12)
        want = expected_y[np.abs(expected_theta - theta).max(axis=1) < 1e-12]
        if marker == "point":
            want = want[:, :3]
        assert np.abs(want - y).max(axis=1).min() < 1e-9
    moving = sum(v for r, v in data.counts.items() if "moving" in r)
    total = len(np.arange(0.03, 6 * (HOLD_S + MOVE_S) - MOVE_S, 1 / 15.0))  # the marker messages written
    assert moving == total - len(data.theta) and moving >= 5 * MOVE_S * 15 - 6
    assert data.columns == (("x", "y", "z") if marker == "point" else ("x", "y", "z", "qw", "qx", "qy", "qz"))


def test_joint_states_are_interpolated_to_the_marker_time_within_the_tolerance():
    t = np.array([0.0, 0.1, 0.2, 0.5])
    q = np.array([[0.0], [0.01], [0.02], [0.02]])
    theta, keep, reasons = match_joint_states(t, q, np.array([0.05, 0.15, 0.3, 0.5, 0.62, -0.01, -0.2]), 0.11, 0.5)
    np.testing.assert_allclose(theta[:2, 0], [0.005, 0.015], rtol=0, atol=1e-15)
    # 0.3: 0.2 s from its later neighbour; before the first or after the last state: kept only within 0.11 s
    assert keep.tolist() == [True, True, False, True, False, True, False]
    assert reasons == {"no joint state within 0.11 s": 3}
    _, keep, reasons = match_joint_states(t, q, np.array([0.05]), 0.11, 0.05)  # 0.1 rad/s > 0.05
    assert not keep[0] and reasons == {"arm moving faster than 0.05 rad/s": 1}
    # one joint state only: its angles, held (no 0/0); two stamped alike count as still, the first's angles
    theta, keep, _ = match_joint_states(np.array([0.2]), np.array([[0.3]]), np.array([0.2, 0.25]), 0.11, 0.05)
    assert theta[:, 0].tolist() == [0.3, 0.3] and keep.all()
    theta, keep, _ = match_joint_states(np.array([0.2, 0.2]), np.array([[0.3], [0.4]]), np.array([0.2]), 0.11, 0.05)
    assert theta[:, 0].tolist() == [0.3] and keep.all()
    # just outside the states but within the tolerance of both neighbours: the end angles, held, not extrapolated
    theta, keep, _ = match_joint_states(np.array([0.1, 0.2, 0.25]), np.array([[0.0], [0.02], [0.025]]),
                                        np.array([0.28, 0.095]), 0.11, 0.5)  # fmt: skip
    assert theta[:, 0].tolist() == [0.025, 0.0] and keep.tolist() == [True, True]
    # two joint states: interpolated between them
    theta, keep, _ = match_joint_states(np.array([0.0, 0.1]), np.array([[0.0], [0.01]]), np.array([0.025]), 0.11, 0.5)
    np.testing.assert_allclose(theta[:, 0], [0.0025], rtol=0, atol=1e-15)
    assert keep.tolist() == [True]
    # "within" includes the tolerance itself: a marker exactly 0.25 s from both neighbours is kept
    _, keep, _ = match_joint_states(np.array([0.0, 0.5]), np.array([[0.0], [0.0]]), np.array([0.25]), 0.25, 0.5)
    assert keep.tolist() == [True]


def test_the_bag_command_writes_a_data_set_the_runner_learns_from(tmp_path):
    write_bag(tmp_path / "run", False, "point", n_holds=40, seed=3)
    out = tmp_path / "data.csv"
    res = subprocess.run([str(BIN / "bodyschema-bag"), str(tmp_path / "run"), "--marker-topic", "/marker", "--out",
                          str(out)], capture_output=True, text=True)  # fmt: skip
    assert res.returncode == 0, res.stderr
    written = int(res.stderr.split("bodyschema-bag: ")[1].split(" rows")[0])
    assert written == len(pd.read_csv(out)) and "arm moving faster than 0.02 rad/s" in res.stderr
    assert pd.read_csv(out).columns.tolist() == NAMES + ["x", "y", "z"]
    run = subprocess.run([str(BIN / "bodyschema-run"), "world=dataset", f"world.path={out}", "robot=baltazar4",
                          "steps=60", "eval_every=60", "noise.measurement_var_m2=1e-6", f"hydra.run.dir={tmp_path / 'o'}"],
                         capture_output=True, text=True)  # fmt: skip
    assert run.returncode == 0, run.stderr[-800:]


@pytest.mark.parametrize("args, message", [
    (["--marker-topic", "/pose"], "no topic '/pose' in the bag (its topics: /joint_states, /marker)"),
    (["--marker-topic", "/joint_states"], "topic '/joint_states' is sensor_msgs/msg/JointState, not PoseStamped"),
    (["--marker-topic", "/marker", "--joint-topic", "/marker"], "topic '/marker' is geometry_msgs/msg/PointStamped, not JointState"),
    (["--marker-topic", "/marker", "--joints", "elbow", "wrist"], "has no joint state with every joint (elbow, wrist)"),
    (["--tf", "world", "marker"], "no topic '/tf' in the bag"),
])  # fmt: skip
def test_bag_errors_are_one_line(tmp_path, args, message):
    write_bag(tmp_path / "run", False, "point", n_holds=2)
    res = subprocess.run([str(BIN / "bodyschema-bag"), str(tmp_path / "run"), "--out", str(tmp_path / "d.csv"), *args],
                         capture_output=True, text=True)  # fmt: skip
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and message in res.stderr, res.stderr
    assert res.stderr.startswith(f"bodyschema-bag: error: {tmp_path / 'run'}: ")


def test_an_image_topic_is_detected_into_pixel_rows(tmp_path):
    """mono8 sensor_msgs/Image frames of a marker pasted at known places: each row's (u, v) is the
    marker's centre (pixel centres at integers: offset + (side − 1) / 2) with the held angles."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    from bodyschema.vision.markers import MarkerSpec, marker_image

    typestore = get_typestore(Stores.ROS2_HUMBLE)
    T = typestore.types
    marker = marker_image(MarkerSpec("4X4_50", 2), 96, 16)
    held = ROBOT.sample(np.random.default_rng(9), 5)
    centres = []
    with Writer(tmp_path / "cam", version=8) as writer:
        joints = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=typestore)
        images = writer.add_connection("/camera/image_raw", "sensor_msgs/msg/Image", typestore=typestore)
        for k, q in enumerate(held):
            for t in np.arange(0.0, 0.5, 0.01) + 1.0 + k:
                msg = T["sensor_msgs/msg/JointState"](header=_header(typestore, t, "", False), name=NAMES,
                                                      position=q, velocity=np.zeros(0), effort=np.zeros(0))  # fmt: skip
                writer.write(joints, int(t * 1e9), typestore.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
            frame = np.full((240, 320), 255, np.uint8)
            x, y = 20 + 40 * k, 20 + 20 * k
            frame[y : y + 128, x : x + 128] = marker
            centres.append([x + 16 + 47.5, y + 16 + 47.5])
            t = 1.25 + k
            if k:  # colour frames (bgr8, rgb8: 3 bytes a pixel; bgra8, rgba8: 4, opaque) among the grey ones
                encoding = ("bgr8", "rgb8", "bgra8", "rgba8")[k - 1]
                channels = [frame] * 3 + ([np.full_like(frame, 255)] if encoding.endswith("a8") else [])
                data, step = np.stack(channels, axis=2).ravel(), len(channels) * 320
            else:
                data, encoding, step = frame.ravel(), "mono8", 320
            msg = T["sensor_msgs/msg/Image"](header=_header(typestore, t, "camera", False), height=240, width=320,
                                             encoding=encoding, is_bigendian=0, step=step, data=data)  # fmt: skip
            writer.write(images, int(t * 1e9), typestore.serialize_cdr(msg, "sensor_msgs/msg/Image"))
    data = read_bag(tmp_path / "cam", BagTopics(marker_topic="/camera/image_raw", marker=MarkerSpec("4X4_50", 2)))
    assert data.columns == ("u", "v")
    np.testing.assert_allclose(data.theta, held, rtol=0, atol=1e-12)
    np.testing.assert_allclose(data.y, centres, rtol=0, atol=0.05)


def test_a_message_is_timed_by_its_header_stamp_or_by_when_the_recorder_got_it():
    from types import SimpleNamespace

    from bodyschema.bags import _stamp

    stamped = SimpleNamespace(header=SimpleNamespace(stamp=SimpleNamespace(sec=5, nanosec=250_000_000)))
    unstamped = SimpleNamespace(header=SimpleNamespace(stamp=SimpleNamespace(sec=0, nanosec=0)))
    assert _stamp(stamped, 7_000_000_000, "header") == 5.25 and _stamp(stamped, 7_000_000_000, "bag") == 7.0
    assert _stamp(unstamped, 7_000_000_000, "header") == 7.0  # a zero stamp: the publisher never set it
    assert _stamp(SimpleNamespace(), 7_500_000_000, "header") == 7.5  # no header at all
    whole_second = SimpleNamespace(header=SimpleNamespace(stamp=SimpleNamespace(sec=5, nanosec=0)))
    assert _stamp(whole_second, 7_000_000_000, "header") == 5.0  # a set stamp on the second is still set


def test_composed_poses_are_scipys_product_with_a_non_negative_qw():
    from bodyschema.bags import _compose

    a = np.r_[0.1, 0.2, 0.3, np.roll(Rotation.from_euler("z", 170, degrees=True).as_quat(), 1)]
    b = np.r_[0.0, 0.5, 0.0, np.roll(Rotation.from_euler("z", 100, degrees=True).as_quat(), 1)]
    pose = _compose(a, b)  # 270° about z: scipy's quaternion has w < 0, the data sets' sign has w >= 0
    assert pose[3] >= 0
    np.testing.assert_allclose(pose[:3], [0.1 - 0.5 * np.sin(np.radians(170)), 0.2 + 0.5 * np.cos(np.radians(170)), 0.3],
                               atol=1e-12)  # fmt: skip
    turned = Rotation.from_quat(np.r_[pose[4:], pose[3]])
    assert turned.approx_equal(Rotation.from_euler("z", 270, degrees=True), atol=1e-12)


def test_a_pose_is_normalised_with_a_non_negative_qw():
    from types import SimpleNamespace

    from bodyschema.bags import _pose

    position = SimpleNamespace(x=0.1, y=-0.2, z=0.3)
    for w, x, y, z in ((-2.0, 0.0, 0.0, 2.0), (0.0, -1.0, 0.0, 0.0), (0.6, 0.0, -0.8, 0.0)):
        pose = _pose(position, SimpleNamespace(w=w, x=x, y=y, z=z))
        sign = -1.0 if w < 0 else 1.0  # the same rotation, its qw made non-negative
        np.testing.assert_allclose(pose, [0.1, -0.2, 0.3, *(sign * np.array([w, x, y, z]) / np.linalg.norm([w, x, y, z]))],
                                   rtol=0, atol=1e-15)  # fmt: skip


def test_a_single_channel_image_of_either_name_is_its_bytes_row_by_row():
    """mono8 and 8UC1 frames, rows padded to a longer step (as drivers do): the image is the bytes of each row."""
    from types import SimpleNamespace

    from bodyschema.bags import _image_array

    pixels = np.arange(12, dtype=np.uint8).reshape(3, 4) * 20
    padded = np.hstack([pixels, np.full((3, 2), 7, np.uint8)])  # step 6 bytes for a 4 px row
    for encoding in ("mono8", "8UC1"):
        msg = SimpleNamespace(encoding=encoding, height=3, width=4, step=6, data=padded.ravel())
        assert np.array_equal(_image_array(msg, "sensor_msgs/msg/Image"), pixels)


def test_bag_topics_are_immutable_and_hashable():
    from dataclasses import FrozenInstanceError

    topics = BagTopics(marker_topic="/marker")
    with pytest.raises(FrozenInstanceError):
        topics.tolerance_s = 1.0
    assert hash(topics) == hash(BagTopics(marker_topic="/marker"))


def _bag_command(argv, capsys):
    """(exit code, stderr) of ``bodyschema-bag ARGV``, asked in-process."""
    from bodyschema.bags import main

    with pytest.raises(SystemExit) as stop:
        main([str(a) for a in argv])
    return stop.value.code, capsys.readouterr().err


def test_what_is_not_a_bag_is_one_line_with_rosbags_first_line(tmp_path, capsys):
    (tmp_path / "x.bag").write_text("not a bag\n")
    code, err = _bag_command([tmp_path / "x.bag", "--marker-topic", "/m", "--out", tmp_path / "d.csv"], capsys)
    assert code == 2 and err == f"bodyschema-bag: error: {tmp_path / 'x.bag'}: not a ROS bag rosbags can read (File magic is invalid.)\n"
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "metadata.yaml").write_text("a: [1\n")  # rosbags' YAML error runs over eight lines
    code, err = _bag_command([tmp_path / "run", "--marker-topic", "/m", "--out", tmp_path / "d.csv"], capsys)
    assert code == 2 and err.count("\n") == 1, err
    assert err.endswith(f"rosbags can read (Could not load YAML from {tmp_path / 'run' / 'metadata.yaml'}: "
                        "while parsing a flow sequence)\n")  # fmt: skip


@pytest.mark.parametrize("flag, value, message", [
    ("--tolerance-s", "0", "--tolerance-s must be > 0, got 0.0"),
    ("--tolerance-s", "-0.5", "--tolerance-s must be > 0, got -0.5"),
    ("--max-velocity", "0", "--max-velocity must be > 0 rad/s, got 0.0"),
])  # fmt: skip
def test_a_tolerance_or_velocity_that_is_not_positive_is_refused(tmp_path, capsys, flag, value, message):
    write_bag(tmp_path / "run", False, "point", n_holds=2)
    code, err = _bag_command([tmp_path / "run", "--marker-topic", "/marker", "--out", tmp_path / "d.csv", flag, value],
                             capsys)  # fmt: skip
    assert code == 2 and err == f"bodyschema-bag: error: {message}\n"


def test_the_command_matches_within_50_ms_unless_told(tmp_path, capsys):
    """Joint states at 8 Hz are 125 ms apart: no marker message has one on each side within the default
    50 ms; with --tolerance-s 0.07, those between 55 and 70 ms from both are kept."""
    write_bag(tmp_path / "run", False, "point", n_holds=3, joint_hz=8.0)
    args = [tmp_path / "run", "--marker-topic", "/marker", "--out", tmp_path / "d.csv"]
    code, err = _bag_command(args, capsys)
    assert code == 2 and "every marker message was dropped (" in err and "no joint state within 0.05 s" in err, err
    from bodyschema.bags import main

    main([str(a) for a in args] + ["--tolerance-s", "0.07"])
    err = capsys.readouterr().err
    kept = len(pd.read_csv(tmp_path / "d.csv"))
    assert 2 <= kept <= 10 and f"{kept} rows written" in err and "no joint state within 0.07 s" in err, err  # measured 5
