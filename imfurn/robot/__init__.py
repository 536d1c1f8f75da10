"""Robot description and whole-body kinematics of a mobile manipulator.

A robot is described by a :class:`RobotSpec` (a small JSON or TOML file next to a URDF) and
turned into a :class:`MobileManipulator`, a thin, fast wrapper around a pinocchio model.

Frames and conventions (all poses are 4x4 homogeneous float64 matrices, ``T_a_b`` = pose of
frame ``b`` in frame ``a``; SI units):

* ``world`` -- the planar world (or odometry) frame, z up.
* ``base`` -- the URDF's root link, on the floor; x forward, y left, z up.  The URDF is treated
  as fixed-base: the planar base pose is composed in front of it,
  ``T_world_base = planar(x, y, phi)`` (translation ``(x, y, 0)``, rotation ``phi`` about z).
* ``hand`` -- the spec's ``ee_frame``: the grasp point between the fingers, z the approach
  direction (out of the gripper), x the finger closing direction.
* ``camera`` -- optical frame (x right, y down, z along the optical axis);
  ``laser`` -- scan frame (x forward, scan plane = xy).

Configuration ``q = (x, y, phi, theta_1 .. theta_n)`` (float64, ``3 + n``), for every base type;
``theta`` is ordered as the spec's ``arm_joints``.  Twists and Jacobian rows are
``(v, omega)``: linear velocity of the hand point and angular velocity, both in world axes
(pinocchio's ``LOCAL_WORLD_ALIGNED``), except :meth:`MobileManipulator.arm_jacobian`, which
uses base axes.

Whole-body Jacobian of the source paper (eq. 2, after Bayle et al.): ``J = J_full(q) S(phi)``
where ``J_full`` is the Jacobian with respect to ``(x_dot, y_dot, phi_dot, theta_dot)`` and
``S(phi)`` maps the base's admissible inputs onto it.  For a differential-drive base the inputs
are ``u = (v, omega, theta_dot)`` with ``v`` the forward speed; an omnidirectional base uses
``u = (x_dot, y_dot, phi_dot, theta_dot)`` (``S = I``); a fixed base uses ``u = theta_dot``.

A :class:`MobileManipulator` owns one pinocchio ``Data``: it is not thread-safe; create one
instance per thread.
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
import numpy.typing as npt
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
from imfurn.errors import FormatError, InputError, RobotError

__all__ = [
    "BUNDLED_SPEC",
    "BASES",
    "Base",
    "DiffDrive",
    "Fixed",
    "Omni",
    "ERD_PREFIX",
    "PACKAGE_PREFIX",
    "FrameMount",
    "MobileManipulator",
    "RobotSpec",
    "bundled_robot_spec",
    "example_robot_data_dir",
    "resolve_urdf",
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

FloatArray = npt.NDArray[np.float64]


# --------------------------------------------------------------------------------------------
# spec
# --------------------------------------------------------------------------------------------


class FrameMount(BaseModel):
    """An extra frame rigidly attached to an existing frame: ``T_parent_frame`` from xyz + rpy.

    ``rpy`` is roll-pitch-yaw in radians as in URDF (``R = Rz(yaw) Ry(pitch) Rx(roll)``).
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    parent: str
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def placement(self) -> FloatArray:
        """``T_parent_frame`` as a 4x4 matrix."""
        T = np.eye(4)
        T[:3, :3] = pin.rpy.rpyToMatrix(*self.rpy)
        T[:3, 3] = self.xyz
        return T


