"""Signed distance of world points to the union of a set of polygons, exactly.

In: polygons ``(k, 2)`` and points ``(N, 2)``, world frame, metres; out: the signed distance
``(N,)`` (negative inside; inside nested polygons the deepest one's boundary counts) and the
nearest boundary point ``(N, 2)``.  Up to :data:`DENSE_EDGES` edges every edge is evaluated for
every point; above, the same arithmetic runs on the few edges the indexes of
:mod:`imfurn.planning.maps.index` leave, bit for bit the same answers."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
import numpy.typing as npt

from imfurn._types import FloatArray
from imfurn.planning.maps.batches import CHUNK, groups, offsets, pieces
from imfurn.planning.maps.index import Buckets, Samples

__all__ = ["DENSE_EDGES", "Edges"]

#: up to this many edges a query evaluates every edge for every point; above, an index
DENSE_EDGES = 512
# polygons of up to this many edges are evaluated edge by edge in the indexed query
_SMALL_POLYGON = 64

_Pairs = tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]


class Edges:
    """All edges of a set of polygons, packed for vectorised distance queries."""

    __slots__ = (
        "a",
        "ab",
        "ab2",
        "ay",
        "by",
        "starts",
        "poly",
        "n",
        "sizes",
        "scale",
        "_samples",
        "_poly_samples",
        "_poly_buckets",
        "_edge_buckets",
        "_box",
    )

    def __init__(self, polygons: Sequence[FloatArray]) -> None:
        self.n = len(polygons)
        self._samples: Samples | None = None
        self._poly_samples: dict[int, Samples] = {}
        self._poly_buckets: Buckets | None = None
        self._edge_buckets: dict[int, Buckets] = {}
        self._box: tuple[FloatArray, ...] = ()
        if self.n == 0:
            self.a = self.ab = np.zeros((0, 2))
            self.ab2 = self.ay = self.by = np.zeros(0)
            self.starts = self.poly = self.sizes = np.zeros(0, dtype=np.intp)
            self.scale = 0.0
            return
        a = np.concatenate(polygons)
        b = np.concatenate([np.roll(p, -1, axis=0) for p in polygons])
        self.a = a
        self.ab = b - a
        self.ab2 = np.maximum(np.einsum("ij,ij->i", self.ab, self.ab), 1e-18)
        self.ay, self.by = a[:, 1].copy(), b[:, 1].copy()
        sizes = [len(p) for p in polygons]
        self.sizes = np.asarray(sizes, dtype=np.intp)
        self.starts = np.cumsum([0] + sizes[:-1]).astype(np.intp)
        self.poly = np.repeat(np.arange(self.n), sizes)
        self.scale = float(np.max(np.abs(a)))

    def query(self, P: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Signed distance ``(N,)`` to the union of the polygons (negative inside) and the
        nearest boundary point ``(N, 2)``."""
        n_edges = len(self.a)
        if n_edges > DENSE_EDGES:
            ok = np.isfinite(P).all(axis=1)
            if ok.all():
                return self._query_indexed(P)
            sd = np.empty(P.shape[0])
            near = np.empty((P.shape[0], 2))
            sd[ok], near[ok] = self._query_indexed(P[ok])
            sd[~ok], near[~ok] = self._query_chunked(P[~ok])  # NaN in, NaN out, as ever
            return sd, near
        return self._query_chunked(P)

    def _query_chunked(self, P: FloatArray) -> tuple[FloatArray, FloatArray]:
        """:meth:`_query_dense` a chunk of points at a time (bounded temporaries)."""
        step = max(1, CHUNK // max(len(self.a), 1))
        if P.shape[0] <= step:
            return self._query_dense(P)
        sd = np.empty(P.shape[0])
        near = np.empty((P.shape[0], 2))
        for i in range(0, P.shape[0], step):
            sd[i : i + step], near[i : i + step] = self._query_dense(P[i : i + step])
        return sd, near

    def _query_dense(self, P: FloatArray) -> tuple[FloatArray, FloatArray]:
        """:meth:`query` evaluating every edge for every point: ``(N, E)`` temporaries."""
        dx = P[:, 0:1] - self.a[None, :, 0]  # (N, E)
        dy = P[:, 1:2] - self.a[None, :, 1]
        t = (dx * self.ab[:, 0] + dy * self.ab[:, 1]) / self.ab2
        np.clip(t, 0.0, 1.0, out=t)
        ex = dx - t * self.ab[:, 0]
        ey = dy - t * self.ab[:, 1]
        d2 = ex * ex + ey * ey
        # crossing number (ray towards +x) for the inside test
        py = P[:, 1:2]
        straddle = (self.ay > py) != (self.by > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            xint = self.a[:, 0] + (py - self.ay) * self.ab[:, 0] / self.ab[:, 1]
        cross = straddle & (P[:, 0:1] < xint)
        inside = (np.add.reduceat(cross, self.starts, axis=1) % 2).astype(bool)  # (N, n)
        rows = np.arange(P.shape[0])
        if inside.any():
            # inside a polygon: its own boundary decides (deepest polygon wins)
            pmin = np.sqrt(np.minimum.reduceat(d2, self.starts, axis=1))
            depth = np.where(inside, pmin, -1.0)
            k = np.argmax(depth, axis=1)
            ins = inside[rows, k]
            d2m = np.where(ins[:, None] & (self.poly[None, :] != k[:, None]), np.inf, d2)
        else:
            ins = np.zeros(P.shape[0], dtype=bool)
            d2m = d2
        e = np.argmin(d2m, axis=1)
        d = np.sqrt(d2m[rows, e])
        near = P - np.stack([ex[rows, e], ey[rows, e]], axis=1)
        return np.where(ins, -d, d), near

    # -- the indexed query: the same arithmetic on the few edges that can matter ------------

    def _pair_d2(
        self, P: FloatArray, pi: npt.NDArray[np.intp], ei: npt.NDArray[np.intp]
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``ex, ey, d2`` of point ``P[pi]`` to edge ``ei`` (pairs), as :meth:`_query_dense`
        computes them."""
        abx, aby = self.ab[ei, 0], self.ab[ei, 1]
        dx = P[pi, 0] - self.a[ei, 0]
        dy = P[pi, 1] - self.a[ei, 1]
        t = (dx * abx + dy * aby) / self.ab2[ei]
        np.clip(t, 0.0, 1.0, out=t)
        ex = dx - t * abx
        ey = dy - t * aby
        return ex, ey, ex * ex + ey * ey

    def _crosses(
        self, P: FloatArray, pi: npt.NDArray[np.intp], ei: npt.NDArray[np.intp]
    ) -> npt.NDArray[np.bool_]:
        """Whether edge ``ei`` crosses the ray from ``P[pi]`` towards +x (pairs), as
        :meth:`_query_dense` decides it."""
        py = P[pi, 1]
        ay = self.ay[ei]
        straddle = (ay > py) != (self.by[ei] > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            xint = self.a[ei, 0] + (py - ay) * self.ab[ei, 0] / self.ab[ei, 1]
        return straddle & (P[pi, 0] < xint)

    def _dense_nearest(
        self, P: FloatArray, ids: npt.NDArray[np.intp]
    ) -> tuple[npt.NDArray[np.intp], FloatArray]:
        """The first nearest edge among ``ids`` (ascending) and its squared distance, for
        every point of ``P``, evaluating them all (chunked)."""
        e_best = np.empty(len(P), dtype=np.intp)
        d2_best = np.empty(len(P))
        step = max(1, CHUNK // max(len(ids), 1))
        for i in range(0, len(P), step):
            Q = P[i : i + step]
            pi = np.repeat(np.arange(len(Q)), len(ids))
            _, _, d2 = self._pair_d2(Q, pi, np.tile(ids, len(Q)))
            d2 = d2.reshape(len(Q), len(ids))
            k = np.argmin(d2, axis=1)
            e_best[i : i + step] = ids[k]
            d2_best[i : i + step] = d2[np.arange(len(Q)), k]
        return e_best, d2_best

    def _nearest(self, P: FloatArray, samples: Samples) -> tuple[npt.NDArray[np.intp], FloatArray]:
        """The first nearest edge among ``samples.edges`` and its squared distance for every
        point of ``P`` -- what :meth:`_dense_nearest` gives, from the edges of the nearest
        samples: the nearest sample's edge bounds the distance ``u``; every edge as near
        has a sample within ``u + step / 2``; once the k-th nearest sample is farther, all
        of them are among the k."""
        n = len(P)
        e_best = np.empty(n, dtype=np.intp)
        d2_best = np.empty(n)
        todo = np.arange(n)
        k = 8
        big = np.iinfo(np.intp).max
        while len(todo):
            if k >= samples.n or k > 2048:
                e_best[todo], d2_best[todo] = self._dense_nearest(P[todo], samples.edges)
                break
            left = []
            step = max(1, CHUNK // (4 * k))
            for c in range(0, len(todo), step):
                rows = todo[c : c + step]
                Q = P[rows]
                dist, j = samples.tree.query(Q, k=k)
                ec = samples.edge[j]
                _, _, d2 = self._pair_d2(Q, np.repeat(np.arange(len(Q)), k), ec.ravel())
                d2 = d2.reshape(len(Q), k)
                m = d2.min(axis=1)
                r = np.sqrt(m) + 0.5 * samples.step
                r += 1e-6 * r + 1e-9 * (1.0 + self.scale + np.max(np.abs(Q), axis=1))
                done = dist[:, -1] > r
                e = np.where(d2 == m[:, None], ec, big).min(axis=1)
                e_best[rows[done]] = e[done]
                d2_best[rows[done]] = m[done]
                left.append(rows[~done])
            todo = np.concatenate(left)
            k *= 4
        return e_best, d2_best

    def _samples_of(self, p: int | None) -> Samples:
        """The sample index of polygon ``p`` (None: of all edges), built on first use."""
        if p is None or self.n == 1:
            if self._samples is None:
                self._samples = Samples(self.a, self.ab, np.arange(len(self.a)))
            return self._samples
        s = self._poly_samples.get(p)
        if s is None:
            lo = int(self.starts[p])
            s = self._poly_samples[p] = Samples(
                self.a, self.ab, np.arange(lo, lo + int(self.sizes[p]))
            )
        return s

    def _inside_pairs(self, P: FloatArray) -> _Pairs:
        """``(point, polygon)`` pairs, sorted, of every polygon that contains a point (odd
        crossing number, as :meth:`_query_dense` counts it)."""
        xlo, ylo, xhi, yhi = self._boxes()
        out_pt: list[npt.NDArray[np.intp]] = []
        out_poly: list[npt.NDArray[np.intp]] = []
        large: list[_Pairs] = []
        for pi, pj in self._polygon_buckets().pairs(P[:, 1]):
            px, py = P[pi, 0], P[pi, 1]
            # only polygons whose box holds the point can hold it (the slack covers rounding
            # of the crossing abscissa; a point left of the box crosses an even number)
            tol = 1e-9 * (1.0 + self.scale + np.abs(px))
            ok = (ylo[pj] <= py) & (py < yhi[pj])
            ok &= (xlo[pj] - tol <= px) & (px <= xhi[pj] + tol)
            pi, pj = pi[ok], pj[ok]
            small = self.sizes[pj] <= _SMALL_POLYGON
            large.append((pi[~small], pj[~small]))
            for hit_pt, hit_poly in self._inside_small(P, pi[small], pj[small]):
                out_pt.append(hit_pt)
                out_poly.append(hit_poly)
        if large:
            lpi = np.concatenate([x[0] for x in large])
            lpj = np.concatenate([x[1] for x in large])
            for p, where in groups(lpj):
                hit = self._inside_large(P, lpi[where], p)
                out_pt.append(hit)
                out_poly.append(np.full(len(hit), p, dtype=np.intp))
        if not out_pt:
            return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
        pt, poly = np.concatenate(out_pt), np.concatenate(out_poly)
        order = np.lexsort((poly, pt))
        return pt[order], poly[order]

    def _boxes(self) -> tuple[FloatArray, ...]:
        """``(xlo, ylo, xhi, yhi)`` of every polygon, computed on first use."""
        if not self._box:
            xs, ys = self.a[:, 0], self.a[:, 1]
            self._box = tuple(
                f.reduceat(v, self.starts)
                for f, v in ((np.minimum, xs), (np.minimum, ys), (np.maximum, xs), (np.maximum, ys))
            )
        return self._box

    def _polygon_buckets(self) -> Buckets:
        """The polygons' y extents in buckets, built on first use."""
        if self._poly_buckets is None:
            box = self._boxes()
            self._poly_buckets = Buckets(box[1], box[3])
        return self._poly_buckets

    def _inside_small(
        self, P: FloatArray, pi: npt.NDArray[np.intp], pj: npt.NDArray[np.intp]
    ) -> Iterable[_Pairs]:
        """The pairs of ``(point P[pi], small polygon pj)`` whose point is inside, testing
        every edge of the polygon, in bounded batches."""
        cnt = self.sizes[pj]
        for i0, i1 in pieces(cnt):
            c = cnt[i0:i1]
            ei = np.repeat(self.starts[pj[i0:i1]], c) + offsets(c)
            cross = self._crosses(P, np.repeat(pi[i0:i1], c), ei)
            seg = np.concatenate(([0], np.cumsum(c)[:-1]))
            odd = np.add.reduceat(cross, seg) % 2 == 1
            yield pi[i0:i1][odd], pj[i0:i1][odd]

    def _inside_large(
        self, P: FloatArray, pts: npt.NDArray[np.intp], p: int
    ) -> npt.NDArray[np.intp]:
        """The points ``pts`` (indices into ``P``) inside the large polygon ``p``, testing only
        the edges its bucket index says straddle each point's level."""
        lo = int(self.starts[p])
        buckets = self._edge_buckets.get(p)
        if buckets is None:
            ids = slice(lo, lo + int(self.sizes[p]))
            buckets = self._edge_buckets[p] = Buckets(
                np.minimum(self.ay[ids], self.by[ids]),
                np.maximum(self.ay[ids], self.by[ids]),
            )
        odd_count = np.zeros(len(pts), dtype=np.intp)
        for qi, qe in buckets.pairs(P[pts, 1]):
            cross = self._crosses(P, pts[qi], qe + lo)
            odd_count += np.bincount(qi[cross], minlength=len(pts))
        return pts[odd_count % 2 == 1]

    def _query_indexed(self, P: FloatArray) -> tuple[FloatArray, FloatArray]:
        """:meth:`query` through the indexes: the same numbers as :meth:`_query_dense`, with
        time and memory about linear in the points and the edges."""
        n = P.shape[0]
        e = np.empty(n, dtype=np.intp)
        ins = np.zeros(n, dtype=bool)
        pt, poly = self._inside_pairs(P)
        if len(pt):
            # the nearest edge of each containing polygon; the deepest polygon wins
            pe, pd2 = self._nearest_own_edges(P, pt, poly)
            depth = np.sqrt(pd2)
            order = np.lexsort((poly, -depth, pt))
            lead = order[np.concatenate(([True], pt[order][1:] != pt[order][:-1]))]
            e[pt[lead]] = pe[lead]
            ins[pt[lead]] = True
        rest = np.flatnonzero(~ins)
        if len(rest):
            e[rest] = self._nearest(P[rest], self._samples_of(None))[0]
        ex, ey, d2 = self._pair_d2(P, np.arange(n), e)
        d = np.sqrt(d2)
        near = P - np.stack([ex, ey], axis=1)
        return np.where(ins, -d, d), near

    def _nearest_own_edges(
        self, P: FloatArray, pt: npt.NDArray[np.intp], poly: npt.NDArray[np.intp]
    ) -> tuple[npt.NDArray[np.intp], FloatArray]:
        """For each pair ``(point P[pt], polygon poly)`` the polygon's first nearest edge and
        its squared distance: large polygons through their sample index, small ones edge by
        edge."""
        pe = np.empty(len(pt), dtype=np.intp)
        pd2 = np.empty(len(pt))
        small = self.sizes[poly] <= _SMALL_POLYGON
        big = np.flatnonzero(~small)
        for p, where in groups(poly[big]):
            sel = big[where]
            pe[sel], pd2[sel] = self._nearest(P[pt[sel]], self._samples_of(p))
        sel_all = np.flatnonzero(small)
        cnt_all = self.sizes[poly[sel_all]]
        for i0, i1 in pieces(cnt_all):  # every edge of each small polygon
            sel, cnt = sel_all[i0:i1], cnt_all[i0:i1]
            seg = np.concatenate(([0], np.cumsum(cnt)[:-1]))
            ei = np.repeat(self.starts[poly[sel]], cnt) + offsets(cnt)
            _, _, d2 = self._pair_d2(P, np.repeat(pt[sel], cnt), ei)
            m = np.minimum.reduceat(d2, seg)
            first = np.flatnonzero(d2 == np.repeat(m, cnt))
            pe[sel] = ei[first[np.searchsorted(first, seg)]]
            pd2[sel] = m
        return pe, pd2
