"""The rules of a session bundle's values that every reader and writer shares: format constants,
size limits, file names, scan point arrays and how a pydantic error becomes a
:class:`~imfurn.errors.FormatError`.

In: raw values (names, arrays, a ``ValidationError``).  Out: the checked value or a
``ValueError`` / ``FormatError`` naming the field (``log.samples.x``...) and the sample.  Scan
points are in the scan's frame (the robot's laser frame at the scan's sample); no frame is
changed here.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from imfurn.errors import FormatError

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "JOINT_LIMIT_TOLERANCE_M",
    "JOINT_LIMIT_TOLERANCE_RAD",
    "MANIFEST",
    "MAX_SCAN_POINTS",
    "check_points",
    "from_validation",
    "scan_points_array",
]

FORMAT_NAME = "imfurn.session"
"""Value of ``format`` in every session manifest."""
FORMAT_VERSION = "1.2"
"""Version written; readers accept every ``1.x``."""
MANIFEST = "session.json"
"""File name of the manifest inside a bundle."""
SCHEMA_PATH = Path(__file__).resolve().parents[2] / "docs" / "schema" / "session.schema.json"
"""Where :func:`write_session_schema` writes by default (the repository's docs/schema/)."""

MAX_SCAN_POINTS = 20_000_000
"""Most points a scan may hold (an ``.npy`` or PLY header claiming more is refused unread)."""
JOINT_LIMIT_TOLERANCE_RAD = 0.1
"""How far (rad) a logged revolute joint may lie outside its URDF limits (encoder overshoot)."""
JOINT_LIMIT_TOLERANCE_M = 0.01
"""How far (m) a logged prismatic joint may lie outside its URDF limits."""

REQUIRED_CAPTURES = ("before", "after")
IMAGE_SUFFIXES = (".png",)
SCAN_SUFFIXES = (".npy", ".ply")
CAMERA_FIELDS = ("fx", "fy", "cx", "cy", "width", "height")
CAPTURE_NAME = re.compile(r"[A-Za-z0-9_-]{1,64}")
MAX_CAPTURES = 32
MAX_NAME_BYTES = 255


def short_name(name: str) -> str:
    return repr(name) if len(name) <= 40 else repr(name[:40]) + "..."


def plain_name(name: str) -> str:
    if (
        not name
        or "/" in name
        or "\\" in name
        or name in (".", "..")
        or name.startswith(".")
        or any(ord(c) < 32 or ord(c) == 127 for c in name)
    ):
        raise ValueError(f"{short_name(name)} must be a plain file name inside the bundle folder")
    if len(name.encode("utf-8", "surrogatepass")) > MAX_NAME_BYTES:
        raise ValueError(
            f"{short_name(name)} is longer than {MAX_NAME_BYTES} bytes, too long for a file name"
        )
    return name


def with_suffix(name: str, suffixes: tuple[str, ...]) -> str:
    name = plain_name(name)
    if Path(name).suffix.lower() not in suffixes:
        raise ValueError(f"{short_name(name)} must end in {' or '.join(suffixes)}")
    return name


def scan_points_array(points: Any) -> np.ndarray:
    """(L, B, 3) with NaN for no return, or (M, 3) finite; float64.  ValueError otherwise."""
    if isinstance(points, np.ndarray) and points.size > 3 * MAX_SCAN_POINTS:
        raise ValueError(f"{points.size // 3} points; at most {MAX_SCAN_POINTS} are accepted")
    try:
        P = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"scan points are not numbers: {exc}") from None
    if P.size > 3 * MAX_SCAN_POINTS:
        raise ValueError(f"{P.size // 3} points; at most {MAX_SCAN_POINTS} are accepted")
    if P.ndim == 3 and P.shape[2] == 3:
        bad = np.isinf(P).any(axis=2) | (np.isnan(P).any(axis=2) & ~np.isnan(P).all(axis=2))
        if bad.any():
            i, j = np.argwhere(bad)[0]
            raise ValueError(
                f"point (line {i}, beam {j}) is infinite or partly NaN (use NaN x, y, z for "
                "no return)"
            )
    elif P.ndim == 2 and P.shape[1] == 3:
        bad = ~np.all(np.isfinite(P), axis=1)
        if bad.any():
            raise ValueError(
                f"point {int(np.flatnonzero(bad)[0])} is not finite (an (M, 3) scan lists "
                "returns only)"
            )
    else:
        raise ValueError(f"scan points must have shape (lines, beams, 3) or (M, 3), got {P.shape}")
    return P


def check_points(points: Any, source: str | None = None) -> np.ndarray:
    """:func:`scan_points_array`, refusing with a FormatError naming ``source``."""
    try:
        return scan_points_array(points)
    except ValueError as exc:
        raise FormatError(str(exc), source=source, field="scan") from None


def from_validation(exc: ValidationError, source: str) -> FormatError:
    """The first pydantic error as a FormatError with a dotted field and a sample index."""
    err = exc.errors()[0]
    loc = [p for p in err["loc"]]
    index = None
    parts: list[str] = []
    for k, p in enumerate(loc):
        if isinstance(p, int) and k > 0 and loc[k - 1] == "samples":
            index = p
            continue
        parts.append(str(p))
    msg = str(err["msg"]).removeprefix("Value error, ")
    field = ".".join(parts) or None
    head, sep, rest = msg.partition(": ")
    # from a validator: "captures.after.sample: ...", "camera.fx: ..." (under field "camera")
    if sep and " " not in head and (field is None or head.startswith(field + ".")):
        field, msg = head, rest
    if msg.startswith("sample ") and index is None:  # from TeachLog: "sample 3: field 'x' ..."
        num, _, rest2 = msg[7:].partition(": ")
        if num.isdigit():
            index, msg = int(num), rest2
    more = f" (and {len(exc.errors()) - 1} more errors)" if len(exc.errors()) > 1 else ""
    return FormatError(msg + more, source=source, field=field, index=index)
