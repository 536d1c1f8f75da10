"""Collision-free paths of a disc (the robot's base footprint) through a 2D map.

In: a map, start and goal (world frame, metres), the disc's radius and the clearance to keep;
out: a path ``(k, 2)`` of world points (the straight line when it is free, else a shortcut
grid path) or None when there is none."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import dijkstra

from imfurn._types import BoolArray, FloatArray, Points2
from imfurn.errors import InputError
from imfurn.planning.maps.polygons import point

if TYPE_CHECKING:
    from imfurn.planning.maps.map2d import Map2D

__all__ = ["shortest_path"]

# how far round start and goal a path is searched when the whole map is too large a grid (m)
_LOCAL_MARGIN = 5.0
# the 4 neighbour directions (row, column) whose two senses make the 8-connected grid
_NEIGHBOURS = ((0, 1), (1, 0), (1, 1), (1, -1))


def shortest_path(
    world_map: Map2D,
    start: Any,
    goal: Any,
    radius: float,
    *,
    clearance: float = 0.0,
    resolution: float = 0.05,
    margin: float = 1.0,
    extra: Sequence[FloatArray] | None = None,
    max_cells: int = 400_000,
) -> Points2 | None:
    """A collision-free path ``(k, 2)`` (world) for a disc of ``radius`` from ``start``
    to ``goal`` keeping ``clearance`` to every obstacle of ``world_map``, or None when there
    is none; also the method ``Map2D.shortest_path``.

    Straight line when it is free; else Dijkstra on an 8-connected grid of
    ``resolution`` over the bounding box of start, goal and obstacles grown by
    ``margin`` (cells cost their length plus a penalty near obstacles), then shortcut
    by straight segments that keep the clearance.  When that grid would exceed
    ``max_cells`` (a map much larger than the way) the grid covers start, goal and
    ``extra`` grown by 5 m (at least ``margin``) instead; InputError when even that is too
    large (or the straight line needs more than
    :data:`~imfurn.planning.maps.limits.MAX_SEGMENT_SAMPLES` samples).
    """
    s, g = _checked_ends(start, goal, radius, clearance, resolution, margin)
    need = radius + clearance
    ends = world_map.signed_distance(np.stack([s, g]), extra)
    if ends[0] < need - 1e-9 or ends[1] < need - 1e-9:
        return None
    if world_map.segment_clearance(s, g, radius, resolution / 2, extra) >= clearance:
        return np.stack([s, g])
    lo, nx, ny = _search_box(world_map, s, g, need, margin, resolution, extra, max_cells)
    grid = _PathGrid(world_map, lo, nx, ny, resolution, radius, clearance, extra)
    cells = grid.path(s, g)
    if cells is None:
        return None
    path = np.vstack([s, cells, g])
    return _shortcut(world_map, path, radius, clearance, resolution, extra)


def _checked_ends(
    start: Any, goal: Any, radius: float, clearance: float, resolution: float, margin: float
) -> tuple[FloatArray, FloatArray]:
    """Start and goal as world points ``(2,)`` (the first two numbers of each), the sizes
    checked; InputError naming the argument otherwise."""
    s = point(np.asarray(start, dtype=np.float64).ravel()[:2], "start")
    g = point(np.asarray(goal, dtype=np.float64).ravel()[:2], "goal")
    for name, v in (("radius", radius), ("clearance", clearance), ("margin", margin)):
        if not math.isfinite(v) or (name != "clearance" and v < 0.0):
            raise InputError(f"{name} must be finite (and >= 0), got {v}", field=name)
    if not (math.isfinite(resolution) and resolution > 0.0):
        raise InputError(
            f"resolution must be finite and positive (m), got {resolution}",
            field="resolution",
        )
    return s, g


def _search_box(
    world_map: Map2D,
    s: FloatArray,
    g: FloatArray,
    need: float,
    margin: float,
    resolution: float,
    extra: Sequence[FloatArray] | None,
    max_cells: int,
) -> tuple[FloatArray, int, int]:
    """The lower corner and the cells ``(nx, ny)`` of the search grid: the box of start, goal,
    ``extra`` and the map's obstacles grown by ``margin + need``; round start, goal and
    ``extra`` only when that exceeds ``max_cells`` (InputError when even that does)."""
    pts = [s[None], g[None]]
    if extra:
        pts.extend(np.asarray(p, dtype=np.float64) for p in extra)
    near = np.concatenate(pts)
    b = world_map.bounds()
    if b is not None:
        pts.append(np.array([[b[0], b[1]], [b[2], b[3]]]))
    allp = np.concatenate(pts)
    lo = allp.min(axis=0) - margin - need
    hi = allp.max(axis=0) + margin + need
    nx, ny = _grid_size(lo, hi, resolution)
    if nx * ny <= max_cells:
        return lo, nx, ny
    # a map much larger than the way: search round start and goal only
    grow = max(margin, _LOCAL_MARGIN) + need
    lo_l, hi_l = near.min(axis=0) - grow, near.max(axis=0) + grow
    nx_l, ny_l = _grid_size(lo_l, hi_l, resolution)
    if nx_l * ny_l > max_cells:
        raise InputError(
            f"path grid of {nx} x {ny} cells exceeds {max_cells}; use a coarser resolution",
            field="resolution",
        )
    return lo_l, nx_l, ny_l


def _grid_size(lo: FloatArray, hi: FloatArray, resolution: float) -> tuple[int, int]:
    """Cells ``(nx, ny)`` of a grid of ``resolution`` from ``lo`` to ``hi``; huge (not an
    error) when the span is not finite."""
    span = (hi - lo) / resolution
    if not np.all(np.isfinite(span)):
        return 1 << 62, 1 << 62
    return int(math.ceil(span[0])) + 1, int(math.ceil(span[1])) + 1


class _PathGrid:
    """An 8-connected grid of world points from ``lo`` (``nx`` x ``ny`` cells of
    ``resolution``): a cell is free when the disc keeps ``clearance`` there; moving between
    free cells costs its length plus a penalty near obstacles."""

    def __init__(
        self,
        world_map: Map2D,
        lo: FloatArray,
        nx: int,
        ny: int,
        resolution: float,
        radius: float,
        clearance: float,
        extra: Sequence[FloatArray] | None,
    ) -> None:
        self.nx, self.ny, self.resolution = nx, ny, resolution
        xs = lo[0] + resolution * np.arange(nx)
        ys = lo[1] + resolution * np.arange(ny)
        X, Y = np.meshgrid(xs, ys)
        self.cells: Points2 = np.stack([X.ravel(), Y.ravel()], axis=1)
        self.clear: FloatArray = world_map.signed_distance(self.cells, extra) - radius
        self.free: BoolArray = self.clear >= clearance

    def graph(self) -> csr_matrix:
        """The grid's weighted adjacency between free cells (both directions)."""
        nx, ny, free = self.nx, self.ny, self.free
        idx = np.arange(nx * ny).reshape(ny, nx)
        penalty = 1.0 + 2.0 * np.clip((0.3 - self.clear) / 0.3, 0.0, 1.0)
        rows, cols, cost = [], [], []
        for di, dj in _NEIGHBOURS:
            a = idx[0 : ny - di, max(0, -dj) : nx - max(0, dj)]
            bb = idx[di:ny, max(0, dj) : nx - max(0, -dj)]
            a, bb = a.ravel(), bb.ravel()
            ok = free[a] & free[bb]
            a, bb = a[ok], bb[ok]
            w = self.resolution * math.hypot(di, dj) * 0.5 * (penalty[a] + penalty[bb])
            rows += [a, bb]
            cols += [bb, a]
            cost += [w, w]
        n = nx * ny
        return coo_matrix(
            (np.concatenate(cost), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
        ).tocsr()

    def nearest_free(self, p: FloatArray) -> int | None:
        """The free cell nearest ``p`` if it is within two cells, else None."""
        d = np.linalg.norm(self.cells - p, axis=1)
        d[~self.free] = np.inf
        k = int(np.argmin(d))
        return k if np.isfinite(d[k]) and d[k] < 2 * self.resolution else None

    def path(self, s: FloatArray, g: FloatArray) -> Points2 | None:
        """The cells ``(k, 2)`` of the cheapest way (Dijkstra) from the free cell nearest
        ``s`` to the one nearest ``g``, or None."""
        ks, kg = self.nearest_free(s), self.nearest_free(g)
        if ks is None or kg is None:
            return None
        dist, pred = dijkstra(self.graph(), indices=ks, return_predecessors=True)
        if not np.isfinite(dist[kg]):
            return None
        chain = [kg]
        while chain[-1] != ks:
            chain.append(int(pred[chain[-1]]))
        return self.cells[chain[::-1]]


def _shortcut(
    world_map: Map2D,
    path: Points2,
    radius: float,
    clearance: float,
    resolution: float,
    extra: Sequence[FloatArray] | None,
) -> Points2:
    """``path`` with every run of points replaced by the longest straight segment from its
    first point that keeps ``clearance``."""
    out = [path[0]]
    i = 0
    n = len(path)
    while i < n - 1:
        j = n - 1
        while j > i + 1:
            if (
                world_map.segment_clearance(path[i], path[j], radius, resolution / 2, extra)
                >= clearance
            ):
                break
            j -= 1
        out.append(path[j])
        i = j
    return np.array(out)
