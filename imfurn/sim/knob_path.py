"""Where the hand holds a simulated furniture's handle, and the path that point follows.

In: a :class:`~imfurn.sim.furniture.Furniture` and the held point in its board frame B.  Out:
the handle's grasp line in B, and the joint coordinate ``s`` whose held point (world frame)
lies nearest a given hand position -- how the execution check moves the furniture with the hand.
"""

from __future__ import annotations

import math

import numpy as np

from imfurn._types import FloatArray, Vec3
from imfurn.sim.furniture import Furniture

__all__ = ["KnobPath", "handle_axis", "segment_closest"]


def segment_closest(p: Vec3, c: Vec3, u: Vec3, half: float) -> Vec3:
    """Closest point to ``p`` on the segment ``c +- half u``."""
    t = float(np.clip((p - c) @ u, -half, half))
    return c + t * u


def handle_axis(furniture: Furniture) -> tuple[Vec3, Vec3, float]:
    """The handle's grasp line in the board frame B: centre, unit direction, half length
    (0 for a knob)."""
    spec = furniture.spec
    c = furniture.handle_point_board
    hy, hz = spec.handle_half_extent
    if hy >= hz:
        return c, np.array([0.0, 1.0, 0.0]), float(hy - spec.handle_diameter / 2)
    return c, np.array([0.0, 0.0, 1.0]), float(hz - spec.handle_diameter / 2)


class KnobPath:
    """The path (world frame) of the point of the handle the hand holds (``g_board``, in B)
    over the furniture's joint range: a dense table plus golden-section refinement."""

    def __init__(self, furniture: Furniture, g_board: Vec3, n: int = 400) -> None:
        self.furniture = furniture
        self.g = np.append(g_board, 1.0)
        lo, hi = furniture.joint_range
        self.s: FloatArray = np.linspace(lo, hi, n)
        self.pts: FloatArray = np.array([self.point(float(v)) for v in self.s])

    def point(self, s: float) -> Vec3:
        """The held point at joint coordinate ``s`` (world frame)."""
        return (self.furniture.board_pose_world(s) @ self.g)[:3]

    def project(self, p: Vec3) -> tuple[float, float]:
        """Joint coordinate whose knob point is nearest to ``p`` and that distance (m)."""
        d = np.linalg.norm(self.pts - p, axis=1)
        i = int(np.argmin(d))
        a = self.s[max(0, i - 1)]
        b = self.s[min(len(self.s) - 1, i + 1)]
        gr = 0.5 * (math.sqrt(5) - 1)

        def f(v: float) -> float:
            return float(np.linalg.norm(self.point(v) - p))

        c, e = b - gr * (b - a), a + gr * (b - a)
        fc, fe = f(c), f(e)
        for _ in range(30):
            if fc < fe:
                b, e, fe = e, c, fc
                c = b - gr * (b - a)
                fc = f(c)
            else:
                a, c, fc = c, e, fe
                e = a + gr * (b - a)
                fe = f(e)
        s = 0.5 * (a + b)
        return float(s), f(s)
