"""A teaching-session bundle assembled from a ROS 1 or ROS 2 bag (optional: ``pip install
'imfurn[ros]'``, the pure-Python ``rosbags`` package).

In: a bag with ``JointState``, ``Odometry`` (``T_teach_base``), ``Image`` / ``CompressedImage``,
``CameraInfo`` and ``PointCloud2`` topics (:class:`BagTopics`).  Out: a
:class:`~imfurn.io.session.TeachSession`: joints and odometry resampled every ``period`` s, the
first and last image as the before and after captures, the first cloud as the scan (in the
robot frame its header names), each attached to the sample nearest its stamp.  Every field is
checked before use (sizes, finiteness, URDF limits); a bad one is a
:class:`~imfurn.errors.FormatError` naming the bag, topic and message.
"""

from __future__ import annotations

import math
import os
import stat
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError

from imfurn.camera import CameraIntrinsics
from imfurn.errors import FormatError, InputError
from imfurn.io.rosbag_messages import _cloud, _image, _intrinsics
from imfurn.io.session import TeachSession, robot_reference
from imfurn.io.session_checks import limit_violation
from imfurn.models import TeachLog, TeachSample
from imfurn.robot import MobileManipulator, RobotSpec, bundled_robot_spec

__all__ = [
    "GRIPPER_SLACK",
    "MAX_PERIOD",
    "MAX_SAMPLES",
    "MIN_PERIOD",
    "BagTopics",
    "session_from_bag",
]

MIN_PERIOD = 1e-3
"""Shortest resampling period accepted, s."""
MAX_PERIOD = 60.0
"""Longest resampling period accepted, s."""
MAX_SAMPLES = 200_000
"""Most resampled samples a bag may give (a longer bag needs a longer period)."""
GRIPPER_SLACK = 1e-3
"""How far (m) below 0 a gripper joint may read and still count as closed (0)."""

_MSG_TYPES = {
    "joint_states": ("sensor_msgs/msg/JointState",),
    "odometry": ("nav_msgs/msg/Odometry",),
    "image": ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"),
    "camera_info": ("sensor_msgs/msg/CameraInfo",),
    "points": ("sensor_msgs/msg/PointCloud2",),
}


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


def _check_bag_path(path: Path) -> None:
    """A bag file, or a ROS 2 bag folder of regular files: a FIFO would block the reader."""
    src = str(path)
    try:
        st = path.stat()
    except FileNotFoundError:
        raise FormatError("no such bag file or folder", source=src) from None
    except (OSError, ValueError) as exc:
        raise FormatError(f"cannot read the bag: {exc}", source=src) from exc
    if stat.S_ISDIR(st.st_mode):
        try:
            entries = list(os.scandir(path))
        except OSError as exc:
            raise FormatError(f"cannot read the bag: {exc.strerror}", source=src) from exc
        for e in entries:
            if not (e.is_file() or e.is_dir()):
                raise FormatError("a bag's files must be regular files", source=e.path)
    elif not stat.S_ISREG(st.st_mode):
        raise FormatError("a bag must be a regular file or a ROS 2 bag folder", source=src)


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
        import rosbags.highlevel  # noqa: F401
        import rosbags.typesys  # noqa: F401
    except ImportError as exc:  # pragma: no cover - the optional extra
        raise InputError(
            "reading bags needs the optional extra: pip install 'imfurn[ros]'", source=str(path)
        ) from exc
    period = _checked_period(period)
    topics = topics or BagTopics()
    if intrinsics is None and not topics.camera_info:
        raise InputError(
            "without a camera_info topic the intrinsics must be given", field="intrinsics"
        )
    spec = (
        robot
        if isinstance(robot, RobotSpec)
        else (RobotSpec.load(robot) if robot is not None else bundled_robot_spec())
    )
    model = MobileManipulator(spec)
    src = str(path)
    _check_bag_path(Path(path))
    wanted = _wanted_topics(topics, with_camera_info=intrinsics is None)
    series = _read_series(Path(path), wanted, src)
    resampled = _Resampled(series, spec, model, topics, period, src)
    log = resampled.log()
    return _assemble(
        path, series, wanted, log, resampled.nearest, spec, model, topics, intrinsics, kind
    )


def _checked_period(period: Any) -> float:
    if isinstance(period, bool) or not isinstance(period, (int, float)):
        raise InputError(f"{period!r} is not a number (s)", field="period")
    if not MIN_PERIOD <= period <= MAX_PERIOD:
        raise InputError(
            f"{period} s is outside [{MIN_PERIOD:g}, {MAX_PERIOD:g}] s", field="period"
        )
    return float(period)


