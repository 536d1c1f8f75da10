"""Quadrangle candidates -> their rank scores (paper section III-C, Fig. 10 I-II).

In: plausible candidates (:class:`~.quad_search.Quads`), their :class:`~.corners.CornerTable`,
line families and side lengths.  Out: ``(N,)`` scores, higher is better: mostly the weakest
side's significance per pixel of side (so that a small front ranks with a large one), plus the
edge evidence at the corners and the segments' closure, less a
penalty when a strong line splits the candidate.  Working image pixels.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from imfurn._types import BoolArray, FloatArray
from imfurn.perception.corners import CornerTable
from imfurn.perception.families import LineFamily, side_triples

if TYPE_CHECKING:  # pragma: no cover
    from imfurn.perception.quad_search import Quads

__all__ = ["quad_scores"]

_SPLIT_SUPPORT = 0.75  # a line this well supported across a quadrangle splits it ...
_SPLIT_PENALTY = 1.0  # ... and costs it this much score
_CORNER_FRACTION = 0.1  # the corner evidence looks at this fraction of each side ...
_CORNER_WEIGHT = 5.0  # ... and adds up to this much score


def quad_scores(
    quads: Quads,
    table: CornerTable,
    H: LineFamily,
    V: LineFamily,
    el: FloatArray,
    min_side: float,
) -> FloatArray:
    """Rank scores ``(N,)`` of ``quads`` (side lengths ``el`` ``(N, 4)``); a quadrangle crossed
    from side to side by a strong line is a union of faces and loses :data:`_SPLIT_PENALTY`."""
    closure = _closure(quads, table, el)
    corner_ev = _corner_evidence(quads, table, H, V, el)
    split = _crossed(quads, table, H, V, min_side)
    sig = quads.sig / np.maximum(el, 1.0)  # per pixel: the rank does not grow with the size
    return _score(sig, closure, corner_ev) - _SPLIT_PENALTY * split


def _closure(quads: Quads, table: CornerTable, el: FloatArray) -> FloatArray:
    """1 less how far the segments stop short of their corners, relative to the perimeter."""
    qh1, qh2, qv1, qv2 = quads.qh1, quads.qh2, quads.qv1, quads.qv2
    gh_l, gh_r, gv_t, gv_b = table.gh_l, table.gh_r, table.gv_t, table.gv_b
    g = np.stack(
        [
            gh_l[qh1, qv1] + gv_t[qh1, qv1],  # TL
            gh_r[qh1, qv2] + gv_t[qh1, qv2],  # TR
            gh_r[qh2, qv2] + gv_b[qh2, qv2],  # BR
            gh_l[qh2, qv1] + gv_b[qh2, qv1],  # BL
        ],
        axis=1,
    )
    return 1.0 - np.clip(g.sum(axis=1) / el.sum(axis=1), 0.0, 1.0)


def _score(sig: FloatArray, closure: FloatArray, corner_ev: FloatArray) -> FloatArray:
    """Rank score from the four sides' significances ``sig`` (N, 4), the segments' closure at
    the corners (N,) and the edge evidence at the corners (N,).

    The weakest side dominates (a quadrangle is only as good as its worst side); the mean, the
    corners and the closure refine.
    """
    return (
        np.log1p(sig.min(axis=1))
        + 0.25 * np.log1p(sig.mean(axis=1))
        + _CORNER_WEIGHT * corner_ev
        + 0.5 * closure
    )


def _corner_evidence(
    quads: Quads, table: CornerTable, H: LineFamily, V: LineFamily, el: FloatArray
) -> FloatArray:
    """Mean over the four corners of the weaker of the two sides' edge support next to the
    corner (the first :data:`_CORNER_FRACTION` of each side): 1 for four visible corners, lower
    where a side only crosses its neighbour's line far from any edge."""
    qh1, qh2, qv1, qv2 = quads.qh1, quads.qh2, quads.qv1, quads.qv2
    th, tv = table.th, table.tv
    # side lengths: el[:, 0] top, 1 right, 2 bottom, 3 left
    wt = np.maximum(_CORNER_FRACTION * el[:, 0], 4.0)
    wr = np.maximum(_CORNER_FRACTION * el[:, 1], 4.0)
    wb = np.maximum(_CORNER_FRACTION * el[:, 2], 4.0)
    wl = np.maximum(_CORNER_FRACTION * el[:, 3], 4.0)
    t_tl, t_tr = th[qh1, qv1], th[qh1, qv2]
    t_bl, t_br = th[qh2, qv1], th[qh2, qv2]
    s_lt, s_lb = tv[qh1, qv1], tv[qh2, qv1]
    s_rt, s_rb = tv[qh1, qv2], tv[qh2, qv2]
    sup_h = H.on.support
    sup_v = V.on.support
    tl = np.minimum(sup_h(qh1, t_tl, t_tl + wt), sup_v(qv1, s_lt, s_lt + wl))
    tr = np.minimum(sup_h(qh1, t_tr - wt, t_tr), sup_v(qv2, s_rt, s_rt + wr))
    br = np.minimum(sup_h(qh2, t_br - wb, t_br), sup_v(qv2, s_rb - wr, s_rb))
    bl = np.minimum(sup_h(qh2, t_bl, t_bl + wb), sup_v(qv1, s_lb - wl, s_lb))
    return 0.25 * (tl + tr + br + bl)


