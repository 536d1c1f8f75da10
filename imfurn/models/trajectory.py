"""The instructed motion taught: :class:`Phases` (the five phases of the paper's Fig. 5 as
sample ranges), :class:`HandTrajectory` (hand poses in the frame its ``frame`` names) and
:class:`Grasp` (the hand at contact, ``T_furniture_hand``, in the **furniture** frame).

In: segmented samples and hand poses.  Out: validated models (contiguous phases, rigid poses,
matching lengths).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import ConfigDict, Field, field_validator, model_validator

from imfurn.models.fields import Pose, Poses, Series, Vec3, _Model, _rigid_pose

__all__ = ["PHASES", "Grasp", "HandTrajectory", "PhaseName", "Phases"]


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
