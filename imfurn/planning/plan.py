"""The result of planning: :class:`Plan`, a JSON-serialisable record of a whole-body motion.

Every configuration ``q = (x, y, phi, theta_1 .. theta_n)`` is in the robot's convention
(:mod:`imfurn.robot`): ``T_world_base = planar(x, y, phi)``; poses are in the **world** frame.
A plan has three streams -- ``approach`` (from the start state to the grasp), ``poses`` (the
handling motion of eq. 1, one configuration per opening step, the first at the grasp with the
furniture closed) and ``store`` (from the last handling pose to the place pose) -- and per
handling step the joint coordinate of the furniture, the hand tracking error, the platform's
clearance, the error-recovery manipulability ``C`` and the joint-limit margin.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from imfurn._files import atomic_write_text, read_model_file

__all__ = ["Plan", "PLAN_SCHEMA_VERSION", "Stage"]

PLAN_SCHEMA_VERSION = "1.0"
Stage = Literal["input", "initial_pose", "approach", "opening", "store", "done"]


class Plan(BaseModel):
    """A planned whole-body motion for opening one piece of furniture (and storing an object).

    ``success`` is True when every requested stage worked; otherwise ``stage`` names the stage
    that failed and ``reason`` says why in words.  Units: metres, radians, seconds.
    ``T_world_furniture`` is the IM-model's furniture frame in the world.  ``timings`` (s) has
    ``initial_pose``, ``opening`` (the eq. 1 loop of the chosen start, ``opening_per_step``
    per step), ``approach``, ``store`` and ``total``.
    """

    model_config = ConfigDict(extra="forbid")

    schema_version: str = PLAN_SCHEMA_VERSION
    success: bool
    stage: Stage = "done"
    reason: str | None = None
    robot: str
    base: str
    kind: str
    joint_type: str = ""
    c_mode: str = "fast"
    T_world_furniture: list[list[float]]
    target_opening: float
    reached_opening: float = 0.0
    q_start: list[float]
    q_init: list[float] | None = Field(None, description="initial handling pose (at the grasp)")
    approach: list[list[float]] = Field(default_factory=list)
    poses: list[list[float]] = Field(default_factory=list)
    openings: list[float] = Field(default_factory=list)
    hand_error: list[float] = Field(default_factory=list, description="position error (m)")
    hand_error_rot: list[float] = Field(default_factory=list, description="rotation error (rad)")
    clearance: list[float] = Field(default_factory=list, description="platform clearance (m)")
    manipulability: list[float] = Field(default_factory=list, description="C (eq. 3), rad")
    limit_margin: list[float] = Field(default_factory=list, description="rad or m")
    subiterations: list[int] = Field(default_factory=list)
    best_trial: list[int] = Field(default_factory=list, description="Fig. 7 trial chosen")
    approach_clearance: float | None = None
    store: list[list[float]] = Field(default_factory=list)
    place_point: list[float] | None = None
    T_world_place: list[list[float]] | None = None
    store_clearance: float | None = Field(
        None,
        description="smallest distance (m) of the robot's shapes over the store stream to the "
        "furniture the model knows (board, pulled-out body, carcass front); 0.05 = 5 cm or more",
    )
    candidates_tried: int = 0
    timings: dict[str, float] = Field(default_factory=dict)
    config: dict[str, Any] = Field(default_factory=dict)

    # -- summaries ---------------------------------------------------------------------------

    @property
    def q(self) -> np.ndarray:
        """The handling pose stream as an ``(N, 3 + n)`` array."""
        return np.asarray(self.poses, dtype=np.float64).reshape(len(self.poses), -1)

    @property
    def max_hand_error(self) -> float:
        """Largest hand position error over the handling stream (m); inf when empty."""
        return float(max(self.hand_error)) if self.hand_error else float("inf")

    @property
    def min_clearance(self) -> float:
        """Smallest platform clearance over the approach and handling streams (m)."""
        vals = list(self.clearance)
        if self.approach_clearance is not None:
            vals.append(self.approach_clearance)
        return float(min(vals)) if vals else float("-inf")

    @property
    def mean_manipulability(self) -> float:
        """Mean ``C`` over the handling stream (rad); nan when empty."""
        return float(np.mean(self.manipulability)) if self.manipulability else float("nan")

    @property
    def limits_held(self) -> bool:
        """True when every handling pose keeps the arm joints within their limits."""
        return bool(self.limit_margin) and min(self.limit_margin) >= -1e-9

    def summary(self) -> str:
        """One line for humans."""
        head = "ok" if self.success else f"FAILED at {self.stage}: {self.reason}"
        if not self.poses:
            return head
        return (
            f"{head}; {len(self.poses)} poses, opening {self.reached_opening:.3f} of "
            f"{self.target_opening:.3f}, max hand error {self.max_hand_error * 1e3:.2f} mm, "
            f"min clearance {self.min_clearance * 100:.1f} cm, mean C "
            f"{self.mean_manipulability:.3f}"
        )

    # -- IO ----------------------------------------------------------------------------------

    def save(self, path: str | Path) -> None:
        """Write the plan as JSON (temporary file renamed into place);
        :class:`~imfurn.errors.OutputError` when ``path`` cannot be written (nothing is
        left behind)."""
        atomic_write_text(Path(path), self.model_dump_json(indent=1), "plan")

    @classmethod
    def load(cls, path: str | Path) -> Plan:
        """Read a plan written by :meth:`save`; :class:`~imfurn.errors.FormatError` on bad
        content (the message names the file and the field)."""
        return read_model_file(cls, path, "plan")
