"""Importing a teaching session from a ROS 2 bag (imfurn.io.rosbag, optional extra)."""

from __future__ import annotations

import dataclasses
import os
import signal
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

rosbags = pytest.importorskip("rosbags")

from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from imfurn.errors import FormatError, InputError  # noqa: E402
from imfurn.io.rosbag import BagTopics, session_from_bag  # noqa: E402
from imfurn.io.session import TeachSession  # noqa: E402
from imfurn.model.build import build_model  # noqa: E402
from imfurn.sim import simulate_session  # noqa: E402

TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types
TS1 = get_typestore(Stores.ROS1_NOETIC)
START = 1_700_000_000.0  # a wall-clock epoch, as a real recorder would stamp


def write_bag(
    session: TeachSession,
    path,
    *,
    drop: str | None = None,
    ros1: bool = False,
    edit: Callable[[str, int, Any], Any] | None = None,
) -> None:
    """The session as a robot's recorder would have written it (joint states and odometry at
    the log's rate, the two images, camera info, the scan as an organised PointCloud2), as a
    ROS 2 bag folder or a ROS 1 ``.bag`` file.  ``edit(name, i, msg)`` may replace a message
    (``name`` as in ``drop``, ``i`` the sample) before it is written."""
    ts = TS1 if ros1 else TS
    T = ts.types  # noqa: N806 - the message classes, by ROS name

    def header(t: float, frame: str = ""):
        sec = int(t)
        stamp = T["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((t - sec) * 1e9)))
        extra = {"seq": 0} if ros1 else {}
        return T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame, **extra)

    robot = session.manipulator()
    laser = robot.spec.laser_frame
    with Writer1(path) if ros1 else Writer(path, version=9) as w:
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

        def put(name, t, msg, i=-1):
            if edit is not None:
                msg = edit(name, i, msg)
            if name in c:
                ser = ts.serialize_ros1 if ros1 else ts.serialize_cdr
                w.write(c[name], int(t * 1e9), ser(msg, msg.__msgtype__))

        P, Q, Tw = (
            T["geometry_msgs/msg/Point"],
            T["geometry_msgs/msg/Quaternion"],
            T["geometry_msgs/msg/Twist"],
        )
        V = T["geometry_msgs/msg/Vector3"]
        for i, s in enumerate(session.log.samples):
            t = START + s.t
            names = list(s.joints) + ["gripper_finger"]
            pos = np.array(list(s.joints.values()) + [s.gripper], dtype=np.float64)
            put(
                "js",
                t,
                T["sensor_msgs/msg/JointState"](
                    header=header(t),
                    name=names,
                    position=pos,
                    velocity=np.zeros(0),
                    effort=np.zeros(0),
                ),
                i,
            )
            pose = T["geometry_msgs/msg/Pose"](
                position=P(x=s.x, y=s.y, z=0.0),
                orientation=Q(x=0.0, y=0.0, z=np.sin(s.phi / 2), w=np.cos(s.phi / 2)),
            )
            put(
                "odom",
                t,
                T["nav_msgs/msg/Odometry"](
                    header=header(t, "odom"),
                    child_frame_id="base",
                    pose=T["geometry_msgs/msg/PoseWithCovariance"](
                        pose=pose, covariance=np.zeros(36)
                    ),
                    twist=T["geometry_msgs/msg/TwistWithCovariance"](
                        twist=Tw(linear=V(x=0.0, y=0.0, z=0.0), angular=V(x=0.0, y=0.0, z=0.0)),
                        covariance=np.zeros(36),
                    ),
                ),
            )
            for name, cap in session.captures.items():
                if cap.sample != i:
                    continue
                img = session.images[name]
                put(
                    "img",
                    t,
                    T["sensor_msgs/msg/Image"](
                        header=header(t, "camera"),
                        height=img.shape[0],
                        width=img.shape[1],
                        encoding="bgr8",
                        is_bigendian=0,
                        step=img.shape[1] * 3,
                        data=img.reshape(-1).copy(),
                    ),
                    i,
                )
                k = session.camera
                mats = dict(
                    d=np.zeros(5), k=k.K.reshape(-1), r=np.eye(3).reshape(-1), p=np.zeros(12)
                )
                if ros1:  # ROS 1 spells them D, K, R, P
                    mats = {key.upper(): v for key, v in mats.items()}
                put(
                    "info",
                    t,
                    T["sensor_msgs/msg/CameraInfo"](
                        header=header(t, "camera"),
                        height=k.height,
                        width=k.width,
                        distortion_model="plumb_bob",
                        **mats,
                        binning_x=0,
                        binning_y=0,
                        roi=T["sensor_msgs/msg/RegionOfInterest"](
                            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
                        ),
                    ),
                    i,
                )
            if i == session.scan.sample:
                pts = np.asarray(session.scan_points, dtype=np.float32)
                h, wd = pts.shape[:2] if pts.ndim == 3 else (1, len(pts))
                F = T["sensor_msgs/msg/PointField"]
                put(
                    "pts",
                    t,
                    T["sensor_msgs/msg/PointCloud2"](
                        header=header(t, laser),
                        height=h,
                        width=wd,
                        fields=[
                            F(name=n, offset=4 * j, datatype=7, count=1)
                            for j, n in enumerate("xyz")
                        ],
                        is_bigendian=False,
                        point_step=12,
                        row_step=12 * wd,
                        data=np.frombuffer(pts.tobytes(), dtype=np.uint8).copy(),
                        is_dense=False,
                    ),
                    i,
                )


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
    assert (
        main(
            [
                "import-bag",
                str(tmp_path / "bag"),
                "--out",
                str(out),
                "--gripper-joint",
                "gripper_finger",
            ]
        )
        == 0
    )
    assert TeachSession.load(out).log.samples[0].gripper is not None
    assert main(["import-bag", str(tmp_path / "bag"), "--out", str(out)]) == 2  # exists
    assert (
        main(
            ["import-bag", str(tmp_path / "bag"), "--out", str(tmp_path / "b2"), "--image", "/nope"]
        )
        == 2
    )
    assert "/nope" in capsys.readouterr().err


