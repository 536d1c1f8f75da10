"""Lines of one family (horizontal-ish or vertical-ish) -> supported sides of quadrangles.

In: segments ``(K, 4)`` of one family and the edge maps of :func:`.edges.oriented_edges`.
Out: :class:`LineFamily` (edge support of any interval of a line and its significance against
the local background) and :func:`sideside_triples` (each side between two corners of given types on
one line, with its support).  Frame: the working image's pixels.
"""

from __future__ import annotations

import numpy as np

from imfurn._types import FloatArray
from imfurn.perception.profiles import line_profiles

__all__ = ["MIN_SUPPORT", "LineFamily", "kl_bernoulli", "side_triples", "top_k"]

BACKGROUND_OFFSET = 6.0  # px: the local background of a side is sampled this far to either side
BACKGROUND_FLOOR = 0.03  # background edge density never taken below this
MIN_SUPPORT = 0.4  # every side of a candidate has at least this edge support
FRAME_SHARE = 0.25  # of a bound, the extra budget of items on the image border
MAX_TRIPLES = 6_000  # bound on top/bottom triples kept (best edge evidence per pixel first)


def top_k(key: np.ndarray, frame: np.ndarray, k: int) -> np.ndarray:
    """Indices of the ``k`` largest ``key`` among the items not on the image border (``frame``
    False) and of the ``FRAME_SHARE * k`` largest among those on it (unordered)."""
    out = []
    for sel, kk in ((~frame, k), (frame, int(FRAME_SHARE * k))):
        idx = np.flatnonzero(sel)
        if len(idx) > kk:
            idx = idx[np.argpartition(-key[idx], kk)[:kk]]
        out.append(idx)
    return np.concatenate(out)


def kl_bernoulli(s: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``KL(s || p)`` of Bernoulli distributions, 0 where ``s <= p``."""
    s = np.clip(s, 1e-6, 1.0 - 1e-6)
    p = np.clip(p, 1e-6, 1.0 - 1e-6)
    kl = s * np.log(s / p) + (1.0 - s) * np.log((1.0 - s) / (1.0 - p))
    return np.where(s > p, kl, 0.0)


class LineFamily:
    """One family of lines (horizontal or vertical) with edge profiles on each line and on the
    two parallel lines :data:`BACKGROUND_OFFSET` px to either side (the local background).

    The first ``frame`` lines are image borders (full support in the edge maps): where the
    number of sides kept is bounded, their sides have a budget of their own
    (:func:`top_k`), so that the many sides along a border do not crowd out the measured ones."""

    def __init__(
        self, segs: FloatArray, edges: np.ndarray, orient: str, reach: FloatArray, frame: int = 0
    ):
        self.frame = frame
        self.on = line_profiles(segs, edges, orient, reach)
        self.u, self.c, self.hl = self.on.u, self.on.c, self.on.hl
        nrm = np.stack([-self.u[:, 1], self.u[:, 0]], axis=1) * BACKGROUND_OFFSET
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
        sig = (tb - ta) * kl_bernoulli(s, np.maximum(bg, BACKGROUND_FLOOR))
        return s, sig


def side_triples(
    A: np.ndarray,
    B: np.ndarray,
    th: np.ndarray,
    H: LineFamily,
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
    ok = s >= (MIN_SUPPORT if strong is None else strong)
    h, v1, v2, ta, tb = h[ok], v1[ok], v2[ok], ta[ok], tb[ok]
    if len(h) == 0:
        return None
    if strong is not None:
        return h, v1, v2, s[ok], s[ok]
    s, sig = H.measure(h, ta, tb)
    if len(h) > MAX_TRIPLES:
        # per pixel of side, so that the short sides of small fronts compete with long lines
        o = top_k(sig / (tb - ta), h < H.frame, MAX_TRIPLES)
        h, v1, v2, s, sig = h[o], v1[o], v2[o], s[o], sig[o]
    return h, v1, v2, s, sig