class RobotSpec(BaseModel):
    """What imfurn needs to know about a robot beyond its URDF.

    Every joint of the URDF that is not in ``arm_joints`` is locked: at its value in
    ``locked_joints`` when given, else at its neutral value (0 for revolute and prismatic
    joints).  Names are checked against the URDF by :class:`MobileManipulator`.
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

    @model_validator(mode="after")
    def _consistent(self) -> RobotSpec:
        arm = set(self.arm_joints)
        for field, names in (
            ("locked_joints", self.locked_joints),
            ("gripper_joints", self.gripper_joints),
        ):
            both = sorted(arm.intersection(names))
            if both:
                raise ValueError(f"{field}: {both} are arm joints and cannot be locked")
        for field, names in (("joint_limits", self.joint_limits), ("home", self.home)):
            unknown = sorted(set(names) - arm)
            if unknown:
                raise ValueError(f"{field}: {unknown} are not in arm_joints")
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
    if urdf.startswith(PACKAGE_PREFIX):
        return _PACKAGE_DIR / urdf[len(PACKAGE_PREFIX) :]
    if urdf.startswith(ERD_PREFIX):
        root = example_robot_data_dir()
        if root is None:
            where = f"{source}: " if source else ""
            raise RobotError(
                f"{where}field 'urdf': {urdf!r} needs example-robot-data, which is not installed"
            )
        return root / urdf[len(ERD_PREFIX) :]
    path = Path(urdf).expanduser()
    if not path.is_absolute():
        path = (Path(base_dir) if base_dir is not None else Path.cwd()) / path
    return path


def bundled_robot_spec() -> RobotSpec:
    """The spec of the robot shipped with imfurn (``imfurn/robots/imfurn_katana.json``): a
    Katana-like 6-joint arm with a parallel gripper on a differential-drive base."""
    return RobotSpec.load(_PACKAGE_DIR / "robots" / BUNDLED_SPEC)


# --------------------------------------------------------------------------------------------
# kinematics
# --------------------------------------------------------------------------------------------

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
class Base:
    """How a robot's base moves: the strategy the planner, the teacher and the manipulability
    criterion ask instead of branching on the base type.

    A base has ``nu`` planar inputs ``u``; :meth:`S` maps them to the planar velocity
    ``(x_dot, y_dot, phi_dot)`` (world axes) at heading ``phi`` (the top-left block of the
    paper's eq. 2 ``S(phi)``).
    """

    #: the RobotSpec's ``base`` value
    name: str = ""
    #: number of base inputs
    nu: int = 0
    #: whether the base moves at all
    mobile: bool = False
    #: whether it can move in any planar direction (no nonholonomic constraint)
    holonomic: bool = True

    def S(self, phi: float) -> FloatArray:
        """``(3, nu)``: planar velocity (world axes) from the base inputs at heading ``phi``."""
        return np.zeros((3, self.nu))

    def integrate(self, x: float, y: float, phi: float, u: FloatArray, dt: float) -> FloatArray:
        """The planar pose ``(x, y, phi)`` after the base inputs ``u`` for ``dt`` seconds."""
        return np.array([x, y, phi], dtype=np.float64)

    def drive_directions(self, phi: float) -> FloatArray:
        """``(k, 2)`` unit directions (world axes) in which the base can translate at heading
        ``phi``; none for a fixed base."""
        return np.zeros((0, 2))

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class Fixed(Base):
    """A base that does not move (an arm on a table): ``nu = 0``."""

    name = "none"


class DiffDrive(Base):
    """A differential-drive base: ``u = (v, omega)``, forward speed and turn rate; it cannot
    move sideways (the nonholonomic constraint of Bayle et al.)."""

    name, nu, mobile, holonomic = "diff_drive", 2, True, False

    def S(self, phi: float) -> FloatArray:
        return np.array([[math.cos(phi), 0.0], [math.sin(phi), 0.0], [0.0, 1.0]])

    def integrate(self, x: float, y: float, phi: float, u: FloatArray, dt: float) -> FloatArray:
        """The exact arc of constant ``(v, omega)``."""
        v, w = float(u[0]), float(u[1])
        dphi = w * dt
        if abs(dphi) > 1e-9:
            r = v / w
            x += r * (math.sin(phi + dphi) - math.sin(phi))
            y -= r * (math.cos(phi + dphi) - math.cos(phi))
        else:
            mid = phi + 0.5 * dphi
            x += v * dt * math.cos(mid)
            y += v * dt * math.sin(mid)
        return np.array([x, y, phi + dphi], dtype=np.float64)

    def drive_directions(self, phi: float) -> FloatArray:
        return np.array([[math.cos(phi), math.sin(phi)]])


class Omni(Base):
    """An omnidirectional base: ``u = (x_dot, y_dot, phi_dot)`` in world axes."""

    name, nu, mobile, holonomic = "omni", 3, True, True

    def S(self, phi: float) -> FloatArray:
        return np.eye(3)

    def integrate(self, x: float, y: float, phi: float, u: FloatArray, dt: float) -> FloatArray:
        return np.array([x + dt * u[0], y + dt * u[1], phi + dt * u[2]], dtype=np.float64)

    def drive_directions(self, phi: float) -> FloatArray:
        return np.eye(2)


#: the base strategy of each RobotSpec ``base`` value
BASES: dict[str, type[Base]] = {b.name: b for b in (Fixed, DiffDrive, Omni)}
_IK_STALL = 30  # iterations without a 0.1 % error improvement before IK gives up
_IK_DAMP_SCALE = 0.01  # error norm below which the IK damping shrinks linearly


def _planar_se3(x: float, y: float, phi: float) -> pin.SE3:
    """``T_world_base = planar(x, y, phi)`` as a pinocchio SE3."""
    c, s = math.cos(phi), math.sin(phi)
    return pin.SE3(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.array([x, y, 0.0]))


class MobileManipulator:
    """Kinematics of a planar mobile base carrying an arm, built with pinocchio from a spec.

    Configuration ``q = (x, y, phi, theta_1 .. theta_n)``: ``T_world_base = planar(x, y, phi)``
    and ``theta`` ordered as ``spec.arm_joints``.  See the module docstring for frames.
    """

    def __init__(self, spec: RobotSpec | None = None) -> None:
        spec = bundled_robot_spec() if spec is None else spec
        self.spec: RobotSpec = spec
        src = spec.source
        path = spec.urdf_path()
        try:
            full = pin.buildModelFromUrdf(str(path))
        except (RuntimeError, ValueError) as exc:
            raise RobotError(f"{src}: field 'urdf': cannot load {path}: {exc}") from exc
        self.full_model: pin.Model = full
        """The URDF's model with every joint (nothing locked)."""

        def joint_of(name: str, field: str) -> Any:
            if name == "universe" or not full.existJointName(name):
                movable = list(full.names)[1:]
                raise RobotError(
                    f"{src}: field {field!r}: joint {name!r} is not in {path.name} "
                    f"(movable joints: {', '.join(movable) or 'none'})"
                )
            return full.joints[full.getJointId(name)]

        for name in spec.arm_joints:
            j = joint_of(name, "arm_joints")
            if j.nq != 1 or j.nv != 1:
                raise RobotError(
                    f"{src}: field 'arm_joints': joint {name!r} ({j.shortname()}) is not a "
                    "1-dof revolute or prismatic joint"
                )
        for name in spec.gripper_joints:
            joint_of(name, "gripper_joints")

        # reference configuration of the locked joints: neutral, moved by locked_joints
        dv = np.zeros(full.nv)
        for name, value in spec.locked_joints.items():
            j = joint_of(name, "locked_joints")
            if j.nv != 1:
                raise RobotError(
                    f"{src}: field 'locked_joints': joint {name!r} ({j.shortname()}) has "
                    f"{j.nv} degrees of freedom; only 1-dof joints can be given a value"
                )
            if j.nq == 1:
                lo, hi = full.lowerPositionLimit[j.idx_q], full.upperPositionLimit[j.idx_q]
                if not lo - 1e-9 <= value <= hi + 1e-9:
                    raise RobotError(
                        f"{src}: field 'locked_joints': {name!r} = {value} is outside its "
                        f"URDF limits [{lo:g}, {hi:g}]"
                    )
            dv[j.idx_v] = value
        q_ref = pin.integrate(full, pin.neutral(full), dv)
        arm = set(spec.arm_joints)
        to_lock = [jid for jid in range(1, full.njoints) if full.names[jid] not in arm]
        model = pin.buildReducedModel(full, to_lock, q_ref) if to_lock else pin.Model(full)
        self.locked_configuration: FloatArray = q_ref
        """Configuration of ``full_model`` used for the locked joints (arm joints at 0)."""

        for fname, mount in spec.extra_frames.items():
            if model.existFrame(fname):
                raise RobotError(
                    f"{src}: field 'extra_frames.{fname}': frame {fname!r} already exists"
                )
            if not model.existFrame(mount.parent):
                raise RobotError(
                    f"{src}: field 'extra_frames.{fname}.parent': unknown frame {mount.parent!r}"
                )
            pid = model.getFrameId(mount.parent)
            parent = model.frames[pid]
            placement = parent.placement * pin.SE3(mount.placement())
            model.addFrame(
                pin.Frame(fname, parent.parentJoint, pid, placement, pin.FrameType.OP_FRAME)
            )

        for field in ("ee_frame", "camera_frame", "laser_frame"):
            fname = getattr(spec, field)
            if fname is not None and not model.existFrame(fname):
                raise RobotError(
                    f"{src}: field {field!r}: frame {fname!r} is not in {path.name} "
                    f"(links: {', '.join(self._body_names(model))})"
                )

        # theta (spec order) <-> model q (tree order)
        idx = np.array([model.joints[model.getJointId(n)].idx_q for n in spec.arm_joints])
        self._perm: np.ndarray | None = None if np.array_equal(idx, np.arange(idx.size)) else idx
        self._inv: np.ndarray = np.argsort(idx)

        lower = model.lowerPositionLimit[idx].astype(np.float64)
        upper = model.upperPositionLimit[idx].astype(np.float64)
        for name, (lo, hi) in spec.joint_limits.items():
            k = spec.arm_joints.index(name)
            lower[k], upper[k] = lo, hi
        model.lowerPositionLimit = lower[self._inv]
        model.upperPositionLimit = upper[self._inv]
        lower.setflags(write=False)
        upper.setflags(write=False)
        self.lower: FloatArray = lower
        """Arm joint lower limits (rad or m), spec order, after ``joint_limits`` overrides."""
        self.upper: FloatArray = upper
        """Arm joint upper limits, as :attr:`lower`."""

        home = np.clip(np.zeros(len(spec.arm_joints)), lower, upper)
        for name, value in spec.home.items():
            k = spec.arm_joints.index(name)
            if not lower[k] <= value <= upper[k]:
                raise RobotError(
                    f"{src}: field 'home': {name!r} = {value} is outside its limits "
                    f"[{lower[k]:g}, {upper[k]:g}]"
                )
            home[k] = value
        self._home = home

        self.model: pin.Model = model
        """Reduced pinocchio model (arm joints only); its world frame is ``base``."""
        self.data: pin.Data = model.createData()
        self.name: str = spec.name
        self.base: str = spec.base
        """The spec's base type; ask :attr:`drive` rather than comparing this string."""
        self.drive: Base = BASES[spec.base]()
        """How the base moves (:class:`Fixed`, :class:`DiffDrive`, :class:`Omni`)."""
        self.n_arm: int = len(spec.arm_joints)
        self.nq: int = 3 + self.n_arm
        """Length of ``q``."""
        self.nu: int = self.drive.nu + self.n_arm
        """Number of whole-body inputs: columns of :meth:`whole_body_jacobian`."""
        self.arm_joint_names: tuple[str, ...] = tuple(spec.arm_joints)
        self.gripper_joint_names: tuple[str, ...] = tuple(spec.gripper_joints)
        self.ee_frame: str = spec.ee_frame
        self.camera_frame: str | None = spec.camera_frame
        self.laser_frame: str | None = spec.laser_frame
        self.footprint_radius: float = spec.footprint_radius
        self._hand_id: int = model.getFrameId(spec.ee_frame)
        self._frame_ids: dict[str, int] = {}
        self._bodies: tuple[tuple[str, int], ...] = tuple(
            (f.name, i) for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY
        )

    @staticmethod
    def _body_names(model: pin.Model) -> list[str]:
        return [f.name for f in model.frames if f.type == pin.FrameType.BODY]

    @classmethod
    def from_file(cls, path: str | Path) -> MobileManipulator:
        """Build from a spec file (``.json`` / ``.toml``)."""
        return cls(RobotSpec.load(path))

    @classmethod
    def bundled(cls) -> MobileManipulator:
        """The robot shipped with imfurn (see :func:`bundled_robot_spec`)."""
        return cls(bundled_robot_spec())

    def __repr__(self) -> str:
        return f"MobileManipulator({self.name!r}, base={self.base!r}, n_arm={self.n_arm})"

    # -- configuration helpers ---------------------------------------------------------------

    def _q(self, q: Any) -> FloatArray:
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (self.nq,):
            raise InputError(
                f"expected q = (x, y, phi, theta_1..theta_{self.n_arm}) of shape ({self.nq},), "
                f"got shape {q.shape}",
                field="q",
            )
        return q

    def _theta(self, theta: Any) -> FloatArray:
        theta = np.asarray(theta, dtype=np.float64)
        if theta.shape != (self.n_arm,):
            raise InputError(
                f"expected theta of shape ({self.n_arm},), got shape {theta.shape}",
                field="theta",
            )
        return theta

    def _model_q(self, theta: FloatArray) -> FloatArray:
        """theta in spec order -> pinocchio configuration (tree order)."""
        return theta if self._perm is None else theta[self._inv]

    def neutral_arm(self) -> FloatArray:
        """The arm's rest posture ``theta`` (spec ``home``, else zeros clamped to the limits)."""
        return self._home.copy()

    def configuration(
        self, x: float = 0.0, y: float = 0.0, phi: float = 0.0, theta: Any = None
    ) -> FloatArray:
        """``q = (x, y, phi, theta)``; ``theta`` defaults to :meth:`neutral_arm`."""
        th = self._home if theta is None else self._theta(theta)
        return np.concatenate(([x, y, phi], th)).astype(np.float64)

    def theta_from_names(self, positions: Mapping[str, float]) -> FloatArray:
        """Arm angles from a joint-name -> value mapping (extra names are ignored).

        Raises :class:`~imfurn.errors.InputError` naming the first missing arm joint.
        """
        try:
            return np.array([positions[n] for n in self.arm_joint_names], dtype=np.float64)
        except KeyError as exc:
            raise InputError(f"arm joint {exc.args[0]!r} missing", field="joints") from exc

    def theta_to_names(self, theta: Any) -> dict[str, float]:
        """Arm angles as a joint-name -> value dict."""
        return dict(zip(self.arm_joint_names, self._theta(theta).tolist(), strict=True))

    def clamp(self, q: Any) -> FloatArray:
        """A copy of ``q`` with the arm joints clipped into ``[lower, upper]``."""
        q = self._q(q).copy()
        np.clip(q[3:], self.lower, self.upper, out=q[3:])
        return q

    def within_limits(self, q: Any, tol: float = 0.0) -> bool:
        """True when every arm joint lies in ``[lower - tol, upper + tol]``."""
        th = self._q(q)[3:]
        return bool(np.all(th >= self.lower - tol) and np.all(th <= self.upper + tol))

    def limit_margin(self, q: Any) -> float:
        """Smallest distance (rad or m) of an arm joint to its nearest limit; negative when a
        joint is outside its limits."""
        th = self._q(q)[3:]
        return float(np.min(np.minimum(th - self.lower, self.upper - th)))

    def S(self, phi: float) -> FloatArray:
        """Input matrix ``S(phi)`` with ``q_dot = S(phi) u`` (paper eq. 2), shape
        ``(3 + n, nu)``.

        diff_drive: ``u = (v, omega, theta_dot)``, ``S = [[cos phi, 0], [sin phi, 0], [0, 1]]``
        (+) ``I_n``; omni: ``S = I``; none: the base rows are zero.
        """
        n, k = self.n_arm, self.drive.nu
        S = np.zeros((3 + n, k + n))
        S[3:, k:] = np.eye(n)
        S[:3, :k] = self.drive.S(phi)
        return S

    def integrate(self, q: Any, u: Any, dt: float = 1.0) -> FloatArray:
        """Configuration after applying the whole-body input ``u`` (see :meth:`S`) for ``dt``.

        The differential-drive base follows the exact arc of constant ``(v, omega)``; joint
        limits are not applied (see :meth:`clamp`).
        """
        q = self._q(q).copy()
        u = np.asarray(u, dtype=np.float64)
        if u.shape != (self.nu,):
            raise InputError(f"expected u of shape ({self.nu},), got {u.shape}", field="u")
        k = self.drive.nu
        q[3:] += dt * u[k:]
        q[:3] = self.drive.integrate(q[0], q[1], q[2], u[:k], dt)
        return q

    # -- forward kinematics ------------------------------------------------------------------

    def frame_id(self, frame_name: str) -> int:
        """pinocchio frame index of ``frame_name`` in :attr:`model`; RobotError if unknown."""
        fid = self._frame_ids.get(frame_name)
        if fid is None:
            if not self.model.existFrame(frame_name):
                raise RobotError(
                    f"{self.name}: unknown frame {frame_name!r} "
                    f"(links: {', '.join(self.link_names)})"
                )
            fid = self._frame_ids[frame_name] = self.model.getFrameId(frame_name)
        return fid

    @property
    def link_names(self) -> list[str]:
        """Names of the links (pinocchio BODY frames) of the reduced model."""
        return [name for name, _ in self._bodies]

    @staticmethod
    def _compose(x: float, y: float, phi: float, M: pin.SE3) -> FloatArray:
        """``planar(x, y, phi) @ M`` as a 4x4 matrix (``M`` = pose in the base frame)."""
        c, s = math.cos(phi), math.sin(phi)
        T = np.array([[c, -s, 0.0, x], [s, c, 0.0, y], [0.0, 0.0, 1.0, 0.0], [0, 0, 0, 1.0]])
        return T @ M.homogeneous

    def hand_pose(self, q: Any) -> FloatArray:
        """``T_world_hand`` (4x4) at configuration ``q``."""
        q = self._q(q)
        pin.forwardKinematics(self.model, self.data, self._model_q(q[3:]))
        M = pin.updateFramePlacement(self.model, self.data, self._hand_id)
        return self._compose(q[0], q[1], q[2], M)

    def hand_pose_base(self, theta: Any) -> FloatArray:
        """``T_base_hand`` (4x4) for arm angles ``theta``."""
        pin.forwardKinematics(self.model, self.data, self._model_q(self._theta(theta)))
        return pin.updateFramePlacement(self.model, self.data, self._hand_id).homogeneous

    def frame_pose(self, q: Any, frame_name: str) -> FloatArray:
        """``T_world_<frame_name>`` (4x4): any link or frame, e.g. the camera or laser."""
        q = self._q(q)
        fid = self.frame_id(frame_name)
        pin.forwardKinematics(self.model, self.data, self._model_q(q[3:]))
        M = pin.updateFramePlacement(self.model, self.data, fid)
        return self._compose(q[0], q[1], q[2], M)

    def frame_pose_base(self, theta: Any, frame_name: str) -> FloatArray:
        """``T_base_<frame_name>`` (4x4) for arm angles ``theta``."""
        fid = self.frame_id(frame_name)
        pin.forwardKinematics(self.model, self.data, self._model_q(self._theta(theta)))
        return pin.updateFramePlacement(self.model, self.data, fid).homogeneous

    def camera_pose(self, q: Any) -> FloatArray:
        """``T_world_camera``: the camera optical frame (x right, y down, z forward)."""
        if self.camera_frame is None:
            raise RobotError(f"{self.name}: the robot spec names no camera_frame")
        return self.frame_pose(q, self.camera_frame)

    def laser_pose(self, q: Any) -> FloatArray:
        """``T_world_laser``: the laser scan frame (x forward, scan plane xy)."""
        if self.laser_frame is None:
            raise RobotError(f"{self.name}: the robot spec names no laser_frame")
        return self.frame_pose(q, self.laser_frame)

    def link_poses(self, q: Any) -> dict[str, FloatArray]:
        """``{link name: T_world_link}`` for every link of the reduced model (locked links
        included), for collision checking and display."""
        q = self._q(q)
        pin.framesForwardKinematics(self.model, self.data, self._model_q(q[3:]))
        c, s = math.cos(q[2]), math.sin(q[2])
        B = np.array([[c, -s, 0.0, q[0]], [s, c, 0.0, q[1]], [0.0, 0.0, 1.0, 0.0], [0, 0, 0, 1.0]])
        oMf = self.data.oMf
        stack = np.array([oMf[i].homogeneous for _, i in self._bodies])
        world = B @ stack
        return {name: world[k] for k, (name, _) in enumerate(self._bodies)}

    # -- Jacobians ---------------------------------------------------------------------------

    def arm_jacobian(self, theta: Any) -> FloatArray:
        """``J_m(theta)`` (6, n): hand twist ``(v, omega)`` per joint rate, in base axes, ``v``
        the velocity of the hand point (pinocchio LOCAL_WORLD_ALIGNED of the arm model)."""
        J = pin.computeFrameJacobian(
            self.model, self.data, self._model_q(self._theta(theta)), self._hand_id, _LWA
        )
        return J if self._perm is None else J[:, self._perm]

    def _world_parts(self, q: FloatArray) -> tuple[FloatArray, float, float]:
        """Arm Jacobian in world axes (6, n) and the hand position relative to the base
        origin, in world axes (rx, ry)."""
        J = pin.computeFrameJacobian(
            self.model, self.data, self._model_q(q[3:]), self._hand_id, _LWA
        )
        if self._perm is not None:
            J = J[:, self._perm]
        p = self.data.oMf[self._hand_id].translation
        c, s = math.cos(q[2]), math.sin(q[2])
        Jw = np.empty_like(J)
        Jw[0::3] = c * J[0::3] - s * J[1::3]
        Jw[1::3] = s * J[0::3] + c * J[1::3]
        Jw[2::3] = J[2::3]
        return Jw, c * p[0] - s * p[1], s * p[0] + c * p[1]

    def base_jacobian(self, q: Any) -> FloatArray:
        """(6, 3) Jacobian of the hand twist (world axes) w.r.t. the planar base velocity
        ``(x_dot, y_dot, phi_dot)`` expressed in the world frame."""
        _, rx, ry = self._world_parts(self._q(q))
        Jb = np.zeros((6, 3))
        Jb[0, 0] = Jb[1, 1] = Jb[5, 2] = 1.0
        Jb[0, 2], Jb[1, 2] = -ry, rx
        return Jb

    def whole_body_jacobian_full(self, q: Any) -> FloatArray:
        """(6, 3 + n) Jacobian of the hand twist (world axes) w.r.t.
        ``q_dot = (x_dot, y_dot, phi_dot, theta_dot)``, ignoring any nonholonomic constraint."""
        q = self._q(q)
        Jw, rx, ry = self._world_parts(q)
        J = np.zeros((6, self.nq))
        J[:, 3:] = Jw
        J[0, 0] = J[1, 1] = J[5, 2] = 1.0
        J[0, 2], J[1, 2] = -ry, rx
        return J

    def whole_body_jacobian(self, q: Any) -> FloatArray:
        """Whole-body Jacobian ``J_full(q) S(phi)`` (6, nu) of paper eq. 2, world axes.

        Columns: diff_drive ``(v, omega, theta_dot)`` with ``v`` the forward speed; omni
        ``(x_dot, y_dot, phi_dot, theta_dot)``; none ``theta_dot``.
        """
        q = self._q(q)
        Jw, rx, ry = self._world_parts(q)
        k = self.drive.nu
        J = np.zeros((6, k + self.n_arm))
        J[:, k:] = Jw
        if k:  # the hand moves with the base: planar velocity, then the lever arm of phi_dot
            B = self.drive.S(q[2])
            J[0, :k] = B[0] - ry * B[2]
            J[1, :k] = B[1] + rx * B[2]
            J[5, :k] = B[2]
        return J

    # -- inverse kinematics ------------------------------------------------------------------

    def ik(
        self,
        T_world_hand_target: Any,
        q0: Any,
        *,
        move_base: bool = False,
        position_only: bool = False,
        tol: float = 1e-4,
        max_iter: int = 200,
        damping: float = 1e-3,
        max_step: float = 0.5,
    ) -> tuple[FloatArray, bool, float]:
        """Damped least-squares IK towards ``T_world_hand_target`` (4x4) starting at ``q0``.

        The pose error is ``log6(T_world_hand^-1 T_world_hand_target)`` (hand frame), or the
        position difference in world axes when ``position_only``.  Only the arm moves unless
        ``move_base`` (then ``x, y, phi`` move too, holonomically: a pose, not a motion -- a
        differential drive can reach any planar pose).  Joint limits are enforced at every
        step; joints pressed against a limit are dropped from the step.  ``max_step`` bounds
        the norm of each step of ``q``.

        Returns ``(q, converged, error)``; ``error`` is the norm of the final error (the 6-vector
        mixing metres and radians, or metres when ``position_only``); ``converged`` is
        ``error < tol``.
        """
        T = np.asarray(T_world_hand_target, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise InputError("target must be a finite 4x4 matrix", field="T_world_hand_target")
        q = self._q(q0)
        if not np.all(np.isfinite(q)):
            raise InputError("q0 must be finite", field="q0")
        if move_base and self.base == "none":
            raise RobotError(f"{self.name}: move_base=True but the robot has no mobile base")
        q = self.clamp(q)
        target = pin.SE3(T[:3, :3], T[:3, 3])
        lo = np.concatenate(([-np.inf] * 3, self.lower))
        hi = np.concatenate(([np.inf] * 3, self.upper))
        cols = slice(0, self.nq) if move_base else slice(3, self.nq)
        eye = np.eye(3 if position_only else 6)
        lo, hi = lo[cols], hi[cols]
        best_q, best_err, best_it = q.copy(), math.inf, 0
        for it in range(max_iter + 1):
            Jfull = self.whole_body_jacobian_full(q)  # also updates oMf[hand]
            M = _planar_se3(q[0], q[1], q[2]) * self.data.oMf[self._hand_id]
            if position_only:
                err = target.translation - M.translation
                J = Jfull[:3, cols]
            else:
                iMd = M.actInv(target)
                err = pin.log6(iMd).vector  # in hand axes
                Rt = M.rotation.T
                J_hand = np.vstack((Rt @ Jfull[:3, cols], Rt @ Jfull[3:, cols]))  # hand axes
                J = pin.Jlog6(iMd.inverse()) @ J_hand
            err_norm = float(np.linalg.norm(err))
            if err_norm < best_err * (1.0 - 1e-3):
                best_it = it
            if err_norm < best_err:
                best_q, best_err = q.copy(), err_norm
            if err_norm < tol:
                return q, True, err_norm
            if it == max_iter or it - best_it > _IK_STALL:
                break
            # damping fades out near the solution: Gauss-Newton convergence at the end
            A = (damping * min(1.0, err_norm / _IK_DAMP_SCALE)) * eye
            dq = J.T @ np.linalg.solve(J @ J.T + A, err)
            qc = q[cols]
            blocked = ((qc <= lo) & (dq < 0)) | ((qc >= hi) & (dq > 0))
            if blocked.any():  # drop joints pushed against a limit, solve again
                J = J.copy()
                J[:, blocked] = 0.0
                dq = J.T @ np.linalg.solve(J @ J.T + A, err)
            norm = float(np.linalg.norm(dq))
            if norm > max_step:
                dq *= max_step / norm
            q[cols] = np.clip(qc + dq, lo, hi)
        return best_q, False, best_err
