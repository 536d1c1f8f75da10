"""Two line families -> the table of their corners (corner closure, paper section III-C).

In: the horizontal and the vertical :class:`~.families.LineFamily` of an image.  Out: a
:class:`CornerTable` ``(nh, nv)``: where every horizontal line meets every vertical one, whether
that point is a valid top-left, top-right, bottom-right or bottom-left corner (both segments
reach it within a gap tolerance, or one does and the other is occluded, and each runs on from it
the way that corner needs), and how far each segment stops short of it.  Frame: the working
image's pixels, x right, y down.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imfurn._types import BoolArray, FloatArray
from imfurn.perception.families import LineFamily

__all__ = [
    "GAP_ABS",
    "GAP_CLOSE",
    "GAP_OCCLUDED",
    "CornerTable",
    "corner_table",
    "cross2",
    "occluded_gap",
]

GAP_ABS = 4.0  # px: a segment may stop this far short of its corner ...
GAP_CLOSE = 0.25  # ... plus this fraction of its length
GAP_OCCLUDED = 1.0  # ... or this fraction when the other segment at the corner reaches it


def occluded_gap(length: FloatArray) -> FloatArray:
    """How far short of a corner segments of ``length`` may stop when the other side reaches it
    (an occluded corner): sides never reach further than this beyond their segments."""
    return GAP_ABS + GAP_OCCLUDED * length


def cross2(a: FloatArray, b: FloatArray) -> FloatArray:
    """z component of the cross product of 2D vectors (along the last axis)."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


@dataclass(frozen=True)
class CornerTable:
    """Corners of every horizontal ``h`` with every vertical ``v`` line, ``(nh, nv)`` arrays.

    ``th``, ``tv``: the corner's parameter on the horizontal and on the vertical line;
    ``X`` ``(nh, nv, 2)`` its position; ``TL``, ``TR``, ``BR``, ``BL`` whether it is a valid
    corner of that type; ``gh_l``, ``gh_r``, ``gv_t``, ``gv_b`` the gap between the corner and
    the horizontal segment's left or right end, the vertical one's top or bottom end (0 when the
    segment passes through it).
    """

    th: FloatArray
    tv: FloatArray
    X: FloatArray
    TL: BoolArray
    TR: BoolArray
    BR: BoolArray
    BL: BoolArray
    gh_l: FloatArray
    gh_r: FloatArray
    gv_t: FloatArray
    gv_b: FloatArray


def corner_table(
    H: LineFamily, V: LineFamily, shape: tuple[int, int], min_len: float
) -> CornerTable:
    """The :class:`CornerTable` of families ``H`` and ``V`` in an image of ``shape`` ``(h, w)``;
    ``min_len``: the shortest segment used as a side (each must run on half of it from a corner).
    """
    h, w = shape
    size = float(max(h, w))
    len_h, len_v = 2.0 * H.hl, 2.0 * V.hl
    # corners lie within a gap tolerance of their segments' ends, so sides never reach further
    gap_h = GAP_ABS + GAP_CLOSE * len_h
    gap_v = GAP_ABS + GAP_CLOSE * len_v
    weak_h = occluded_gap(len_h)
    weak_v = occluded_gap(len_v)
    sin = cross2(H.u[:, None, :], V.u[None, :, :])  # (nh, nv); > 0 for near-orthogonal pairs
    dc = V.c[None, :, :] - H.c[:, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        th = cross2(dc, V.u[None, :, :]) / sin  # parameter of the corner on the horizontal line
        tv = cross2(dc, H.u[:, None, :]) / sin  # ... on the vertical line
    good = (sin >= 0.5) & np.isfinite(th) & np.isfinite(tv)
    th = np.where(good, th, 0.0)
    tv = np.where(good, tv, 0.0)
    X = H.c[:, None, :] + th[..., None] * H.u[:, None, :]  # (nh, nv, 2) corner positions
    margin = 0.02 * size
    good &= (X[..., 0] >= -margin) & (X[..., 0] <= w - 1 + margin)
    good &= (X[..., 1] >= -margin) & (X[..., 1] <= h - 1 + margin)
    # corner closure: both segments reach the corner within a gap tolerance, or (an occluded
    # corner) one of them does and the other stops short by up to its own length
    hlh, hlv = H.hl[:, None], V.hl[None, :]
    close_h = np.abs(th) <= hlh + gap_h[:, None]
    close_v = np.abs(tv) <= hlv + gap_v[None, :]
    near_h = np.abs(th) <= hlh + weak_h[:, None]
    near_v = np.abs(tv) <= hlv + weak_v[None, :]
    good &= (close_h & near_v) | (near_h & close_v)
    ext = 0.5 * min_len  # the segment must extend this far from the corner on the quad's side
    h_right = hlh - th >= ext  # horizontal runs on to the right of the corner
    h_left = th + hlh >= ext
    v_down = hlv - tv >= ext
    v_up = tv + hlv >= ext
    return CornerTable(
        th=th,
        tv=tv,
        X=X,
        TL=good & h_right & v_down,
        TR=good & h_left & v_down,
        BR=good & h_left & v_up,
        BL=good & h_right & v_up,
        gh_l=np.maximum(0.0, -hlh - th),  # corner beyond the left end of the horizontal
        gh_r=np.maximum(0.0, th - hlh),
        gv_t=np.maximum(0.0, -hlv - tv),
        gv_b=np.maximum(0.0, tv - hlv),
    )