def _wanted_topics(topics: BagTopics, *, with_camera_info: bool) -> dict[str, str]:
    """What is read -> its topic; a topic given for two things is an InputError."""
    wanted = {
        "joint_states": topics.joint_states,
        "odometry": topics.odometry,
        "image": topics.image,
        "points": topics.points,
    }
    if topics.camera_info and with_camera_info:
        wanted["camera_info"] = topics.camera_info
    for key, topic in wanted.items():
        other = next(k for k, t in wanted.items() if t == topic)
        if other != key:
            raise InputError(
                f"topic {topic!r} is given for both {other} and {key}", field=f"topics.{key}"
            )
    return wanted


_Series = dict[str, list[tuple[float, Any]]]


def _read_series(path: Path, wanted: dict[str, str], src: str) -> _Series:
    """``(stamp, message)`` of each wanted topic, in bag order (the first cloud only)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    series: _Series = {k: [] for k in wanted}
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as rd:
            have = set(rd.topics)
            for key, topic in wanted.items():
                if topic not in have:
                    raise FormatError(
                        f"no topic {topic!r} in the bag (it has: {', '.join(sorted(have))})",
                        source=src,
                        field=f"topics.{key}",
                    )
            by_topic = {t: k for k, t in wanted.items()}
            conns = [c for c in rd.connections if c.topic in by_topic]
            for c in conns:
                key = by_topic[c.topic]
                if c.msgtype not in _MSG_TYPES[key]:
                    raise FormatError(
                        f"topic {c.topic!r} carries {c.msgtype}, not "
                        f"{' or '.join(_MSG_TYPES[key])}",
                        source=src,
                        field=f"topics.{key}",
                    )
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
    return series


class _Resampled:
    """Joint states and odometry resampled every ``period`` s over the span both cover."""

    def __init__(
        self,
        series: _Series,
        spec: RobotSpec,
        model: MobileManipulator,
        topics: BagTopics,
        period: float,
        src: str,
    ) -> None:
        self.spec, self.model, self.topics, self.period, self.src = (
            spec,
            model,
            topics,
            period,
            src,
        )
        self.js = sorted(series["joint_states"], key=lambda m: m[0])
        self.odo = sorted(series["odometry"], key=lambda m: m[0])
        self.grid = self._grid()

    def _grid(self) -> np.ndarray:
        js, odo, period, src = self.js, self.odo, self.period, self.src
        if len(js) < 2 or len(odo) < 2:
            raise FormatError(
                "needs at least two joint states and two odometry messages",
                source=src,
                field="topics.joint_states" if len(js) < 2 else "topics.odometry",
            )
        t0, t1 = max(js[0][0], odo[0][0]), min(js[-1][0], odo[-1][0])
        if not t1 > t0:
            raise FormatError("joint states and odometry do not overlap in time", source=src)
        n_grid = math.floor((t1 - t0) / period + 1e-9) + 1
        if n_grid < 2:
            raise FormatError(
                f"joint states and odometry overlap for {t1 - t0:.3g} s, less "
                f"than one period ({period:g} s)",
                source=src,
                field="period",
            )
        if n_grid > MAX_SAMPLES:
            raise FormatError(
                f"{t1 - t0:.6g} s every {period:g} s would give {n_grid} samples; "
                f"at most {MAX_SAMPLES} (use a longer period)",
                source=src,
                field="period",
            )
        return t0 + period * np.arange(n_grid)

    def nearest(self, t: float) -> int:
        """The sample nearest time ``t``."""
        grid = self.grid
        return int(np.clip(np.rint((t - grid[0]) / self.period), 0, len(grid) - 1))

    def _joint_columns(self) -> dict[str, tuple[list[float], list[float], list[int]]]:
        """Joint name -> (stamps, positions, joint state message indices)."""
        cols: dict[str, tuple[list[float], list[float], list[int]]] = {}
        for i, (t, m) in enumerate(self.js):
            for n, p in zip(m.name, m.position, strict=False):
                if not np.isfinite(p):
                    raise FormatError(
                        f"joint {n} position {p} is not finite",
                        source=self.src,
                        field=f"{self.topics.joint_states}.position",
                        index=i,
                    )
                col = cols.setdefault(n, ([], [], []))
                col[0].append(t)
                col[1].append(float(p))
                col[2].append(i)
        return cols

    def joints(self) -> dict[str, np.ndarray]:
        """Arm (and gripper) joint positions on the grid, limits checked."""
        topics, src, spec = self.topics, self.src, self.spec
        cols = self._joint_columns()
        wanted = list(spec.arm_joints) + ([topics.gripper_joint] if topics.gripper_joint else [])
        for n in wanted:
            if n not in cols:
                raise FormatError(
                    f"joint {n!r} of robot {spec.name!r} is never in the joint states",
                    source=src,
                    field=f"{topics.joint_states}.name",
                )
            hit = limit_violation(self.model, n, np.asarray(cols[n][1]))
            if hit is not None:  # index: of the joint state message
                raise FormatError(
                    hit[1],
                    source=src,
                    field=f"{topics.joint_states}.position",
                    index=cols[n][2][hit[0]],
                )
        jt = {
            n: np.interp(self.grid, np.asarray(cols[n][0]), np.asarray(cols[n][1])) for n in wanted
        }
        if topics.gripper_joint:
            _, raw, msg_index = cols[topics.gripper_joint]
            g = np.asarray(raw)
            if np.any(g < -GRIPPER_SLACK):
                k = int(np.flatnonzero(g < -GRIPPER_SLACK)[0])
                raise FormatError(
                    f"gripper joint {topics.gripper_joint!r} reads {g[k]:g} m; an "
                    "opening cannot be negative",
                    source=src,
                    field=f"{topics.joint_states}.position",
                    index=msg_index[k],
                )
            jt[topics.gripper_joint] = np.maximum(jt[topics.gripper_joint], 0.0)
        return jt

    def odometry(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x, y, phi)`` = ``T_teach_base`` on the grid (yaw unwrapped before resampling)."""
        odo = self.odo
        ot = np.array([t for t, _ in odo])
        ox = np.array([m.pose.pose.position.x for _, m in odo])
        oy = np.array([m.pose.pose.position.y for _, m in odo])
        oyaw = np.unwrap([_yaw(m.pose.pose.orientation) for _, m in odo])
        if not (np.all(np.isfinite(ox)) and np.all(np.isfinite(oy)) and np.all(np.isfinite(oyaw))):
            bad = int(np.flatnonzero(~np.isfinite(ox + oy + oyaw))[0])
            raise FormatError(
                "odometry is not finite",
                source=self.src,
                field=f"{self.topics.odometry}.pose",
                index=bad,
            )
        x, y, phi = (np.interp(self.grid, ot, v) for v in (ox, oy, oyaw))
        return x, y, phi

    def log(self) -> TeachLog:
        """The resampled :class:`~imfurn.models.TeachLog` (times from the grid's start)."""
        names, grip, grid = list(self.spec.arm_joints), self.topics.gripper_joint, self.grid
        jt = self.joints()
        x, y, phi = self.odometry()
        try:
            samples = [
                TeachSample(
                    t=float(grid[i] - grid[0]),
                    x=float(x[i]),
                    y=float(y[i]),
                    phi=float(phi[i]),
                    joints={n: float(jt[n][i]) for n in names},
                    gripper=float(jt[grip][i]) if grip else None,
                )
                for i in range(len(grid))
            ]
            return TeachLog(robot=robot_reference(self.spec), period=self.period, samples=samples)
        except ValidationError as exc:  # pragma: no cover - every value was checked above
            raise FormatError(
                f"the resampled log is not valid: {exc.errors()[0]['msg']}", source=self.src
            ) from exc


