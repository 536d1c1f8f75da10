"""Clearances of the robot in the planning world: the platform's disc and the arm's link
origins against the map's obstacles and the board's footprints.

In: base positions or configurations (world), a :class:`~imfurn.planning.maps.Map2D` and
board footprints ``(4, 2)`` or ``(N, 4, 2)`` (world xy).  Out: distances in metres, negative
when overlapping.
"""

from __future__ import annotations

import math

import numpy as np

from imfurn._types import Config, FloatArray, Points2
from imfurn.geometry import convex_signed_distance
from imfurn.planning.maps import Map2D
from imfurn.robot import MobileManipulator

__all__ = [
    "Footprints",
    "arm_clearance",
    "platform_clearance",
    "point_clearance",
    "segment_clearance",
]


class Footprints:
    """Convex footprints ``(L, 4, 2)`` (world xy) with their edges precomputed for the
    loop's point queries (:meth:`nearest`; the same distance as
    :func:`~imfurn.geometry.convex_signed_distance`)."""

    def __init__(self, quads: FloatArray) -> None:
        self.A = np.asarray(quads, dtype=np.float64)
        self.AB = np.roll(self.A, -1, axis=1) - self.A
        self.iab2 = 1.0 / np.maximum(np.einsum("lki,lki->lk", self.AB, self.AB), 1e-18)

    def slice(self, lo: int, hi: int) -> Footprints:
        """The footprints ``lo:hi`` (views, no copy)."""
        out = Footprints.__new__(Footprints)
        out.A, out.AB, out.iab2 = self.A[lo:hi], self.AB[lo:hi], self.iab2[lo:hi]
        return out

    def nearest(self, p: FloatArray) -> tuple[float, FloatArray]:
        """Signed distance (negative inside) of the point ``p`` (2,) to the nearest
        footprint and its gradient (2,)."""
        A, AB = self.A, self.AB
        AP = p - A
        t = (AP[..., 0] * AB[..., 0] + AP[..., 1] * AB[..., 1]) * self.iab2
        t = np.minimum(np.maximum(t, 0.0), 1.0)  # np.clip costs more on small arrays
        E = AP - t[..., None] * AB
        d2 = E[..., 0] ** 2 + E[..., 1] ** 2
        cross = AB[..., 0] * AP[..., 1] - AB[..., 1] * AP[..., 0]
        inside = np.all(cross > 0, axis=1) | np.all(cross < 0, axis=1)
        k = np.argmin(d2, axis=1)
        rows = np.arange(len(k))
        d = np.sqrt(d2[rows, k])
        sd = np.where(inside, -d, d)
        i = int(np.argmin(sd))
        e = E[i, k[i]]
        g = e / max(float(d[i]), 1e-12)
        return float(sd[i]), (-g if inside[i] else g)


def point_clearance(
    obstacles: Map2D, P: Points2, quad: FloatArray, radius: float = 0.0
) -> FloatArray:
    """Clearance ``(N,)`` of discs of ``radius`` at the points ``P`` ``(N, 2)`` (world xy) to
    ``obstacles`` and the one board footprint ``quad`` ``(4, 2)``."""
    sd = np.minimum(
        obstacles.signed_distance(P),
        convex_signed_distance(P, np.broadcast_to(quad, (len(P), 4, 2)))[0],
    )
    return sd - radius


def platform_clearance(
    robot: MobileManipulator, obstacles: Map2D, q: FloatArray, quads: FloatArray
) -> FloatArray:
    """Platform clearance (m) of poses ``q`` ``(N, nq)`` to ``obstacles`` and, per pose, the
    board footprint ``quads`` ``(N, 4, 2)`` (world)."""
    P = np.atleast_2d(q)[:, :2]
    sd = obstacles.signed_distance(P)
    sb, _ = convex_signed_distance(P, quads)
    return np.minimum(sd, sb) - robot.footprint_radius


def segment_clearance(
    robot: MobileManipulator, qa: Config, qb: Config, obstacles: Map2D, quad: FloatArray
) -> float:
    """Smallest platform clearance (m) on the straight drive from ``qa``'s base to ``qb``'s
    (samples 2 cm apart) to ``obstacles`` and the board footprint ``quad``."""
    d = float(np.linalg.norm(qb[:2] - qa[:2]))
    seg = np.linspace(qa[:2], qb[:2], max(2, int(d / 0.02) + 2))
    return float(np.min(point_clearance(obstacles, seg, quad))) - robot.footprint_radius


def arm_clearance(
    robot: MobileManipulator, Q: FloatArray, obstacles: Map2D, quad: FloatArray, z_min: float
) -> float:
    """Smallest horizontal distance (m) of the robot's link origins above ``z_min`` to the
    obstacles and the board footprint ``quad`` over the poses ``Q`` (N, nq) -- a coarse check
    of the arm sweeping into furniture (the base is checked by its footprint disc; the
    execution check uses the links' real shapes)."""
    best = math.inf
    for q in Q:
        P = np.array([T[:3, 3] for T in robot.link_poses(q).values()])
        P = P[P[:, 2] > z_min][:, :2]
        if not len(P):
            continue
        best = min(best, float(point_clearance(obstacles, P, quad).min()))
    return best
