"""Importing a teaching session from a ROS 2 bag (imfurn.io.rosbag, optional extra)."""

from __future__ import annotations

import numpy as np
import pytest

rosbags = pytest.importorskip("rosbags")

from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from imfurn.errors import FormatError  # noqa: E402
from imfurn.io.rosbag import BagTopics, session_from_bag  # noqa: E402
from imfurn.io.session import TeachSession  # noqa: E402
from imfurn.modeling import build_model  # noqa: E402
from imfurn.sim import simulate_session  # noqa: E402

TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types
TS1 = get_typestore(Stores.ROS1_NOETIC)
START = 1_700_000_000.0  # a wall-clock epoch, as a real recorder would stamp


def write_bag(session: TeachSession, path, *, drop: str | None = None, ros1: bool = False) -> None:
    """The session as a robot's recorder would have written it (joint states and odometry at
    the log's rate, the two images, camera info, the scan as an organised PointCloud2), as a
    ROS 2 bag folder or a ROS 1 ``.bag`` file."""
    ts = TS1 if ros1 else TS
    T = ts.types  # noqa: N806 - the message classes, by ROS name

    def header(t: float, frame: str = ""):
        sec = int(t)
        stamp = T["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((t - sec) * 1e9)))
        extra = {"seq": 0} if ros1 else {}
        return T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame, **extra)

    robot = session.manipulator()
    laser = robot.spec.laser_frame
    with (Writer1(path) if ros1 else Writer(path, version=9)) as w:
        c = {
            name: w.add_connection(topic, mtype, typestore=ts)
            for name, topic, mtype in [
                ("js", "/joint_states", "sensor_msgs/msg/JointState"),
                ("odom", "/odom", "nav_msgs/msg/Odometry"),
                ("img", "/camera/image_raw", "sensor_msgs/msg/Image"),
                ("info", "/camera/camera_info", "sensor_msgs/msg/CameraInfo"),
                ("pts", "/scan_cloud", "sensor_msgs/msg/PointCloud2"),
            ]
            if name != drop
        }

        def put(name, t, msg):
            if name in c:
                ser = ts.serialize_ros1 if ros1 else ts.serialize_cdr
                w.write(c[name], int(t * 1e9), ser(msg, msg.__msgtype__))

        P, Q, Tw = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"], T[
            "geometry_msgs/msg/Twist"]
        V = T["geometry_msgs/msg/Vector3"]
        for i, s in enumerate(session.log.samples):
            t = START + s.t
            names = list(s.joints) + ["gripper_finger"]
            pos = np.array(list(s.joints.values()) + [s.gripper], dtype=np.float64)
            put("js", t, T["sensor_msgs/msg/JointState"](header=header(t), name=names,
                position=pos, velocity=np.zeros(0), effort=np.zeros(0)))
            pose = T["geometry_msgs/msg/Pose"](
                position=P(x=s.x, y=s.y, z=0.0),
                orientation=Q(x=0.0, y=0.0, z=np.sin(s.phi / 2), w=np.cos(s.phi / 2)))
            put("odom", t, T["nav_msgs/msg/Odometry"](
                header=header(t, "odom"), child_frame_id="base",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose,
                                                              covariance=np.zeros(36)),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=Tw(linear=V(x=0.0, y=0.0, z=0.0), angular=V(x=0.0, y=0.0, z=0.0)),
                    covariance=np.zeros(36))))
            for name, cap in session.captures.items():
                if cap.sample != i:
                    continue
                img = session.images[name]
                put("img", t, T["sensor_msgs/msg/Image"](
                    header=header(t, "camera"), height=img.shape[0], width=img.shape[1],
                    encoding="bgr8", is_bigendian=0, step=img.shape[1] * 3,
                    data=img.reshape(-1).copy()))
                k = session.camera
                mats = dict(d=np.zeros(5), k=k.K.reshape(-1), r=np.eye(3).reshape(-1),
                            p=np.zeros(12))
                if ros1:  # ROS 1 spells them D, K, R, P
                    mats = {key.upper(): v for key, v in mats.items()}
                put("info", t, T["sensor_msgs/msg/CameraInfo"](
                    header=header(t, "camera"), height=k.height, width=k.width,
                    distortion_model="plumb_bob", **mats, binning_x=0, binning_y=0,
                    roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0,
                                                               width=0, do_rectify=False)))
            if i == session.scan.sample:
                pts = np.asarray(session.scan_points, dtype=np.float32)
                h, wd = pts.shape[:2] if pts.ndim == 3 else (1, len(pts))
                F = T["sensor_msgs/msg/PointField"]
                put("pts", t, T["sensor_msgs/msg/PointCloud2"](
                    header=header(t, laser), height=h, width=wd,
                    fields=[F(name=n, offset=4 * j, datatype=7, count=1)
                            for j, n in enumerate("xyz")],
                    is_bigendian=False, point_step=12, row_step=12 * wd,
                    data=np.frombuffer(pts.tobytes(), dtype=np.uint8).copy(), is_dense=False))


