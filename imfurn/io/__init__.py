"""Reading and writing imfurn's files: teaching-session bundles (:mod:`imfurn.io.session`)."""

from imfurn.io.session import (
    FORMAT_NAME,
    FORMAT_VERSION,
    MANIFEST,
    CaptureRef,
    ScanRef,
    TeachSession,
    robot_reference,
    session_json_schema,
    write_session_schema,
)

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "MANIFEST",
    "CaptureRef",
    "ScanRef",
    "TeachSession",
    "robot_reference",
    "session_json_schema",
    "write_session_schema",
]
