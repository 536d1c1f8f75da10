"""A robot's description: the :class:`RobotSpec` file (JSON or TOML next to a URDF) and where its
files are found.

In: a spec file path or mapping.  Out: a validated :class:`RobotSpec` whose ``urdf`` resolves to
a file (``package://imfurn/...``, ``example-robot-data://...``, relative or absolute), and the
reference a session bundle stores for it (:func:`spec_reference`).  No frames are computed
here; :class:`FrameMount` states ``T_parent_frame`` of an extra frame.
"""

from __future__ import annotations

import functools
import math
import os
import stat
import sys
import tomllib
from collections.abc import Mapping
from importlib import metadata
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pinocchio as pin
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    field_validator,
    model_validator,
)

from imfurn._files import check_regular_file, loads_json
from imfurn._types import Pose
from imfurn.errors import FormatError, RobotError
from imfurn.robot.compliance import Compliance

__all__ = [
    "BUNDLED_SPEC",
    "ERD_PREFIX",
    "MAX_SPEC_BYTES",
    "MAX_URDF_BYTES",
    "PACKAGE_PREFIX",
    "FrameMount",
    "RobotSpec",
    "bundled_robot_spec",
    "example_robot_data_dir",
    "load_spec_reference",
    "resolve_urdf",
    "spec_reference",
]

PACKAGE_PREFIX = "package://imfurn/"
"""``urdf`` prefix resolving into the installed imfurn package (bundled robots)."""
ERD_PREFIX = "example-robot-data://"
"""``urdf`` prefix resolving into example-robot-data's ``robots`` directory."""
BUNDLED_SPEC = "imfurn_katana.json"
"""File name of the default robot's spec inside ``imfurn/robots/``."""

_PACKAGE_DIR = Path(__file__).resolve().parent.parent  # the imfurn package
#: largest robot spec file read (a spec is a few kilobytes)
MAX_SPEC_BYTES = 16 * 1024 * 1024
#: largest URDF file handed to pinocchio
MAX_URDF_BYTES = 256 * 1024 * 1024
_ERD_SUBDIR = ("cmeel.prefix", "share", "example-robot-data", "robots")


