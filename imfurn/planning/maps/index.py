"""Spatial indexes over a map's edges: intervals filed into buckets along one axis, and points
sampled along the edges in a k-d tree.

In: interval ends, or edges as start points and directions ``(E, 2)`` (world frame, metres);
out: candidate ``(point, item)`` pairs (a superset, tested exactly by the caller) and the
samples' tree."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from imfurn._types import FloatArray
from imfurn.planning.maps.batches import offsets, pieces

__all__ = ["Buckets", "Samples"]


class Buckets:
    """Intervals ``[lo_i, hi_i]`` of a line filed into equal buckets, for "which intervals
    may contain v" queries; buckets are sized so that the filing stays linear in the number
    of intervals however long they are."""

    __slots__ = ("v0", "h", "nb", "ptr", "items", "vmin", "vmax")

    def __init__(self, lo: FloatArray, hi: FloatArray) -> None:
        n = len(lo)
        self.vmin, self.vmax = float(lo.min()), float(hi.max())
        span = self.vmax - self.vmin
        self.v0 = self.vmin
        self.h = max(span / n, float(np.sum(hi - lo)) / (2 * n), 1e-300)
        self.nb = min(int(span / self.h) + 1, n + 1)
        b_lo = self._bucket(lo)
        b_hi = self._bucket(hi)
        cnt = b_hi - b_lo + 1
        item = np.repeat(np.arange(n), cnt)
        bucket = np.repeat(b_lo, cnt) + offsets(cnt)
        order = np.argsort(bucket, kind="stable")
        self.items = item[order]
        self.ptr = np.concatenate(([0], np.cumsum(np.bincount(bucket, minlength=self.nb))))

    def _bucket(self, v: FloatArray) -> npt.NDArray[np.intp]:
        b = np.floor((v - self.v0) / self.h)
        return np.clip(b, 0, self.nb - 1).astype(np.intp)

    def pairs(self, v: FloatArray) -> Iterable[tuple[Any, Any]]:
        """Chunks ``(pos, item)``: every interval that may contain ``v[pos]`` (a superset:
        test exactly afterwards)."""
        pos = np.flatnonzero((v >= self.vmin) & (v <= self.vmax))
        if not len(pos):
            return
        b = self._bucket(v[pos])
        first = self.ptr[b]
        cnt = self.ptr[b + 1] - first
        for p0, p1 in pieces(cnt):
            c = cnt[p0:p1]
            if c.sum():
                yield (
                    np.repeat(pos[p0:p1], c),
                    self.items[np.repeat(first[p0:p1], c) + offsets(c)],
                )


class Samples:
    """Points along a set of edges (at most ``step`` apart along each edge, both ends
    included) in a k-d tree: a point's nearest edges are among the edges of its nearest
    samples (see :class:`~imfurn.planning.maps.edges.Edges`)."""

    __slots__ = ("edges", "edge", "step", "tree", "n")

    def __init__(self, a: FloatArray, ab: FloatArray, ids: npt.NDArray[np.intp]) -> None:
        """Samples along the edges ``ids`` (ascending) of the edges from ``a`` to ``a + ab``."""
        self.edges = ids  # ascending
        length = np.sqrt(np.einsum("ij,ij->i", ab[ids], ab[ids]))
        self.step = max(float(length.mean()), 1e-9)
        m = np.maximum(1, np.ceil(length / self.step)).astype(np.intp)
        cnt = m + 1
        local = np.repeat(np.arange(len(ids)), cnt)
        t = offsets(cnt) / np.repeat(m, cnt)
        self.edge = ids[local]
        pts = a[self.edge] + t[:, None] * ab[self.edge]
        self.tree = cKDTree(pts, balanced_tree=False, compact_nodes=False)
        self.n = len(pts)
