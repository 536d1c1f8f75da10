"""Projected quadrangles + an :class:`~.edge_field.EdgeField` -> their oriented chamfer match.

In: contours ``(n, 4, 2)`` in working image pixels.  Out: per contour the best match in
``[0, 1]`` over a small search of image shifts and rotations, that shift ``(n, 2)`` (px), that
rotation (rad) and the contour's fraction inside the image.  A side's match is the mean over
its samples of ``1 - d / TRUNCATE`` (``d`` the distance to the nearest edge of its direction,
truncated); a contour's is the mean of its mean side match and its weakest side's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imfurn._types import FloatArray, Points2
from imfurn.perception.edge_field import TRUNCATE, EdgeField
from imfurn.perception.edges import direction_bin

__all__ = ["MIN_SIDE_VISIBLE", "ContourMatch", "rotate_about", "search_contours"]

SAMPLE_STEP = 5.0  # px between contour samples
MAX_SAMPLES_PER_SIDE = 30
SHIFT_COARSE = 4  # px: coarse step of the shift search (then +-2 px at 1 px)
SHIFT_PENALTY = 0.004  # match lost per px of shift (prefers the unshifted prediction on ties)
ROTATION_PENALTY = 2.0  # px of shift one degree of rotation costs as much as
MIN_SIDE_VISIBLE = 0.3  # a side with less of it inside the image is left out of the match


@dataclass(frozen=True)
class ContourMatch:
    """The best match ``(n,)`` of each contour, its shift ``(n, 2)`` (working px), its rotation
    ``(n,)`` (rad, about the contour's centroid) and the contour's visible fraction ``(n,)``."""

    match: FloatArray
    shift: FloatArray
    angle: FloatArray
    visible: FloatArray


def _contour_samples(uvs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Samples along the closed polygons ``uvs`` (n, 4, 2) (working px), every
    :data:`SAMPLE_STEP` px (3 to :data:`MAX_SAMPLES_PER_SIDE` per side), ordered by polygon
    and side: points (m, 2), direction bins (m,), polygon index (m,), side index (m,)."""
    a = uvs
    d = np.roll(uvs, -1, axis=1) - a  # (n, 4, 2): side k runs from corner k to k + 1
    L = np.hypot(d[..., 0], d[..., 1])
    side_ok = L >= 1e-6
    cand, side = np.nonzero(side_ok)
    a, d, L = a[cand, side], d[cand, side], L[cand, side]
    m = np.clip(L / SAMPLE_STEP, 3, MAX_SAMPLES_PER_SIDE).astype(np.intp)
    g = np.repeat(np.arange(len(m)), m)
    t = (np.arange(int(m.sum())) - np.repeat(np.cumsum(m) - m, m) + 0.5) / m[g]
    bins = direction_bin(d / np.maximum(L, 1e-12)[:, None])
    return a[g] + t[:, None] * d[g], bins[g], cand[g], side[g]


class _Contours:
    """Contour samples of many quadrangles, concatenated (working px), for batched matching."""

    def __init__(self, uvs: np.ndarray) -> None:
        uvs = np.asarray(uvs, dtype=np.float64).reshape(-1, 4, 2)
        self.n = len(uvs)
        self.pts, self.bins, self.cand, side = _contour_samples(uvs)
        self.group = np.cumsum(np.r_[0, (np.diff(self.cand) != 0) | (np.diff(side) != 0)])
        self.g_start = np.flatnonzero(np.r_[True, self.group[1:] != self.group[:-1]])
        self.g_count = np.diff(np.r_[self.g_start, len(self.group)])
        self.g_cand = self.cand[self.g_start]
        self.c_gstart = np.flatnonzero(np.r_[True, self.g_cand[1:] != self.g_cand[:-1]])
        self.c_start = np.flatnonzero(np.r_[True, self.cand[1:] != self.cand[:-1]])
        self.c_count = np.diff(np.r_[self.c_start, len(self.cand)])
        self.present = np.unique(self.cand)  # candidates with samples, in order
        self.centroid = uvs.mean(axis=1)
        self.by_bin = np.argsort(self.bins, kind="stable")
        sb = self.bins[self.by_bin]
        self.bin_start = np.flatnonzero(np.r_[True, sb[1:] != sb[:-1]]) if len(sb) else sb
        self.bin_values = sb[self.bin_start]

    def rotated(self, angle: float) -> np.ndarray:
        """The samples (m, 2) rotated by ``angle`` (rad) about their contour's centroid."""
        if not angle:
            return self.pts
        c = self.centroid[self.cand]
        ca, sa = np.cos(angle), np.sin(angle)
        r = self.pts - c
        return c + np.stack([ca * r[:, 0] - sa * r[:, 1], sa * r[:, 0] + ca * r[:, 1]], 1)

    def boxes(
        self, shape: tuple[int, int], pts: np.ndarray, reach: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per direction bin present, the pixel-index box (``x0, y0, x1, y1``, past the end)
        that samples ``pts`` (m, 2) shifted by up to ``reach`` px look up in an image of
        ``shape``: ``(bins, boxes)``."""
        h, w = shape
        p = pts[self.by_bin]
        lo = np.minimum.reduceat(p, self.bin_start, axis=0) - reach
        hi = np.maximum.reduceat(p, self.bin_start, axis=0) + reach
        # the lookups' rounding (see match), monotonic in the coordinate
        ilo = np.clip((lo + 0.5).astype(np.intp), 0, [w - 1, h - 1])
        ihi = np.clip((hi + 0.5).astype(np.intp), 0, [w - 1, h - 1]) + 1
        return self.bin_values, np.concatenate([ilo, ihi], axis=1)

    def match(
        self,
        ef: EdgeField,
        grid: np.ndarray,
        offset: np.ndarray | None = None,
        angle: float = 0.0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Match and visible fraction, both (n, S), of the contours rotated by ``angle`` (rad)
        about their centroids, moved by ``offset`` (n, 2) per candidate (default none) and then
        by each of the shifts ``grid`` (S, 2) (working px)."""
        S = len(grid)
        m_out = np.zeros((self.n, S))
        v_out = np.zeros((self.n, S))
        if len(self.pts) == 0:
            return m_out, v_out
        pts = self.rotated(angle)
        if offset is not None:
            pts = pts + offset[self.cand]
        h, w = ef.shape
        reach = float(np.abs(grid).max()) if grid.size else 0.0
        dist = ef.ensure(*self.boxes(ef.shape, pts, reach))
        x = pts[:, 0, None] + grid[None, :, 0]  # (M, S)
        y = pts[:, 1, None] + grid[None, :, 1]
        inside = (x > -0.5) & (x < w - 0.5) & (y > -0.5) & (y < h - 0.5)
        u = np.clip((x + 0.5).astype(np.intp), 0, w - 1)
        v = np.clip((y + 0.5).astype(np.intp), 0, h - 1)
        d = dist[self.bins[:, None], v, u]
        s = np.where(inside, 1.0 - np.minimum(d, TRUNCATE) * (1.0 / TRUNCATE), 0.0)
        # per side, over its samples inside the image; a side mostly outside is not judged
        n_in = np.add.reduceat(inside.astype(np.float64), self.g_start, axis=0)  # (G, S)
        per_side = np.add.reduceat(s, self.g_start, axis=0) / np.maximum(n_in, 1.0)
        judged = n_in >= MIN_SIDE_VISIBLE * self.g_count[:, None]
        n_judged = np.add.reduceat(judged.astype(np.float64), self.c_gstart, axis=0)
        mean = np.add.reduceat(np.where(judged, per_side, 0.0), self.c_gstart, axis=0)
        mean = mean / np.maximum(n_judged, 1.0)
        low = np.minimum.reduceat(np.where(judged, per_side, np.inf), self.c_gstart, axis=0)
        low = np.where(np.isfinite(low), low, 0.0)
        vis = np.add.reduceat(n_in, self.c_gstart, axis=0)
        m_out[self.present] = np.where(n_judged >= 2, 0.5 * (mean + low), 0.0)
        v_out[self.present] = vis / self.c_count[:, None]
        return m_out, v_out


def _grid(r: int, step: int) -> np.ndarray:
    a = np.arange(-r, r + 1, step, dtype=np.float64)
    return np.stack(np.meshgrid(a, a), axis=-1).reshape(-1, 2)


def _prepare(ef: EdgeField, cont: _Contours, reach: float, rotations: tuple[float, ...]) -> None:
    """Compute the distance maps, once, over all that a search of ``cont`` with shifts up to
    ``reach`` px and ``rotations`` (deg) will look up (rather than growing them per call)."""
    if len(cont.pts) == 0:
        return
    boxes = [cont.boxes(ef.shape, cont.rotated(float(np.radians(d))), reach) for d in rotations]
    ub = boxes[0][0]
    b = np.stack([bx for _, bx in boxes])
    ef.ensure(ub, np.concatenate([b[:, :, :2].min(axis=0), b[:, :, 2:].max(axis=0)], axis=1))


def search_contours(
    ef: EdgeField, uvs: FloatArray, search: int, rotations: tuple[float, ...]
) -> ContourMatch:
    """Batched best (match, shift (n, 2), rotation (n,) rad, visible) of contours ``uvs``
    (n, 4, 2) (working px): a coarse shift grid, then +-2 px at 1 px for each rotation."""
    n = len(uvs)
    cont = _Contours(uvs)
    if search <= 0:
        m, v = cont.match(ef, np.zeros((1, 2)))
        return ContourMatch(m[:, 0], np.zeros((n, 2)), np.zeros(n), v[:, 0])
    _prepare(ef, cont, float(search + min(2, search)), (0.0, *rotations))
    coarse = _grid(search, SHIFT_COARSE)
    m, _ = cont.match(ef, coarse)
    m = m - SHIFT_PENALTY * np.hypot(coarse[:, 0], coarse[:, 1])[None]
    best = coarse[np.argmax(m, axis=1)]  # (n, 2)
    local = _grid(min(2, search), 1)
    fine = best[:, None, :] + local[None]  # (n, F, 2)
    out_m = np.full(n, -np.inf)
    out_s, out_a, out_v = np.zeros((n, 2)), np.zeros(n), np.zeros(n)
    rows = np.arange(n)
    for deg in rotations:
        a = float(np.radians(deg))
        m2, v2 = cont.match(ef, local, best, a)
        m2 = m2 - SHIFT_PENALTY * (
            np.hypot(fine[..., 0], fine[..., 1]) + ROTATION_PENALTY * abs(deg)
        )
        k = np.argmax(m2, axis=1)
        better = m2[rows, k] > out_m
        out_m = np.where(better, m2[rows, k], out_m)
        out_s[better] = fine[rows, k][better]
        out_a[better] = a
        out_v = np.where(better, v2[rows, k], out_v)
    return ContourMatch(out_m, out_s, out_a, out_v)


def rotate_about(P: Points2, c: FloatArray, a: float) -> Points2:
    """Points ``P`` rotated by ``a`` (rad) about ``c``."""
    ca, sa = np.cos(a), np.sin(a)
    R = np.array([[ca, -sa], [sa, ca]])
    return (P - c) @ R.T + c
