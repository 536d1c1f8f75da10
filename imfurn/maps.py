"""2D maps of the robot's surroundings: obstacle polygons and/or an occupancy grid.

A :class:`Map2D` lives in the planar **world** frame (x, y in metres, z up; the floor is
z = 0).  It answers vectorised clearance queries -- the signed distance of points to the
nearest obstacle (negative inside) and its gradient -- and finds collision-free paths for a
disc-shaped robot base on a grid (:meth:`Map2D.shortest_path`).

Obstacles are simple polygons (convex or not; either orientation), each with an optional
``height`` (top above the floor, ``None`` = floor to ceiling), and/or an occupancy grid.
Polygons are exact; the grid's distance field is the Euclidean distance transform of its
cells, interpolated bilinearly.

JSON format (:meth:`Map2D.load` / :meth:`Map2D.save`; validated, errors name the field)::

    {
      "format": "imfurn-map2d", "version": "1.0", "frame": "world",
      "obstacles": [
        {"name": "carcass", "polygon": [[x, y], ...], "height": 0.8},
        {"name": "wall", "polygon": [[x, y], ...]}
      ],
      "grid": {"origin": [x0, y0], "resolution": 0.05,
               "rows": ["..##..", "......"]}          # or "data": [[0, 1, ...], ...]
    }

Grid rows go along +x, the first row is the lowest y: cell ``(i, j)`` covers
``x in [x0 + j r, x0 + (j + 1) r]``, ``y in [y0 + i r, y0 + (i + 1) r]``.  In ``rows``
``#`` (or any character other than ``.``, ``0`` or space) is occupied; in ``data`` a value
``>= 0.5`` is occupied.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from imfurn._files import atomic_write_text, read_json
from imfurn.errors import FormatError, InputError

__all__ = ["Map2D", "MapObstacle", "OccupancyGrid", "MAP_FORMAT", "MAP_VERSION"]

FloatArray = npt.NDArray[np.float64]
MAP_FORMAT = "imfurn-map2d"
MAP_VERSION = "1.0"
_FAR = 1e6  # distance reported when a map has no obstacle at all (m)


# --------------------------------------------------------------------------------------------
# on-disk models
# --------------------------------------------------------------------------------------------


class MapObstacle(BaseModel):
    """One obstacle polygon in the world frame (x, y in metres)."""

    model_config = ConfigDict(extra="forbid")

    name: str = ""
    polygon: list[tuple[float, float]] = Field(min_length=3)
    height: float | None = Field(
        None, gt=0, description="top of the obstacle above the floor (m); None: full height"
    )

    @field_validator("polygon")
    @classmethod
    def _finite_area(cls, pts: list[tuple[float, float]]) -> list[tuple[float, float]]:
        arr = np.asarray(pts, dtype=np.float64)
        if not np.all(np.isfinite(arr)):
            raise ValueError("polygon has non-finite coordinates")
        if abs(_area(arr)) < 1e-12:
            raise ValueError("polygon has zero area")
        return pts


class OccupancyGrid(BaseModel):
    """An occupancy grid in the world frame; see the module docstring for the layout."""

    model_config = ConfigDict(extra="forbid")

    origin: tuple[float, float]
    resolution: float = Field(gt=0)
    rows: list[str] | None = None
    data: list[list[float]] | None = None

    def occupied(self) -> npt.NDArray[np.bool_]:
        """Boolean array ``(ny, nx)``: True where a cell is occupied."""
        if (self.rows is None) == (self.data is None):
            raise ValueError("give exactly one of 'rows' and 'data'")
        if self.rows is not None:
            widths = {len(r) for r in self.rows}
            if len(widths) != 1 or 0 in widths:
                raise ValueError("all rows must have the same, non-zero length")
            return np.array([[c not in ".0 " for c in r] for r in self.rows], dtype=bool)
        arr = np.asarray(self.data, dtype=np.float64)
        if arr.ndim != 2 or arr.size == 0 or not np.all(np.isfinite(arr)):
            raise ValueError("data must be a non-empty rectangular array of finite numbers")
        return arr >= 0.5


class MapFile(BaseModel):
    """The JSON document of a :class:`Map2D`."""

    model_config = ConfigDict(extra="forbid")

    format: Literal["imfurn-map2d"] = MAP_FORMAT
    version: str = MAP_VERSION
    frame: str = "world"
    obstacles: list[MapObstacle] = Field(default_factory=list)
    grid: OccupancyGrid | None = None


# --------------------------------------------------------------------------------------------
# polygon helpers
# --------------------------------------------------------------------------------------------


def _area(poly: FloatArray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _as_polygon(poly: Any, where: str) -> FloatArray:
    arr = np.asarray(poly, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 3:
        raise InputError(f"a polygon must be (k >= 3, 2), got shape {arr.shape}", field=where)
    if not np.all(np.isfinite(arr)):
        raise InputError("polygon has non-finite coordinates", field=where)
    if np.allclose(arr[0], arr[-1]) and arr.shape[0] > 3:
        arr = arr[:-1]  # closed ring given: drop the repeated vertex
    return arr


class _Edges:
    """All edges of a set of polygons, packed for vectorised distance queries."""

    __slots__ = ("a", "ab", "ab2", "ay", "by", "starts", "poly", "n")

    def __init__(self, polygons: Sequence[FloatArray]) -> None:
        self.n = len(polygons)
        if self.n == 0:
            self.a = self.ab = np.zeros((0, 2))
            self.ab2 = self.ay = self.by = np.zeros(0)
            self.starts = self.poly = np.zeros(0, dtype=np.intp)
            return
        a = np.concatenate(polygons)
        b = np.concatenate([np.roll(p, -1, axis=0) for p in polygons])
        self.a = a
        self.ab = b - a
        self.ab2 = np.maximum(np.einsum("ij,ij->i", self.ab, self.ab), 1e-18)
        self.ay, self.by = a[:, 1].copy(), b[:, 1].copy()
        sizes = [len(p) for p in polygons]
        self.starts = np.cumsum([0] + sizes[:-1]).astype(np.intp)
        self.poly = np.repeat(np.arange(self.n), sizes)

    def query(self, P: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Signed distance ``(N,)`` to the union of the polygons (negative inside) and the
        nearest boundary point ``(N, 2)``."""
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


