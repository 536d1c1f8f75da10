"""Teaching-session bundles: what a robot records while a person teaches it (docs/formats.md).

In: a bundle folder (``session.json`` manifest, ``before.png`` / ``after.png`` captures,
``scan.npy`` or PLY scan) or its parts in memory.  Out: a validated :class:`TeachSession` whose
odometry ``(x, y, phi)`` is ``T_teach_base`` (the teach frame: whatever the robot's odometry
integrates in), with camera and scan poses ``T_teach_camera`` / ``T_teach_laser`` from the
recorded samples.  Reading, checking and writing live in :mod:`imfurn.io.session_read`,
:mod:`imfurn.io.session_checks` and :mod:`imfurn.io.session_write`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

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

from imfurn._files import MAX_IMAGE_PIXELS, atomic_write_text
from imfurn.camera import CameraIntrinsics
from imfurn.errors import FormatError, InputError
from imfurn.io.session_base_scans import BaseScansRef, base_ranges_array
from imfurn.io.session_format import (
    CAMERA_FIELDS,
    CAPTURE_NAME,
    FORMAT_NAME,
    FORMAT_VERSION,
    IMAGE_SUFFIXES,
    JOINT_LIMIT_TOLERANCE_M,
    JOINT_LIMIT_TOLERANCE_RAD,
    MANIFEST,
    MAX_CAPTURES,
    MAX_SCAN_POINTS,
    REQUIRED_CAPTURES,
    SCAN_SUFFIXES,
    SCHEMA_PATH,
    from_validation,
    scan_points_array,
    short_name,
    with_suffix,
)
from imfurn.io.session_read import read_bundle
from imfurn.io.session_write import check_bundle_target, write_bundle
from imfurn.models import TeachLog
from imfurn.robot import MobileManipulator, RobotSpec
from imfurn.robot.spec import load_spec_reference, spec_reference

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
        return with_suffix(v, IMAGE_SUFFIXES)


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
        return with_suffix(v, SCAN_SUFFIXES)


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
    scan_after: ScanRef | None = Field(
        None,
        description="optional second scan after teaching (same laser, e.g. at the last "
        "sample); registered to the first, it corrects the odometry's heading drift",
    )
    base_scans: BaseScansRef | None = Field(
        None,
        description="optional (format 1.2): the base laser's level 2D scans during teaching, "
        "with their times; matched to the first, they correct the odometry's heading at each",
    )
    kind: str | None = Field(None, description="furniture kind when known (e.g. 'drawer')")
    metadata: dict[str, Any] = Field(
        default_factory=dict, description="free-form JSON (recorder name, site, operator...)"
    )
    images: SkipJsonSchema[dict[str, np.ndarray]] = Field(default_factory=dict, exclude=True)
    scan_points: SkipJsonSchema[np.ndarray | None] = Field(None, exclude=True)
    scan_after_points: SkipJsonSchema[np.ndarray | None] = Field(None, exclude=True)
    base_scan_ranges: SkipJsonSchema[np.ndarray | None] = Field(None, exclude=True)

    _robot: MobileManipulator | None = PrivateAttr(default=None)
    _base_dir: Path | None = PrivateAttr(default=None)

    @field_validator("camera", mode="before")
    @classmethod
    def _stated_camera(cls, v: Any) -> Any:
        if isinstance(v, Mapping):
            for key in CAMERA_FIELDS:
                if key not in v:
                    raise ValueError(
                        f"camera.{key}: missing; the camera intrinsics have no default "
                        f"(state {', '.join(CAMERA_FIELDS)})"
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
        if len(caps) > MAX_CAPTURES:
            raise ValueError(f"{len(caps)} captures; at most {MAX_CAPTURES} are read")
        for name in caps:
            if not CAPTURE_NAME.fullmatch(name):
                raise ValueError(
                    f"capture name {short_name(name)} must be 1 to 64 letters, digits, '_' or '-'"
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
        if self.scan_after is not None:
            if self.scan_after.file in seen:
                raise ValueError(f"scan_after: file {self.scan_after.file!r} is the scan's file")
            seen.add(self.scan_after.file)
            if self.scan_after.sample >= n:
                raise ValueError(
                    f"scan_after.sample: sample {self.scan_after.sample} is out of range "
                    f"(the log has {n} samples)"
                )
        for cap in self.captures.values():
            if cap.file in seen:
                raise ValueError(f"captures: file {cap.file!r} is used twice (captures, scan)")
            seen.add(cap.file)
        for name in REQUIRED_CAPTURES:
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
        for name in ("scan_points", "scan_after_points"):
            if getattr(self, name) is not None:
                try:
                    setattr(self, name, scan_points_array(getattr(self, name)))
                except ValueError as exc:
                    raise ValueError(f"{name}: {exc}") from None
        if self.scan_after_points is not None and self.scan_after is None:
            raise ValueError("scan_after_points: points given but no scan_after reference")
        self._check_base_scans()
        return self

    def _check_base_scans(self) -> None:
        ref = self.base_scans
        if ref is None:
            if self.base_scan_ranges is not None:
                raise ValueError("base_scan_ranges: ranges given but no base_scans reference")
            return
        if ref.file in {self.scan.file} | {c.file for c in self.captures.values()} or (
            self.scan_after is not None and ref.file == self.scan_after.file
        ):
            raise ValueError(f"base_scans: file {ref.file!r} is used twice")
        t = [s.t for s in self.log.samples]
        ref.check_log(t[0], t[-1], self.log.period)
        if self.base_scan_ranges is not None:
            try:
                self.base_scan_ranges = base_ranges_array(self.base_scan_ranges, ref)
            except ValueError as exc:
                raise ValueError(f"base_scan_ranges: {exc}") from None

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
        scan_after_points: np.ndarray | None = None,
        scan_after_sample: int | None = None,
        base_scans: BaseScansRef | None = None,
        base_scan_ranges: np.ndarray | None = None,
    ) -> TeachSession:
        """A session with the standard file names (``before.png``, ``after.png``,
        ``scan.npy`` and, with ``scan_after_points``, ``scan_after.npy``); ``after_sample`` and
        ``scan_after_sample`` default to the last sample; ``base_scans`` (its ``file`` usually
        ``base_scans.npy``) with ``base_scan_ranges`` (K, B) adds the base laser's scans.  Raises
        :class:`~imfurn.errors.InputError` when the parts do not fit together."""
        try:
            P = scan_points_array(scan_points)
        except ValueError as exc:
            raise InputError(str(exc), source="TeachSession", field="scan_points") from exc
        P2 = None
        if scan_after_points is not None:
            try:
                P2 = scan_points_array(scan_after_points)
            except ValueError as exc:
                raise InputError(
                    str(exc), source="TeachSession", field="scan_after_points"
                ) from exc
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
                scan_after=None
                if P2 is None
                else ScanRef(
                    file="scan_after.npy",
                    sample=n - 1 if scan_after_sample is None else scan_after_sample,
                ),
                base_scans=base_scans,
                kind=kind,
                metadata=meta,
                images={"before": before, "after": after},
                scan_points=P,
                scan_after_points=P2,
                base_scan_ranges=base_scan_ranges,
            )
        except ValidationError as exc:
            raise from_validation(exc, "TeachSession") from exc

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
        return load_spec_reference(self.log.robot, self._base_dir)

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
        """(N, 3) recorded odometry ``(x, y, phi)`` = ``T_teach_base`` per sample."""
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
        """(N, 3 + n) whole-body configurations ``q = (x, y, phi, theta)`` in the teach frame,
        as recorded."""
        return np.hstack((self.odometry(), self.arm_angles()))

    def with_odometry(self, odometry: np.ndarray) -> TeachSession:
        """A copy whose log holds ``odometry`` (N, 3) instead of the recorded ``(x, y, phi)``
        (e.g. corrected by the second scan); images, scans and robot are shared."""
        odo = np.asarray(odometry, dtype=np.float64)
        if odo.shape != (self.n_samples, 3) or not np.all(np.isfinite(odo)):
            raise InputError(
                f"expected {self.n_samples} finite (x, y, phi) rows, got shape {odo.shape}",
                field="odometry",
            )
        samples = [
            s.model_copy(update={"x": float(p[0]), "y": float(p[1]), "phi": float(p[2])})
            for s, p in zip(self.log.samples, odo, strict=True)
        ]
        return self.model_copy(update={"log": self.log.model_copy(update={"samples": samples})})

    def capture_pose(self, name: str) -> np.ndarray:
        """``T_teach_camera`` (4x4) of capture ``name`` from the recorded sample."""
        q = self.configurations()[self.captures[name].sample]
        return self.manipulator().camera_pose(q)

    def scan_pose(self, which: str = "scan", odometry: np.ndarray | None = None) -> np.ndarray:
        """``T_teach_laser`` (4x4): the frame of the scan's points at its sample (the laser
        frame, or the scan's ``frame``); ``which`` is ``"scan"`` or ``"scan_after"``,
        ``odometry`` (N, 3) replaces the recorded odometry."""
        ref = self.scan if which == "scan" else self.scan_after
        if ref is None:
            raise InputError("the session holds no second scan", field=which)
        robot = self.manipulator()
        odo = self.odometry() if odometry is None else odometry
        q = np.concatenate((odo[ref.sample], self.arm_angles()[ref.sample]))
        frame = ref.frame or robot.laser_frame
        if frame is None:
            raise FormatError(
                f"the robot spec names no laser_frame; set {which}.frame", field=f"{which}.frame"
            )
        return robot.frame_pose(q, frame)

    def scan_points_odom(self, which: str = "scan") -> np.ndarray:
        """(M, 3) valid points of the scan ``which`` (``"scan"`` or ``"scan_after"``) in the
        teach frame, through the recorded odometry at its sample."""
        pts = self.scan_points if which == "scan" else self.scan_after_points
        if pts is None:
            raise InputError(f"the session holds no {which} points", field=f"{which}_points")
        P = pts.reshape(-1, 3)
        P = P[np.all(np.isfinite(P), axis=1)]
        T_teach_laser = self.scan_pose(which)
        return P @ T_teach_laser[:3, :3].T + T_teach_laser[:3, 3]

    # ------------------------------------------------------------------ disk

    @classmethod
    def load(cls, path: str | Path, *, robot: MobileManipulator | None = None) -> TeachSession:
        """Read and validate a bundle folder (see the module docstring).

        ``robot`` replaces the bundle's robot model (its joint names are checked instead).
        Raises :class:`~imfurn.errors.FormatError` naming the file, field and sample.
        """
        return read_bundle(cls, Path(path), robot)

    def save(self, path: str | Path, *, overwrite: bool = False) -> Path:
        """Write the bundle folder ``path`` atomically; returns the path.

        The files go to a temporary sibling folder that is renamed to ``path`` at the end
        (an existing bundle is replaced only with ``overwrite=True``, and only once the new
        one is complete).  Raises :class:`~imfurn.errors.InputError` when ``path`` exists and
        ``overwrite`` is false, when image / scan data are missing or when ``metadata`` is not
        JSON; :class:`~imfurn.errors.OutputError` when ``path`` cannot be written (nothing is
        left behind).
        """
        return write_bundle(self, Path(path), overwrite)

    def manifest(self) -> dict[str, Any]:
        """The ``session.json`` content as a JSON-ready dict."""
        return self.model_dump(mode="json", exclude_none=True)


def robot_reference(spec: RobotSpec) -> str:
    """How a session refers to ``spec``: ``package://imfurn/<path>`` for a spec shipped inside
    the imfurn package, else the spec's file path (absolute)."""
    return spec_reference(spec)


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
    # the published text keeps the frame's old name "odom" (= the teach frame)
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
