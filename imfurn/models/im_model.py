"""The IM-model of one piece of furniture (section III of the paper): articulation, grasp and
instructed hand trajectory in the **furniture** frame, the front board, and
``T_teach_furniture`` (the furniture frame in the teach frame, provenance).

In: the parts built by :mod:`imfurn.model`.  Out: a validated, versioned model
(:data:`~imfurn.models.fields.SCHEMA_VERSION`); the parts must agree on kind and frames.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field, field_validator, model_validator

from imfurn.geometry import RIGID_TOL, rigid_problem
from imfurn.limits import MAX_COORDINATE, MAX_TIME
from imfurn.models.articulation import Articulation
from imfurn.models.board import FrontBoardModel
from imfurn.models.fields import (
    _SCHEMA,
    SCHEMA_VERSION,
    Pose,
    _bounded,
    _error,
    _Model,
    _rigid_pose,
    _short,
    check_kind_name,
)
from imfurn.models.trajectory import Grasp, HandTrajectory
from imfurn.models.uncertainty import ModelUncertainty

__all__ = ["IMModel"]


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
    uncertainty: ModelUncertainty | None = Field(
        None, description="covariances of the articulation and grasp (schema 1.1; None before)"
    )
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
                title,
                ("kind",),
                f"the model's kind {self.kind!r} differs from articulation.kind "
                f"{art.kind!r}; they must be the same",
                self.kind,
            )
        if art.frame != "furniture":
            raise _error(
                title,
                ("articulation", "frame"),
                "articulation must be expressed in the 'furniture' frame",
                art.frame,
            )
        if self.trajectory.frame != "furniture":
            raise _error(
                title,
                ("trajectory", "frame"),
                "trajectory must be expressed in the 'furniture' frame",
                self.trajectory.frame,
            )
        bad = art.bounds_problem()
        if bad is not None:
            raise _error(title, ("articulation", bad[0]), bad[1])
        if art.joint_type == "revolute" and art.radius is not None:
            # the furniture frame's origin is the grasp: it lies on the hinge's circle
            d = float(np.linalg.norm(art.origin - (art.origin @ art.axis) * art.axis))
            if abs(d - art.radius) > max(0.05, 0.25 * art.radius):
                raise _error(
                    title,
                    ("articulation", "radius"),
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
                title,
                ("trajectory", "poses", i),
                f"pose {i} is not a rigid transform: {rigid_problem(P[i])}",
            )
        checks = [
            ("poses", tr.poses[:, :3, 3], MAX_COORDINATE, "m"),
            ("times", tr.times, MAX_TIME, "s"),
        ]
        if tr.gripper is not None:
            checks.append(("gripper", tr.gripper, MAX_COORDINATE, "m"))
        for name, arr, bound, unit in checks:
            try:
                _bounded(arr, bound, unit)
            except ValueError as exc:
                raise _error(title, ("trajectory", name), str(exc)) from None