def _assemble(
    path: str | Path,
    series: _Series,
    wanted: dict[str, str],
    log: TeachLog,
    nearest: Callable[[float], int],
    spec: RobotSpec,
    model: MobileManipulator,
    topics: BagTopics,
    intrinsics: CameraIntrinsics | None,
    kind: str | None,
) -> TeachSession:
    """The session: the first and last image, the first cloud, attached to their samples."""
    src = str(path)
    images = sorted(series["image"], key=lambda m: m[0])
    if len(images) < 2:
        raise FormatError(
            "needs at least two images (before and after teaching)",
            source=src,
            field="topics.image",
        )
    if intrinsics is None:
        if not series["camera_info"]:
            raise FormatError(
                "no CameraInfo message (or pass the intrinsics)",
                source=src,
                field="topics.camera_info",
            )
        intrinsics = _intrinsics(series["camera_info"][0][1], src, wanted["camera_info"])
    before = _image(images[0][1], src, topics.image, 0, intrinsics)
    after = _image(images[-1][1], src, topics.image, len(images) - 1, intrinsics)
    if not series["points"]:
        raise FormatError("no point cloud", source=src, field="topics.points")
    t_scan, cloud = series["points"][0]
    frame = cloud.header.frame_id or None
    if frame is not None and not model.model.existFrame(frame):
        raise FormatError(
            f"the cloud's frame {frame!r} is not a frame of robot {spec.name!r}",
            source=src,
            field=f"{topics.points}.header.frame_id",
        )
    session = TeachSession.create(
        log=log,
        camera=intrinsics,
        before=before,
        after=after,
        scan_points=_cloud(cloud, src, topics.points),
        before_sample=nearest(images[0][0]),
        after_sample=nearest(images[-1][0]),
        scan_sample=nearest(t_scan),
        robot_spec=None if log.robot.startswith("package://") else spec.resolved(),
        kind=kind,
        metadata={"imported_from": Path(path).name, "topics": topics.model_dump()},
    )
    if frame is not None and frame != spec.laser_frame:
        session.scan = session.scan.model_copy(update={"frame": frame})
    return session
