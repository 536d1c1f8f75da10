"""Segments + oriented edges -> scored quadrangle candidates (the core of :mod:`.quadrangles`).

In: merged segments ``(K, 4)``, longest first, and the ``(N_BINS, h, w)`` edge maps of
:func:`.edges.oriented_edges`, both in the working image.  Out: corners ``(N, 4, 2)`` (top-left,
top-right, bottom-right, bottom-left), scores ``(N,)`` best first and side supports ``(N, 4)``
(top, right, bottom, left); working image pixels, x right, y down.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imfurn._types import FloatArray
from imfurn.perception.corners import CornerTable, corner_table, cross2, occluded_gap
from imfurn.perception.edges import EDGE_TOL, N_BINS
from imfurn.perception.families import (
    FRAME_SHARE,
    MIN_SUPPORT,
    LineFamily,
    side_triples,
    top_k,
)
from imfurn.perception.quad_score import quad_scores

__all__ = ["NMS_TOL", "find_quadrangles", "with_border"]

_MAX_PER_FAMILY = 160  # longest segments kept per family (bounds the O(n^3) triple tables)
_MAX_QUADS = 12_000  # bound on joined quadrangles scored
_BORDER_PENALTY = 0.5  # score cost of each side on the image border (no edge evidence of its own)
#: near-duplicates: all four corners within this fraction of the diagonal of a better candidate
NMS_TOL = 0.08

Triples = tuple[np.ndarray, np.ndarray, np.ndarray, FloatArray, FloatArray]
Found = tuple[FloatArray, FloatArray, FloatArray]


@dataclass(frozen=True)
class Quads:
    """Quadrangle candidates as line indices: top ``qh1`` and bottom ``qh2`` (horizontal
    family), left ``qv1`` and right ``qv2`` (vertical family), with the edge support ``sup``
    and significance ``sig`` ``(N, 4)`` of the top, right, bottom and left side."""

    qh1: np.ndarray
    qh2: np.ndarray
    qv1: np.ndarray
    qv2: np.ndarray
    sup: FloatArray
    sig: FloatArray

    def __len__(self) -> int:
        return len(self.qh1)

    def take(self, idx: np.ndarray) -> Quads:
        """The candidates ``idx``."""
        return Quads(
            self.qh1[idx], self.qh2[idx], self.qv1[idx], self.qv2[idx], self.sup[idx], self.sig[idx]
        )

    def corners(self, table: CornerTable) -> FloatArray:
        """``(N, 4, 2)`` corner positions TL, TR, BR, BL."""
        X, qh1, qh2, qv1, qv2 = table.X, self.qh1, self.qh2, self.qv1, self.qv2
        return np.stack([X[qh1, qv1], X[qh1, qv2], X[qh2, qv2], X[qh2, qv1]], axis=1)


def _empty() -> Found:
    return np.zeros((0, 4, 2)), np.zeros(0), np.zeros((0, 4))


def find_quadrangles(
    segs: FloatArray,
    edges: np.ndarray,
    max_candidates: int,
    *,
    border: bool = False,
    nms_tol: float = NMS_TOL,
) -> Found:
    """Quadrangles of the working image, best first: corners ``(N, 4, 2)``, scores, supports.

    Families of near-horizontal and near-vertical lines, their corner table, top and bottom
    sides joined on their two verticals, left and right sides checked, plausible perspective
    rectangles scored (:func:`.quad_score.quad_scores`) and near-duplicates suppressed.
    ``border``: the image's four borders count as lines with full edge support, so that a front
    cut by the border (a side on the border) is a candidate too.  ``nms_tol``: see :func:`_nms`.
    """
    _, h, w = edges.shape
    size = float(max(h, w))
    min_len = max(8.0, 0.02 * size)  # shortest segment used as a side
    min_side = max(8.0, 0.025 * size)  # shortest side of a quadrangle
    if border:
        segs, edges = with_border(segs, edges)
    families = _families(segs, edges, min_len, 2 if border else 0)
    if families is None:
        return _empty()
    H, V = families
    table = corner_table(H, V, (h, w), min_len)
    top = side_triples(table.TL, table.TR, table.th, H, min_side)
    bot = side_triples(table.BL, table.BR, table.th, H, min_side)
    if top is None or bot is None:
        return _empty()
    quads = _joined(top, bot, table, V, min_side, H.frame)
    if quads is None:
        return _empty()
    plausible = _plausible(quads, table, (h, w), min_side)
    if plausible is None:
        return _empty()
    quads, corners, el = plausible
    score = quad_scores(quads, table, H, V, el, min_side)
    on_border = None
    if border:  # the frame's lines are the first two of each family (see with_border)
        on_border = sum(
            (q < 2).astype(np.intp) for q in (quads.qh1, quads.qh2, quads.qv1, quads.qv2)
        )
        score = score - _BORDER_PENALTY * on_border
    keep = _nms(corners, score, max_candidates, nms_tol, on_border)
    return corners[keep], score[keep], quads.sup[keep]


def with_border(segs: FloatArray, edges: np.ndarray) -> tuple[FloatArray, np.ndarray]:
    """The segments with the four image borders prepended (so that the top and bottom border
    are the first two lines of the horizontal family, the left and right of the vertical one,
    see :func:`_families`) and a copy of the edge maps in which the border rows and columns are
    edges of the border's direction.  Working frame."""
    _, h, w = edges.shape
    x1, y1 = w - 1.0, h - 1.0
    frame = np.array([[0, 0, x1, 0], [0, y1, x1, y1], [0, 0, 0, y1], [x1, 0, x1, y1]], float)
    maps = edges.copy()
    r = EDGE_TOL + 1
    for b in range(N_BINS):
        d = min(b, N_BINS - b)  # bins away from horizontal (bin 0)
        if d <= 1:  # horizontal edges: the top and bottom rows
            maps[b, :r, :] = 1
            maps[b, h - r :, :] = 1
        if abs(b - N_BINS // 2) <= 1:  # vertical edges: the left and right columns
            maps[b, :, :r] = 1
            maps[b, :, w - r :] = 1
    return np.concatenate([frame, segs.reshape(-1, 4)]), maps


def _families(
    segs: FloatArray, edges: np.ndarray, min_len: float, frame: int = 0
) -> tuple[LineFamily, LineFamily] | None:
    """The horizontal (within 50 deg, oriented to the right) and vertical (within 50 deg,
    oriented down) families of the segments at least ``min_len`` long; a segment may be in
    both.  ``frame``: the first lines of each family that are image borders.  None when either
    has fewer than two lines."""
    if len(segs) == 0:
        return None
    length = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
    segs = segs[length >= min_len]
    length = length[length >= min_len]
    if len(segs) < 2:
        return None
    ang = np.degrees(np.arctan2(segs[:, 3] - segs[:, 1], segs[:, 2] - segs[:, 0])) % 180.0
    dev_h = np.minimum(ang, 180.0 - ang)  # deviation from horizontal
    is_h = np.flatnonzero(dev_h <= 50.0)[:_MAX_PER_FAMILY]  # segs are sorted longest first
    is_v = np.flatnonzero(np.abs(ang - 90.0) <= 50.0)[:_MAX_PER_FAMILY]
    if len(is_h) < 2 or len(is_v) < 2:
        return None
    return (
        LineFamily(segs[is_h], edges, "h", occluded_gap(length[is_h]) + 1.0, frame),
        LineFamily(segs[is_v], edges, "v", occluded_gap(length[is_v]) + 1.0, frame),
    )


def _join(
    top: Triples, bot: Triples, th: FloatArray, frame: int = 0
) -> tuple[np.ndarray, np.ndarray] | None:
    """Pairs ``(it, ib)`` of top and bottom triples on the same two vertical lines (at most
    :data:`_MAX_QUADS`, those whose weaker horizontal side is most significant per pixel; ``th``
    the corner table's parameters on the horizontal lines; pairs with a side on the first
    ``frame`` lines, the image borders, have a budget of their own, see :func:`.families.top_k`)."""
    h1, v1a, v2a, _, g_top = top
    h2, v1b, v2b, _, g_bot = bot
    nv = th.shape[1]
    # significance per pixel of side: a small front's pair is not crowded out by long lines
    g_top = g_top / np.maximum(th[h1, v2a] - th[h1, v1a], 1.0)
    g_bot = g_bot / np.maximum(th[h2, v2b] - th[h2, v1b], 1.0)
    key_t = v1a * nv + v2a
    key_b = v1b * nv + v2b
    ob = np.argsort(key_b, kind="stable")
    key_b_sorted = key_b[ob]
    lo = np.searchsorted(key_b_sorted, key_t, side="left")
    hi = np.searchsorted(key_b_sorted, key_t, side="right")
    cnt = hi - lo
    if cnt.sum() == 0:
        return None
    it = np.repeat(np.arange(len(key_t)), cnt)
    first = np.repeat(lo, cnt)
    within = np.arange(len(it)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    ib = ob[first + within]
    if len(it) > _MAX_QUADS:
        pre = np.minimum(g_top[it], g_bot[ib])
        sel = top_k(pre, (h1[it] < frame) | (h2[ib] < frame), _MAX_QUADS)
        it, ib = it[sel], ib[sel]
    return it, ib


def _joined(
    top: Triples, bot: Triples, table: CornerTable, V: LineFamily, min_side: float, frame: int
) -> Quads | None:
    """Top and bottom sides joined into quadrangles whose left and right sides are supported
    too (every side at least :data:`~.families.MIN_SUPPORT`)."""
    pairs = _join(top, bot, table.th, frame)
    if pairs is None:
        return None
    it, ib = pairs
    h1, v1a, v2a, s_top, g_top = top
    h2, _, _, s_bot, g_bot = bot
    qh1, qh2 = h1[it], h2[ib]
    qv1, qv2 = v1a[it], v2a[it]
    keep = qh1 != qh2
    qh1, qh2, qv1, qv2, it, ib = qh1[keep], qh2[keep], qv1[keep], qv2[keep], it[keep], ib[keep]
    if len(qh1) == 0:
        return None
    tv = table.tv
    ta_l, tb_l = tv[qh1, qv1], tv[qh2, qv1]
    ta_r, tb_r = tv[qh1, qv2], tv[qh2, qv2]
    ok = (tb_l - ta_l >= min_side) & (tb_r - ta_r >= min_side)
    s_left, g_left = V.measure(qv1, ta_l, np.maximum(tb_l, ta_l + 1.0))
    s_right, g_right = V.measure(qv2, ta_r, np.maximum(tb_r, ta_r + 1.0))
    sup = np.stack([s_top[it], s_right, s_bot[ib], s_left], axis=1)
    sig = np.stack([g_top[it], g_right, g_bot[ib], g_left], axis=1)
    ok &= sup.min(axis=1) >= MIN_SUPPORT
    idx = np.flatnonzero(ok)
    if len(idx) == 0:
        return None
    return Quads(qh1, qh2, qv1, qv2, sup, sig).take(idx)


def _plausible(
    quads: Quads, table: CornerTable, shape: tuple[int, int], min_side: float
) -> tuple[Quads, FloatArray, FloatArray] | None:
    """The candidates that are convex, clockwise on screen and a plausible perspective of a
    rectangle, with their corners ``(N, 4, 2)`` and side lengths ``(N, 4)``."""
    h, w = shape
    corners = quads.corners(table)
    e = np.roll(corners, -1, axis=1) - corners  # edges TL->TR, TR->BR, BR->BL, BL->TL
    el = np.hypot(e[..., 0], e[..., 1])
    turn = cross2(e, np.roll(e, -1, axis=1)) / np.maximum(el * np.roll(el, -1, axis=1), 1e-9)
    ok = (turn > 0.34).all(axis=1) & (el.min(axis=1) >= min_side)  # corner angles 20..160 deg
    # opposite sides roughly parallel (perspective convergence below ~40 deg)
    par_tb = -cross2(e[:, 0], e[:, 2]) / np.maximum(el[:, 0] * el[:, 2], 1e-9)
    par_lr = -cross2(e[:, 1], e[:, 3]) / np.maximum(el[:, 1] * el[:, 3], 1e-9)
    ok &= (np.abs(par_tb) < 0.64) & (np.abs(par_lr) < 0.64)
    area = 0.5 * np.abs(cross2(corners, np.roll(corners, -1, axis=1)).sum(axis=1))
    ok &= area >= 4.0 * min_side * min_side
    ok &= area <= 0.98 * w * h
    idx = np.flatnonzero(ok)
    if len(idx) == 0:
        return None
    return quads.take(idx), corners[idx], el[idx]


def _nms(
    corners: np.ndarray,
    score: np.ndarray,
    max_keep: int,
    nms_tol: float = NMS_TOL,
    on_border: np.ndarray | None = None,
) -> np.ndarray:
    """Greedy suppression: a candidate is dropped when all four of its corners lie within
    ``max(2 px, nms_tol * its diagonal)`` of a better kept one (with no more sides on the image
    border, ``on_border`` ``(N,)``: a front near the border is not replaced by its copy with a
    side on the border; at most ``FRAME_SHARE * max_keep`` of those are kept).  Returns kept
    indices, best first."""
    n = len(corners)
    if n == 0 or max_keep <= 0:
        return np.zeros(0, np.intp)
    order = np.argsort(-score, kind="stable")
    flat = corners.reshape(n, 8)
    # duplicates have nearby top-left corners: find them through an x-sorted index
    by_x = np.argsort(flat[:, 0], kind="stable")
    xs = flat[by_x, 0]
    y0 = flat[by_x, 1]
    diag = np.maximum(
        np.hypot(flat[:, 4] - flat[:, 0], flat[:, 5] - flat[:, 1]),
        np.hypot(flat[:, 6] - flat[:, 2], flat[:, 7] - flat[:, 3]),
    )
    tol = np.maximum(2.0, nms_tol * diag)
    dead = np.zeros(n, bool)
    kept: list[int] = []
    n_border, max_border = 0, int(FRAME_SHARE * max_keep)
    for i in order.tolist():
        if dead[i]:
            continue
        if on_border is not None and on_border[i]:
            if n_border >= max_border:
                continue
            n_border += 1
        kept.append(i)
        if len(kept) >= max_keep:
            break
        q, t = flat[i], tol[i]
        lo, hi = np.searchsorted(xs, (q[0] - t, q[0] + t))
        sub = np.flatnonzero(np.abs(y0[lo:hi] - q[1]) <= t) + lo
        if len(sub) == 0:
            continue
        cand = by_x[sub]
        d = flat[cand] - q
        d2 = d[:, 0::2] ** 2 + d[:, 1::2] ** 2
        dup = (d2 <= t * t).all(axis=1)
        if on_border is not None:
            dup &= on_border[cand] >= on_border[i]
        dead[cand[dup]] = True
    return np.asarray(kept, dtype=np.intp)
