"""Teaching-session bundles: what a robot records while a person teaches it (docs/formats.md).

A bundle is a folder::

    session.json   manifest: format + version, the TeachLog, the robot, camera intrinsics,
                   which sample each capture and the scan were taken at, kind, metadata
    before.png     camera image before teaching (8-bit colour or grey PNG)
    after.png      camera image after teaching, the arm back at rest, the furniture open
    scan.npy       laser scan points (metres, float) in the scan frame at the scan's sample:
                   (lines, beams, 3) organised (NaN = no return) or (M, 3); or scan.ply

:meth:`TeachSession.load` validates everything and refuses a bad bundle with a
:class:`~imfurn.errors.FormatError` whose ``source`` is the offending file, ``field`` the dotted
path of the bad value in ``session.json`` (``log.samples.x``, ``captures.after.sample``...) and
``index`` the sample.  :meth:`TeachSession.save` writes into a temporary sibling folder and
renames it into place at the end: a crash leaves either no bundle or the complete old one.

Limits checked before anything large is read or allocated: images at most
:data:`~imfurn._files.MAX_IMAGE_PIXELS` pixels (from the PNG header, compared with the camera
intrinsics before decoding), scans at most :data:`MAX_SCAN_POINTS` points (from the ``.npy`` or
PLY header), regular files only (a FIFO would block).  The camera intrinsics have no default: a
bundle states all of ``fx, fy, cx, cy, width, height``.  Logged joint values may exceed the URDF's
limits by at most :data:`JOINT_LIMIT_TOLERANCE_RAD` (revolute) or :data:`JOINT_LIMIT_TOLERANCE_M`
(prismatic); a bundle has at most 32 captures, named by 1 to 64 letters, digits, ``_`` or
``-``.

Frames: odometry ``(x, y, phi)`` is ``T_odom_base`` (the odometry frame is whatever the robot's
odometry integrates in; it need not start at zero).  Camera and scan poses follow from the
recorded sample: ``T_odom_camera = planar(x, y, phi) @ T_base_camera(theta)``.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import stat
import uuid
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    field_validator,
    model_validator,
)
from pydantic.json_schema import SkipJsonSchema

from imfurn._files import (
    MAX_IMAGE_PIXELS,
    MAX_JSON_DEPTH,
    MAX_JSON_INT_DIGITS,
    atomic_write_text,
    check_output_path,
    check_regular_file,
    image_size,
    loads_json,
    npy_header,
    read_json,
)
from imfurn.camera import CameraIntrinsics
from imfurn.errors import FormatError, ImfurnError, InputError, OutputError
from imfurn.models import TeachLog
from imfurn.robot import PACKAGE_PREFIX, MobileManipulator, RobotSpec

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "JOINT_LIMIT_TOLERANCE_M",
    "JOINT_LIMIT_TOLERANCE_RAD",
    "MANIFEST",
    "MAX_SCAN_POINTS",
    "SCHEMA_PATH",
    "CaptureRef",
    "ScanRef",
    "TeachSession",
    "check_bundle_target",
    "robot_reference",
    "session_json_schema",
    "write_session_schema",
]

FORMAT_NAME = "imfurn.session"
"""Value of ``format`` in every session manifest."""
FORMAT_VERSION = "1.0"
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

_PACKAGE_DIR = Path(__file__).resolve().parents[1]
_REQUIRED_CAPTURES = ("before", "after")
_IMAGE_SUFFIXES = (".png",)
_SCAN_SUFFIXES = (".npy", ".ply")
_CAMERA_FIELDS = ("fx", "fy", "cx", "cy", "width", "height")
_CAPTURE_NAME = re.compile(r"[A-Za-z0-9_-]{1,64}")
_MAX_CAPTURES = 32
_MAX_NAME_BYTES = 255
_MAX_PLY_BYTES = 1 << 30
_PLY_HEADER_BYTES = 1 << 16


def _short(name: str) -> str:
    return repr(name) if len(name) <= 40 else repr(name[:40]) + "..."


def _plain_name(name: str) -> str:
    if (
        not name
        or "/" in name
        or "\\" in name
        or name in (".", "..")
        or name.startswith(".")
        or any(ord(c) < 32 or ord(c) == 127 for c in name)
    ):
        raise ValueError(f"{_short(name)} must be a plain file name inside the bundle folder")
    if len(name.encode("utf-8", "surrogatepass")) > _MAX_NAME_BYTES:
        raise ValueError(
            f"{_short(name)} is longer than {_MAX_NAME_BYTES} bytes, too long for a file name"
        )
    return name


def _with_suffix(name: str, suffixes: tuple[str, ...]) -> str:
    name = _plain_name(name)
    if Path(name).suffix.lower() not in suffixes:
        raise ValueError(f"{_short(name)} must end in {' or '.join(suffixes)}")
    return name


class CaptureRef(BaseModel):
    """One camera image of the bundle: its file and the log sample it was taken at.

    The camera pose is that of the robot's ``camera_frame`` at sample ``sample`` (odometry +
    forward kinematics of that sample's joint angles).
    """

    model_config = ConfigDict(extra="forbid")

    file: str = Field(description="PNG file name inside the bundle folder, e.g. 'before.png'")
    sample: int = Field(ge=0, description="index into log.samples of the robot state")

    @field_validator("file")
    @classmethod
    def _plain(cls, v: str) -> str:
        return _with_suffix(v, _IMAGE_SUFFIXES)


class ScanRef(BaseModel):
    """The laser scan: file, the sample it was taken at and the frame of its points."""

    model_config = ConfigDict(extra="forbid")

    file: str = Field(description="'scan.npy' ((L, B, 3) or (M, 3) float, metres) or a PLY file")
    sample: int = Field(ge=0, description="index into log.samples of the robot state")
    frame: str | None = Field(
        None,
        description="robot frame the points are expressed in, at that sample; "
        "null = the robot spec's laser_frame",
    )

    @field_validator("file")
    @classmethod
    def _plain(cls, v: str) -> str:
        return _with_suffix(v, _SCAN_SUFFIXES)


class TeachSession(BaseModel):
    """A teaching session: the manifest fields (``session.json``) and the data files.

    The JSON fields are validated by pydantic; the data (``images``: capture name -> (H, W, 3)
    uint8 BGR image; ``scan_points``: (L, B, 3) or (M, 3) float64 points in the scan frame) are
    kept in memory and written next to the manifest by :meth:`save`.

    ``log.robot`` references the robot spec: ``package://imfurn/robots/<file>`` (a robot shipped
    with imfurn), a path relative to the bundle folder, or an absolute path.  When
    ``robot_spec`` embeds a spec, it is used instead and ``log.robot`` is informational.
    """

    model_config = ConfigDict(extra="forbid", arbitrary_types_allowed=True)

    format: Literal["imfurn.session"] = Field(FORMAT_NAME, description="always 'imfurn.session'")
    version: str = Field(
        FORMAT_VERSION, pattern=r"^1\.\d+$", description="format version, '1.<minor>'"
    )
    log: TeachLog = Field(description="the direct-teaching recording (odometry, joints, gripper)")
    robot_spec: RobotSpec | None = Field(
        None, description="embedded robot spec (else log.robot is resolved)"
    )
    camera: CameraIntrinsics = Field(description="pinhole intrinsics of every capture (pixels)")
    captures: dict[str, CaptureRef] = Field(
        description="camera images by name; 'before' and 'after' are required"
    )
    scan: ScanRef = Field(description="the tilting-laser scan taken before teaching")
    kind: str | None = Field(None, description="furniture kind when known (e.g. 'drawer')")
    metadata: dict[str, Any] = Field(
        default_factory=dict, description="free-form JSON (recorder name, site, operator...)"
    )
    images: SkipJsonSchema[dict[str, np.ndarray]] = Field(default_factory=dict, exclude=True)
    scan_points: SkipJsonSchema[np.ndarray | None] = Field(None, exclude=True)

    _robot: MobileManipulator | None = PrivateAttr(default=None)
    _base_dir: Path | None = PrivateAttr(default=None)

    @field_validator("camera", mode="before")
    @classmethod
    def _stated_camera(cls, v: Any) -> Any:
        if isinstance(v, Mapping):
            for key in _CAMERA_FIELDS:
                if key not in v:
                    raise ValueError(
                        f"camera.{key}: missing; the camera intrinsics have no default "
                        f"(state {', '.join(_CAMERA_FIELDS)})"
                    )
        return v

    @field_validator("camera")
    @classmethod
    def _finite_camera(cls, k: CameraIntrinsics) -> CameraIntrinsics:
        for key in ("fx", "fy", "cx", "cy"):
            v = getattr(k, key)
            if not math.isfinite(v):
                raise ValueError(f"camera.{key}: {v} is not finite (pixels)")
        if k.width * k.height > MAX_IMAGE_PIXELS:
            raise ValueError(
                f"camera.width: {k.width}x{k.height} pixels; at most {MAX_IMAGE_PIXELS} pixels "
                "are read"
            )
        return k

    @field_validator("captures")
    @classmethod
    def _capture_names(cls, caps: dict[str, CaptureRef]) -> dict[str, CaptureRef]:
        if len(caps) > _MAX_CAPTURES:
            raise ValueError(f"{len(caps)} captures; at most {_MAX_CAPTURES} are read")
        for name in caps:
            if not _CAPTURE_NAME.fullmatch(name):
                raise ValueError(
                    f"capture name {_short(name)} must be 1 to 64 letters, digits, '_' or '-'"
                )
        return caps

    @model_validator(mode="after")
    def _consistent(self) -> TeachSession:
        n = len(self.log.samples)
        if not math.isfinite(self.log.period):
            raise ValueError(f"log.period: {self.log.period} s is not finite")
        for i, s in enumerate(self.log.samples):
            g = s.gripper
            if g is not None and not (math.isfinite(g) and g >= 0):
                raise ValueError(
                    f"log.samples.gripper: sample {i}: gripper opening {g!r} must be a finite "
                    "number >= 0 (m) or null"
                )
        seen: set[str] = {self.scan.file}
        for cap in self.captures.values():
            if cap.file in seen:
                raise ValueError(f"captures: file {cap.file!r} is used twice (captures, scan)")
            seen.add(cap.file)
        for name in _REQUIRED_CAPTURES:
            if name not in self.captures:
                raise ValueError(f"captures: the {name!r} capture is required")
        for name, cap in self.captures.items():
            if cap.sample >= n:
                raise ValueError(
                    f"captures.{name}.sample: sample {cap.sample} is out of range "
                    f"(the log has {n} samples)"
                )
        if self.scan.sample >= n:
            raise ValueError(
                f"scan.sample: sample {self.scan.sample} is out of range (the log has {n} samples)"
            )
        k = self.camera
        for name, img in self.images.items():
            if name not in self.captures:
                raise ValueError(f"images: {name!r} is not a capture")
            if (
                not isinstance(img, np.ndarray)
                or img.dtype != np.uint8
                or img.ndim not in (2, 3)
                or (img.ndim == 3 and img.shape[2] not in (1, 3, 4))
            ):
                raise ValueError(f"images.{name}: expected an 8-bit (H, W[, 3]) array")
            if img.shape[:2] != (k.height, k.width):
                raise ValueError(
                    f"images.{name}: {img.shape[1]}x{img.shape[0]} pixels but the camera "
                    f"intrinsics say {k.width}x{k.height}"
                )
        if self.scan_points is not None:
            try:
                self.scan_points = _points(self.scan_points)
            except ValueError as exc:
                raise ValueError(f"scan_points: {exc}") from None
        return self

    # ------------------------------------------------------------------ construction

    @classmethod
    def create(
        cls,
        *,
        log: TeachLog,
        camera: CameraIntrinsics,
        before: np.ndarray,
        after: np.ndarray,
        scan_points: np.ndarray,
        before_sample: int = 0,
        after_sample: int | None = None,
        scan_sample: int = 0,
        robot_spec: RobotSpec | None = None,
        kind: str | None = None,
        metadata: Mapping[str, Any] | None = None,
    ) -> TeachSession:
        """A session with the standard file names (``before.png``, ``after.png``,
        ``scan.npy``); ``after_sample`` defaults to the last sample.  Raises
        :class:`~imfurn.errors.InputError` when the parts do not fit together."""
        try:
            P = _points(scan_points)
        except ValueError as exc:
            raise InputError(str(exc), source="TeachSession", field="scan_points") from exc
        try:
            meta = dict(metadata or {})
        except (TypeError, ValueError) as exc:
            raise InputError(
                f"must be a mapping: {exc}", source="TeachSession", field="metadata"
            ) from exc
        try:
            log = log if isinstance(log, TeachLog) else TeachLog.model_validate(log)
            n = len(log.samples)
            return cls(
                log=log,
                robot_spec=robot_spec,
                camera=camera,
                captures={
                    "before": CaptureRef(file="before.png", sample=before_sample),
                    "after": CaptureRef(
                        file="after.png", sample=n - 1 if after_sample is None else after_sample
                    ),
                },
                scan=ScanRef(file="scan.npy", sample=scan_sample),
                kind=kind,
                metadata=meta,
                images={"before": before, "after": after},
                scan_points=P,
            )
        except ValidationError as exc:
            raise _from_validation(exc, "TeachSession") from exc

    # ------------------------------------------------------------------ accessors

    @property
    def before(self) -> np.ndarray:
        """The image taken before teaching, (H, W, 3) uint8 BGR."""
        return self.images["before"]

    @property
    def after(self) -> np.ndarray:
        """The image taken after teaching, (H, W, 3) uint8 BGR."""
        return self.images["after"]

    @property
    def n_samples(self) -> int:
        return len(self.log.samples)

    @property
    def base_dir(self) -> Path | None:
        """The bundle folder this session was loaded from (None if built in memory)."""
        return self._base_dir

    def resolved_robot_spec(self) -> RobotSpec:
        """The robot spec: embedded, or resolved from ``log.robot`` (relative to the bundle)."""
        if self.robot_spec is not None:
            return self.robot_spec
        return _load_robot_ref(self.log.robot, self._base_dir)

    def manipulator(self) -> MobileManipulator:
        """The :class:`~imfurn.robot.MobileManipulator` of the robot (built once, cached)."""
        if self._robot is None:
            self._robot = MobileManipulator(self.resolved_robot_spec())
        return self._robot

    def set_manipulator(self, robot: MobileManipulator) -> None:
        """Use an already built robot model (must match the spec's arm joints)."""
        missing = [n for n in robot.arm_joint_names if n not in self.log.samples[0].joints]
        if missing:
            raise InputError(f"the log has no joint {missing[0]!r}", field="log.samples.joints")
        self._robot = robot

    def times(self) -> np.ndarray:
        """(N,) sample times (s)."""
        return np.array([s.t for s in self.log.samples], dtype=np.float64)

    def odometry(self) -> np.ndarray:
        """(N, 3) recorded odometry ``(x, y, phi)`` = ``T_odom_base`` per sample."""
        return np.array([(s.x, s.y, s.phi) for s in self.log.samples], dtype=np.float64)

    def gripper(self) -> np.ndarray | None:
        """(N,) finger opening (m), or None when any sample lacks it."""
        g = [s.gripper for s in self.log.samples]
        return None if any(v is None for v in g) else np.asarray(g, dtype=np.float64)

    def arm_angles(self) -> np.ndarray:
        """(N, n) arm joint angles in the robot spec's ``arm_joints`` order."""
        names = self.manipulator().arm_joint_names
        return np.array([[s.joints[n] for n in names] for s in self.log.samples])

    def configurations(self) -> np.ndarray:
        """(N, 3 + n) whole-body configurations ``q = (x, y, phi, theta)`` in the odometry
        frame, as recorded."""
        return np.hstack((self.odometry(), self.arm_angles()))

    def capture_pose(self, name: str) -> np.ndarray:
        """``T_odom_camera`` (4x4) of capture ``name`` from the recorded sample."""
        q = self.configurations()[self.captures[name].sample]
        return self.manipulator().camera_pose(q)

    def scan_pose(self) -> np.ndarray:
        """``T_odom_scan`` (4x4): the frame of :attr:`scan_points` at the scan's sample."""
        robot = self.manipulator()
        q = self.configurations()[self.scan.sample]
        frame = self.scan.frame or robot.laser_frame
        if frame is None:
            raise FormatError(
                "the robot spec names no laser_frame; set scan.frame", field="scan.frame"
            )
        return robot.frame_pose(q, frame)

    def scan_points_odom(self) -> np.ndarray:
        """(M, 3) valid scan points in the odometry frame."""
        if self.scan_points is None:
            raise InputError("the session holds no scan points", field="scan_points")
        P = self.scan_points.reshape(-1, 3)
        P = P[np.all(np.isfinite(P), axis=1)]
        T = self.scan_pose()
        return P @ T[:3, :3].T + T[:3, 3]

    # ------------------------------------------------------------------ disk

    @classmethod
    def load(cls, path: str | Path, *, robot: MobileManipulator | None = None) -> TeachSession:
        """Read and validate a bundle folder (see the module docstring).

        ``robot`` replaces the bundle's robot model (its joint names are checked instead).
        Raises :class:`~imfurn.errors.FormatError` naming the file, field and sample.
        """
        return _load(Path(path), robot)

    def save(self, path: str | Path, *, overwrite: bool = False) -> Path:
        """Write the bundle folder ``path`` atomically; returns the path.

        The files go to a temporary sibling folder that is renamed to ``path`` at the end
        (an existing bundle is replaced only with ``overwrite=True``, and only once the new
        one is complete).  Raises :class:`~imfurn.errors.InputError` when ``path`` exists and
        ``overwrite`` is false, when image / scan data are missing or when ``metadata`` is not
        JSON; :class:`~imfurn.errors.OutputError` when ``path`` cannot be written (nothing is
        left behind).
        """
        return _save(self, Path(path), overwrite)

    def manifest(self) -> dict[str, Any]:
        """The ``session.json`` content as a JSON-ready dict."""
        return self.model_dump(mode="json", exclude_none=True)


# --------------------------------------------------------------------------------------------
# robot references
# --------------------------------------------------------------------------------------------


def robot_reference(spec: RobotSpec) -> str:
    """How a session refers to ``spec``: ``package://imfurn/<path>`` for a spec shipped inside
    the imfurn package, else the spec's file path (absolute)."""
    src = Path(spec.source)
    try:
        rel = src.resolve().relative_to(_PACKAGE_DIR)
    except (ValueError, OSError):
        return str(src.resolve()) if src.exists() else spec.source
    return PACKAGE_PREFIX + rel.as_posix()


def _load_robot_ref(ref: str, base_dir: Path | None) -> RobotSpec:
    if ref.startswith(PACKAGE_PREFIX):
        path = _PACKAGE_DIR / ref[len(PACKAGE_PREFIX) :]
    else:
        path = Path(ref).expanduser()
        if not path.is_absolute():
            path = (base_dir or Path.cwd()) / path
    return RobotSpec.load(path)


# --------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------


def _points(points: Any) -> np.ndarray:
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


def _check_points(points: Any, source: str | None = None) -> np.ndarray:
    """:func:`_points`, refusing with a FormatError naming ``source``."""
    try:
        return _points(points)
    except ValueError as exc:
        raise FormatError(str(exc), source=source, field="scan") from None


def _from_validation(exc: ValidationError, source: str) -> FormatError:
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


def _prevalidate_log(data: Any, source: str) -> None:
    """Precise errors for the log's samples: numbers, NaN odometry, time order, joint names."""
    if not isinstance(data, Mapping):
        raise FormatError("the manifest must be a JSON object", source=source)
    log = data.get("log")
    if not isinstance(log, Mapping):
        raise FormatError("missing or not an object", source=source, field="log")
    period = log.get("period")
    if isinstance(period, bool) or not isinstance(period, (int, float)):
        raise FormatError(
            f"{'missing' if period is None else repr(period) + ' is not a number'} (s)",
            source=source,
            field="log.period",
        )
    if not (math.isfinite(period) and period > 0):
        raise FormatError(
            f"sampling period {period} s must be finite and > 0", source=source, field="log.period"
        )
    samples = log.get("samples")
    if not isinstance(samples, list) or len(samples) < 2:
        raise FormatError(
            "must be a list of at least 2 samples", source=source, field="log.samples"
        )
    names0: set[str] | None = None
    prev_t = -math.inf
    for i, s in enumerate(samples):
        if not isinstance(s, Mapping):
            raise FormatError(
                "a sample must be an object", source=source, field="log.samples", index=i
            )
        for key in ("t", "x", "y", "phi"):
            v = s.get(key)
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise FormatError(
                    f"{'missing' if v is None else repr(v) + ' is not a number'}",
                    source=source,
                    field=f"log.samples.{key}",
                    index=i,
                )
            if not math.isfinite(v):
                what = "odometry" if key != "t" else "time"
                raise FormatError(
                    f"{what} value {v} is not finite",
                    source=source,
                    field=f"log.samples.{key}",
                    index=i,
                )
        t = float(s["t"])
        if t <= prev_t:
            raise FormatError(
                f"time {t} s does not increase (sample {i - 1} was at {prev_t} s)",
                source=source,
                field="log.samples.t",
                index=i,
            )
        prev_t = t
        joints = s.get("joints")
        if not isinstance(joints, Mapping) or not joints:
            raise FormatError(
                "missing or empty", source=source, field="log.samples.joints", index=i
            )
        for name, v in joints.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise FormatError(
                    f"joint value {v!r} is not a finite number",
                    source=source,
                    field=f"log.samples.joints.{name}",
                    index=i,
                )
        if names0 is None:
            names0 = set(joints)
        elif set(joints) != names0:
            diff = sorted(set(joints) ^ names0)
            raise FormatError(
                f"joint names differ from sample 0 ({', '.join(diff)})",
                source=source,
                field=f"log.samples.joints.{diff[0]}",
                index=i,
            )
        g = s.get("gripper")
        if g is not None and (
            isinstance(g, bool) or not isinstance(g, (int, float)) or not math.isfinite(g) or g < 0
        ):
            raise FormatError(
                f"gripper opening {g!r} must be a finite number >= 0 (m) or null",
                source=source,
                field="log.samples.gripper",
                index=i,
            )


def _prevalidate_camera(data: Mapping[str, Any], source: str) -> None:
    """Every intrinsic stated, as a finite number: a real robot's bundle has no default camera."""
    cam = data.get("camera")
    if not isinstance(cam, Mapping):
        raise FormatError(
            f"missing or not an object (state {', '.join(_CAMERA_FIELDS)})",
            source=source,
            field="camera",
        )
    for key in _CAMERA_FIELDS:
        if key not in cam:
            raise FormatError(
                "missing: the camera intrinsics have no default (pixels; width and height of "
                "the images)",
                source=source,
                field=f"camera.{key}",
            )
        v = cam[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise FormatError(f"{v!r} is not a number", source=source, field=f"camera.{key}")
        if not math.isfinite(v):
            raise FormatError(f"{v} is not finite", source=source, field=f"camera.{key}")


def _limit_violation(
    robot: MobileManipulator, name: str, values: np.ndarray
) -> tuple[int, str] | None:
    """``(index, reason)`` of the first of ``values`` of joint ``name`` outside its URDF limits
    by more than the tolerance; None when all are within (or the joint has no 1-dof limits)."""
    full = robot.full_model
    if name == "universe" or not full.existJointName(name):
        return None
    j = full.joints[full.getJointId(name)]
    if j.nq != 1:
        return None
    lo, hi = float(full.lowerPositionLimit[j.idx_q]), float(full.upperPositionLimit[j.idx_q])
    prismatic = j.shortname().startswith("JointModelP")
    tol, unit = (JOINT_LIMIT_TOLERANCE_M, "m") if prismatic else (JOINT_LIMIT_TOLERANCE_RAD, "rad")
    v = np.asarray(values, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        bad = ~((v >= lo - tol) & (v <= hi + tol))
    if not bad.any():
        return None
    i = int(np.flatnonzero(bad)[0])
    return i, (
        f"joint {name!r} = {v[i]:g} {unit} is outside its URDF limits [{lo:g}, {hi:g}] by more "
        f"than the {tol:g} {unit} allowed (robot {robot.name!r})"
    )


def _check_joint_limits(session: TeachSession, robot: MobileManipulator, source: str) -> None:
    """Every logged value within the URDF's limits, up to the documented tolerance."""
    samples = session.log.samples
    for name in samples[0].joints:
        hit = _limit_violation(robot, name, np.array([s.joints[name] for s in samples]))
        if hit is not None:
            raise FormatError(
                hit[1], source=source, field=f"log.samples.joints.{name}", index=hit[0]
            )


def _check_joint_names(session: TeachSession, robot: MobileManipulator, source: str) -> None:
    """Every logged joint must exist in the URDF; every arm joint must be logged."""
    urdf = set(list(robot.full_model.names)[1:])
    s0 = session.log.samples[0].joints
    for name in s0:
        if name not in urdf:
            raise FormatError(
                f"joint {name!r} is not in the robot's URDF ({robot.spec.urdf_path().name}; "
                f"robot {robot.name!r})",
                source=source,
                field=f"log.samples.joints.{name}",
                index=0,
            )
    for name in robot.arm_joint_names:
        if name not in s0:
            raise FormatError(
                f"arm joint {name!r} of robot {robot.name!r} is not logged",
                source=source,
                field=f"log.samples.joints.{name}",
                index=0,
            )


def _read_image(path: Path, field: str, k: CameraIntrinsics) -> np.ndarray:
    """The image ``path``, its size checked (header) against the intrinsics before decoding."""
    from PIL import Image

    with warnings.catch_warnings():  # image_size refuses it: no second line on stderr
        warnings.simplefilter("ignore", Image.DecompressionBombWarning)
        w, h = image_size(path, field=field)
    if (w, h) != (k.width, k.height):
        raise FormatError(
            f"image is {w}x{h} pixels but the camera intrinsics in {MANIFEST} say "
            f"{k.width}x{k.height}",
            source=str(path),
            field="camera.width" if w != k.width else "camera.height",
        )
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None or img.shape[:2] != (h, w):
        raise FormatError(
            "not a readable image (corrupt or not PNG)", source=str(path), field=field
        )
    return img


def _ply_vertices(path: Path) -> int:
    """The vertex count in the header of the PLY file ``path`` (every element count bounded)."""
    field = "scan.file"
    try:
        with open(path, "rb") as fh:
            head = fh.read(_PLY_HEADER_BYTES)
    except OSError as exc:
        raise FormatError(f"cannot read: {exc.strerror}", source=str(path), field=field) from exc
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        raise FormatError(
            "not a PLY file (no 'ply' ... 'end_header' header)", source=str(path), field=field
        )
    vertices = None
    for line in head[:end].decode("ascii", "replace").splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0] == "element":
            if not parts[2].isdigit() or len(parts[2]) > 12 or int(parts[2]) > 2 * MAX_SCAN_POINTS:
                raise FormatError(
                    f"element {parts[1]!r} count {parts[2]!r}: at most {MAX_SCAN_POINTS} points "
                    "are read",
                    source=str(path),
                    field=field,
                )
            if parts[1] == "vertex":
                vertices = int(parts[2])
    if vertices is None:
        raise FormatError("the PLY header has no vertex element", source=str(path), field=field)
    return vertices


def _read_scan(path: Path) -> np.ndarray:
    field = "scan.file"
    if path.suffix.lower() == ".ply":
        check_regular_file(path, "scan", field=field, max_bytes=_MAX_PLY_BYTES)
        n = _ply_vertices(path)
        if n > MAX_SCAN_POINTS:
            raise FormatError(
                f"the scan has {n} points; at most {MAX_SCAN_POINTS} are read",
                source=str(path),
                field=field,
            )
        try:
            import trimesh

            geom = trimesh.load(str(path), process=False)
            P = np.asarray(geom.vertices, dtype=np.float64)
        except Exception as exc:  # trimesh raises many types for a broken file
            raise FormatError(
                f"not a readable PLY point cloud: {exc}", source=str(path), field=field
            ) from exc
        return _check_points(P, str(path))
    check_regular_file(path, "scan", field=field)
    shape, dtype = npy_header(path, field=field)
    if dtype.kind != "f":
        raise FormatError(f"scan points must be floats, got {dtype}", source=str(path), field=field)
    if len(shape) not in (2, 3) or shape[-1] != 3:
        raise FormatError(
            f"scan points must have shape (lines, beams, 3) or (M, 3), got {shape}",
            source=str(path),
            field=field,
        )
    n = math.prod(shape[:-1])
    if n > MAX_SCAN_POINTS:
        raise FormatError(
            f"the scan has {n} points (shape {shape}); at most {MAX_SCAN_POINTS} are read",
            source=str(path),
            field=field,
        )
    try:
        P = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise FormatError(
            f"not a readable .npy array: {exc}", source=str(path), field=field
        ) from exc
    return _check_points(P, str(path))


def _load(folder: Path, robot: MobileManipulator | None) -> TeachSession:
    try:
        st = folder.stat()
    except (OSError, ValueError):
        st = None
    if st is None:
        raise FormatError("no such bundle folder", source=str(folder))
    if not stat.S_ISDIR(st.st_mode):
        raise FormatError(
            f"not a folder (a session bundle is a folder holding {MANIFEST})", source=str(folder)
        )
    mpath = folder / MANIFEST
    src = str(mpath)
    if not os.path.lexists(mpath):
        raise FormatError(f"the bundle has no {MANIFEST}", source=src)
    data = read_json(mpath, "session manifest")
    if not isinstance(data, dict):
        raise FormatError("the manifest must be a JSON object", source=src)
    if data.get("format") != FORMAT_NAME:
        raise FormatError(
            f"expected {FORMAT_NAME!r}, got {data.get('format')!r}", source=src, field="format"
        )
    version = str(data.get("version", ""))
    if not version.startswith("1."):
        raise FormatError(
            f"unsupported version {version!r} (this imfurn reads 1.x)",
            source=src,
            field="version",
        )
    _prevalidate_log(data, src)
    _prevalidate_camera(data, src)
    spec_data = data.get("robot_spec")
    if spec_data is not None:
        spec = RobotSpec.from_mapping(spec_data, base_dir=folder, source=f"{src}: robot_spec")
        data = {**data, "robot_spec": spec}
    try:
        session = TeachSession.model_validate(data)
    except ValidationError as exc:
        raise _from_validation(exc, src) from exc
    session._base_dir = folder.resolve()
    try:
        if robot is None:
            robot = session.manipulator()
        else:
            session._robot = robot
    except ImfurnError as exc:
        field = "robot_spec" if session.robot_spec is not None else "log.robot"
        raise FormatError(f"cannot load the robot: {exc}", source=src, field=field) from exc
    _check_joint_names(session, robot, src)
    _check_joint_limits(session, robot, src)
    if session.scan.frame is not None and not robot.model.existFrame(session.scan.frame):
        raise FormatError(
            f"frame {session.scan.frame!r} is not in robot {robot.name!r}",
            source=src,
            field="scan.frame",
        )
    k = session.camera
    images: dict[str, np.ndarray] = {}
    for name, cap in session.captures.items():
        ipath = folder / cap.file
        if ipath.suffix.lower() not in _IMAGE_SUFFIXES:
            raise FormatError(
                "captures must be PNG files", source=src, field=f"captures.{name}.file"
            )
        images[name] = _read_image(ipath, f"captures.{name}.file", k)
    spath = folder / session.scan.file
    if spath.suffix.lower() not in _SCAN_SUFFIXES:
        raise FormatError("the scan must be a .npy or .ply file", source=src, field="scan.file")
    session.images = images
    session.scan_points = _read_scan(spath)
    return session


# --------------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------------


def _write_bytes(path: Path, data: bytes) -> None:
    with open(path, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())


def _bundle_error(target: Path, reason: object) -> OutputError:
    return OutputError(f"cannot write session bundle {str(target)!r}: {reason}")


def check_bundle_target(
    path: str | Path, *, overwrite: bool = False, hint: str = "pass overwrite=True to replace it"
) -> Path:
    """``path`` if a session bundle can be written there, checked before any work is done.

    Raises :class:`~imfurn.errors.InputError` when a bundle exists and ``overwrite`` is false
    (``hint`` says how to replace it) and :class:`~imfurn.errors.OutputError` when a file is in
    the way, a folder that is not a bundle would be replaced, the path lies under a file or its
    name is too long.
    """
    target = Path(path)
    name = target.name
    if name in ("", ".", "..") or "\0" in str(target):
        raise _bundle_error(target, "not a folder name")
    if len(os.fsencode(name)) > _MAX_NAME_BYTES:
        raise _bundle_error(target, f"the folder name is longer than {_MAX_NAME_BYTES} bytes")
    try:
        st: os.stat_result | None = os.stat(target)
    except (FileNotFoundError, NotADirectoryError):  # a file among the parents: checked below
        st = None
    except OSError as exc:
        raise _bundle_error(target, exc.strerror or exc) from exc
    if st is not None:
        if not stat.S_ISDIR(st.st_mode):
            raise _bundle_error(target, "a file is in the way (a bundle is a folder)")
        if not overwrite:
            raise InputError(f"already exists ({hint})", source=str(target))
        try:
            foreign = not (target / MANIFEST).is_file() and any(target.iterdir())
        except OSError as exc:
            raise _bundle_error(target, exc.strerror or exc) from exc
        if foreign:
            raise _bundle_error(
                target, f"the folder is not a session bundle (no {MANIFEST}); not replacing it"
            )
    check_output_path(target / MANIFEST, "session bundle")
    return target


def _json_problem(value: Any, where: str, depth: int) -> tuple[str, str] | None:
    """``(field, reason)`` for the first part of ``value`` that is not plain JSON which
    :func:`~imfurn._files.loads_json` reads back; ``depth`` is the nesting ``value`` sits at."""
    if value is None or isinstance(value, (bool, str)):
        return None
    if isinstance(value, int):
        if abs(value) >= 10**MAX_JSON_INT_DIGITS:
            return where, f"an integer of more than {MAX_JSON_INT_DIGITS} digits"
        return None
    if isinstance(value, float):
        return None if math.isfinite(value) else (where, f"{value} is not finite")
    if isinstance(value, (Mapping, list, tuple)):
        if depth > MAX_JSON_DEPTH:
            return where, f"nested deeper than {MAX_JSON_DEPTH} levels"
        if isinstance(value, Mapping):
            items = []
            for k, v in value.items():
                if k is not None and not isinstance(k, (str, int, float, bool)):
                    return where, f"key {k!r} is not a string"
                items.append((f"{where}.{k}", v))
        else:
            items = [(f"{where}.{i}", v) for i, v in enumerate(value)]
        for w, v in items:
            hit = _json_problem(v, w, depth + 1)
            if hit is not None:
                return hit
        return None
    return where, f"a {type(value).__name__} is not JSON (use numbers, strings, lists, objects)"


def _manifest_text(session: TeachSession, target: Path) -> str:
    """``session.json``'s text; InputError when it would not load back."""
    hit = _json_problem(session.metadata, "metadata", 2)  # the manifest, then metadata
    if hit is not None:
        raise InputError(hit[1], source=str(target), field=hit[0])
    try:
        text = json.dumps(session.manifest(), indent=1, allow_nan=False) + "\n"
        loads_json(text, str(target / MANIFEST), what="session manifest")
    except (TypeError, ValueError, RecursionError) as exc:  # FormatError is a ValueError
        raise InputError(f"cannot be written as JSON: {exc}", source=str(target)) from exc
    return text


def _save(session: TeachSession, target: Path, overwrite: bool) -> Path:
    for name in session.captures:
        if name not in session.images:
            raise InputError(f"no image data for capture {name!r}", field=f"images.{name}")
    if session.scan_points is None:
        raise InputError("no scan points to write", field="scan_points")
    text = _manifest_text(session, target)
    check_bundle_target(target, overwrite=overwrite)
    parent = target.parent
    tag = uuid.uuid4().hex[:8]
    stem = target.name[: _MAX_NAME_BYTES // 2]
    tmp = parent / f".{stem}.tmp-{tag}"
    old = parent / f".{stem}.old-{tag}"
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp.mkdir()
    except OSError as exc:
        raise _bundle_error(target, exc.strerror or exc) from exc
    try:
        _write_bytes(tmp / MANIFEST, text.encode("utf-8"))
        for name, cap in session.captures.items():
            try:
                ok = cv2.imwrite(str(tmp / cap.file), session.images[name])
            except cv2.error as exc:
                raise _bundle_error(target, f"cannot encode {cap.file}: {exc}") from exc
            if not ok:
                raise _bundle_error(target, f"cv2.imwrite failed for {cap.file}")
        spath = tmp / session.scan.file
        P = np.asarray(session.scan_points, dtype=np.float64)
        if spath.suffix.lower() == ".ply":
            import trimesh

            trimesh.PointCloud(
                P.reshape(-1, 3)[np.all(np.isfinite(P.reshape(-1, 3)), axis=1)]
            ).export(str(spath))
        else:
            with open(spath, "wb") as fh:
                np.save(fh, P.astype(np.float32), allow_pickle=False)
                fh.flush()
                os.fsync(fh.fileno())
        if target.exists():
            os.replace(target, old)
            try:
                os.replace(tmp, target)
            except BaseException:
                os.replace(old, target)
                raise
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, target)
    except OutputError:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise _bundle_error(target, exc.strerror or exc) from exc
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    session._base_dir = target.resolve()
    return target


# --------------------------------------------------------------------------------------------
# schema
# --------------------------------------------------------------------------------------------


def session_json_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of ``session.json``."""
    schema = TeachSession.model_json_schema()
    schema = {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://imfurn.invalid/schema/session.schema.json",
        **schema,
    }
    schema["title"] = "imfurn teaching-session manifest (session.json)"
    schema["description"] = (
        f"Format {FORMAT_NAME} version {FORMAT_VERSION}; see docs/formats.md. SI units "
        "(m, rad, s); odometry (x, y, phi) is T_odom_base."
    )
    return schema


def write_session_schema(path: str | Path | None = None) -> Path:
    """Write :func:`session_json_schema` to ``path`` (default :data:`SCHEMA_PATH`) atomically;
    :class:`~imfurn.errors.OutputError` when it cannot be written."""
    out = Path(path) if path is not None else SCHEMA_PATH
    text = json.dumps(session_json_schema(), indent=2) + "\n"
    return atomic_write_text(out, text, "session schema")
