"""Data models of imfurn (pydantic v2): what crosses the public API and what goes to disk.

Conventions (see docs/architecture.md):

* SI units: metres, radians, seconds.
* Poses are 4×4 homogeneous float64 arrays; ``T_a_b`` is the pose of frame *b* in frame *a*.
* Vectors and poses are NumPy arrays in Python and nested lists in JSON.
* Every model that is written to disk is versioned by :data:`SCHEMA_VERSION`; a reader
  accepts every ``1.x`` and refuses a newer major version.

Inner code works on NumPy arrays; these models validate at the boundary.  Every number is
finite; kind names are ``[a-z][a-z0-9_]*``; poses are rigid (orthonormal rotation, last row
``0 0 0 1``).  An :class:`IMModel` also bounds its sizes (furniture frame): coordinates within
:data:`MAX_COORDINATE`, a hinge radius of at most :data:`MAX_RADIUS`, a taught range within
:data:`MAX_TRAVEL` (prismatic) or :data:`MAX_TURN` (revolute).  The bounds are far beyond any
furniture; they are there so that a corrupt or hostile file is refused instead of poisoning
the planner or the URDF export.
"""

from __future__ import annotations

import base64
import binascii
import math
import re
import struct
from collections.abc import Sequence
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PlainSerializer,
    ValidationError,
    WithJsonSchema,
    field_validator,
    model_validator,
)
from pydantic_core import InitErrorDetails, PydanticCustomError

from imfurn._files import MAX_IMAGE_PIXELS
from imfurn.geometry import RIGID_TOL, rigid_problem
from imfurn.limits import MAX_COORDINATE, MAX_TIME

SCHEMA_VERSION = "1.0"

#: largest hinge radius (m) of a revolute articulation in an IM-model
MAX_RADIUS = 100.0
#: largest |q| (m) of a prismatic articulation's taught range in an IM-model
MAX_TRAVEL = 100.0
#: largest |q| and span (rad) of a revolute articulation's taught range in an IM-model
MAX_TURN = 2 * math.pi
#: largest |coordinate| (pixels) of an image point of a board candidate
MAX_PIXEL = 1e9
#: longest base64 text of the board's appearance patch
MAX_APPEARANCE_CHARS = 32 * 1024 * 1024

_KIND_NAME = re.compile(r"[a-z][a-z0-9_]*")
_SCHEMA = re.compile(r"(\d{1,9})\.(\d{1,9})")
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _short(value: Any, n: int = 40) -> str:
    text = repr(value)
    return text if len(text) <= n else text[: n - 3] + "..."


def check_kind_name(name: Any) -> str:
    """``name`` if it is a kind name (``[a-z][a-z0-9_]*``); ValueError otherwise."""
    if not isinstance(name, str) or not _KIND_NAME.fullmatch(name):
        raise ValueError(
            f"a kind name is lower-case letters, digits and '_', starting with a letter; "
            f"got {_short(name)}"
        )
    return name


def _error(
    title: str, loc: Sequence[str | int], message: str, value: Any = None
) -> ValidationError:
    """A ValidationError at ``loc`` (pydantic keeps it, prefixed by the outer fields, so the
    reader names the exact field)."""
    return ValidationError.from_exception_data(
        title,
        [
            InitErrorDetails(
                type=PydanticCustomError("value_error", "{message}", {"message": message}),
                loc=tuple(loc),
                input=value,
            )
        ],
    )


def _finite(value: float | None, what: str = "number") -> float | None:
    if value is not None and not math.isfinite(value):
        raise ValueError(f"must be a finite {what}, got {value}")
    return value


def _length(value: float | None) -> float | None:
    """A finite length (m) within :data:`MAX_COORDINATE`, or None."""
    _finite(value, "length in metres")
    if value is not None and abs(value) > MAX_COORDINATE:
        raise ValueError(f"is {value:.6g} m; at most {MAX_COORDINATE:g} m is allowed")
    return value


def _rigid_pose(v: np.ndarray) -> np.ndarray:
    """``v`` if it is a rigid 4x4 transform whose translation is within MAX_COORDINATE."""
    why = rigid_problem(v)
    if why is not None:
        raise ValueError(f"must be a rigid transform: {why}")
    _bounded(v[:3, 3], MAX_COORDINATE, "m")
    return v


