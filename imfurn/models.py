"""Data models of imfurn (pydantic v2): what crosses the public API and what goes to disk.

Conventions (see docs/architecture.md):

* SI units: metres, radians, seconds.
* Poses are 4×4 homogeneous float64 arrays; ``T_a_b`` is the pose of frame *b* in frame *a*.
* Vectors and poses are NumPy arrays in Python and nested lists in JSON.
* Every model that is written to disk is versioned by :data:`SCHEMA_VERSION`.

Inner code works on NumPy arrays; these models validate at the boundary.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PlainSerializer,
    WithJsonSchema,
    field_validator,
    model_validator,
)

SCHEMA_VERSION = "1.0"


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

    @field_validator("axis", "up")
    @classmethod
    def _unit(cls, v: np.ndarray) -> np.ndarray:
        n = float(np.linalg.norm(v))
        if n < 1e-9:
            raise ValueError("direction must not be zero")
        return v / n

    @model_validator(mode="after")
    def _revolute_has_radius(self) -> Articulation:
        if self.joint_type == "revolute" and self.radius is None:
            raise ValueError("a revolute articulation needs a radius")
        if self.q_range[0] > self.q_range[1]:
            raise ValueError("q_range must be (low, high)")
        return self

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

    @model_validator(mode="after")
    def _frames(self) -> IMModel:
        if self.articulation.frame != "furniture":
            raise ValueError("articulation must be expressed in the 'furniture' frame")
        if self.trajectory.frame != "furniture":
            raise ValueError("trajectory must be expressed in the 'furniture' frame")
        return self


def json_schemas() -> dict[str, dict[str, Any]]:
    """JSON Schemas of the on-disk models, keyed by file stem (written to docs/schema/)."""
    from imfurn.maps import MapFile  # the planning side's files, imported only here
    from imfurn.planning.plan import Plan

    return {
        "articulation": Articulation.model_json_schema(),
        "teach_log": TeachLog.model_json_schema(),
        "im_model": IMModel.model_json_schema(),
        "plan": Plan.model_json_schema(),
        "map": MapFile.model_json_schema(),
    }


def write_json_schemas(folder: str) -> list[str]:
    """Write :func:`json_schemas` as ``<stem>.schema.json`` files into ``folder``."""
    import json
    from pathlib import Path

    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for stem, schema in json_schemas().items():
        path = out / f"{stem}.schema.json"
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(schema, indent=2, sort_keys=True) + "\n", encoding="utf-8")
        tmp.replace(path)
        written.append(str(path))
    return written


if __name__ == "__main__":  # python -m imfurn.models docs/schema
    import sys

    for p in write_json_schemas(sys.argv[1] if len(sys.argv) > 1 else "docs/schema"):
        print(p)
