"""A teaching-session bundle assembled from a ROS 1 or ROS 2 bag (optional: ``pip install
'imfurn[ros]'``, the pure-Python ``rosbags`` package).

What is read (topic names are :class:`BagTopics`; message types as in ROS):

- ``sensor_msgs/JointState``: the arm joints of the robot spec (and, when ``gripper_joint`` is
  set, the finger opening in metres);
- ``nav_msgs/Odometry``: the base's ``x, y`` and yaw (``T_odom_base``);
- ``sensor_msgs/Image`` (``bgr8``, ``rgb8``, ``mono8``) or ``sensor_msgs/CompressedImage``: the
  first message is the *before* image, the last the *after* image;
- ``sensor_msgs/CameraInfo``: the intrinsics (its ``K``; images must be rectified);
- ``sensor_msgs/PointCloud2``: the first cloud is the scan (``x, y, z`` float fields, in the
  frame its header names, which must be a frame of the robot; organised when ``height > 1``).

Joint states and odometry are resampled onto a common clock every ``period`` seconds (linear
interpolation; yaw unwrapped), the span both cover; each capture and the scan are attached to the
sample nearest their stamp.  Times are header stamps (the bag's receive time where a stamp is 0).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict

from imfurn.camera import CameraIntrinsics
from imfurn.errors import FormatError, InputError
from imfurn.io.session import TeachSession, robot_reference
from imfurn.models import TeachLog, TeachSample
from imfurn.robot import MobileManipulator, RobotSpec, bundled_robot_spec

__all__ = ["BagTopics", "session_from_bag"]


class BagTopics(BaseModel):
    """Topic names in the bag (defaults: common ROS names)."""

    model_config = ConfigDict(extra="forbid")

    joint_states: str = "/joint_states"
    odometry: str = "/odom"
    image: str = "/camera/image_raw"
    camera_info: str | None = "/camera/camera_info"
    points: str = "/scan_cloud"
    gripper_joint: str | None = None


def _stamp(msg: Any, bag_ns: int) -> float:
    """The header stamp (s), or the bag's receive time where the message has none."""
    h = getattr(msg, "header", None)
    if h is not None:
        t = float(h.stamp.sec) + 1e-9 * float(getattr(h.stamp, "nanosec", 0))
        if t > 0:
            return t
    return bag_ns * 1e-9


def _yaw(q: Any) -> float:
    return float(np.arctan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y**2 + q.z**2)))