# --------------------------------------------------------------------------------------------
# the map
# --------------------------------------------------------------------------------------------


class Map2D:
    """Obstacles in the planar world frame: polygons and/or an occupancy grid.

    ``polygons`` are ``(k, 2)`` arrays of vertices (x, y) in metres in the world frame;
    ``names`` and ``heights`` (top above the floor, ``None`` = full height) are optional, one
    per polygon.  Queries are vectorised over points; the map is immutable
    (:meth:`with_polygons` returns a new one).
    """

    def __init__(
        self,
        polygons: Iterable[Any] = (),
        *,
        names: Sequence[str] | None = None,
        heights: Sequence[float | None] | None = None,
        grid: OccupancyGrid | None = None,
    ) -> None:
        polys = [_as_polygon(p, f"polygons[{i}]") for i, p in enumerate(polygons)]
        n = len(polys)
        self.polygons: tuple[FloatArray, ...] = tuple(polys)
        """Obstacle polygons, world frame, metres."""
        self.names: tuple[str, ...] = tuple(names) if names is not None else ("",) * n
        self.heights: tuple[float | None, ...] = (
            tuple(heights) if heights is not None else (None,) * n
        )
        if len(self.names) != n or len(self.heights) != n:
            raise InputError("names and heights need one entry per polygon", field="polygons")
        self._edges = _Edges(polys)
        self.grid: OccupancyGrid | None = grid
        self._grid_field: tuple[FloatArray, FloatArray, FloatArray] | None = None
        if grid is not None:
            try:
                occ = grid.occupied()
            except ValueError as exc:
                raise InputError(str(exc), field="grid") from exc
            self._grid_field = _grid_sdf(occ, grid.resolution)
            self._grid_occ = occ

    # -- construction / IO -------------------------------------------------------------------

    @classmethod
    def from_dict(cls, data: Any, *, source: str = "<map>") -> Map2D:
        """Validate a JSON-like mapping (see the module docstring); raises
        :class:`~imfurn.errors.FormatError` naming the field."""
        try:
            doc = MapFile.model_validate(data)
        except ValidationError as exc:
            err = exc.errors()[0]
            loc = ".".join(str(p) for p in err["loc"]) or None
            raise FormatError(
                str(err["msg"]).removeprefix("Value error, "), source=source, field=loc
            ) from exc
        try:
            return cls(
                [o.polygon for o in doc.obstacles],
                names=[o.name for o in doc.obstacles],
                heights=[o.height for o in doc.obstacles],
                grid=doc.grid,
            )
        except InputError as exc:
            raise FormatError(str(exc), source=source) from exc

    @classmethod
    def load(cls, path: str | Path) -> Map2D:
        """Read a map from a JSON file; :class:`~imfurn.errors.FormatError` on bad content."""
        return cls.from_dict(read_json(path, "map"), source=str(path))

    def to_dict(self) -> dict[str, Any]:
        """The JSON document of this map."""
        doc = MapFile(
            obstacles=[
                MapObstacle(name=n, polygon=[tuple(map(float, v)) for v in p], height=h)
                for p, n, h in zip(self.polygons, self.names, self.heights, strict=True)
            ],
            grid=self.grid,
        )
        return doc.model_dump(mode="json", exclude_none=True)

    def save(self, path: str | Path) -> None:
        """Write the map as JSON (to a temporary file renamed into place)."""
        atomic_write_text(Path(path), json.dumps(self.to_dict(), indent=1))

    def with_polygons(
        self,
        polygons: Iterable[Any],
        names: Sequence[str] | None = None,
        heights: Sequence[float | None] | None = None,
    ) -> Map2D:
        """A new map with extra obstacle polygons (world frame) added."""
        extra = list(polygons)
        names = list(names) if names is not None else [""] * len(extra)
        heights = list(heights) if heights is not None else [None] * len(extra)
        out = Map2D(
            [*self.polygons, *extra],
            names=[*self.names, *names],
            heights=[*self.heights, *heights],
        )
        out.grid, out._grid_field = self.grid, self._grid_field
        if self._grid_field is not None:
            out._grid_occ = self._grid_occ
        return out

    def __repr__(self) -> str:
        g = "" if self.grid is None else f", grid {self._grid_occ.shape[::-1]}"
        return f"Map2D({len(self.polygons)} polygons{g})"

    @property
    def empty(self) -> bool:
        """True when the map holds no obstacle."""
        return not self.polygons and (self.grid is None or not self._grid_occ.any())

    def bounds(self) -> tuple[float, float, float, float] | None:
        """``(xmin, ymin, xmax, ymax)`` of every obstacle (and the grid), or None if empty."""
        pts = [p for p in self.polygons]
        if self.grid is not None:
            ny, nx = self._grid_occ.shape
            x0, y0 = self.grid.origin
            r = self.grid.resolution
            pts.append(np.array([[x0, y0], [x0 + nx * r, y0 + ny * r]]))
        if not pts:
            return None
        allp = np.concatenate(pts)
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))

    # -- queries -----------------------------------------------------------------------------

    def signed_distance(self, points: Any, extra: Sequence[FloatArray] | None = None) -> FloatArray:
        """Signed distance (m) of world points ``(N, 2)`` (or one ``(2,)``) to the nearest
        obstacle: positive outside, negative inside.  ``extra`` polygons (world frame) count
        as obstacles for this query only (e.g. a moving front board)."""
        return self.distance_and_gradient(points, extra)[0]

    def distance_and_gradient(
        self, points: Any, extra: Sequence[FloatArray] | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """Signed distance ``(N,)`` and its gradient ``(N, 2)`` (unit vector pointing away
        from the nearest obstacle, world axes) at world points ``(N, 2)``; see
        :meth:`signed_distance`.  A single ``(2,)`` point gives shapes ``()`` and ``(2,)``."""
        P = np.asarray(points, dtype=np.float64)
        single = P.ndim == 1
        P = np.atleast_2d(P)
        if P.shape[1] != 2:
            raise InputError(f"points must be (N, 2), got {np.shape(points)}", field="points")
        n = P.shape[0]
        sd = np.full(n, _FAR)
        grad = np.zeros((n, 2))
        grad[:, 0] = 1.0
        edge_sets = [self._edges] if self._edges.n else []
        if extra:
            edge_sets.append(_Edges([_as_polygon(p, "extra") for p in extra]))
        for edges in edge_sets:
            sk, near = edges.query(P)
            better = sk < sd
            if better.any():
                diff = P - near
                norm = np.linalg.norm(diff, axis=1)
                g = diff / np.maximum(norm, 1e-12)[:, None]
                g = np.where((sk < 0)[:, None], -g, g)
                sd = np.where(better, sk, sd)
                grad = np.where(better[:, None], g, grad)
        if self._grid_field is not None:
            gs, gg = self._grid_query(P)
            better = gs < sd
            sd = np.where(better, gs, sd)
            grad = np.where(better[:, None], gg, grad)
        if single:
            return sd[0], grad[0]
        return sd, grad

    def _grid_query(self, P: FloatArray) -> tuple[FloatArray, FloatArray]:
        assert self.grid is not None and self._grid_field is not None
        field, gx, gy = self._grid_field
        r = self.grid.resolution
        x0, y0 = self.grid.origin
        ny, nx = field.shape
        # cell centres at x0 + (j + 0.5) r
        u = (P[:, 0] - x0) / r - 0.5
        v = (P[:, 1] - y0) / r - 0.5
        uc = np.clip(u, 0.0, nx - 1.0)
        vc = np.clip(v, 0.0, ny - 1.0)
        j0 = np.minimum(np.floor(uc).astype(np.intp), max(nx - 2, 0))
        i0 = np.minimum(np.floor(vc).astype(np.intp), max(ny - 2, 0))
        j1 = np.minimum(j0 + 1, nx - 1)
        i1 = np.minimum(i0 + 1, ny - 1)
        fu, fv = uc - j0, vc - i0

        def lerp(a: FloatArray) -> FloatArray:
            return (
                a[i0, j0] * (1 - fu) * (1 - fv)
                + a[i0, j1] * fu * (1 - fv)
                + a[i1, j0] * (1 - fu) * fv
                + a[i1, j1] * fu * fv
            )

        sd = lerp(field)
        g = np.stack([lerp(gx), lerp(gy)], axis=1)
        # outside the grid: free space, distance grows with the distance to the grid's edge
        out = np.hypot((u - uc) * r, (v - vc) * r)
        sd = sd + out
        norm = np.linalg.norm(g, axis=1)
        g = np.where(norm[:, None] > 1e-9, g / np.maximum(norm, 1e-12)[:, None], [1.0, 0.0])
        return sd, g

    def disc_clearance(
        self, centers: Any, radius: float, extra: Sequence[FloatArray] | None = None
    ) -> FloatArray:
        """Clearance (m) of discs of ``radius`` centred at world points ``(N, 2)``: the
        signed distance minus the radius (negative = overlap)."""
        return self.signed_distance(centers, extra) - radius

    def segment_clearance(
        self,
        a: Any,
        b: Any,
        radius: float = 0.0,
        step: float = 0.02,
        extra: Sequence[FloatArray] | None = None,
    ) -> float:
        """Smallest clearance of a disc of ``radius`` swept from ``a`` to ``b`` (world),
        sampled every ``step`` metres."""
        a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
        n = max(2, int(math.ceil(float(np.linalg.norm(b - a)) / step)) + 1)
        t = np.linspace(0.0, 1.0, n)[:, None]
        return float(np.min(self.disc_clearance(a + t * (b - a), radius, extra)))

    # -- paths -------------------------------------------------------------------------------

    def shortest_path(
        self,
        start: Any,
        goal: Any,
        radius: float,
        *,
        clearance: float = 0.0,
        resolution: float = 0.05,
        margin: float = 1.0,
        extra: Sequence[FloatArray] | None = None,
        max_cells: int = 400_000,
    ) -> FloatArray | None:
        """A collision-free path ``(k, 2)`` (world) for a disc of ``radius`` from ``start``
        to ``goal`` keeping ``clearance`` to every obstacle, or None when there is none.

        Straight line when it is free; else Dijkstra on an 8-connected grid of
        ``resolution`` over the bounding box of start, goal and obstacles grown by
        ``margin`` (cells cost their length plus a penalty near obstacles), then shortcut
        by straight segments that keep the clearance.  Raises InputError when the grid
        would exceed ``max_cells``.
        """
        s = np.asarray(start, dtype=np.float64)[:2]
        g = np.asarray(goal, dtype=np.float64)[:2]
        need = radius + clearance
        ends = self.signed_distance(np.stack([s, g]), extra)
        if ends[0] < need - 1e-9 or ends[1] < need - 1e-9:
            return None
        if self.segment_clearance(s, g, radius, resolution / 2, extra) >= clearance:
            return np.stack([s, g])
        pts = [s[None], g[None]]
        b = self.bounds()
        if b is not None:
            pts.append(np.array([[b[0], b[1]], [b[2], b[3]]]))
        if extra:
            pts.extend(np.asarray(p, dtype=np.float64) for p in extra)
        allp = np.concatenate(pts)
        lo = allp.min(axis=0) - margin - need
        hi = allp.max(axis=0) + margin + need
        nx = int(math.ceil((hi[0] - lo[0]) / resolution)) + 1
        ny = int(math.ceil((hi[1] - lo[1]) / resolution)) + 1
        if nx * ny > max_cells:
            raise InputError(
                f"path grid of {nx} x {ny} cells exceeds {max_cells}; use a coarser resolution",
                field="resolution",
            )
        xs = lo[0] + resolution * np.arange(nx)
        ys = lo[1] + resolution * np.arange(ny)
        X, Y = np.meshgrid(xs, ys)
        cells = np.stack([X.ravel(), Y.ravel()], axis=1)
        clear = self.signed_distance(cells, extra) - radius
        free = clear >= clearance
        idx = np.arange(nx * ny).reshape(ny, nx)
        penalty = 1.0 + 2.0 * np.clip((0.3 - clear) / 0.3, 0.0, 1.0)
        rows, cols, cost = [], [], []
        for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
            a = idx[0 : ny - di, max(0, -dj) : nx - max(0, dj)]
            bb = idx[di:ny, max(0, dj) : nx - max(0, -dj)]
            a, bb = a.ravel(), bb.ravel()
            ok = free[a] & free[bb]
            a, bb = a[ok], bb[ok]
            w = resolution * math.hypot(di, dj) * 0.5 * (penalty[a] + penalty[bb])
            rows += [a, bb]
            cols += [bb, a]
            cost += [w, w]
        n = nx * ny
        graph = coo_matrix(
            (np.concatenate(cost), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
        ).tocsr()

        def nearest_free(p: FloatArray) -> int | None:
            d = np.linalg.norm(cells - p, axis=1)
            d[~free] = np.inf
            k = int(np.argmin(d))
            return k if np.isfinite(d[k]) and d[k] < 2 * resolution else None

        ks, kg = nearest_free(s), nearest_free(g)
        if ks is None or kg is None:
            return None
        dist, pred = dijkstra(graph, indices=ks, return_predecessors=True)
        if not np.isfinite(dist[kg]):
            return None
        chain = [kg]
        while chain[-1] != ks:
            chain.append(int(pred[chain[-1]]))
        path = np.vstack([s, cells[chain[::-1]], g])
        return self._shortcut(path, radius, clearance, resolution, extra)

    def _shortcut(
        self,
        path: FloatArray,
        radius: float,
        clearance: float,
        resolution: float,
        extra: Sequence[FloatArray] | None,
    ) -> FloatArray:
        out = [path[0]]
        i = 0
        n = len(path)
        while i < n - 1:
            j = n - 1
            while j > i + 1:
                if (
                    self.segment_clearance(path[i], path[j], radius, resolution / 2, extra)
                    >= clearance
                ):
                    break
                j -= 1
            out.append(path[j])
            i = j
        return np.array(out)


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def _grid_sdf(occ: npt.NDArray[np.bool_], res: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Signed distance (m) at cell centres (positive in free cells) and its gradient."""
    if not occ.any():
        field = np.full(occ.shape, _FAR)
        return field, np.zeros(occ.shape), np.zeros(occ.shape)
    outside = ndimage.distance_transform_edt(~occ) * res
    inside = ndimage.distance_transform_edt(occ) * res
    # boundary between cells lies half a cell from either centre
    field = np.where(occ, -(inside - 0.5 * res), outside - 0.5 * res)
    if min(occ.shape) >= 2:
        gy, gx = np.gradient(field, res)
    else:
        gy = gx = np.zeros(occ.shape)
    return field, gx, gy