@pytest.fixture(scope="module")
def recorded():
    session, truth = simulate_session("rotating_door", seed=6)
    return session, truth


@pytest.mark.parametrize("ros1", [False, True], ids=["ros2", "ros1"])
def test_a_bag_becomes_the_same_session(recorded, tmp_path, ros1) -> None:
    session, truth = recorded
    bag = tmp_path / ("teach.bag" if ros1 else "bag")
    write_bag(session, bag, ros1=ros1)
    got = session_from_bag(bag, topics=BagTopics(gripper_joint="gripper_finger"))
    assert abs(got.n_samples - session.n_samples) <= 1
    assert np.array_equal(got.before, session.before) and np.array_equal(got.after, session.after)
    assert got.camera == session.camera
    assert np.allclose(got.scan_points, session.scan_points, atol=1e-6, equal_nan=True)
    # resampled on a 0.3 s clock: the recorded states, up to the recorder's timing jitter
    n = min(got.n_samples, session.n_samples)
    assert np.allclose(got.configurations()[:n, :3], session.configurations()[:n, :3], atol=0.03)
    # the bundle round-trips and models like the original
    back = TeachSession.load(got.save(tmp_path / "bundle"))
    a, b = build_model(back), build_model(session)
    assert a.kind == b.kind == "rotating_door"
    assert a.articulation.radius == pytest.approx(b.articulation.radius, abs=0.02)


def test_a_bag_without_a_needed_topic(recorded, tmp_path) -> None:
    session, _ = recorded
    write_bag(session, tmp_path / "bag", drop="odom")
    with pytest.raises(FormatError, match="no topic '/odom'") as exc:
        session_from_bag(tmp_path / "bag")
    assert exc.value.field == "topics.odometry"


def test_a_joint_the_robot_has_is_missing(recorded, tmp_path) -> None:
    session, _ = recorded
    write_bag(session, tmp_path / "bag")
    with pytest.raises(FormatError, match="never in the joint states"):
        session_from_bag(tmp_path / "bag", topics=BagTopics(gripper_joint="no_such_finger"))


def test_not_a_bag(tmp_path) -> None:
    (tmp_path / "junk.bag").write_bytes(b"\x00" * 64)
    with pytest.raises(FormatError, match="cannot read the bag"):
        session_from_bag(tmp_path / "junk.bag")


def test_cli_import_bag(recorded, tmp_path, capsys) -> None:
    from imfurn.cli import main

    session, _ = recorded
    write_bag(session, tmp_path / "bag")
    out = tmp_path / "bundle"
    assert main(["import-bag", str(tmp_path / "bag"), "--out", str(out),
                 "--gripper-joint", "gripper_finger"]) == 0
    assert TeachSession.load(out).log.samples[0].gripper is not None
    assert main(["import-bag", str(tmp_path / "bag"), "--out", str(out)]) == 2  # exists
    assert main(["import-bag", str(tmp_path / "bag"), "--out", str(tmp_path / "b2"),
                 "--image", "/nope"]) == 2
    assert "/nope" in capsys.readouterr().err