class FrameMount(BaseModel):
    """An extra frame rigidly attached to an existing frame: ``T_parent_frame`` from xyz + rpy.

    ``rpy`` is roll-pitch-yaw in radians as in URDF (``R = Rz(yaw) Ry(pitch) Rx(roll)``).
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    parent: str
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def placement(self) -> Pose:
        """``T_parent_frame`` as a 4x4 matrix."""
        T_parent_frame = np.eye(4)
        T_parent_frame[:3, :3] = pin.rpy.rpyToMatrix(*self.rpy)
        T_parent_frame[:3, 3] = self.xyz
        return T_parent_frame


class RobotSpec(BaseModel):
    """What imfurn needs to know about a robot beyond its URDF.

    Every joint of the URDF that is not in ``arm_joints`` is locked: at its value in
    ``locked_joints`` when given, else at its neutral value (0 for revolute and prismatic
    joints).  ``head_joints`` (optional) names the locked joints that point the camera and
    the range each may be set in: where the robot looks (a session's teaching, the pre-grasp
    look) it may lock them elsewhere in that range (:meth:`with_head`,
    :class:`~imfurn.robot.gaze.HeadGaze`); without them the camera looks as the spec locks it.
    Names are checked against the URDF by :class:`MobileManipulator`.
    """

    # every number finite: an infinite footprint or a NaN locked joint is a broken spec
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    name: str = Field(min_length=1, description="Robot name.")
    urdf: str = Field(
        min_length=1,
        description="URDF path: relative to the spec file, absolute, 'package://imfurn/...' "
        "or 'example-robot-data://...'.",
    )
    arm_joints: list[str] = Field(
        min_length=1, description="Movable arm joints, in the order of theta in q."
    )
    ee_frame: str = Field(
        min_length=1,
        description="Hand frame: grasp point between the fingers, z approach, x closing.",
    )
    base: Literal["diff_drive", "omni", "none"] = "diff_drive"
    locked_joints: dict[str, float] = Field(
        default_factory=dict, description="Joint name -> locked value (rad or m)."
    )
    camera_frame: str | None = Field(
        default=None, description="Camera optical frame (x right, y down, z forward)."
    )
    laser_frame: str | None = Field(
        default=None, description="Laser scan frame (x forward, scan plane xy)."
    )
    footprint_radius: float = Field(gt=0, description="Radius (m) of a disc covering the base.")
    joint_limits: dict[str, tuple[float, float]] = Field(
        default_factory=dict, description="Arm joint name -> (lower, upper), overriding the URDF."
    )
    gripper_joints: list[str] = Field(
        default_factory=list, description="Finger joints (locked in the kinematic model)."
    )
    home: dict[str, float] = Field(
        default_factory=dict,
        description="Arm rest posture, joint name -> value; missing joints take 0 (clamped).",
    )
    extra_frames: dict[str, FrameMount] = Field(
        default_factory=dict,
        description="Frames to add to the model, in order (e.g. a hand frame with the imfurn "
        "convention on a URDF whose tool frame differs).",
    )
    compliance: Compliance = Field(
        default_factory=Compliance,
        description="The hand's Cartesian impedance and the grip's limits (closed-loop opening).",
    )
    head_joints: dict[str, tuple[float, float]] = Field(
        default_factory=dict,
        description="Joints that point the camera (a head's pan and tilt), name -> the "
        "(lower, upper) range (rad or m) they may be set in.  They stay locked in the "
        "kinematic model, at their locked_joints value (the default gaze); a session may lock "
        "them elsewhere in the range to keep the furniture in view (see with_head).",
    )

    _base_dir: Path | None = PrivateAttr(default=None)
    _source: str | None = PrivateAttr(default=None)

    @field_validator("arm_joints", "gripper_joints")
    @classmethod
    def _unique(cls, names: list[str]) -> list[str]:
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"duplicate joint names {dup}")
        return names

    @field_validator("joint_limits")
    @classmethod
    def _ordered_limits(
        cls, limits: dict[str, tuple[float, float]]
    ) -> dict[str, tuple[float, float]]:
        for name, (lo, hi) in limits.items():
            if not (math.isfinite(lo) and math.isfinite(hi)) or not lo < hi:
                raise ValueError(f"joint {name!r}: need finite lower < upper, got [{lo}, {hi}]")
        return limits

    @field_validator("head_joints")
    @classmethod
    def _ordered_head(
        cls, ranges: dict[str, tuple[float, float]]
    ) -> dict[str, tuple[float, float]]:
        for name, (lo, hi) in ranges.items():
            if not lo < hi:
                raise ValueError(f"joint {name!r}: need lower < upper, got [{lo}, {hi}]")
        return ranges

    @model_validator(mode="after")
    def _consistent(self) -> RobotSpec:
        arm = set(self.arm_joints)
        for field, names in (
            ("locked_joints", self.locked_joints),
            ("gripper_joints", self.gripper_joints),
            ("head_joints", self.head_joints),
        ):
            both = sorted(arm.intersection(names))
            if both:
                raise ValueError(f"{field}: {both} are arm joints and cannot be locked")
        for field, names in (("joint_limits", self.joint_limits), ("home", self.home)):
            unknown = sorted(set(names) - arm)
            if unknown:
                raise ValueError(f"{field}: {unknown} are not in arm_joints")
        fingers = sorted(set(self.gripper_joints).intersection(self.head_joints))
        if fingers:
            raise ValueError(f"head_joints: {fingers} are gripper joints")
        for name, (lo, hi) in self.head_joints.items():
            v = self.locked_joints.get(name, 0.0)
            if not lo <= v <= hi:
                raise ValueError(
                    f"head_joints: {name!r} is locked at {v:g}, outside its range [{lo:g}, {hi:g}]"
                )
        return self

    # -- construction ------------------------------------------------------------------------

    @classmethod
    def load(cls, path: str | Path) -> RobotSpec:
        """Read a spec from a ``.json`` or ``.toml`` file.

        Relative ``urdf`` paths are resolved relative to the spec file.  Raises
        :class:`~imfurn.errors.FormatError` when the file cannot be parsed or fails validation
        (the message names the file and the field) and :class:`~imfurn.errors.RobotError` when
        the URDF file does not exist.
        """
        if "\0" in str(path):
            raise FormatError("a robot spec path cannot contain a NUL character", source=repr(path))
        path = check_regular_file(path, "robot spec", max_bytes=MAX_SPEC_BYTES)
        suffix = path.suffix.lower()
        if suffix not in (".json", ".toml"):
            raise FormatError(
                f"unknown robot spec format {suffix!r} (use .json or .toml)", source=str(path)
            )
        try:
            raw = path.read_bytes()
        except OSError as exc:
            raise FormatError(f"cannot read robot spec: {exc.strerror}", source=str(path)) from exc
        if suffix == ".json":
            data = loads_json(raw, str(path), what="robot spec")
        else:
            try:
                data = tomllib.loads(raw.decode("utf-8").removeprefix("\ufeff"))
            except UnicodeDecodeError as exc:
                raise FormatError(f"not UTF-8 text: {exc}", source=str(path)) from exc
            except (ValueError, RecursionError) as exc:  # TOMLDecodeError, a huge integer
                raise FormatError(f"not valid TOML: {exc}", source=str(path)) from exc
        spec = cls.from_mapping(data, base_dir=path.resolve().parent, source=str(path))
        spec.urdf_path()  # fail early on a missing URDF
        return spec

    @classmethod
    def from_mapping(
        cls,
        data: Any,
        *,
        base_dir: str | Path | None = None,
        source: str | None = None,
    ) -> RobotSpec:
        """Validate a mapping (e.g. a spec embedded in a session manifest).

        ``base_dir`` anchors a relative ``urdf`` (default: the current directory); ``source``
        names the origin in error messages.  Raises :class:`~imfurn.errors.FormatError`.
        """
        src = source or "<robot spec>"
        if not isinstance(data, Mapping):
            raise FormatError(
                f"robot spec must be a mapping, got {type(data).__name__}", source=src
            )
        try:
            spec = cls.model_validate(dict(data))
        except ValidationError as exc:
            err = exc.errors()[0]
            loc = ".".join(str(p) for p in err["loc"]) or None
            msg = str(err["msg"]).removeprefix("Value error, ")
            head, _, rest = msg.partition(": ")
            if loc is None and head in cls.model_fields:  # from _consistent: "field: ..."
                loc, msg = head, rest
            more = f" (and {len(exc.errors()) - 1} more errors)" if len(exc.errors()) > 1 else ""
            raise FormatError(f"{msg}{more}", source=src, field=loc) from exc
        spec._base_dir = Path(base_dir).resolve() if base_dir is not None else None
        spec._source = source
        return spec

    # -- accessors ---------------------------------------------------------------------------

    @property
    def source(self) -> str:
        """Where the spec came from (file path), for messages."""
        return self._source or f"<RobotSpec {self.name!r}>"

    def urdf_path(self) -> Path:
        """The URDF file, resolved; raises :class:`~imfurn.errors.RobotError` if it is missing,
        not a regular file (a FIFO would block the URDF parser) or larger than
        :data:`MAX_URDF_BYTES`."""
        where = f"{self.source}: field 'urdf'"
        if "\0" in self.urdf:
            raise RobotError(f"{where}: a path cannot contain a NUL character")
        path = resolve_urdf(self.urdf, self._base_dir, source=self.source)
        try:
            st = os.stat(path)
        except (FileNotFoundError, NotADirectoryError):
            raise RobotError(f"{where}: URDF file not found: {path}") from None
        except (OSError, ValueError) as exc:
            reason = getattr(exc, "strerror", None) or exc
            raise RobotError(f"{where}: cannot read the URDF {path}: {reason}") from exc
        if not stat.S_ISREG(st.st_mode):
            kind = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file"
            raise RobotError(f"{where}: the URDF {path} must be a regular file, this is {kind}")
        if st.st_size > MAX_URDF_BYTES:
            raise RobotError(
                f"{where}: the URDF {path} is {st.st_size} bytes, more than the "
                f"{MAX_URDF_BYTES} allowed"
            )
        return path

    def head_posture(self) -> dict[str, float]:
        """The default gaze: each of ``head_joints`` at its ``locked_joints`` value (else 0)."""
        return {n: float(self.locked_joints.get(n, 0.0)) for n in self.head_joints}

    def with_head(self, posture: Mapping[str, float]) -> RobotSpec:
        """A copy whose ``head_joints`` are locked at ``posture`` (joint name -> value; joints
        left out keep their value): the robot as it looked during one session.  Raises
        :class:`~imfurn.errors.RobotError` for a joint that is not a head joint or a value
        outside its range."""
        locked = dict(self.locked_joints)
        for name, value in posture.items():
            rng = self.head_joints.get(name)
            if rng is None:
                raise RobotError(
                    f"{self.source}: {name!r} is not one of the head joints "
                    f"{sorted(self.head_joints)}"
                )
            v = float(value)
            if not (math.isfinite(v) and rng[0] - 1e-9 <= v <= rng[1] + 1e-9):
                raise RobotError(
                    f"{self.source}: head joint {name!r} = {value} is outside its range "
                    f"[{rng[0]:g}, {rng[1]:g}]"
                )
            locked[name] = min(max(v, rng[0]), rng[1])
        out = self.model_copy(update={"locked_joints": locked})
        out._base_dir = self._base_dir
        out._source = self._source
        return out

    def resolved(self) -> RobotSpec:
        """A copy whose relative ``urdf`` is made absolute (prefixed paths are kept), so the
        spec can be embedded elsewhere, e.g. in a session manifest."""
        urdf = self.urdf
        if not urdf.startswith((PACKAGE_PREFIX, ERD_PREFIX)):
            urdf = str(resolve_urdf(urdf, self._base_dir, source=self.source))
        out = self.model_copy(update={"urdf": urdf})
        out._base_dir = self._base_dir
        out._source = self._source
        return out


def example_robot_data_dir() -> Path | None:
    """example-robot-data's ``robots`` directory, or ``None`` when it is not installed.

    Found through the ``example_robot_data`` module when it imports, else through the
    ``example-robot-data`` distribution's files (the cmeel wheel installs no Python module),
    else by looking for ``cmeel.prefix/share/example-robot-data/robots`` on ``sys.path``.
    """
    return _erd_dir()


@functools.cache
def _erd_dir() -> Path | None:
    candidates: list[Path] = []
    try:  # pragma: no cover - depends on the installation
        from example_robot_data.path import EXAMPLE_ROBOT_DATA_MODEL_DIR  # type: ignore

        candidates.append(Path(EXAMPLE_ROBOT_DATA_MODEL_DIR))
    except Exception:  # any failure means: look elsewhere
        pass
    try:
        dist = metadata.distribution("example-robot-data")
        candidates.append(Path(str(dist.locate_file(Path(*_ERD_SUBDIR)))))
    except metadata.PackageNotFoundError:
        pass
    candidates.extend(Path(p, *_ERD_SUBDIR) for p in sys.path if p)
    for cand in candidates:
        if cand.is_dir():
            return cand.resolve()
    return None


def resolve_urdf(urdf: str, base_dir: str | Path | None = None, *, source: str = "") -> Path:
    """Turn a spec's ``urdf`` string into a path (existence is not checked).

    ``package://imfurn/<p>`` -> ``<imfurn package>/<p>``; ``example-robot-data://<p>`` ->
    ``<example-robot-data robots dir>/<p>``; a relative path is taken relative to ``base_dir``
    (default: the current directory).
    """
    if urdf.startswith(ERD_PREFIX):
        root = example_robot_data_dir()
        if root is None:
            where = f"{source}: " if source else ""
            raise RobotError(
                f"{where}field 'urdf': {urdf!r} needs example-robot-data, which is not "
                "installed: install imfurn with the 'robots' extra (pip install 'imfurn[robots]', "
                "or pip install example-robot-data)"
            )
        return root / urdf[len(ERD_PREFIX) :]
    return _package_or_path(urdf, base_dir)


def _package_or_path(ref: str, base_dir: str | Path | None) -> Path:
    """``package://imfurn/<p>`` inside the imfurn package, else a path (relative to
    ``base_dir``, default the current directory)."""
    if ref.startswith(PACKAGE_PREFIX):
        return _PACKAGE_DIR / ref[len(PACKAGE_PREFIX) :]
    path = Path(ref).expanduser()
    if not path.is_absolute():
        path = (Path(base_dir) if base_dir is not None else Path.cwd()) / path
    return path


def bundled_robot_spec() -> RobotSpec:
    """The spec of the robot shipped with imfurn (``imfurn/robots/imfurn_katana.json``): a
    Katana-like 6-joint arm with a parallel gripper on a differential-drive base."""
    return RobotSpec.load(_PACKAGE_DIR / "robots" / BUNDLED_SPEC)


def spec_reference(spec: RobotSpec) -> str:
    """How a session refers to ``spec``: ``package://imfurn/<path>`` for a spec shipped inside
    the imfurn package, else the spec's file path (absolute)."""
    src = Path(spec.source)
    try:
        rel = src.resolve().relative_to(_PACKAGE_DIR)
    except (ValueError, OSError):
        return str(src.resolve()) if src.exists() else spec.source
    return PACKAGE_PREFIX + rel.as_posix()


def load_spec_reference(ref: str, base_dir: Path | None) -> RobotSpec:
    """The spec that :func:`spec_reference` ``ref`` names; a relative path is taken relative to
    ``base_dir`` (default: the current directory)."""
    return RobotSpec.load(_package_or_path(ref, base_dir))
