"""Planar scan matching: one level 2D laser scan aligned to a reference scan of the same room.

In: the reference scan's points and the scan's points, both 2D in the teach frame (each
placed through the odometry at its own time), and the scan's laser position there.  Out:
:class:`PlanarMatch` — the rigid correction (a turn ``dphi`` about the laser's position, then
a shift ``shift``, teach frame) that takes the scan onto the reference, with its covariance
and how much of the scan found the reference.

The method is a point-to-line ICP in the plane: the reference's normals come from its
neighbouring beams, correspondences are nearest neighbours (scipy's KD-tree) within a
shrinking gate, weighted by a Cauchy kernel so that what is not in the reference (the board
that moved, the room behind it) drops out, and a weak prior on the shift (the odometry's own
position is good to millimetres) keeps the shift along a lone wall from wandering.  Three
degrees of freedom only: a 3D registration (``small_gicp``) of a single scan line has
degenerate point covariances (collinear neighbours), and the information matrix here is what
the odometry fusion needs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from imfurn._types import FloatArray

__all__ = ["PlanarMatch", "PlanarReference", "match_scan", "scan_points_2d"]

#: correspondence gates (m), one per round of iterations: the drift a teaching can gather,
#: then the sensor's noise
GATES = (0.10, 0.05, 0.03)
#: Cauchy kernel width (m): a few times the range noise of an indoor 2D laser
KERNEL = 0.02
#: the range noise (m) the residuals are weighed with
NOISE = 0.01
#: sd (m) of the prior on the shift (the odometry's position error over a teaching)
SHIFT_PRIOR = 0.02
#: neighbouring beams (each side) that give a reference point its line
NORMAL_SPAN = 3
#: farthest (m) two neighbouring returns may be for a normal (else an edge: no normal)
NORMAL_GAP = 0.05


def scan_points_2d(ranges: FloatArray, beam_angles: FloatArray) -> FloatArray:
    """(B, 2) points of one level scan in the laser frame (x forward, y left), NaN rows for
    no return."""
    r = np.asarray(ranges, dtype=np.float64)
    return np.column_stack((r * np.cos(beam_angles), r * np.sin(beam_angles)))


@dataclass(frozen=True, eq=False)
class PlanarReference:
    """The reference scan (teach frame, 2D): points with a line normal each and their tree."""

    points: FloatArray
    normals: FloatArray
    tree: cKDTree

    @classmethod
    def from_scan(cls, grid: FloatArray) -> PlanarReference:
        """From ``grid`` (B, 2) in beam order (NaN for no return): each point whose
        ``NORMAL_SPAN`` neighbours either side returned, each within ``NORMAL_GAP`` of the
        next and all on a line (rms under the kernel width), moved onto that line (a least
        squares fit: the sensor's noise averaged out of the reference), with its normal."""
        P = np.asarray(grid, dtype=np.float64)
        w = 2 * NORMAL_SPAN + 1
        if len(P) < w:
            return cls(np.zeros((0, 2)), np.zeros((0, 2)), cKDTree(np.zeros((1, 2))))
        win = np.lib.stride_tricks.sliding_window_view(P, w, axis=0)  # (B - w + 1, 2, w)
        gaps = np.linalg.norm(np.diff(P, axis=0), axis=1)
        with np.errstate(invalid="ignore"):
            gap_ok = np.lib.stride_tricks.sliding_window_view(gaps < NORMAL_GAP, w - 1).all(1)
        ok = np.isfinite(win).all(axis=(1, 2)) & gap_ok
        win = win[ok]
        mean = win.mean(axis=2)
        d = win - mean[:, :, None]
        cov = np.einsum("kiw,kjw->kij", d, d) / w
        vals, vecs = np.linalg.eigh(cov)  # ascending: the normal is the first vector
        normal = vecs[:, :, 0]
        straight = np.sqrt(np.maximum(vals[:, 0], 0.0)) < KERNEL
        centre = win[:, :, NORMAL_SPAN]
        on_line = centre - np.einsum("ki,ki->k", centre - mean, normal)[:, None] * normal
        pts, n = on_line[straight], normal[straight]
        if not len(pts):
            return cls(np.zeros((0, 2)), np.zeros((0, 2)), cKDTree(np.zeros((1, 2))))
        return cls(pts, n, cKDTree(pts))

    def __len__(self) -> int:
        return len(self.points)


@dataclass(frozen=True)
class PlanarMatch:
    """The correction of one scan: turn ``dphi`` (rad) about ``pivot`` then ``shift`` (m,
    teach frame); ``cov`` (3, 3) of ``(shift_x, shift_y, dphi)`` from the fit's information;
    ``matched``: share of the scan's points within the last gate; ``rms`` (m) of their
    point-to-line residuals; ``converged`` when the last step was below a micro-radian."""

    dphi: float
    shift: FloatArray
    pivot: FloatArray
    cov: FloatArray
    matched: float
    rms: float
    converged: bool

    def apply(self, points: FloatArray) -> FloatArray:
        """``points`` (M, 2) moved by the correction."""
        c, s = np.cos(self.dphi), np.sin(self.dphi)
        R = np.array([[c, -s], [s, c]])
        return (points - self.pivot) @ R.T + self.pivot + self.shift


def match_scan(
    ref: PlanarReference,
    points: FloatArray,
    pivot: FloatArray,
    *,
    iterations: int = 8,
    start: PlanarMatch | None = None,
) -> PlanarMatch:
    """Align ``points`` (M, 2, teach frame, finite) to ``ref``: up to ``iterations``
    Gauss-Newton steps per gate of :data:`GATES` (see the module docstring); ``pivot`` (2,) is
    the laser's position (the turn's centre).  ``start``: a neighbouring scan's match to start
    from (the drift changes little between two scans): only the last gate is then used."""
    S = np.asarray(points, dtype=np.float64)
    pivot = np.asarray(pivot, dtype=np.float64)
    x = np.zeros(3)  # shift x, shift y, dphi
    gates = GATES
    if start is not None:
        x = np.array([*start.shift, start.dphi])
        gates = GATES[-1:]
    prior = np.diag([1.0 / SHIFT_PRIOR**2, 1.0 / SHIFT_PRIOR**2, 0.0])
    step = np.inf
    H = np.eye(3)
    rms, matched = np.inf, 0.0
    for gate in gates:
        for _ in range(iterations):
            c, s = np.cos(x[2]), np.sin(x[2])
            rel = (S - pivot) @ np.array([[c, -s], [s, c]]).T
            moved = rel + pivot + x[:2]
            dist, idx = ref.tree.query(moved, distance_upper_bound=gate)
            use = np.isfinite(dist)
            if use.sum() < 10:
                return PlanarMatch(float(x[2]), x[:2].copy(), pivot, np.eye(3), 0.0, np.inf, False)
            n = ref.normals[idx[use]]
            r = np.einsum("ij,ij->i", n, moved[use] - ref.points[idx[use]])
            # d(moved)/d(dphi) = perp(rel) = (-rel_y, rel_x)
            turn = -n[:, 0] * rel[use, 1] + n[:, 1] * rel[use, 0]
            J = np.column_stack((n, turn))
            w = 1.0 / (1.0 + (r / KERNEL) ** 2)
            H = (J * w[:, None]).T @ J / NOISE**2
            g = (J * w[:, None]).T @ r / NOISE**2
            delta = -np.linalg.solve(H + prior, g + prior @ x)
            x = x + delta
            step = float(np.abs(delta[2]))
            rms = float(np.sqrt(np.sum(w * r**2) / max(np.sum(w), 1e-12)))
            matched = float(use.sum()) / len(S)
            if step < 1e-5 and np.abs(delta[:2]).max() < 1e-4:
                break
    # the information of the scan alone (no prior), kept invertible along a lone wall, for
    # the residuals' own spread
    cov = np.linalg.inv(H + np.diag([1.0, 1.0, 1e-3])) * (max(rms, 1e-3) / NOISE) ** 2
    return PlanarMatch(float(x[2]), x[:2].copy(), pivot, cov, matched, rms, bool(step < 2e-4))