def _image(msg: Any, source: str) -> np.ndarray:
    if hasattr(msg, "format"):  # CompressedImage
        img = cv2.imdecode(np.asarray(msg.data, dtype=np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            raise FormatError("a CompressedImage that does not decode", source=source)
        return img
    enc = msg.encoding.lower()
    data = np.asarray(msg.data, dtype=np.uint8)
    channels = {"bgr8": 3, "rgb8": 3, "mono8": 1}.get(enc)
    if channels is None:
        raise FormatError(f"image encoding {msg.encoding!r} is not bgr8, rgb8 or mono8",
                          source=source, field="encoding")
    rows = data.reshape(msg.height, msg.step)[:, : msg.width * channels]
    img = rows.reshape(msg.height, msg.width, channels)
    if enc == "rgb8":
        img = img[..., ::-1]
    return np.ascontiguousarray(img if channels == 3 else img[..., 0])


def _cloud(msg: Any, source: str) -> np.ndarray:
    types = {7: np.float32, 8: np.float64}
    fields = {f.name: f for f in msg.fields}
    if not {"x", "y", "z"} <= set(fields):
        raise FormatError("a PointCloud2 without x, y, z fields", source=source, field="fields")
    n = msg.width * msg.height
    raw = np.asarray(msg.data, dtype=np.uint8)
    out = np.empty((n, 3))
    for k, name in enumerate("xyz"):
        f = fields[name]
        if f.datatype not in types:
            raise FormatError(f"field {name} is not float32 or float64", source=source,
                              field=f"fields.{name}")
        dt = np.dtype(types[f.datatype]).newbyteorder(">" if msg.is_bigendian else "<")
        out[:, k] = np.ndarray((n,), dtype=dt, buffer=raw, offset=f.offset,
                               strides=(msg.point_step,))
    return out.reshape(msg.height, msg.width, 3) if msg.height > 1 else out


def session_from_bag(
    path: str | Path,
    *,
    robot: RobotSpec | str | Path | None = None,
    topics: BagTopics | None = None,
    period: float = 0.3,
    intrinsics: CameraIntrinsics | None = None,
    kind: str | None = None,
) -> TeachSession:
    """Assemble a :class:`~imfurn.io.session.TeachSession` from a bag (file or ROS 2 folder).

    ``robot`` is the robot's spec (default: the bundled robot); ``intrinsics`` replace the
    bag's ``CameraInfo``.  Raises :class:`~imfurn.errors.FormatError` naming the bag, topic and
    message when something is missing or malformed.
    """
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:  # pragma: no cover - the optional extra
        raise InputError("reading bags needs the optional extra: pip install 'imfurn[ros]'",
                         source=str(path)) from exc
    topics = topics or BagTopics()
    spec = robot if isinstance(robot, RobotSpec) else (
        RobotSpec.load(robot) if robot is not None else bundled_robot_spec()
    )
    model = MobileManipulator(spec)
    if not period > 0:
        raise InputError("must be positive", field="period")
    src = str(path)
    wanted = {"joint_states": topics.joint_states, "odometry": topics.odometry,
              "image": topics.image, "points": topics.points}
    if topics.camera_info and intrinsics is None:
        wanted["camera_info"] = topics.camera_info
    series: dict[str, list[tuple[float, Any]]] = {k: [] for k in wanted}
    try:
        with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as rd:
            have = set(rd.topics)
            for key, topic in wanted.items():
                if topic not in have:
                    raise FormatError(
                        f"no topic {topic!r} in the bag (it has: {', '.join(sorted(have))})",
                        source=src, field=f"topics.{key}",
                    )
            by_topic = {t: k for k, t in wanted.items()}
            conns = [c for c in rd.connections if c.topic in by_topic]
            for conn, ns, raw in rd.messages(connections=conns):
                key = by_topic[conn.topic]
                if key == "points" and series[key]:
                    continue  # the first scan only
                msg = rd.deserialize(raw, conn.msgtype)
                series[key].append((_stamp(msg, ns), msg))
    except FormatError:
        raise
    except Exception as exc:  # rosbags raises its own error types for unreadable bags
        raise FormatError(f"cannot read the bag: {exc}", source=src) from exc

    names = list(spec.arm_joints)
    js = sorted(series["joint_states"], key=lambda m: m[0])
    odo = sorted(series["odometry"], key=lambda m: m[0])
    if len(js) < 2 or len(odo) < 2:
        raise FormatError("needs at least two joint states and two odometry messages",
                          source=src, field="topics.joint_states" if len(js) < 2 else
                          "topics.odometry")
    t0, t1 = max(js[0][0], odo[0][0]), min(js[-1][0], odo[-1][0])
    if not t1 > t0:
        raise FormatError("joint states and odometry do not overlap in time", source=src)
    grid = np.arange(t0, t1 + 1e-9, period)
    joint_cols: dict[str, tuple[list[float], list[float]]] = {}
    for i, (t, m) in enumerate(js):
        for n, p in zip(m.name, m.position, strict=False):
            if not np.isfinite(p):
                raise FormatError(f"joint {n} position {p} is not finite", source=src,
                                  field=f"{topics.joint_states}.position", index=i)
            joint_cols.setdefault(n, ([], []))
            joint_cols[n][0].append(t)
            joint_cols[n][1].append(float(p))
    for n in names + ([topics.gripper_joint] if topics.gripper_joint else []):
        if n not in joint_cols:
            raise FormatError(f"joint {n!r} of robot {spec.name!r} is never in the joint states",
                              source=src, field=f"{topics.joint_states}.name")
    jt = {n: np.interp(grid, *map(np.asarray, joint_cols[n])) for n in joint_cols}
    ot = np.array([t for t, _ in odo])
    ox = np.array([m.pose.pose.position.x for _, m in odo])
    oy = np.array([m.pose.pose.position.y for _, m in odo])
    oyaw = np.unwrap([_yaw(m.pose.pose.orientation) for _, m in odo])
    if not (np.all(np.isfinite(ox)) and np.all(np.isfinite(oy)) and np.all(np.isfinite(oyaw))):
        bad = int(np.flatnonzero(~np.isfinite(ox + oy + oyaw))[0])
        raise FormatError("odometry is not finite", source=src,
                          field=f"{topics.odometry}.pose", index=bad)
    x, y, phi = (np.interp(grid, ot, v) for v in (ox, oy, oyaw))
    samples = [
        TeachSample(
            t=float(grid[i] - grid[0]), x=float(x[i]), y=float(y[i]), phi=float(phi[i]),
            joints={n: float(jt[n][i]) for n in names},
            gripper=float(jt[topics.gripper_joint][i]) if topics.gripper_joint else None,
        )
        for i in range(len(grid))
    ]
    log = TeachLog(robot=robot_reference(spec), period=float(period), samples=samples)

    def nearest(t: float) -> int:
        return int(np.clip(np.rint((t - grid[0]) / period), 0, len(grid) - 1))

    images = sorted(series["image"], key=lambda m: m[0])
    if len(images) < 2:
        raise FormatError("needs at least two images (before and after teaching)",
                          source=src, field="topics.image")
    before, after = _image(images[0][1], src), _image(images[-1][1], src)
    if intrinsics is None:
        info = series["camera_info"][0][1]
        K = np.asarray(info.k if hasattr(info, "k") else info.K, dtype=np.float64)  # ROS 2 / 1
        K = K.reshape(3, 3)
        intrinsics = CameraIntrinsics(fx=K[0, 0], fy=K[1, 1], cx=K[0, 2], cy=K[1, 2],
                                      width=int(info.width), height=int(info.height))
    if not series["points"]:
        raise FormatError("no point cloud", source=src, field="topics.points")
    t_scan, cloud = series["points"][0]
    frame = cloud.header.frame_id or None
    if frame is not None and not model.model.existFrame(frame):
        raise FormatError(f"the cloud's frame {frame!r} is not a frame of robot {spec.name!r}",
                          source=src, field=f"{topics.points}.header.frame_id")
    session = TeachSession.create(
        log=log, camera=intrinsics, before=before, after=after,
        scan_points=_cloud(cloud, src), before_sample=nearest(images[0][0]),
        after_sample=nearest(images[-1][0]), scan_sample=nearest(t_scan),
        robot_spec=None if log.robot.startswith("package://") else spec.resolved(),
        kind=kind, metadata={"imported_from": Path(path).name, "topics": topics.model_dump()},
    )
    if frame is not None and frame != spec.laser_frame:
        session.scan = session.scan.model_copy(update={"frame": frame})
    return session