def _bounded(arr: np.ndarray, bound: float, unit: str) -> None:
    big = float(np.max(np.abs(arr))) if arr.size else 0.0
    if big > bound:
        raise ValueError(f"holds {big:.6g} {unit}; at most {bound:g} {unit} is allowed")


def _corner_rows(arr: np.ndarray) -> np.ndarray:
    if arr.shape[0] != 4:
        raise ValueError(
            f"expected 4 corners (top-left, top-right, bottom-right, bottom-left), "
            f"got {arr.shape[0]}"
        )
    _bounded(arr, MAX_COORDINATE, "m")
    return arr


def _image_points(value: list[tuple[float, float]] | None) -> list[tuple[float, float]] | None:
    if value is None:
        return None
    if len(value) != 4:
        raise ValueError(f"expected 4 image points, got {len(value)}")
    arr = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise ValueError("contains NaN or infinite values")
    _bounded(arr, MAX_PIXEL, "pixels")
    return value


def png_size(data: bytes) -> tuple[int, int]:
    """``(width, height)`` of PNG ``data`` from its header; ValueError when it is not a PNG."""
    if len(data) < 24 or data[:8] != _PNG_SIGNATURE or data[12:16] != b"IHDR":
        raise ValueError("not a PNG image")
    w, h = struct.unpack(">II", data[16:24])
    return int(w), int(h)


def check_appearance_png(text: str) -> bytes:
    """The PNG bytes of a base64 appearance patch, its size checked from the header before
    anything is decoded; ValueError otherwise."""
    if len(text) > MAX_APPEARANCE_CHARS:
        raise ValueError(
            f"is {len(text)} characters; at most {MAX_APPEARANCE_CHARS} are read"
        )
    try:
        data = base64.b64decode(text, validate=True)
    except (binascii.Error, ValueError):
        raise ValueError("is not base64 text") from None
    try:
        w, h = png_size(data)
    except ValueError:
        raise ValueError("is not a base64 PNG image") from None
    if w <= 0 or h <= 0 or w * h > MAX_IMAGE_PIXELS:
        raise ValueError(
            f"is a {w}x{h} pixel image; at most {MAX_IMAGE_PIXELS} pixels are read"
        )
    return data


