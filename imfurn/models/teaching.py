"""The direct-teaching recording: :class:`TeachSample` (time, odometry ``(x, y, phi)`` =
``T_teach_base``, joint positions, gripper opening) and :class:`TeachLog` (the samples every
``period`` seconds, the robot's spec reference).

In: recorded numbers.  Out: a validated log (finite values, increasing times, the same joint
names in every sample).
"""

from __future__ import annotations

import numpy as np
from pydantic import Field, field_validator, model_validator

from imfurn.models.fields import _finite, _Model

__all__ = ["TeachLog", "TeachSample"]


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