# --------------------------------------------------------------------------------------------
# bags with one bad field: refused naming the topic and field, before anything is allocated
# --------------------------------------------------------------------------------------------


def _replace(target: str, changes):
    def edit(name, _i, msg):
        return dataclasses.replace(msg, **changes(msg)) if name == target else msg

    return edit


@pytest.mark.parametrize(
    ("target", "changes", "field", "match"),
    [
        ("img", lambda m: {"data": m.data[:1000]}, "/camera/image_raw.data", "height x step"),
        ("img", lambda m: {"step": 10}, "/camera/image_raw.step", "step 10"),
        (
            "img",
            lambda m: {"height": 100_000, "width": 100_000},
            "/camera/image_raw.width",
            "pixels",
        ),
        ("pts", lambda m: {"data": m.data[:100]}, "/scan_cloud.data", "need"),
        (
            "pts",
            lambda m: {
                "fields": [dataclasses.replace(m.fields[0], offset=100)] + list(m.fields[1:])
            },
            "/scan_cloud.fields.x.offset",
            "offset 100",
        ),
        ("pts", lambda m: {"width": 2**31, "height": 2**20}, "/scan_cloud.width", "at most"),
        ("pts", lambda m: {"point_step": 0}, "/scan_cloud.point_step", "positive"),
        ("info", lambda m: {"k": np.zeros(9)}, "/camera/camera_info.k", "positive"),
        ("info", lambda m: {"k": np.full(9, np.nan)}, "/camera/camera_info.k", "not finite"),
        ("info", lambda m: {"width": 0}, "/camera/camera_info.width", "pixels"),
    ],
    ids=[
        "short-image",
        "short-step",
        "huge-image",
        "short-cloud",
        "bad-offset",
        "huge-cloud",
        "zero-point-step",
        "K-zeros",
        "K-nan",
        "info-width-0",
    ],
)
def test_a_bag_with_one_bad_field(recorded, tmp_path, target, changes, field, match) -> None:
    session, _ = recorded
    write_bag(session, tmp_path / "bag", edit=_replace(target, changes))
    with pytest.raises(FormatError, match=match) as exc:
        session_from_bag(tmp_path / "bag")
    assert exc.value.field == field and str(tmp_path / "bag") in str(exc.value)


def test_a_joint_far_outside_its_urdf_limits(recorded, tmp_path) -> None:
    session, _ = recorded

    def edit(name, i, msg):
        if name == "js" and i == 7:
            pos = msg.position.copy()
            pos[1] = 100.0  # rad, arm_joint_2 (URDF limits [-1.6, 2.35])
            return dataclasses.replace(msg, position=pos)
        return msg

    write_bag(session, tmp_path / "bag", edit=edit)
    with pytest.raises(FormatError, match="outside its URDF limits") as exc:
        session_from_bag(tmp_path / "bag")
    assert exc.value.index == 7 and "arm_joint_2" in str(exc.value)


