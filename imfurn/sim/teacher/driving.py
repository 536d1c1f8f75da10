"""How the teacher pushes the base from one pose to another.

In: start and goal base poses ``(x, y, phi)`` (``world`` frame) and the number of integration
steps.  Out: ``(n, 3)`` body-frame increments ``(forward, left, dphi)`` for
:meth:`~imfurn.sim.teacher.recorder.Recorder.move`.
"""

from __future__ import annotations

import math

import numpy as np

from imfurn._types import FloatArray
from imfurn.geometry import wrap_angle
from imfurn.robot import Base

__all__ = ["drive"]


def _bezier(start: FloatArray, goal: FloatArray, s: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Positions (len(s), 2) and headings along a cubic Bézier curve whose tangent is the
    heading at both ends (driven backwards when the goal lies behind)."""
    p0, p3 = start[:2], goal[:2]
    dphi_total = wrap_angle(goal[2] - start[2])
    h0 = np.array([math.cos(start[2]), math.sin(start[2])])
    h3 = np.array([math.cos(goal[2]), math.sin(goal[2])])
    L = float(np.linalg.norm(p3 - p0))
    sign = 1.0 if float(np.dot(p3 - p0, h0 + h3)) >= 0.0 else -1.0
    p1, p2 = p0 + sign * L / 3.0 * h0, p3 - sign * L / 3.0 * h3
    u = s[:, None]
    xy = (1 - u) ** 3 * p0 + 3 * (1 - u) ** 2 * u * p1 + 3 * (1 - u) * u**2 * p2 + u**3 * p3
    d = 3 * (1 - u) ** 2 * (p1 - p0) + 6 * (1 - u) * u * (p2 - p1) + 3 * u**2 * (p3 - p2)
    ph = np.arctan2(sign * d[:, 1], sign * d[:, 0])
    ph[0], ph[-1] = start[2], start[2] + dphi_total
    ph = start[2] + np.concatenate(([0.0], np.cumsum(wrap_angle(np.diff(ph)))))
    return xy, ph


def drive(start: FloatArray, goal: FloatArray, n: int, base: Base) -> FloatArray:
    """(n, 3) body-frame increments (forward, left, dphi) driving from ``start`` to ``goal``.

    A base that cannot move sideways follows a Bézier curve along its heading; one that can
    moves along a straight line with a blended heading.
    """
    s = (1.0 - np.cos(np.pi * np.linspace(0.0, 1.0, n + 1))) / 2.0  # smooth start and stop
    p0, p3 = start[:2], goal[:2]
    if base.holonomic or np.linalg.norm(p3 - p0) < 0.03:
        xy = p0[None] + s[:, None] * (p3 - p0)[None]
        ph = start[2] + s * wrap_angle(goal[2] - start[2])
    else:
        xy, ph = _bezier(start, goal, s)
    out = np.zeros((n, 3))
    for k in range(n):
        dxy = xy[k + 1] - xy[k]
        dp = float(ph[k + 1] - ph[k])
        m = ph[k] + 0.5 * dp
        c, sn = math.cos(m), math.sin(m)
        out[k] = (c * dxy[0] + sn * dxy[1], -sn * dxy[0] + c * dxy[1], dp)
    return out
