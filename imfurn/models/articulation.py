"""What a kind plugin states and fits: :class:`KindInfo` (Table I of the paper),
:class:`BoardGeometry` (a closed board in the **board** frame) and :class:`Articulation` (the
joint fitted to the handling phase, in the frame its ``frame`` names: teach or furniture).

In: a plugin's numbers or a fit.  Out: validated models; :meth:`Articulation.transformed` moves
one into another frame with ``T_new_old``.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from imfurn.limits import MAX_COORDINATE
from imfurn.models.fields import (
    MAX_RADIUS,
    MAX_TRAVEL,
    MAX_TURN,
    Vec3,
    _error,
    _finite,
    _Model,
    check_kind_name,
)

__all__ = ["Articulation", "BoardGeometry", "KindInfo"]


class KindInfo(_Model):
    """What a plugin says about one furniture kind (Table I of the paper, plus priors).

    ``priors`` are the numbers the plugin uses to reject implausible fits (for example
    ``max_travel`` in metres); they are reported by ``imfurn plugins`` and in docs.

    What moves, so that the core never guesses it from the motion or the variant names:
    ``moves`` (``"slides_out"`` along the board's normal, ``"slides_across"`` in its plane,
    ``"swings"`` about a hinge of any direction), ``pulls_out_cavity`` (a drawer box comes out
    with the board: the planner adds its walls as obstacles, the simulator builds one) and, for
    simulation, ``handle`` (``"vertical_bar"``, ``"horizontal_bar"``, ``"knob"``) placed by
    ``handle_place`` (``"free_edge"`` or ``"centred"``).  Left unset, they are filled in from
    ``joint_type`` and ``variants`` as before they existed (see each field); after validation
    they are always set.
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
    moves: Literal["slides_out", "slides_across", "swings"] | None = Field(
        None,
        description=(
            "how the front board moves: 'slides_out' along its own normal (a drawer), "
            "'slides_across' in its own plane (a sliding door) or 'swings' about a hinge (any "
            "direction: a door, a flap); unset: 'swings' for a revolute kind, for a prismatic "
            "one 'slides_out' when its only variant is 'default', else 'slides_across'"
        ),
    )
    pulls_out_cavity: bool | None = Field(
        None,
        description=(
            "whether the board pulls a cavity (a drawer box: side walls and floor) out of the "
            "carcass with it; unset: true exactly when the board slides out"
        ),
    )
    handle: Literal["vertical_bar", "horizontal_bar", "knob"] | None = Field(
        None,
        description=(
            "the handle the simulator puts on the board (a bar may be swapped for a knob at "
            "the same place); unset: 'horizontal_bar' for a board that slides out, else "
            "'vertical_bar'"
        ),
    )
    handle_place: Literal["free_edge", "centred"] | None = Field(
        None,
        description=(
            "where the simulator puts the handle: 'centred' across the board, or 'free_edge', "
            "near the edge that moves the most (a swinging board: the edge away from the "
            "hinge; a sliding one: its trailing edge); unset: 'centred' for a board that "
            "slides out, else 'free_edge'"
        ),
    )

    @model_validator(mode="after")
    def _declared_motion(self) -> KindInfo:
        """Fill the motion fields a plugin left unset (the behaviour before they existed)."""
        moves = self.moves
        if moves is None:
            if self.joint_type == "revolute":
                moves = "swings"
            elif list(self.variants) == ["default"]:
                moves = "slides_out"
            else:
                moves = "slides_across"
        title = type(self).__name__
        if (moves == "swings") != (self.joint_type == "revolute"):
            raise _error(
                title,
                ("moves",),
                f"a {self.joint_type} kind cannot declare moves={moves!r} "
                "('swings' is revolute, 'slides_out' / 'slides_across' prismatic)",
                moves,
            )
        out = moves == "slides_out"
        cavity = out if self.pulls_out_cavity is None else self.pulls_out_cavity
        if cavity and not out:
            raise _error(
                title,
                ("pulls_out_cavity",),
                "only a board that slides out along its normal pulls a cavity out with it",
                cavity,
            )
        handle = self.handle or ("horizontal_bar" if out else "vertical_bar")
        place = self.handle_place or ("centred" if out else "free_edge")
        for f, v in (
            ("moves", moves),
            ("pulls_out_cavity", cavity),
            ("handle", handle),
            ("handle_place", place),
        ):
            object.__setattr__(self, f, v)
        return self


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
      (the closed state); ``q`` in metres, positive opening (``axis`` points the way it opens).
    * revolute: the board turns by ``q`` about ``axis`` through ``origin``; ``q`` in radians,
      positive opening: by the right-hand rule about ``axis`` the board turns outward.
      ``origin`` is a point on the hinge axis, the foot of the perpendicular from the grasp
      (for a vertical hinge: on the hinge at the grasp's height; for a horizontal one: on the
      hinge level with the grasp across the board); ``radius`` is the grasp's distance from the
      hinge axis.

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
                title,
                ("radius",),
                "a prismatic articulation has no radius (must be null)",
                self.radius,
            )
        if self.q_range[0] > self.q_range[1]:
            raise _error(title, ("q_range",), "q_range must be (low, high)", self.q_range)
        if self.n_inliers > self.n_samples:
            raise _error(
                title,
                ("n_inliers",),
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
                    f"({lo:.6g}, {hi:.6g}) m; a prismatic range lies within ±{MAX_TRAVEL:g} m"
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