@pytest.mark.parametrize("period", [float("inf"), float("nan"), 1e9, 1e-9, 0.0, -1.0])
def test_the_period_is_bounded_before_anything_is_read(tmp_path, period) -> None:
    with pytest.raises(InputError, match=r"s is outside \[0.001, 60\] s") as exc:
        session_from_bag(tmp_path / "never-read", period=period)
    assert exc.value.field == "period"


def test_the_number_of_samples_is_bounded(recorded, tmp_path, monkeypatch) -> None:
    import imfurn.io.rosbag as mod

    session, _ = recorded
    write_bag(session, tmp_path / "bag")
    monkeypatch.setattr(mod, "MAX_SAMPLES", 100)
    with pytest.raises(FormatError, match="samples; at most 100") as exc:
        session_from_bag(tmp_path / "bag", period=0.01)
    assert exc.value.field == "period"


def test_a_topic_of_the_wrong_type(recorded, tmp_path) -> None:
    session, _ = recorded
    write_bag(session, tmp_path / "bag")
    with pytest.raises(FormatError, match="carries sensor_msgs/msg/CameraInfo") as exc:
        session_from_bag(
            tmp_path / "bag",
            topics=BagTopics(points="/camera/camera_info"),
            intrinsics=session.camera,
        )
    assert exc.value.field == "topics.points"
    with pytest.raises(InputError, match="both") as exc:
        session_from_bag(tmp_path / "bag", topics=BagTopics(joint_states="/odom"))
    assert exc.value.field == "topics.odometry"


def test_an_unorganised_cloud_with_no_returns_is_read(recorded, tmp_path) -> None:
    session, _ = recorded
    grid = np.asarray(session.scan_points, dtype=np.float32)
    flat = grid.reshape(-1, 3)
    n = len(flat)

    def edit(name, _i, msg):
        if name != "pts":
            return msg
        data = np.frombuffer(flat.tobytes(), dtype=np.uint8).copy()
        return dataclasses.replace(msg, height=1, width=n, row_step=12 * n, data=data)

    write_bag(session, tmp_path / "bag", edit=edit)
    got = session_from_bag(tmp_path / "bag")
    want = flat[np.all(np.isfinite(flat), axis=1)]
    assert got.scan_points.shape == want.shape and np.allclose(got.scan_points, want)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_a_fifo_named_as_a_bag_is_refused_not_read(tmp_path) -> None:
    fifo = tmp_path / "teach.bag"
    os.mkfifo(fifo)

    def hang(*_a):
        pytest.fail("blocked on the FIFO")  # not an OSError: no handler may catch it

    old = signal.signal(signal.SIGALRM, hang)
    signal.alarm(10)
    try:
        with pytest.raises(FormatError, match="regular file"):
            session_from_bag(fifo)
        folder = tmp_path / "bag2"
        folder.mkdir()
        os.mkfifo(folder / "metadata.yaml")
        with pytest.raises(FormatError, match="regular file"):
            session_from_bag(folder)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def test_cli_import_bag_bad_period_and_target(recorded, tmp_path, capsys) -> None:
    from imfurn.cli import main

    session, _ = recorded
    write_bag(session, tmp_path / "bag")
    for period in ("inf", "1e-9", "nan"):
        assert (
            main(
                [
                    "import-bag",
                    str(tmp_path / "bag"),
                    "--out",
                    str(tmp_path / "o"),
                    "--period",
                    period,
                ]
            )
            == 2
        )
        err = capsys.readouterr().err
        assert "period" in err and len(err.strip().splitlines()) == 1
    (tmp_path / "file").write_text("x")
    assert main(["import-bag", str(tmp_path / "bag"), "--out", str(tmp_path / "file" / "o")]) == 2
    assert "is a file" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag", "file"]


@pytest.mark.parametrize(("value", "ok"), [(-0.0005, True), (-0.5, False)])
def test_a_negative_gripper_reading(recorded, tmp_path, value, ok) -> None:
    """A hair below 0 is a closed gripper; further would write a bundle that does not load."""
    session, _ = recorded

    def edit(name, i, msg):
        if name == "js" and i == 3:
            pos = msg.position.copy()
            pos[-1] = value  # gripper_finger
            return dataclasses.replace(msg, position=pos)
        return msg

    write_bag(session, tmp_path / "bag", edit=edit)
    topics = BagTopics(gripper_joint="gripper_finger")
    if ok:
        got = session_from_bag(tmp_path / "bag", topics=topics)
        assert min(got.gripper()) >= 0.0
        TeachSession.load(got.save(tmp_path / "bundle"))
    else:
        with pytest.raises(FormatError, match="cannot be negative") as exc:
            session_from_bag(tmp_path / "bag", topics=topics)
        assert (exc.value.field, exc.value.index) == ("/joint_states.position", 3)