def _crossed(
    quads: Quads, table: CornerTable, H: LineFamily, V: LineFamily, min_side: float
) -> BoolArray:
    """Whether each quadrangle is crossed, between two opposite sides, by another strongly
    supported line that runs through both of those sides (a T-junction at each end)."""
    t = table
    # horizontal splitters h' between h1 and h2: v1 and v2 pass through h'
    by_h = _split_between(
        t.TL & t.BL, t.TR & t.BR, t.th, H, t.X, 1, (quads.qh1, quads.qh2),
        (quads.qv1, quads.qv2), min_side,
    )  # fmt: skip
    # vertical splitters v' between v1 and v2: h1 and h2 pass through v' (transposed tables)
    by_v = _split_between(
        (t.TL & t.TR).T, (t.BL & t.BR).T, t.tv.T, V, t.X.transpose(1, 0, 2), 0,
        (quads.qv1, quads.qv2), (quads.qh1, quads.qh2), min_side,
    )  # fmt: skip
    return by_h | by_v


def _split_between(
    A: BoolArray,
    B: BoolArray,
    t: FloatArray,
    family: LineFamily,
    X: FloatArray,
    axis: int,
    sides: tuple[np.ndarray, np.ndarray],
    through: tuple[np.ndarray, np.ndarray],
    min_side: float,
) -> BoolArray:
    """Whether a strong line of ``family`` (rows of the corner tables ``A``, ``B``, ``t`` and
    of the corner positions ``X``) lies between each quadrangle's two ``sides`` (rows) and runs
    through both of its sides ``through`` (columns); ``axis`` the coordinate across the rows."""
    n_cols = A.shape[1]
    (a1, a2), (b1, b2) = sides, through
    splitters = side_triples(A, B, t, family, min_side, strong=_SPLIT_SUPPORT)
    if splitters is None:
        return np.zeros(len(a1), bool)
    row, c1, c2 = splitters[0], splitters[1], splitters[2]
    return _between(
        c1 * n_cols + c2,
        0.5 * (X[row, c1, axis] + X[row, c2, axis]),
        b1 * n_cols + b2,
        0.5 * (X[a1, b1, axis] + X[a1, b2, axis]),
        0.5 * (X[a2, b1, axis] + X[a2, b2, axis]),
        min_side,
    )


def _between(
    key: np.ndarray,
    pos: np.ndarray,
    qkey: np.ndarray,
    qlo: np.ndarray,
    qhi: np.ndarray,
    margin: float,
) -> np.ndarray:
    """For each query, whether some item with the same key has ``qlo + margin < pos <
    qhi - margin``."""
    span = 4.0 * (np.abs(pos).max() + np.abs(qlo).max() + np.abs(qhi).max() + 1.0)
    v = np.sort(key * span + pos)
    a = np.searchsorted(v, qkey * span + qlo + margin, side="right")
    b = np.searchsorted(v, qkey * span + qhi - margin, side="left")
    return b > a
