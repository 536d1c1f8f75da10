"""Joint-space and base motions the approach and the store streams are made of.

In: configurations ``q`` (world base pose, arm angles) and base paths (world xy).  Out:
lists of configurations in small steps (the last one the goal).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from imfurn._types import Config, FloatArray, Points2
from imfurn.geometry import wrap_angle
from imfurn.robot import Base

__all__ = ["UNFOLD_ORDERS", "chain", "drive", "interp", "unfold"]

#: the ways :func:`unfold` moves an arm: all joints together, from the shoulder out, from the
#: hand in
UNFOLD_ORDERS = ("together", "proximal", "distal")


def interp(qa: FloatArray, qb: FloatArray, step: float) -> list[FloatArray]:
    """Joint-space interpolation from ``qa`` to ``qb`` with steps of at most ``step``."""
    d = float(np.max(np.abs(qb - qa))) if len(qa) else 0.0
    n = max(1, int(math.ceil(d / step)))
    return [qa + (qb - qa) * (i / n) for i in range(n + 1)]


def chain(start: FloatArray, waypoints: Sequence[FloatArray], step: float) -> list[FloatArray]:
    """Joint-space interpolation from ``start`` through each of ``waypoints`` in turn, steps of
    at most ``step``; ``start`` itself is not included."""
    out = [start]
    for qw in waypoints:
        out += interp(out[-1], qw, step)[1:]
    return out[1:]


def unfold(qa: FloatArray, qb: FloatArray, step: float, order: str) -> list[FloatArray]:
    """Arm motion from ``qa`` to ``qb`` (same base) in steps of at most ``step``: all joints
    together (``"together"``, :func:`interp`), or one arm joint after the other from the
    shoulder out (``"proximal"``) or from the hand in (``"distal"``) -- other sweeps of the
    links past the furniture when the straight one in joint space meets it."""
    if order == "together":
        return interp(qa, qb, step)
    joints = range(3, len(qa)) if order == "proximal" else range(len(qa) - 1, 2, -1)
    out = [qa.copy()]
    for j in joints:
        if abs(qb[j] - out[-1][j]) < 1e-12:
            continue
        q_next = out[-1].copy()
        q_next[j] = qb[j]
        out += interp(out[-1], q_next, step)[1:]
    return out


def drive(base: Base, q0: Config, path: Points2, heading: float) -> list[Config]:
    """Base poses along ``path`` (world xy): a nonholonomic base turns on the spot towards
    each segment and drives straight, then turns to ``heading``; a holonomic one moves and
    turns together.
    The arm keeps ``q0``'s angles.  Steps of at most 5 cm / 0.1 rad."""
    out = [q0.copy()]
    q = q0.copy()

    def add_turn(target: float) -> None:
        nonlocal q
        dphi = wrap_angle(target - q[2])
        n = max(1, int(math.ceil(abs(dphi) / 0.1)))
        for i in range(1, n + 1):
            qn = q.copy()
            qn[2] = q[2] + dphi * i / n
            out.append(qn)
        q = out[-1].copy()

    for a, b in zip(path[:-1], path[1:], strict=True):
        seg = b - a
        L = float(np.linalg.norm(seg))
        if L < 1e-6:
            continue
        if not base.holonomic:
            add_turn(math.atan2(seg[1], seg[0]))
        n = max(1, int(math.ceil(L / 0.05)))
        start = q.copy()
        for i in range(1, n + 1):
            qn = start.copy()
            qn[:2] = a + seg * (i / n)
            if base.holonomic:
                qn[2] = start[2] + wrap_angle(heading - start[2]) * (i / n) / max(1, len(path) - 1)
            out.append(qn)
        q = out[-1].copy()
    add_turn(heading)
    return out
