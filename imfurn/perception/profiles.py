"""Segments + oriented edges -> edge profiles along the segments' lines, and what they give.

In: segments ``(K, 4)`` rows ``x1, y1, x2, y2`` and the edge maps of :func:`.edges.oriented_edges`.
Out: :class:`LineProfiles` (O(1) edge support of any interval of a line), segments grown along
their edges (:func:`extend_segments`) or moved onto them (:func:`refine_on_edges`).  Frame: the
working image's pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imfurn._types import FloatArray
from imfurn.perception.edges import N_BINS, EdgeMaps, direction_bin

__all__ = ["LineProfiles", "extend_segments", "line_profiles", "refine_on_edges"]


def refine_on_edges(segs: FloatArray, edges: EdgeMaps, *, tol: int = 2) -> np.ndarray:
    """Move each segment onto the edge pixels (of its direction) within ``tol`` px of it.

    Along the segment, each pixel step looks for the nearest edge pixel perpendicular to it; a
    straight line ``offset = a + b t`` is fitted to those offsets and applied.  Segments with
    edge evidence at fewer than half their samples are returned unchanged.  Working frame.
    """
    segs = np.asarray(segs, dtype=np.float64).reshape(-1, 4)
    if len(segs) == 0:
        return segs.copy()
    h, w = edges.bins.shape
    p0, p1 = segs[:, :2], segs[:, 2:]
    d = p1 - p0
    length = np.hypot(d[:, 0], d[:, 1])
    u = d / np.maximum(length, 1e-12)[:, None]
    nrm = np.stack([-u[:, 1], u[:, 0]], axis=1)
    n = np.floor(length).astype(np.int64) + 1
    sid = np.repeat(np.arange(len(segs)), n)
    t = (np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)).astype(np.float64)
    b = direction_bin(u)[sid]
    best = np.full(len(t), np.inf)
    for o in sorted(range(-tol, tol + 1), key=abs):
        x = np.rint(p0[sid, 0] + t * u[sid, 0] + o * nrm[sid, 0]).astype(np.intp)
        y = np.rint(p0[sid, 1] + t * u[sid, 1] + o * nrm[sid, 1]).astype(np.intp)
        inside = (x >= 0) & (x < w) & (y >= 0) & (y < h)
        eb = np.full(len(t), 255, np.int16)
        eb[inside] = edges.bins[y[inside], x[inside]]
        diff = (eb - b) % N_BINS
        hit = (eb != 255) & ((diff <= 1) | (diff == N_BINS - 1)) & np.isinf(best)
        best[hit] = o
    ok = np.isfinite(best)
    k = len(segs)
    cnt = np.bincount(sid[ok], minlength=k).astype(np.float64)
    st = np.bincount(sid[ok], weights=t[ok], minlength=k)
    so = np.bincount(sid[ok], weights=best[ok], minlength=k)
    stt = np.bincount(sid[ok], weights=t[ok] ** 2, minlength=k)
    sto = np.bincount(sid[ok], weights=t[ok] * best[ok], minlength=k)
    den = cnt * stt - st * st
    good = (cnt >= 0.5 * n) & (den > 1e-9)
    slope = np.where(good, (cnt * sto - st * so) / np.where(good, den, 1.0), 0.0)
    icpt = np.where(good, (so - slope * st) / np.maximum(cnt, 1.0), 0.0)
    q0 = p0 + icpt[:, None] * nrm
    q1 = p0 + length[:, None] * u + (icpt + slope * length)[:, None] * nrm
    return np.concatenate([q0, q1], axis=1)


@dataclass
class LineProfiles:
    """Segments as infinite lines with their edge profiles (working frame).

    Line ``k`` is ``c[k] + t * u[k]``; the segment itself is ``|t| <= hl[k]``.  The line is sampled
    every pixel from ``t0[k]`` for ``n[k]`` samples inside the image; ``cum`` holds, per line, the
    cumulative count of samples lying on an edge of the line's direction (``cum[off[k]] == 0``).
    """

    c: np.ndarray
    u: np.ndarray
    hl: np.ndarray
    t0: np.ndarray
    off: np.ndarray
    n: np.ndarray
    cum: np.ndarray
    hits: np.ndarray  # per-sample 0/1 edge evidence, concatenated (line k at off[k] - k ...)

    def support(self, k: np.ndarray, ta: np.ndarray, tb: np.ndarray) -> np.ndarray:
        """Fraction of ``[ta, tb]`` (``ta < tb``) on line ``k`` covered by oriented edges.

        Parts of the interval outside the image count as uncovered.
        """
        t0, n = self.t0[k], self.n[k]
        ia = np.minimum(np.maximum(ta - t0 + 0.5, 0.0), n).astype(np.int64)
        ib = np.minimum(np.maximum(tb - t0 + 0.5, 0.0), n).astype(np.int64)
        base = self.off[k]
        hits = self.cum[base + ib] - self.cum[base + ia]
        return np.minimum(np.maximum(hits / np.maximum(tb - ta, 1.0), 0.0), 1.0)


def line_profiles(
    segs: FloatArray,
    edges: np.ndarray,
    orient: str | None = None,
    reach: np.ndarray | float | None = None,
) -> LineProfiles:
    """Profile the lines of ``segs`` on ``edges`` (from :func:`oriented_edges`).

    ``orient``: ``"h"`` turns directions to point right, ``"v"`` to point down, ``None`` keeps them.
    ``reach``: profile only up to this far beyond each segment's ends (default: the whole line
    inside the image).  Supports asked for beyond the profiled range count as uncovered.
    """
    _, h, w = edges.shape
    segs = np.asarray(segs, dtype=np.float64).reshape(-1, 4)
    k = len(segs)
    p0, p1 = segs[:, :2], segs[:, 2:]
    d = p1 - p0
    length = np.hypot(d[:, 0], d[:, 1])
    u = d / np.maximum(length, 1e-12)[:, None]
    if orient == "h":
        u[u[:, 0] < 0] *= -1.0
    elif orient == "v":
        u[u[:, 1] < 0] *= -1.0
    c = 0.5 * (p0 + p1)
    # parameter range of the line inside [0, w-1] x [0, h-1]
    big = 1e9
    lo = np.full(k, -big)
    hi = np.full(k, big)
    for axis, top in ((0, w - 1.0), (1, h - 1.0)):
        ua = u[:, axis]
        nz = np.abs(ua) > 1e-9
        safe = np.where(nz, ua, 1.0)
        ta = (0.0 - c[:, axis]) / safe
        tb = (top - c[:, axis]) / safe
        lo = np.where(nz, np.maximum(lo, np.minimum(ta, tb)), lo)
        hi = np.where(nz, np.minimum(hi, np.maximum(ta, tb)), hi)
        # a line parallel to this axis but outside the image has no samples
        out = ~nz & ((c[:, axis] < -0.5) | (c[:, axis] > top + 0.5))
        hi = np.where(out, lo - 1.0, hi)
    if reach is not None:
        r = 0.5 * length + np.asarray(reach, dtype=np.float64)
        lo = np.maximum(lo, -r)
        hi = np.minimum(hi, r)
    lo = np.floor(lo)
    n = np.maximum(np.floor(hi - lo).astype(np.int64) + 1, 0)
    total = int(n.sum())
    seg_id = np.repeat(np.arange(k), n)
    start = np.cumsum(n) - n
    t = np.arange(total, dtype=np.float64) + (lo - start)[seg_id]
    # nearest pixel (x + 0.5 floored), clamped to the image
    x = c[:, 0][seg_id] + 0.5 + t * u[:, 0][seg_id]
    y = c[:, 1][seg_id] + 0.5 + t * u[:, 1][seg_id]
    np.clip(x, 0.0, w - 0.5, out=x)
    np.clip(y, 0.0, h - 0.5, out=y)
    flat = (direction_bin(u) * (h * w))[seg_id] + y.astype(np.intp) * w + x.astype(np.intp)
    vals = edges.reshape(-1)[flat].astype(np.int32)
    # per-line cumulative sums with a leading zero: line k occupies off[k] .. off[k] + n[k]
    off = start + np.arange(k)
    cum = np.zeros(total + k, np.int32)
    cs = np.cumsum(vals)
    base = np.where(start > 0, cs[np.maximum(start - 1, 0)] if total else 0, 0)
    cum[np.arange(total) + seg_id + 1] = cs - base[seg_id]
    return LineProfiles(c=c, u=u, hl=0.5 * length, t0=lo, off=off, n=n, cum=cum, hits=vals)


def extend_segments(
    segs: FloatArray, edges: np.ndarray, *, max_gap: int = 5, max_ratio: float = 4.0
) -> np.ndarray:
    """Grow each segment along its own line while oriented edge pixels continue.

    An end moves outwards up to the last edge sample before the first run of ``max_gap``
    samples without edge evidence, and by at most ``max_ratio`` times the segment's own length
    per side (a short, imprecise segment is not extrapolated across the image).  Segments never
    shrink.  Working frame; returns a new ``(K, 4)`` array in the same order.
    """
    segs = np.asarray(segs, dtype=np.float64).reshape(-1, 4)
    if len(segs) == 0:
        return segs.copy()
    length = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
    lp = line_profiles(segs, edges, reach=max_ratio * length)
    n, t0 = lp.n, lp.t0
    k = len(segs)
    total = int(n.sum())
    if total == 0:
        return segs.copy()
    seg_id = np.repeat(np.arange(k), n)
    start = np.cumsum(n) - n
    local = np.arange(total) - start[seg_id]
    # hits in the window [i, i + G) (right) and (i - G, i] (left), clipped to the line
    cum = lp.cum
    base = lp.off[seg_id]
    r_end = np.minimum(local + max_gap, n[seg_id])
    right_empty = (cum[base + r_end] - cum[base + local]) == 0
    l_beg = np.maximum(local + 1 - max_gap, 0)
    left_empty = (cum[base + local + 1] - cum[base + l_beg]) == 0
    pos = np.arange(total)
    # the line's ends act as gaps, so the scans never run into the neighbouring line
    nxt = np.where(right_empty, pos, np.where(local == n[seg_id] - 1, pos + 1, total + 1))
    nxt = np.minimum.accumulate(nxt[::-1])[::-1]
    prv = np.where(left_empty, pos, np.where(local == 0, pos - 1, -2))
    prv = np.maximum.accumulate(prv)
    hl = lp.hl
    ia = np.clip(np.rint(-hl - t0), 0, np.maximum(n - 1, 0)).astype(np.int64)
    ib = np.clip(np.rint(hl - t0), 0, np.maximum(n - 1, 0)).astype(np.int64)
    has = n > 0
    out_t1 = hl.copy()
    out_t0 = -hl.copy()
    e = nxt[np.where(has, start + ib, 0)] - start  # first empty window at or after ib
    s = prv[np.where(has, start + ia, 0)] - start  # last empty window at or before ia
    new_t1 = t0 + (e - 1)
    new_t0 = t0 + (s + 1)
    out_t1 = np.where(has, np.maximum(out_t1, new_t1), out_t1)
    out_t0 = np.where(has, np.minimum(out_t0, new_t0), out_t0)
    c, u = lp.c, lp.u
    return np.concatenate([c + out_t0[:, None] * u, c + out_t1[:, None] * u], axis=1)
