"""The base laser's level scans during teaching: the odometry's heading, measured as it drifts.

In: a :class:`~imfurn.io.session.TeachSession` with ``base_scans`` (level 2D scans with their
times, in the robot's laser frame).  Each scan is placed in the teach frame through the
odometry interpolated at its time; the first scan is the reference (the static room, the
furniture still closed), and a subset of the others (:data:`MAX_SCANS`, spread over the
distance the wheels travelled) is matched to it by :func:`~imfurn.model.scan_matching.match_scan`.
The board that moved, and what it uncovered, find no partner and drop out.  Out:
:class:`BaseScanFix` (what was used, what was kept out and why) and the
:class:`~imfurn.model.drift.HeadingDrift` — the heading conditioned on every accepted match
by the odometry's noise model (:func:`~imfurn.model.drift.condition_heading`), so that the
samples between two matched scans follow the odometry's own increments.

Only the heading is taken: a room seen by a level scan is a wall and a carcass, and the shift
along the wall is hardly constrained (errors of centimetres in simulation, against the
odometry's millimetres), while the heading comes out to a few hundredths of a degree.  A match
that did not converge, found too little of the reference, or says the heading drifted more
than the odometry model allows is kept out; with none left, the odometry is kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from imfurn._types import FloatArray
from imfurn.model.drift import (
    HeadingDrift,
    OdometryNoise,
    condition_heading,
    correct_heading,
    heading_allowance,
    slip_variance,
)
from imfurn.model.scan_matching import PlanarReference, match_scan, scan_points_2d

if TYPE_CHECKING:  # pragma: no cover
    from imfurn.io.session import TeachSession

__all__ = ["BaseScanFix", "base_scan_odometry"]

#: most scans matched per session besides the reference (the build's CPU budget)
MAX_SCANS = 16
#: while the base moves, a scan is matched at least every this many samples
EVERY = 2.0
#: fewest returns a scan needs to be matched
MIN_RETURNS = 50
#: share of a scan's points that must find the reference
MIN_MATCHED = 0.4
#: the matches' stated heading variance is widened by this (the moved board and the
#: correlated range errors make it optimistic: measured 2x in sd in simulation)
WIDEN = 4.0
#: the least heading variance (rad²) a match is given
FLOOR_VARIANCE = math.radians(0.02) ** 2
#: every how many beams the matched scans keep a point (the reference keeps all)
BEAM_STRIDE = 2


@dataclass(frozen=True)
class BaseScanFix:
    """What the base scans did: ``status`` (``"applied"``, ``"kept_odometry"``),
    ``tried`` / ``used`` scans besides the reference, ``rejected`` ``(scan, reason)`` pairs,
    ``headings`` the accepted fixes' errors (rad, true minus recorded) and ``reason`` when the
    odometry was kept."""

    status: str
    tried: int = 0
    used: int = 0
    rejected: tuple[tuple[int, str], ...] = ()
    headings: tuple[float, ...] = field(default=())
    reason: str = ""

    @property
    def applied(self) -> bool:
        return self.status == "applied"

    def provenance(self) -> dict[str, Any]:
        """What the model records of it (``provenance["odometry_fix"]``)."""
        h = np.degrees(self.headings) if self.headings else np.zeros(1)
        return {
            "source": "base_scans",
            "status": self.status,
            "scans_tried": self.tried,
            "scans_used": self.used,
            "heading_deg": [round(float(h.min()), 4), round(float(h.max()), 4)],
            "rejected": [{"scan": k, "reason": r} for k, r in self.rejected[:10]],
            "reason": self.reason,
        }


def _chosen(positions: FloatArray, walk: FloatArray) -> np.ndarray:
    """Indices of the scans to match (the reference, scan 0, left out): a scan whenever the
    heading variance the odometry's slip gathers (``walk`` (N,), per sample) has grown by a
    :data:`MAX_SCANS`-th of its total since the last one chosen, and the first scan after
    each stretch of motion (the base at rest: its heading holds until it moves again), and
    while it moves at least one every :data:`EVERY` samples, the last scan always among
    them."""
    at = np.interp(positions, np.arange(len(walk), dtype=np.float64), walk)
    k = len(positions)
    step = max(float(at[-1] - at[0]) / MAX_SCANS, 1e-12)
    grew = np.diff(at) > 1e-3 * step  # the base moved between scans i and i + 1
    picks = {k - 1}
    last, last_i = at[0], 0
    for i in range(1, k):
        rest = grew[i - 1] and (i == k - 1 or not grew[i])
        often = grew[i - 1] and positions[i] - positions[last_i] >= EVERY
        if at[i] - last >= step or rest or often:
            picks.add(i)
            last, last_i = at[i], i
    return np.array(sorted(picks))


def _laser_pose(session: TeachSession, odometry: FloatArray, arm: FloatArray, frame: str):
    """A function of a fractional sample index giving ``T_teach_laser`` (4x4) there, through
    the odometry interpolated linearly between samples (the arm of the nearest sample)."""
    robot = session.manipulator()
    idx = np.arange(len(odometry), dtype=np.float64)

    def pose(position: float) -> FloatArray:
        base = np.array([np.interp(position, idx, odometry[:, j]) for j in range(3)])
        q = np.concatenate((base, arm[min(int(round(position)), len(arm) - 1)]))
        return robot.frame_pose(q, frame)

    return pose


def _to_teach(T: FloatArray, points: FloatArray) -> FloatArray:
    """(M, 2) laser-frame points of a level scan (NaN rows kept) in the teach plane."""
    P3 = np.column_stack((points, np.zeros(len(points))))
    return (P3 @ T[:3, :3].T + T[:3, 3])[:, :2]


def base_scan_odometry(
    session: TeachSession, noise: OdometryNoise | None = None
) -> tuple[HeadingDrift, BaseScanFix]:
    """The session's odometry with its heading conditioned on the base scans (see the module
    docstring), the heading variance left at each sample, and what was used."""
    robot = session.manipulator()
    odo = session.odometry()
    kw = {"holonomic": robot.drive.holonomic, "footprint_radius": robot.footprint_radius}
    prior = correct_heading(odo, noise=noise, **kw)
    ref_info, R = session.base_scans, session.base_scan_ranges
    if ref_info is None or R is None or len(R) < 2:
        return prior, BaseScanFix("kept_odometry", reason="fewer than two base scans")
    if (ref_info.frame or robot.laser_frame) is None:
        return prior, BaseScanFix("kept_odometry", reason="the robot spec names no laser_frame")
    times = session.times()
    idx = np.arange(len(odo), dtype=np.float64)
    positions = np.interp(np.asarray(ref_info.times), times, idx)
    angles = ref_info.beam_angles(R.shape[1])
    frame = ref_info.frame or robot.laser_frame
    pose = _laser_pose(session, odo, session.arm_angles(), frame)
    ref = PlanarReference.from_scan(_to_teach(pose(positions[0]), scan_points_2d(R[0], angles)))
    if len(ref) < MIN_RETURNS:
        return prior, BaseScanFix("kept_odometry", reason="the first base scan is nearly empty")
    chosen = _chosen(positions, slip_variance(odo, noise=noise, **kw))
    fixes, rejected = [], []
    last = None
    for k in chosen:
        T = pose(positions[k])
        pts = _to_teach(T, scan_points_2d(R[k, ::BEAM_STRIDE], angles[::BEAM_STRIDE]))
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        pivot = T[:2, 3]
        if len(pts) < MIN_RETURNS // BEAM_STRIDE:
            rejected.append((int(k), f"{len(pts)} returns"))
            continue
        m = match_scan(ref, pts, pivot, start=last)
        sample = min(int(math.ceil(positions[k])), len(odo) - 1)
        allowed = heading_allowance(prior, sample)
        if not m.converged:
            rejected.append((int(k), "the match did not converge"))
        elif m.matched < MIN_MATCHED:
            rejected.append((int(k), f"{100 * m.matched:.0f} % of it found the first scan"))
        elif abs(m.dphi) > allowed:
            rejected.append(
                (
                    int(k),
                    f"it says the heading drifted {math.degrees(m.dphi):+.2f}°, more than the "
                    f"odometry allows ({math.degrees(allowed):.2f}°)",
                )
            )
        else:
            var = max(WIDEN * float(m.cov[2, 2]), FLOOR_VARIANCE)
            fixes.append((positions[k], m.dphi, var))
            last = m
    tried = len(chosen)
    if not fixes:
        return prior, BaseScanFix(
            "kept_odometry", tried, 0, tuple(rejected), reason="no base scan matched"
        )
    drift = condition_heading(
        odo, np.array(fixes), reference=float(positions[0]), noise=noise, **kw
    )
    fix = BaseScanFix(
        "applied", tried, len(fixes), tuple(rejected), tuple(float(f[1]) for f in fixes)
    )
    return drift, fix
