"""The second scan registered to the first: the teaching odometry's heading, measured.

In: a :class:`~imfurn.io.session.TeachSession` with a ``scan_after`` (the laser scanned again
where teaching ended).  Both scans are taken to the teach frame through the recorded odometry;
the first is exact (the odometry starts there), the second carries the drift gathered while
the person led the robot.  Generalised ICP (``small_gicp``) aligns the second to the first;
the furniture's moved part finds no partner within the correspondence distance and drops
out.  Out: :class:`ScanFix` — the heading error at the second scan's sample, or why it was
not used.  :func:`corrected_odometry` spreads it over the teaching (:mod:`imfurn.model.drift`).

Only the heading is taken: the scans of walls and fronts constrain the translation along the
walls badly (6 mm median error against the odometry's 2 mm, bundled robot), while the heading
comes out to 0.01°.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from imfurn._types import FloatArray
from imfurn.model.base_odometry import BaseScanFix, base_scan_odometry
from imfurn.model.drift import HeadingDrift, OdometryNoise, correct_heading, heading_allowance

if TYPE_CHECKING:  # pragma: no cover
    from imfurn.io.session import TeachSession

__all__ = ["ScanFix", "corrected_odometry", "register_scans"]

#: voxel size (m) both scans are thinned to before the alignment
DOWNSAMPLE = 0.08
#: farthest partner (m) a point may have: the drift the odometry can gather in a teaching
MAX_CORRESPONDENCE = 0.06
#: a registration is used when at least this share of the second scan's points found a partner
MIN_OVERLAP = 0.4
#: the variance (rad²) the heading fix is given: 0.05°, five times its error in simulation
FIX_VARIANCE = math.radians(0.05) ** 2


@dataclass(frozen=True)
class ScanFix:
    """The heading measured by the scans at ``sample``: ``error`` (rad, true minus recorded;
    0 when not used), ``status`` (``"applied"``, ``"kept_odometry"`` or ``"no_second_scan"``),
    ``reason`` (why it was kept), ``overlap`` (share of the second scan's points matched) and
    ``translation`` (m, the registration's own correction of the position, reported only)."""

    status: str
    sample: int
    error: float = 0.0
    reason: str = ""
    overlap: float = 0.0
    translation: float = 0.0

    @property
    def applied(self) -> bool:
        return self.status == "applied"

    def provenance(self) -> dict[str, Any]:
        """What the model records of it (``provenance["odometry_fix"]``)."""
        return {
            "source": "scan_after",
            "status": self.status,
            "sample": self.sample,
            "heading_deg": round(math.degrees(self.error), 4),
            "overlap": round(self.overlap, 3),
            "translation_mm": round(1000.0 * self.translation, 1),
            "reason": self.reason,
        }


def _yaw(R: FloatArray) -> float:
    return math.atan2(R[1, 0] - R[0, 1], R[0, 0] + R[1, 1])


def register_scans(session: TeachSession, prior: HeadingDrift) -> ScanFix:
    """The heading error at the second scan's sample, from its registration to the first;
    kept out (``"kept_odometry"``) when the alignment did not converge, overlapped too little
    or disagrees with the odometry beyond what the ``prior`` allows."""
    ref = session.scan_after
    if ref is None or session.scan_after_points is None:
        return ScanFix("no_second_scan", 0)
    import small_gicp  # imported here: a session without a second scan never needs it

    target = session.scan_points_odom("scan")
    source = session.scan_points_odom("scan_after")
    if len(target) < 100 or len(source) < 100:
        return ScanFix("kept_odometry", ref.sample, reason="a scan has under 100 points")
    # thinned, with the covariances GICP needs, once each
    tgt, tgt_tree = small_gicp.preprocess_points(target, DOWNSAMPLE)
    src, _ = small_gicp.preprocess_points(source, DOWNSAMPLE)
    res = small_gicp.align(
        tgt,
        src,
        tgt_tree,
        registration_type="GICP",
        max_correspondence_distance=MAX_CORRESPONDENCE,
        num_threads=1,
        max_iterations=30,
    )
    T = np.asarray(res.T_target_source)
    overlap = float(res.num_inliers) / max(src.size(), 1)
    err = _yaw(T[:3, :3])
    moved = float(np.linalg.norm(T[:2, 3]))
    fix = ScanFix("applied", ref.sample, err, overlap=overlap, translation=moved)
    allowed = heading_allowance(prior, ref.sample)
    reason = ""
    if not res.converged:
        reason = "the registration did not converge"
    elif overlap < MIN_OVERLAP:
        reason = f"the scans overlap by {100 * overlap:.0f} % (under {100 * MIN_OVERLAP:.0f} %)"
    elif abs(err) > allowed:
        reason = (
            f"the scans say the heading drifted {math.degrees(err):+.2f}°, more than the "
            f"odometry allows ({math.degrees(allowed):.2f}°)"
        )
    if reason:
        return ScanFix("kept_odometry", ref.sample, 0.0, reason, overlap, moved)
    return fix


def corrected_odometry(
    session: TeachSession, noise: OdometryNoise | None = None
) -> tuple[HeadingDrift, ScanFix | BaseScanFix]:
    """The session's odometry with its heading corrected — by the base laser's scans during
    teaching when the session has them and they match (:mod:`imfurn.model.base_odometry`),
    else by the second scan when there is one and it agrees — the heading variance left at
    each sample, and the fix itself."""
    if session.base_scans is not None and session.base_scan_ranges is not None:
        drift, base_fix = base_scan_odometry(session, noise)
        if base_fix.applied or session.scan_after is None:
            return drift, base_fix
    robot = session.manipulator()
    odo = session.odometry()
    kw = {"holonomic": robot.drive.holonomic, "footprint_radius": robot.footprint_radius}
    prior = correct_heading(odo, noise=noise, **kw)
    fix = register_scans(session, prior)
    if not fix.applied:
        return prior, fix
    return correct_heading(odo, noise=noise, fix=(fix.sample, fix.error, FIX_VARIANCE), **kw), fix
