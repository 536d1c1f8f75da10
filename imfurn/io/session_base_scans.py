"""The optional base-laser scans of a session bundle (format 1.2): level 2D scans taken while
the person led the robot, with their times.

In: the manifest's ``base_scans`` object and the ranges file it names (``base_scans.npy``,
(K, B) floats, metres, NaN or +inf for no return).  Out: a checked :class:`BaseScansRef` and
its (K, B) float64 ranges with NaN for no return, or a ``ValueError`` /
:class:`~imfurn.errors.FormatError` naming the field and the scan.  Each scan's points are in
the robot's ``laser_frame`` (or ``frame``) at the scan's time, beam ``j`` at angle
``angle_min + j * angle_increment`` (rad, counter-clockwise about the frame's z from its x
axis) in the frame's xy plane; the pose at that time comes from the logged odometry,
interpolated between samples.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from imfurn._files import check_regular_file, load_npy, npy_header
from imfurn.errors import FormatError
from imfurn.io.session_format import with_suffix

__all__ = [
    "MAX_BASE_BEAMS",
    "MAX_BASE_SCANS",
    "BaseScansRef",
    "base_ranges_array",
    "read_base_ranges",
]

MAX_BASE_SCANS = 100_000
"""Most base scans a bundle may hold."""
MAX_BASE_BEAMS = 10_000
"""Most beams one base scan may have."""


class BaseScansRef(BaseModel):
    """The base laser's level scans: their file, frame, beam angles and times."""

    model_config = ConfigDict(extra="forbid")

    file: str = Field(description="'.npy' file of (K, B) ranges (m), NaN or +inf for no return")
    frame: str | None = Field(
        None,
        description="robot frame of the scans (level: the scan plane is its xy plane); "
        "null = the robot spec's laser_frame",
    )
    angle_min: float = Field(description="angle (rad) of beam 0 about the frame's z axis")
    angle_increment: float = Field(gt=0.0, description="angle (rad) between beams")
    times: list[float] = Field(
        max_length=MAX_BASE_SCANS,
        description="time (s, the log's clock) of each scan, non-decreasing; the pose is the "
        "odometry interpolated at that time",
    )

    @field_validator("file")
    @classmethod
    def _plain(cls, v: str) -> str:
        return with_suffix(v, (".npy",))

    @field_validator("angle_min", "angle_increment")
    @classmethod
    def _finite(cls, v: float) -> float:
        if not math.isfinite(v):
            raise ValueError(f"{v} is not finite (rad)")
        return v

    @field_validator("times")
    @classmethod
    def _times(cls, v: list[float]) -> list[float]:
        for k, t in enumerate(v):
            if not math.isfinite(t):
                raise ValueError(f"base_scans.times: scan {k}: time {t} is not finite")
            if k and t < v[k - 1]:
                raise ValueError(
                    f"base_scans.times: scan {k}: time {t} s is before scan {k - 1}'s "
                    f"({v[k - 1]} s); the times must not decrease"
                )
        return v

    def check_log(self, t0: float, t1: float, period: float) -> None:
        """ValueError when a scan's time lies outside the log's ``[t0, t1]`` by more than one
        ``period`` (its pose could only be extrapolated)."""
        for k, t in enumerate(self.times):
            if t < t0 - period or t > t1 + period:
                raise ValueError(
                    f"base_scans.times: scan {k}: time {t} s is outside the log ({t0} to {t1} s)"
                )

    def beam_angles(self, beams: int) -> np.ndarray:
        """(beams,) rad."""
        return self.angle_min + self.angle_increment * np.arange(beams)


def base_ranges_array(ranges: Any, ref: BaseScansRef) -> np.ndarray:
    """(K, B) float64 ranges with NaN for no return (+inf becomes NaN), one row per time of
    ``ref``; ValueError naming the scan and beam otherwise."""
    try:
        R = np.array(ranges, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"base scan ranges are not numbers: {exc}") from None
    if R.ndim != 2:
        raise ValueError(f"base scan ranges must have shape (scans, beams), got {R.shape}")
    k, b = R.shape
    if k != len(ref.times):
        raise ValueError(f"{k} scans in the ranges but {len(ref.times)} times in base_scans.times")
    if not 2 <= b <= MAX_BASE_BEAMS:
        raise ValueError(f"{b} beams per scan; 2 to {MAX_BASE_BEAMS} are accepted")
    span = ref.angle_min + ref.angle_increment * (b - 1)
    if ref.angle_min < -math.pi - 1e-6 or span > math.pi + 1e-6:
        raise ValueError(
            f"the beams span {ref.angle_min:.4f} to {span:.4f} rad, beyond one turn (-pi to pi)"
        )
    R[np.isposinf(R)] = np.nan
    bad = ~np.isnan(R) & ~(np.isfinite(R) & (R >= 0.0))
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise ValueError(
            f"scan {i}, beam {j}: range {R[i, j]} must be >= 0 m (NaN or +inf for no return)"
        )
    return R


def read_base_ranges(path: Path, ref: BaseScansRef) -> np.ndarray:
    """The ranges file ``path`` of ``ref``, its header checked before it is read."""
    field = "base_scans.file"
    check_regular_file(path, "base scans", field=field)
    shape, dtype = npy_header(path, field=field)
    if dtype.kind != "f":
        raise FormatError(f"ranges must be floats, got {dtype}", source=str(path), field=field)
    if len(shape) != 2 or shape[0] > MAX_BASE_SCANS or shape[1] > MAX_BASE_BEAMS:
        raise FormatError(
            f"ranges must have shape (scans <= {MAX_BASE_SCANS}, beams <= {MAX_BASE_BEAMS}), "
            f"got {shape}",
            source=str(path),
            field=field,
        )
    R = load_npy(path, field)
    try:
        return base_ranges_array(R, ref)
    except ValueError as exc:
        raise FormatError(str(exc), source=str(path), field=field) from None
