"""Reading and writing imfurn's files: teaching-session bundles (:mod:`imfurn.io.session`, read
by :mod:`~imfurn.io.session_read`, written by :mod:`~imfurn.io.session_write`), ROS bags
(:mod:`~imfurn.io.rosbag`) and hand tracks (:mod:`~imfurn.io.tracks`).  Poses of a session are
in the teach frame (the odometry frame of the teaching session)."""

from imfurn.io.session import (
    FORMAT_NAME,
    FORMAT_VERSION,
    JOINT_LIMIT_TOLERANCE_M,
    JOINT_LIMIT_TOLERANCE_RAD,
    MANIFEST,
    MAX_SCAN_POINTS,
    CaptureRef,
    ScanRef,
    TeachSession,
    check_bundle_target,
    robot_reference,
    session_json_schema,
    write_session_schema,
)

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "JOINT_LIMIT_TOLERANCE_M",
    "JOINT_LIMIT_TOLERANCE_RAD",
    "MANIFEST",
    "MAX_SCAN_POINTS",
    "CaptureRef",
    "ScanRef",
    "TeachSession",
    "check_bundle_target",
    "robot_reference",
    "session_json_schema",
    "write_session_schema",
]