def _array_type(shape: tuple[int | None, ...], description: str) -> Any:
    """An ``Annotated`` NumPy float64 array type with a fixed shape (None = any length)."""

    def validate(value: Any) -> np.ndarray:
        try:
            arr = np.array(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"expected numbers of shape {shape}: {exc}") from None
        if arr.ndim != len(shape) or any(
            want is not None and got != want for got, want in zip(arr.shape, shape, strict=True)
        ):
            raise ValueError(f"expected shape {shape}, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError("contains NaN or infinite values")
        return arr

    def nested(dim: int) -> dict[str, Any]:
        if dim == len(shape):
            return {"type": "number"}
        schema: dict[str, Any] = {"type": "array", "items": nested(dim + 1)}
        if shape[dim] is not None:
            schema["minItems"] = schema["maxItems"] = shape[dim]
        return schema

    json_schema = nested(0)
    json_schema["description"] = description
    return Annotated[
        np.ndarray,
        BeforeValidator(validate),
        PlainSerializer(lambda a: np.asarray(a).tolist(), return_type=list),
        WithJsonSchema(json_schema),
    ]


Vec3 = _array_type((3,), "3-vector, metres or unit direction")
Pose = _array_type((4, 4), "4x4 homogeneous transform T_a_b (row-major)")
Poses = _array_type((None, 4, 4), "sequence of 4x4 homogeneous transforms")
Points = _array_type((None, 3), "sequence of 3D points, metres")
Series = _array_type((None,), "sequence of numbers")


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", arbitrary_types_allowed=True, frozen=False)


# ----------------------------------------------------------------------------- kinds


class KindInfo(_Model):
    """What a plugin says about one furniture kind (Table I of the paper, plus priors).

    ``priors`` are the numbers the plugin uses to reject implausible fits (for example
    ``max_travel`` in metres); they are reported by ``imfurn plugins`` and in docs.
    """

    name: str = Field(pattern=r"^[a-z][a-z0-9_]*$")
    joint_type: Literal["prismatic", "revolute"]
    description: str
    examples: list[str] = Field(default_factory=list)
    motion: str = Field(description="the motion of the front board, in words")
    priors: dict[str, float] = Field(default_factory=dict)
    variants: list[str] = Field(
        default_factory=lambda: ["default"],
        description="geometric variants, e.g. the hinge side; the first is the default",
    )
    prior_weight: float = Field(
        1.0, gt=0, description="relative prior probability of the kind; breaks exact ties"
    )


class BoardGeometry(_Model):
    """A closed front board in its own frame, for making ground truth.

    Board frame: origin at the centre of the board's outer face, x its outward normal, z up,
    y = z × x (the right-hand side as seen by a person facing the furniture).  ``handle`` is the
    grasp point (y, z) on the board; ``depth`` how far the moving part can travel or the carcass
    reaches behind the board.
    """

    width: float = Field(gt=0)
    height: float = Field(gt=0)
    thickness: float = Field(0.02, gt=0)
    handle: tuple[float, float] = (0.0, 0.0)
    depth: float = Field(0.45, gt=0)
    variant: str = "default"


# ----------------------------------------------------------------------------- articulation


class Articulation(_Model):
    """A kind's primitive fitted to the handling phase, in the frame named by ``frame``.

    * prismatic: the board moves by ``q * axis``; ``origin`` is the grasp point at ``q = 0``
      (the closed state); ``q`` in metres, positive opening.
    * revolute: the board turns by ``q`` about ``axis`` through ``origin`` (a point on the hinge
      at the grasp's height); ``radius`` is the grasp's distance from the hinge; ``q`` in radians,
      positive opening.

    ``q_range`` is the taught range of the joint coordinate.  Fit statistics: ``rms`` (m) over
    inliers, ``n_inliers`` of ``n_samples``, ``log_likelihood`` of all samples under the
    inlier/outlier mixture, ``n_params`` and ``bic`` (lower is better).
    """

    kind: str
    joint_type: Literal["prismatic", "revolute"]
    frame: str = "track"
    axis: Vec3
    origin: Vec3
    radius: float | None = None
    q_range: tuple[float, float]
    rms: float = Field(ge=0)
    n_samples: int = Field(ge=0)
    n_inliers: int = Field(ge=0)
    log_likelihood: float
    n_params: int = Field(ge=0)
    bic: float
    up: Vec3 = Field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    approach: Vec3 | None = Field(
        None, description="direction in which the hand approached the board (into the furniture)"
    )
    params: dict[str, Any] = Field(
        default_factory=dict, description="kind-specific extras, e.g. hinge_side"
    )

    @field_validator("kind")
    @classmethod
    def _kind_name(cls, v: str) -> str:
        return check_kind_name(v)

    @field_validator("axis", "up")
    @classmethod
    def _unit(cls, v: np.ndarray) -> np.ndarray:
        n = float(np.linalg.norm(v))
        if n < 1e-9:
            raise ValueError("direction must not be zero")
        return v / n

    @field_validator("approach")
    @classmethod
    def _nonzero(cls, v: np.ndarray | None) -> np.ndarray | None:
        if v is not None and float(np.linalg.norm(v)) < 1e-9:
            raise ValueError("direction must not be zero")
        return v

    @field_validator("radius")
    @classmethod
    def _positive_radius(cls, v: float | None) -> float | None:
        if v is not None and not (math.isfinite(v) and v > 0):
            raise ValueError(f"must be a positive finite length in metres, got {v}")
        return v

    @field_validator("q_range")
    @classmethod
    def _finite_range(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not all(math.isfinite(x) for x in v):
            raise ValueError(f"must be two finite numbers (low, high), got {v}")
        return v

    @field_validator("rms", "log_likelihood", "bic")
    @classmethod
    def _finite_statistic(cls, v: float) -> float:
        return _finite(v, "fit statistic")  # type: ignore[return-value]

    @model_validator(mode="after")
    def _revolute_has_radius(self) -> Articulation:
        title = type(self).__name__
        if self.joint_type == "revolute" and self.radius is None:
            raise _error(title, ("radius",), "a revolute articulation needs a radius (m)")
        if self.joint_type == "prismatic" and self.radius is not None:
            raise _error(
                title, ("radius",), "a prismatic articulation has no radius (must be null)",
                self.radius,
            )
        if self.q_range[0] > self.q_range[1]:
            raise _error(title, ("q_range",), "q_range must be (low, high)", self.q_range)
        if self.n_inliers > self.n_samples:
            raise _error(
                title, ("n_inliers",),
                f"{self.n_inliers} inliers of {self.n_samples} samples; at most n_samples",
                self.n_inliers,
            )
        return self

    def bounds_problem(self) -> tuple[str, str] | None:
        """``(field, why)`` when the articulation is beyond the sizes an IM-model allows
        (:data:`MAX_COORDINATE`, :data:`MAX_RADIUS`, :data:`MAX_TRAVEL`, :data:`MAX_TURN`);
        None otherwise.  Not checked on every articulation: a fit in a track's own frame and
        units (millimetres, say) may be larger and is rejected by the kinds' priors."""
        big = float(np.max(np.abs(self.origin)))
        if big > MAX_COORDINATE:
            return "origin", f"holds {big:.6g} m; at most {MAX_COORDINATE:g} m is allowed"
        if self.radius is not None and self.radius > MAX_RADIUS:
            return "radius", f"is {self.radius:.6g} m; at most {MAX_RADIUS:g} m is allowed"
        lo, hi = self.q_range
        if self.joint_type == "prismatic":
            if max(abs(lo), abs(hi)) > MAX_TRAVEL:
                return "q_range", (
                    f"({lo:.6g}, {hi:.6g}) m; a prismatic range lies within "
                    f"±{MAX_TRAVEL:g} m"
                )
        elif max(abs(lo), abs(hi), hi - lo) > MAX_TURN:
            return "q_range", (
                f"({lo:.6g}, {hi:.6g}) rad; a revolute range lies within ±2π rad and spans "
                "at most 2π"
            )
        return None

    @property
    def travel(self) -> float:
        """Taught range of the joint coordinate (m or rad)."""
        return float(self.q_range[1] - self.q_range[0])

    def transformed(self, T_new_old: np.ndarray, frame: str) -> Articulation:
        """The same articulation expressed in another frame: ``T_new_old`` is the pose of the
        current frame (``self.frame``) in the new one."""
        R, t = T_new_old[:3, :3], T_new_old[:3, 3]
        return self.model_copy(
            update={
                "frame": frame,
                "axis": R @ self.axis,
                "origin": R @ self.origin + t,
                "up": R @ self.up,
                "approach": None if self.approach is None else R @ self.approach,
            }
        )


# ----------------------------------------------------------------------------- teaching log


class TeachSample(_Model):
    """One record of the direct-teaching log.

    ``x, y, phi`` is the base's odometry (m, m, rad) in the odometry frame; ``joints`` the joint
    positions by name (rad or m); ``gripper`` the finger opening in metres, or None if not recorded.
    """

    t: float
    x: float
    y: float
    phi: float
    joints: dict[str, float]
    gripper: float | None = None


class TeachLog(_Model):
    """The direct-teaching recording: samples every ``period`` seconds (300 ms in the paper)."""

    robot: str = Field(description="robot spec reference: a path or 'package://imfurn/...' name")
    period: float = Field(gt=0)
    samples: list[TeachSample] = Field(min_length=2)

    @field_validator("period")
    @classmethod
    def _finite_period(cls, v: float) -> float:
        return _finite(v, "time in seconds")  # type: ignore[return-value]

    @model_validator(mode="after")
    def _check_samples(self) -> TeachLog:
        names = set(self.samples[0].joints)
        prev = -np.inf
        for i, s in enumerate(self.samples):
            for field in ("t", "x", "y", "phi"):
                if not np.isfinite(getattr(s, field)):
                    raise ValueError(f"sample {i}: field {field!r} is not finite")
            for name, val in s.joints.items():
                if not np.isfinite(val):
                    raise ValueError(f"sample {i}: joint {name!r} is not finite")
            if s.gripper is not None and not np.isfinite(s.gripper):
                raise ValueError(f"sample {i}: field 'gripper' is not finite")
            if set(s.joints) != names:
                raise ValueError(f"sample {i}: joint names differ from sample 0")
            if s.t <= prev:
                raise ValueError(f"sample {i}: field 't' does not increase ({s.t} after {prev})")
            prev = s.t
        return self


# ----------------------------------------------------------------------------- trajectory


PhaseName = Literal["approach", "insert", "handle", "release", "return"]
PHASES: tuple[str, ...] = ("approach", "insert", "handle", "release", "return")


class Phases(_Model):
    """Sample index ranges ``[start, stop)`` of the five phases of Fig. 5 of the paper.

    Phases are contiguous and in order; an absent phase is an empty range.
    """

    approach: tuple[int, int]
    insert: tuple[int, int]
    handle: tuple[int, int]
    release: tuple[int, int]
    ret: tuple[int, int] = Field(alias="return")

    model_config = ConfigDict(extra="forbid", populate_by_name=True)

    def labels(self) -> np.ndarray:
        """Per-sample phase index 0..4 (approach..return)."""
        ranges = self.as_dict()
        n = max(stop for _, stop in ranges.values())
        out = np.zeros(n, dtype=np.int64)
        for k, name in enumerate(PHASES):
            a, b = ranges[name]
            out[a:b] = k
        return out

    def as_dict(self) -> dict[str, tuple[int, int]]:
        return {
            "approach": self.approach,
            "insert": self.insert,
            "handle": self.handle,
            "release": self.release,
            "return": self.ret,
        }


class HandTrajectory(_Model):
    """Hand poses ``T_frame_hand`` over time, in the frame named by ``frame``.

    For a teaching session the frame is ``odom0``: the odometry frame at the first sample.
    """

    frame: str = "odom0"
    times: Series
    poses: Poses
    gripper: Series | None = None

    @model_validator(mode="after")
    def _lengths(self) -> HandTrajectory:
        n = len(self.times)
        if self.poses.shape[0] != n:
            raise ValueError(f"{self.poses.shape[0]} poses for {n} times")
        if self.gripper is not None and len(self.gripper) != n:
            raise ValueError(f"{len(self.gripper)} gripper values for {n} times")
        return self

    @property
    def positions(self) -> np.ndarray:
        """(N, 3) hand positions in ``frame``."""
        return self.poses[:, :3, 3]


# ----------------------------------------------------------------------------- IM-model parts


class Grasp(_Model):
    """How the hand holds the board, in the furniture frame at ``q = 0`` (closed).

    ``T_furniture_hand`` is the hand pose at contact; ``approach`` the direction in which the hand
    moved in to grasp (into the furniture).  Independent of where the robot stood while taught.
    """

    T_furniture_hand: Pose
    approach: Vec3

    @field_validator("T_furniture_hand")
    @classmethod
    def _rigid(cls, v: np.ndarray) -> np.ndarray:
        return _rigid_pose(v)

    @field_validator("approach")
    @classmethod
    def _direction(cls, v: np.ndarray) -> np.ndarray:
        if float(np.linalg.norm(v)) < 1e-9:
            raise ValueError("direction must not be zero")
        return v


class BoardCandidate(_Model):
    """One 3D front-board contour candidate and its selection scores (perception fills it).

    ``corners`` (4, 3): the fitted rectangle's corners top-left, top-right, bottom-right,
    bottom-left as seen from the front, in the furniture frame at ``q = 0``; ``width`` and
    ``height`` in metres.  ``score`` ranks the candidates (higher is better); ``match`` in
    [0, 1] is how well the contour, moved by the taught motion and projected into the after
    image, lies on that image's edges; ``grasp`` in [0, 1] whether the grasp point sits on it;
    ``kept`` whether it was selected.  ``image_corners``: its quadrangle in the before image and
    ``predicted_corners``: the predicted contour in the after image (pixels, x right, y down).
    """

    corners: Points
    score: float
    kept: bool = False
    width: float | None = Field(None, gt=0)
    height: float | None = Field(None, gt=0)
    match: float | None = None
    match_before: float | None = Field(None, description="edge match in the before image")
    grasp: float | None = None
    quad_score: float | None = Field(None, description="score of the 2D quadrangle")
    plane_rms: float | None = Field(None, ge=0, description="scan residual of its plane (m)")
    rim: float | None = Field(
        None, description="fraction of scan rays just inside its sides that hit its plane"
    )
    contrast: float | None = Field(
        None, description="colour contrast across its weakest side in the before image, [0, 1)"
    )
    image_corners: list[tuple[float, float]] | None = None
    predicted_corners: list[tuple[float, float]] | None = None

    @field_validator("corners")
    @classmethod
    def _four_corners(cls, v: np.ndarray) -> np.ndarray:
        return _corner_rows(v)

    @field_validator(
        "score", "match", "match_before", "grasp", "quad_score", "rim", "contrast"
    )
    @classmethod
    def _finite_score(cls, v: float | None) -> float | None:
        return _finite(v)

    @field_validator("width", "height", "plane_rms")
    @classmethod
    def _finite_length(cls, v: float | None) -> float | None:
        return _length(v)

    @field_validator("image_corners", "predicted_corners")
    @classmethod
    def _pixels(cls, v: list[tuple[float, float]] | None) -> list[tuple[float, float]] | None:
        return _image_points(v)


class FrontBoardModel(_Model):
    """Size, shape and appearance of the front board, in the furniture frame at ``q = 0``.

    ``corners`` are the outer-face corners (top-left, top-right, bottom-right, bottom-left as
    seen from the front) of the selected board, ``center`` its centre and ``normal`` its outward
    normal; ``appearance_png`` is the board rectified from the before image (base64 PNG).
    ``candidates`` holds every 3D candidate by descending score (the board is the first kept
    one); the counts say how many quadrangles the before image gave (``n_quadrangles``), how
    many landed on the scan as 3D candidates (``n_candidates``, the paper's 81) and how many
    were kept (``n_kept``, the paper's 5).  ``q`` is the joint coordinate used for the
    prediction; ``reason`` says why no board was selected; ``timings_ms`` the time of each
    stage.  All fields are optional until perception ran.
    """

    corners: Points | None = None
    width: float | None = Field(None, gt=0)
    height: float | None = Field(None, gt=0)
    center: Vec3 | None = None
    normal: Vec3 | None = None
    appearance_png: str | None = None
    candidates: list[BoardCandidate] = Field(default_factory=list)
    n_quadrangles: int = Field(0, ge=0)
    n_candidates: int = Field(0, ge=0)
    n_kept: int = Field(0, ge=0)
    q: float | None = None
    reason: str | None = None
    timings_ms: dict[str, float] = Field(default_factory=dict, description="time per stage")

    @field_validator("corners")
    @classmethod
    def _four_corners(cls, v: np.ndarray | None) -> np.ndarray | None:
        return None if v is None else _corner_rows(v)

    @field_validator("width", "height", "q")
    @classmethod
    def _finite_length(cls, v: float | None) -> float | None:
        return _length(v)

    @field_validator("center", "normal")
    @classmethod
    def _bounded_vector(cls, v: np.ndarray | None) -> np.ndarray | None:
        if v is not None:
            _bounded(v, MAX_COORDINATE, "m")
        return v

    @field_validator("appearance_png")
    @classmethod
    def _png(cls, v: str | None) -> str | None:
        if v is not None:
            check_appearance_png(v)
        return v

    @field_validator("timings_ms")
    @classmethod
    def _finite_timings(cls, v: dict[str, float]) -> dict[str, float]:
        for stage, ms in v.items():
            if not math.isfinite(ms):
                raise ValueError(f"stage {_short(stage)}: {ms} is not a finite time")
        return v


class IMModel(_Model):
    """The Instructed-Motion model of one piece of furniture (section III of the paper).

    Frame ``furniture``: origin at the grasp point with the furniture closed, z up (against
    gravity), x the board's outward normal (opposite to the approach, horizontal), y = z × x.
    ``trajectory`` is the instructed hand trajectory (phases insert..release) in that frame;
    ``T_teach_furniture`` the furniture frame in the teaching odometry frame (provenance).
    """

    schema_version: str = SCHEMA_VERSION
    kind: str
    articulation: Articulation
    grasp: Grasp
    trajectory: HandTrajectory
    board: FrontBoardModel = Field(default_factory=FrontBoardModel)
    T_teach_furniture: Pose
    provenance: dict[str, Any] = Field(default_factory=dict)

    @field_validator("schema_version")
    @classmethod
    def _readable_version(cls, v: str) -> str:
        m = _SCHEMA.fullmatch(v)
        if m is None:
            raise ValueError(f"expected MAJOR.MINOR such as {SCHEMA_VERSION!r}, got {_short(v)}")
        major = int(m.group(1))
        ours = int(SCHEMA_VERSION.split(".")[0])
        if major > ours:
            raise ValueError(
                f"schema {v} was written by a newer imfurn; this one reads {ours}.x: upgrade "
                "imfurn to read it"
            )
        if major < ours:
            raise ValueError(f"schema {v} is older than any this imfurn reads ({ours}.x)")
        return v

    @field_validator("kind")
    @classmethod
    def _kind_name(cls, v: str) -> str:
        return check_kind_name(v)

    @field_validator("T_teach_furniture")
    @classmethod
    def _rigid(cls, v: np.ndarray) -> np.ndarray:
        return _rigid_pose(v)

    @model_validator(mode="after")
    def _frames(self) -> IMModel:
        title = type(self).__name__
        art = self.articulation
        if self.kind != art.kind:
            raise _error(
                title, ("kind",),
                f"the model's kind {self.kind!r} differs from articulation.kind "
                f"{art.kind!r}; they must be the same",
                self.kind,
            )
        if art.frame != "furniture":
            raise _error(
                title, ("articulation", "frame"),
                "articulation must be expressed in the 'furniture' frame", art.frame,
            )
        if self.trajectory.frame != "furniture":
            raise _error(
                title, ("trajectory", "frame"),
                "trajectory must be expressed in the 'furniture' frame", self.trajectory.frame,
            )
        bad = art.bounds_problem()
        if bad is not None:
            raise _error(title, ("articulation", bad[0]), bad[1])
        if art.joint_type == "revolute" and art.radius is not None:
            # the furniture frame's origin is the grasp: it lies on the hinge's circle
            d = float(np.linalg.norm(art.origin - (art.origin @ art.axis) * art.axis))
            if abs(d - art.radius) > max(0.05, 0.25 * art.radius):
                raise _error(
                    title, ("articulation", "radius"),
                    f"is {art.radius:.6g} m but the grasp (the furniture origin) is {d:.6g} m "
                    "from the hinge axis; they must agree",
                    art.radius,
                )
        self._check_trajectory(title)
        return self

    def _check_trajectory(self, title: str) -> None:
        tr = self.trajectory
        P = tr.poses
        R = P[:, :3, :3]
        err = np.max(np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)), axis=(1, 2), initial=0)
        row = np.max(np.abs(P[:, 3] - [0.0, 0.0, 0.0, 1.0]), axis=1, initial=0)
        bad = np.flatnonzero((err > RIGID_TOL) | (row > RIGID_TOL) | (np.linalg.det(R) < 0))
        if len(bad):
            i = int(bad[0])
            raise _error(
                title, ("trajectory", "poses", i),
                f"pose {i} is not a rigid transform: {rigid_problem(P[i])}",
            )
        checks = [("poses", tr.poses[:, :3, 3], MAX_COORDINATE, "m"),
                  ("times", tr.times, MAX_TIME, "s")]
        if tr.gripper is not None:
            checks.append(("gripper", tr.gripper, MAX_COORDINATE, "m"))
        for name, arr, bound, unit in checks:
            try:
                _bounded(arr, bound, unit)
            except ValueError as exc:
                raise _error(title, ("trajectory", name), str(exc)) from None
