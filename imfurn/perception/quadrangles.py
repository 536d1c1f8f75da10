"""Line segments -> quadrangles: 2D contour candidates of a front board (paper III.C, Fig. 4/10).

A front board (a drawer or door front) seen by a camera is a quadrangle: a rectangle under
perspective.  Its four sides lie on image edges, two "horizontal-ish" and two "vertical-ish".

Method (all in a working copy whose longer side is at most 640 px, see :mod:`.segments`):

1. **Segments**: LSD + merging of collinear pieces; keep those at least ~2 % of the image size.
2. **Families**: segments within 50 deg of horizontal (oriented left to right) and within 50 deg of
   vertical (oriented downwards); a segment may be in both.
3. **Corners** (corner closure): for every horizontal/vertical pair the intersection of their lines
   is a top-left, top-right, bottom-right or bottom-left corner when each segment reaches it (ends
   within a gap tolerance of it, or passes through it: T-junctions are allowed) and extends from it
   in the direction that corner type needs (e.g. right and down for top-left).
4. **Quadrangles**: top (h1, v1, v2) and bottom (h2, v1, v2) triples whose corners are valid and
   whose side is supported are joined on (v1, v2); the left and right sides are checked the same
   way.
5. **Edge support**: the fraction of each side covered by Canny edge pixels whose orientation agrees
   with the side (+-1 px, +-22..34 deg), computed in O(1) per side from cumulative sums along each
   segment's line.
6. **Score** (mostly the weakest side's support, plus closure and size terms), **ranking** and
   **non-maximum suppression** of near-duplicates (all corners close).

Frame: corners are pixel coordinates of the input image, x right, y down, origin at the centre of
the top-left pixel; order top-left, top-right, bottom-right, bottom-left (clockwise on screen).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from imfurn.errors import ImfurnError, InputError
from imfurn.perception.segments import (
    CANNY_HIGH,
    CANNY_LOW,
    WORK_SIZE,
    EdgeMaps,
    line_profiles,
    segments_work,
    work_image,
)

__all__ = ["QuadrangleResult", "detect_quadrangles", "quad_iou", "quadrangles"]

_GAP_ABS = 4.0  # px: a segment may stop this far short of its corner ...
_GAP_CLOSE = 0.25  # ... plus this fraction of its length
_GAP_OCCLUDED = 1.0  # ... or this fraction when the other segment at the corner reaches it
_MAX_PER_FAMILY = 160  # longest segments kept per family (bounds the O(n^3) triple tables)
_BACKGROUND_OFFSET = 6.0  # px: the local background of a side is sampled this far to either side
_BACKGROUND_FLOOR = 0.03  # background edge density never taken below this
_SPLIT_SUPPORT = 0.75  # a line this well supported across a quadrangle splits it ...
_SPLIT_PENALTY = 1.0  # ... and costs it this much score
_CORNER_FRACTION = 0.1  # the corner evidence looks at this fraction of each side ...
_CORNER_WEIGHT = 5.0  # ... and adds up to this much score
_MIN_SUPPORT = 0.4  # every side of a candidate has at least this edge support
_MAX_TRIPLES = 6_000  # bound on top/bottom triples kept (most significant first)
_MAX_QUADS = 12_000  # bound on joined quadrangles scored


@dataclass(frozen=True)
class QuadrangleResult:
    """Quadrangle candidates of one image, best first (input pixel frame, see module doc).

    Attributes
    ----------
    corners
        ``(N, 4, 2)`` float64: top-left, top-right, bottom-right, bottom-left ``(x, y)``.
    scores
        ``(N,)`` in ``[0, 1]``, descending.
    support
        ``(N, 4)`` edge support of the top, right, bottom and left side, each in ``[0, 1]``.
    segments
        ``(K, 4)`` the merged line segments ``x1, y1, x2, y2`` the candidates were built from.
    edges
        The working image's oriented Canny edges (None when the image was blank or too small);
        ``scale`` maps input to working pixels (``p_work = (p + 0.5) * scale - 0.5``).
    """

    corners: np.ndarray
    scores: np.ndarray
    support: np.ndarray
    segments: np.ndarray = field(repr=False)
    edges: EdgeMaps | None = field(default=None, repr=False, compare=False)
    scale: float = 1.0

    def __len__(self) -> int:
        return len(self.corners)

    def as_list(self) -> list[np.ndarray]:
        """The candidates as a list of ``(4, 2)`` arrays (what :func:`quadrangles` returns)."""
        return [c.copy() for c in self.corners]


def _empty(
    segs: np.ndarray | None = None, edges: EdgeMaps | None = None, scale: float = 1.0
) -> QuadrangleResult:
    return QuadrangleResult(
        corners=np.zeros((0, 4, 2)),
        scores=np.zeros(0),
        support=np.zeros((0, 4)),
        segments=np.zeros((0, 4)) if segs is None else segs,
        edges=edges,
        scale=scale,
    )


def quadrangles(
    image: np.ndarray, *, max_candidates: int = 200, canny: tuple[float, float] | None = None
) -> list[np.ndarray]:
    """Quadrangles in an image that may be the contour of a drawer or door front, best first.

    Parameters
    ----------
    image
        ``(H, W)`` grey, ``(H, W, 3)`` BGR or ``(H, W, 4)`` BGRA array of any size; ``uint8`` or
        float with values in ``[0, 1]`` (``uint16`` and ``bool`` are accepted too).
    max_candidates
        At most this many candidates are returned.
    canny
        ``(low, high)`` Canny thresholds of the edge evidence (default
        ``(CANNY_LOW, CANNY_HIGH)``); lower values find fainter edges at the cost of more
        candidates and time.

    Returns
    -------
    list of np.ndarray
        Each ``(4, 2)`` float64, corners top-left, top-right, bottom-right, bottom-left as
        ``(x, y)`` pixel coordinates of ``image`` (x right, y down, origin at the centre of the
        top-left pixel).  Empty when nothing quadrangular is seen (blank image, no straight edges,
        image smaller than 8 px).

    Raises
    ------
    InputError
        ``image`` is not an image (wrong number of dimensions or channels, unsupported dtype,
        float values outside ``[0, 1]`` or NaN).
    """
    return detect_quadrangles(image, max_candidates=max_candidates, canny=canny).as_list()


def detect_quadrangles(
    image: np.ndarray,
    *,
    max_candidates: int = 200,
    work_size: int = WORK_SIZE,
    canny: tuple[float, float] | None = None,
) -> QuadrangleResult:
    """Like :func:`quadrangles` but also returns scores, side supports and the segments used."""
    if not isinstance(max_candidates, int | np.integer) or max_candidates < 0:
        raise InputError(f"max_candidates must be an int >= 0, got {max_candidates!r}")
    lo, hi = (CANNY_LOW, CANNY_HIGH) if canny is None else canny
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo <= hi):
        raise InputError(f"canny thresholds must be 0 < low <= high, got {canny!r}", field="canny")
    wi = work_image(image, work_size=work_size)
    if wi is None or max_candidates == 0:
        return _empty()
    try:
        segs, edges = segments_work(wi, canny=(float(lo), float(hi)))
    except cv2.error as exc:  # pragma: no cover - inputs are validated before
        raise ImfurnError(f"segment or edge detection failed: {exc}") from exc
    corners, scores, support = _find(segs, edges.maps, max_candidates)
    segs_in = wi.to_input(segs) if len(segs) else np.zeros((0, 4))
    if len(corners) == 0:
        return _empty(segs_in, edges, wi.scale)
    return QuadrangleResult(
        corners=wi.to_input(corners),
        scores=scores,
        support=support,
        segments=segs_in,
        edges=edges,
        scale=wi.scale,
    )


# ----------------------------------------------------------------------------- quadrangles


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _find(
    segs: np.ndarray, edges: np.ndarray, max_candidates: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Core search in the working frame; returns corners ``(N, 4, 2)``, scores, supports."""
    _, h, w = edges.shape
    size = float(max(h, w))
    empty = (np.zeros((0, 4, 2)), np.zeros(0), np.zeros((0, 4)))
    if len(segs) == 0:
        return empty
    length = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
    min_len = max(8.0, 0.02 * size)  # shortest segment used as a side
    min_side = max(8.0, 0.025 * size)  # shortest side of a quadrangle
    segs = segs[length >= min_len]
    length = length[length >= min_len]
    if len(segs) < 2:
        return empty
    ang = np.degrees(np.arctan2(segs[:, 3] - segs[:, 1], segs[:, 2] - segs[:, 0])) % 180.0
    dev_h = np.minimum(ang, 180.0 - ang)  # deviation from horizontal
    is_h = np.flatnonzero(dev_h <= 50.0)[:_MAX_PER_FAMILY]  # segs are sorted longest first
    is_v = np.flatnonzero(np.abs(ang - 90.0) <= 50.0)[:_MAX_PER_FAMILY]
    if len(is_h) < 2 or len(is_v) < 2:
        return empty
    # corners lie within a gap tolerance of their segments' ends, so sides never reach further
    gap_h = _GAP_ABS + _GAP_CLOSE * length[is_h]
    gap_v = _GAP_ABS + _GAP_CLOSE * length[is_v]
    weak_h = _GAP_ABS + _GAP_OCCLUDED * length[is_h]
    weak_v = _GAP_ABS + _GAP_OCCLUDED * length[is_v]
    H = _Family(segs[is_h], edges, "h", weak_h + 1.0)
    V = _Family(segs[is_v], edges, "v", weak_v + 1.0)
    nv = len(is_v)

    # --- corners: intersections of every horizontal with every vertical line
    sin = _cross(H.u[:, None, :], V.u[None, :, :])  # (nh, nv); > 0 for near-orthogonal pairs
    dc = V.c[None, :, :] - H.c[:, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        th = _cross(dc, V.u[None, :, :]) / sin  # parameter of the corner on the horizontal line
        tv = _cross(dc, H.u[:, None, :]) / sin  # ... on the vertical line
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
    TL = good & h_right & v_down
    TR = good & h_left & v_down
    BR = good & h_left & v_up
    BL = good & h_right & v_up
    # gap between each segment's end and the corner (0 when the segment passes through it)
    gh_l = np.maximum(0.0, -hlh - th)  # corner beyond the left end of the horizontal
    gh_r = np.maximum(0.0, th - hlh)
    gv_t = np.maximum(0.0, -hlv - tv)
    gv_b = np.maximum(0.0, tv - hlv)

    top = _triples(TL, TR, th, H, min_side)
    bot = _triples(BL, BR, th, H, min_side)
    if top is None or bot is None:
        return empty
    h1, v1a, v2a, s_top, g_top = top
    h2, v1b, v2b, s_bot, g_bot = bot
    # --- join top and bottom triples on (v1, v2)
    key_t = v1a * nv + v2a
    key_b = v1b * nv + v2b
    ob = np.argsort(key_b, kind="stable")
    key_b_sorted = key_b[ob]
    lo = np.searchsorted(key_b_sorted, key_t, side="left")
    hi = np.searchsorted(key_b_sorted, key_t, side="right")
    cnt = hi - lo
    if cnt.sum() == 0:
        return empty
    it = np.repeat(np.arange(len(key_t)), cnt)
    first = np.repeat(lo, cnt)
    within = np.arange(len(it)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    ib = ob[first + within]
    if len(it) > _MAX_QUADS:  # keep those whose weaker horizontal side is most significant
        pre = np.minimum(g_top[it], g_bot[ib])
        sel = np.argpartition(-pre, _MAX_QUADS)[:_MAX_QUADS]
        it, ib = it[sel], ib[sel]
    qh1, qh2 = h1[it], h2[ib]
    qv1, qv2 = v1a[it], v2a[it]
    keep = qh1 != qh2
    qh1, qh2, qv1, qv2, it, ib = qh1[keep], qh2[keep], qv1[keep], qv2[keep], it[keep], ib[keep]
    if len(qh1) == 0:
        return empty
    # --- left and right sides
    ta_l, tb_l = tv[qh1, qv1], tv[qh2, qv1]
    ta_r, tb_r = tv[qh1, qv2], tv[qh2, qv2]
    ok = (tb_l - ta_l >= min_side) & (tb_r - ta_r >= min_side)
    s_left, g_left = V.measure(qv1, ta_l, np.maximum(tb_l, ta_l + 1.0))
    s_right, g_right = V.measure(qv2, ta_r, np.maximum(tb_r, ta_r + 1.0))
    sup = np.stack([s_top[it], s_right, s_bot[ib], s_left], axis=1)
    sig = np.stack([g_top[it], g_right, g_bot[ib], g_left], axis=1)
    ok &= sup.min(axis=1) >= _MIN_SUPPORT
    idx = np.flatnonzero(ok)
    if len(idx) == 0:
        return empty
    qh1, qh2, qv1, qv2, sup, sig = qh1[idx], qh2[idx], qv1[idx], qv2[idx], sup[idx], sig[idx]
    corners = np.stack([X[qh1, qv1], X[qh1, qv2], X[qh2, qv2], X[qh2, qv1]], axis=1)

    # --- geometry: convex, clockwise on screen, plausible perspective of a rectangle
    e = np.roll(corners, -1, axis=1) - corners  # edges TL->TR, TR->BR, BR->BL, BL->TL
    el = np.hypot(e[..., 0], e[..., 1])
    turn = _cross(e, np.roll(e, -1, axis=1)) / np.maximum(el * np.roll(el, -1, axis=1), 1e-9)
    ok = (turn > 0.34).all(axis=1) & (el.min(axis=1) >= min_side)  # corner angles 20..160 deg
    # opposite sides roughly parallel (perspective convergence below ~40 deg)
    par_tb = -_cross(e[:, 0], e[:, 2]) / np.maximum(el[:, 0] * el[:, 2], 1e-9)
    par_lr = -_cross(e[:, 1], e[:, 3]) / np.maximum(el[:, 1] * el[:, 3], 1e-9)
    ok &= (np.abs(par_tb) < 0.64) & (np.abs(par_lr) < 0.64)
    area = 0.5 * np.abs(_cross(corners, np.roll(corners, -1, axis=1)).sum(axis=1))
    ok &= area >= 4.0 * min_side * min_side
    ok &= area <= 0.98 * w * h
    idx = np.flatnonzero(ok)
    if len(idx) == 0:
        return empty
    corners, sup, el, sig = corners[idx], sup[idx], el[idx], sig[idx]
    qh1, qh2, qv1, qv2 = qh1[idx], qh2[idx], qv1[idx], qv2[idx]

    # --- closure: how far segments stop short of their corners, relative to the side lengths
    g = np.stack(
        [
            gh_l[qh1, qv1] + gv_t[qh1, qv1],  # TL
            gh_r[qh1, qv2] + gv_t[qh1, qv2],  # TR
            gh_r[qh2, qv2] + gv_b[qh2, qv2],  # BR
            gh_l[qh2, qv1] + gv_b[qh2, qv1],  # BL
        ],
        axis=1,
    )
    closure = 1.0 - np.clip(g.sum(axis=1) / el.sum(axis=1), 0.0, 1.0)
    corner_ev = _corner_evidence(qh1, qh2, qv1, qv2, th, tv, H, V, el)
    # --- score; a quadrangle crossed from side to side by a strong line is a union of faces
    split = _crossed(qh1, qh2, qv1, qv2, X, TL, TR, BR, BL, th, tv, H, V, min_side)
    score = _score(sig, closure, corner_ev) - _SPLIT_PENALTY * split
    keep = _nms(corners, score, max_candidates)
    return corners[keep], score[keep], sup[keep]


def _crossed(
    qh1: np.ndarray,
    qh2: np.ndarray,
    qv1: np.ndarray,
    qv2: np.ndarray,
    X: np.ndarray,
    TL: np.ndarray,
    TR: np.ndarray,
    BR: np.ndarray,
    BL: np.ndarray,
    th: np.ndarray,
    tv: np.ndarray,
    H: _Family,
    V: _Family,
    min_side: float,
) -> np.ndarray:
    """Whether each quadrangle is crossed, between two opposite sides, by another strongly
    supported line that runs through both of those sides (a T-junction at each end)."""
    nh, nv = TL.shape
    out = np.zeros(len(qh1), bool)
    # horizontal splitters h' between h1 and h2: v1 and v2 pass through h'
    hs = _triples(TL & BL, TR & BR, th, H, min_side, strong=_SPLIT_SUPPORT)
    if hs is not None:
        h, v1, v2 = hs[0], hs[1], hs[2]
        pos = 0.5 * (X[h, v1, 1] + X[h, v2, 1])
        out |= _between(
            v1 * nv + v2,
            pos,
            qv1 * nv + qv2,
            0.5 * (X[qh1, qv1, 1] + X[qh1, qv2, 1]),
            0.5 * (X[qh2, qv1, 1] + X[qh2, qv2, 1]),
            min_side,
        )
    # vertical splitters v' between v1 and v2: h1 and h2 pass through v'
    vs = _triples((TL & TR).T, (BL & BR).T, tv.T, V, min_side, strong=_SPLIT_SUPPORT)
    if vs is not None:
        v, h1, h2 = vs[0], vs[1], vs[2]
        pos = 0.5 * (X[h1, v, 0] + X[h2, v, 0])
        out |= _between(
            h1 * nh + h2,
            pos,
            qh1 * nh + qh2,
            0.5 * (X[qh1, qv1, 0] + X[qh2, qv1, 0]),
            0.5 * (X[qh1, qv2, 0] + X[qh2, qv2, 0]),
            min_side,
        )
    return out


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


def _kl_bernoulli(s: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``KL(s || p)`` of Bernoulli distributions, 0 where ``s <= p``."""
    s = np.clip(s, 1e-6, 1.0 - 1e-6)
    p = np.clip(p, 1e-6, 1.0 - 1e-6)
    kl = s * np.log(s / p) + (1.0 - s) * np.log((1.0 - s) / (1.0 - p))
    return np.where(s > p, kl, 0.0)


def _score(sig: np.ndarray, closure: np.ndarray, corner_ev: np.ndarray) -> np.ndarray:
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
    qh1: np.ndarray,
    qh2: np.ndarray,
    qv1: np.ndarray,
    qv2: np.ndarray,
    th: np.ndarray,
    tv: np.ndarray,
    H: _Family,
    V: _Family,
    el: np.ndarray,
) -> np.ndarray:
    """Mean over the four corners of the weaker of the two sides' edge support next to the
    corner (the first :data:`_CORNER_FRACTION` of each side): 1 for four visible corners, lower
    where a side only crosses its neighbour's line far from any edge."""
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


class _Family:
    """One family of lines (horizontal or vertical) with edge profiles on each line and on the
    two parallel lines :data:`_BACKGROUND_OFFSET` px to either side (the local background)."""

    def __init__(self, segs: np.ndarray, edges: np.ndarray, orient: str, reach: np.ndarray):
        self.on = line_profiles(segs, edges, orient, reach)
        self.u, self.c, self.hl = self.on.u, self.on.c, self.on.hl
        nrm = np.stack([-self.u[:, 1], self.u[:, 0]], axis=1) * _BACKGROUND_OFFSET
        p0 = self.c - self.hl[:, None] * self.u
        p1 = self.c + self.hl[:, None] * self.u
        self.sides = [
            line_profiles(
                np.concatenate([p0 + sgn * nrm, p1 + sgn * nrm], axis=1), edges, orient, reach
            )
            for sgn in (1.0, -1.0)
        ]

    def measure(
        self, k: np.ndarray, ta: np.ndarray, tb: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Support of ``[ta, tb]`` on lines ``k`` and its significance against the background.

        Significance ``length * KL(support || background)``: how unlikely that much edge evidence
        is on a line through the local texture (0 when the side is no better than its
        surroundings).  The background is the less edgy of the two parallel lines.
        """
        s = self.on.support(k, ta, tb)
        bg = np.minimum(self.sides[0].support(k, ta, tb), self.sides[1].support(k, ta, tb))
        sig = (tb - ta) * _kl_bernoulli(s, np.maximum(bg, _BACKGROUND_FLOOR))
        return s, sig


def _triples(
    A: np.ndarray,
    B: np.ndarray,
    th: np.ndarray,
    H: _Family,
    min_side: float,
    strong: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """All (h, v1, v2) with corner types A(h, v1) and B(h, v2), v1 left of v2 on h, and the side
    between them supported; returns index arrays, the side's support and its significance.

    (With transposed tables the same finds (v, h1, h2) for vertical lines.)  ``strong``: keep
    only sides with at least this support and skip the significance.
    """
    nh, nv = A.shape
    hs, v1s = np.nonzero(A)
    if len(hs) == 0:
        return None
    # for every A-corner, every B-corner on the same horizontal (B's nonzeros are row-major)
    bh, bv = np.nonzero(B)
    row_cnt = np.bincount(bh, minlength=nh)
    row_ptr = np.cumsum(row_cnt) - row_cnt
    cnt = row_cnt[hs]
    if cnt.sum() == 0:
        return None
    it = np.repeat(np.arange(len(hs)), cnt)
    within = np.arange(len(it)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    v2s = bv[row_ptr[hs[it]] + within]
    h = hs[it]
    v1 = v1s[it]
    ta, tb = th[h, v1], th[h, v2s]
    ok = (v1 != v2s) & (tb - ta >= min_side)
    h, v1, v2, ta, tb = h[ok], v1[ok], v2s[ok], ta[ok], tb[ok]
    if len(h) == 0:
        return None
    s = H.on.support(h, ta, tb)
    ok = s >= (_MIN_SUPPORT if strong is None else strong)
    h, v1, v2, ta, tb = h[ok], v1[ok], v2[ok], ta[ok], tb[ok]
    if len(h) == 0:
        return None
    if strong is not None:
        return h, v1, v2, s[ok], s[ok]
    s, sig = H.measure(h, ta, tb)
    if len(h) > _MAX_TRIPLES:
        o = np.argpartition(-sig, _MAX_TRIPLES)[:_MAX_TRIPLES]
        h, v1, v2, s, sig = h[o], v1[o], v2[o], s[o], sig[o]
    return h, v1, v2, s, sig


def _nms(corners: np.ndarray, score: np.ndarray, max_keep: int) -> np.ndarray:
    """Greedy suppression: a candidate is dropped when all four of its corners lie within
    ``max(2 px, 4 % of the diagonal)`` of a better kept one.  Returns kept indices, best first."""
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
    tol = np.maximum(2.0, 0.04 * diag)
    dead = np.zeros(n, bool)
    kept: list[int] = []
    for i in order.tolist():
        if dead[i]:
            continue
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
        dead[cand[(d2 <= t * t).all(axis=1)]] = True
    return np.asarray(kept, dtype=np.intp)


# ----------------------------------------------------------------------------- evaluation


def quad_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two convex quadrangles ``(4, 2)`` (any consistent frame).

    Uses exact convex polygon clipping; returns 0 for degenerate inputs.
    """
    pa = np.asarray(a, dtype=np.float32).reshape(-1, 1, 2)
    pb = np.asarray(b, dtype=np.float32).reshape(-1, 1, 2)
    try:
        ha = cv2.convexHull(pa)
        hb = cv2.convexHull(pb)
        area_a = float(cv2.contourArea(ha))
        area_b = float(cv2.contourArea(hb))
        inter, _ = cv2.intersectConvexConvex(ha, hb)
    except cv2.error:
        return 0.0
    union = area_a + area_b - float(inter)
    return float(inter) / union if union > 0 else 0.0
