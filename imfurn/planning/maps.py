"""2D maps of the robot's surroundings: obstacle polygons and/or an occupancy grid.

A :class:`Map2D` lives in the planar **world** frame (x, y in metres, z up; the floor is
z = 0).  It answers vectorised clearance queries -- the signed distance of points to the
nearest obstacle (negative inside) and its gradient -- and finds collision-free paths for a
disc-shaped robot base on a grid (:meth:`Map2D.shortest_path`).

Obstacles are simple polygons (convex or not; either orientation; not crossing or touching
themselves), each with an optional ``height`` (top above the floor, ``None`` = floor to
ceiling), and/or an occupancy grid.  Polygons are exact; the grid's distance field is the
Euclidean distance transform of its cells, interpolated bilinearly.  Queries on maps with many
edges use a spatial index over the edges, so time and memory grow about linearly with the
map's size and the number of points asked for (the answers are the same as without it).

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

Limits (checked before anything is built): at most :data:`MAX_MAP_OBJECTS` obstacles and
:data:`MAX_MAP_VERTICES` polygon vertices in all, :data:`MAX_GRID_CELLS` grid cells, and every
coordinate (the grid's extent included) within :data:`MAX_MAP_COORD` metres of the origin;
heights and the grid resolution are finite and positive.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from imfurn._files import atomic_write_text, read_json
from imfurn.errors import FormatError, InputError

__all__ = [
    "MAP_FORMAT",
    "MAP_VERSION",
    "MAX_GRID_CELLS",
    "MAX_MAP_COORD",
    "MAX_MAP_OBJECTS",
    "MAX_MAP_VERTICES",
    "MAX_SEGMENT_SAMPLES",
    "Map2D",
    "MapObstacle",
    "OccupancyGrid",
]

FloatArray = npt.NDArray[np.float64]
MAP_FORMAT = "imfurn-map2d"
MAP_VERSION = "1.0"
_FAR = 1e6  # distance reported when a map has no obstacle at all (m)

#: most obstacles in one map
MAX_MAP_OBJECTS = 100_000
#: most polygon vertices in one map, all obstacles together
MAX_MAP_VERTICES = 1_000_000
#: most cells of a map's occupancy grid
MAX_GRID_CELLS = 10_000_000
#: largest absolute coordinate (m) of a map (polygon vertices, the grid's extent)
MAX_MAP_COORD = 1e6
#: most points :meth:`Map2D.segment_clearance` samples along one segment
MAX_SEGMENT_SAMPLES = 2_000_000

# points x edges evaluated at once (bounds the temporaries of a query to some 100 MB)
_CHUNK = 1 << 20
# up to this many edges a query evaluates every edge for every point; above, an index
_DENSE_EDGES = 512
# polygons of up to this many edges are evaluated edge by edge in the indexed query
_SMALL_POLYGON = 64
# candidate edge pairs tested at most when checking that a polygon does not cross itself
_MAX_PAIR_TESTS = 50_000_000


# --------------------------------------------------------------------------------------------
# on-disk models
# --------------------------------------------------------------------------------------------


class MapObstacle(BaseModel):
    """One obstacle polygon in the world frame (x, y in metres): a simple polygon (it does not
    cross or touch itself) of non-zero area."""

    model_config = ConfigDict(extra="forbid")

    name: str = ""
    polygon: list[tuple[float, float]] = Field(min_length=3)
    height: float | None = Field(
        None,
        gt=0,
        allow_inf_nan=False,
        description="top of the obstacle above the floor (m); None: full height",
    )

    @field_validator("polygon")
    @classmethod
    def _finite_area(cls, pts: list[tuple[float, float]]) -> list[tuple[float, float]]:
        arr = _closed_ring_dropped(np.asarray(pts, dtype=np.float64))
        problem = _polygon_problem(arr, simple=False)  # simplicity: checked by the map
        if problem is not None:
            raise ValueError(problem)
        return pts


class OccupancyGrid(BaseModel):
    """An occupancy grid in the world frame; see the module docstring for the layout.

    Exactly one of ``rows`` and ``data``; at most :data:`MAX_GRID_CELLS` cells; the grid
    lies within :data:`MAX_MAP_COORD` of the origin."""

    model_config = ConfigDict(extra="forbid")

    origin: tuple[float, float]
    resolution: float = Field(gt=0, allow_inf_nan=False)
    rows: list[str] | None = None
    data: list[list[float]] | None = None

    @field_validator("origin")
    @classmethod
    def _finite_origin(cls, origin: tuple[float, float]) -> tuple[float, float]:
        if not all(math.isfinite(v) and abs(v) <= MAX_MAP_COORD for v in origin):
            raise ValueError(
                f"origin must be finite and within {MAX_MAP_COORD:g} m of the world origin, "
                f"got {list(origin)}"
            )
        return origin

    @field_validator("rows")
    @classmethod
    def _rectangular_rows(cls, rows: list[str] | None) -> list[str] | None:
        if rows is None:
            return rows
        _check_cells(len(rows), max((len(r) for r in rows), default=0))
        widths = {len(r) for r in rows}
        if len(widths) != 1 or 0 in widths:
            raise ValueError("all rows must have the same, non-zero length")
        return rows

    @field_validator("data")
    @classmethod
    def _rectangular_data(cls, data: list[list[float]] | None) -> list[list[float]] | None:
        if data is None:
            return data
        _check_cells(len(data), max((len(r) for r in data), default=0))
        widths = {len(r) for r in data}
        if len(widths) != 1 or 0 in widths:
            raise ValueError("data must be a non-empty rectangular array of finite numbers")
        if not all(math.isfinite(v) for r in data for v in r):
            raise ValueError("data must be a non-empty rectangular array of finite numbers")
        return data

    @model_validator(mode="after")
    def _one_layout(self) -> OccupancyGrid:
        if (self.rows is None) == (self.data is None):
            raise ValueError("give exactly one of 'rows' and 'data'")
        ny, nx = self.shape
        x0, y0 = self.origin
        far = max(abs(x0), abs(y0), abs(x0 + nx * self.resolution), abs(y0 + ny * self.resolution))
        if not far <= MAX_MAP_COORD:
            raise ValueError(
                f"the grid ({nx} x {ny} cells of {self.resolution:g} m) reaches beyond "
                f"{MAX_MAP_COORD:g} m of the world origin"
            )
        return self

    @property
    def shape(self) -> tuple[int, int]:
        """``(ny, nx)``: rows and columns."""
        if self.rows is not None:
            return len(self.rows), len(self.rows[0]) if self.rows else 0
        data = self.data or []
        return len(data), len(data[0]) if data else 0

    def occupied(self) -> npt.NDArray[np.bool_]:
        """Boolean array ``(ny, nx)``: True where a cell is occupied."""
        if (self.rows is None) == (self.data is None):
            raise ValueError("give exactly one of 'rows' and 'data'")
        if self.rows is not None:
            widths = {len(r) for r in self.rows}
            if len(widths) != 1 or 0 in widths:
                raise ValueError("all rows must have the same, non-zero length")
            ny, nx = len(self.rows), widths.pop()
            # one code point per character: utf-32 gives a (ny, nx) array without a Python loop
            raw = "".join(self.rows).encode("utf-32-le", "surrogatepass")
            codes = np.frombuffer(raw, dtype="<u4").reshape(ny, nx)
            return ~np.isin(codes, [ord("."), ord("0"), ord(" ")])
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
    obstacles: list[MapObstacle] = Field(default_factory=list, max_length=MAX_MAP_OBJECTS)
    grid: OccupancyGrid | None = None


def _check_cells(ny: int, nx: int) -> None:
    if ny * nx > MAX_GRID_CELLS:
        raise ValueError(
            f"the grid has {ny} x {nx} cells, more than the {MAX_GRID_CELLS} allowed"
        )


def _check_grid(grid: Any) -> None:
    """Refuse a grid that bypassed validation (``model_construct``, assignment) with an
    InputError naming the field, before any array is built from it."""
    if not isinstance(grid, OccupancyGrid):
        raise InputError(f"grid must be an OccupancyGrid, got {type(grid).__name__}", field="grid")
    try:
        OccupancyGrid._finite_origin(tuple(float(v) for v in grid.origin))
        if len(grid.origin) != 2:
            raise ValueError(f"origin must be (x0, y0), got {grid.origin!r}")
    except (TypeError, ValueError) as exc:
        raise InputError(str(exc), field="grid.origin") from None
    r = grid.resolution
    if not (isinstance(r, (int, float)) and math.isfinite(r) and r > 0):
        raise InputError(f"resolution must be finite and positive (m), got {r!r}",
                         field="grid.resolution")
    try:
        for key in ("rows", "data"):
            val = getattr(grid, key)
            if val is not None:
                _check_cells(len(val), max((len(v) for v in val), default=0))
        grid._one_layout()
    except (TypeError, ValueError) as exc:
        raise InputError(str(exc), field="grid") from None


def _precheck_sizes(data: Any, source: str) -> None:
    """Refuse a map document that is too large before anything is validated or built."""
    if not isinstance(data, dict):
        return
    obs = data.get("obstacles")
    if isinstance(obs, list):
        if len(obs) > MAX_MAP_OBJECTS:
            raise FormatError(
                f"the map has {len(obs)} obstacles, more than the {MAX_MAP_OBJECTS} allowed",
                source=source,
                field="obstacles",
            )
        total = 0
        for i, ob in enumerate(obs):
            poly = ob.get("polygon") if isinstance(ob, dict) else None
            if isinstance(poly, list):
                total += len(poly)
                if total > MAX_MAP_VERTICES:
                    raise FormatError(
                        f"the map's polygons have more than the {MAX_MAP_VERTICES} vertices "
                        "allowed in all",
                        source=source,
                        field=f"obstacles.{i}.polygon",
                    )
    grid = data.get("grid")
    if isinstance(grid, dict):
        for key in ("rows", "data"):
            val = grid.get(key)
            if isinstance(val, list):
                width = max((len(r) for r in val if isinstance(r, (str, list))), default=0)
                try:
                    _check_cells(len(val), width)
                except ValueError as exc:
                    raise FormatError(str(exc), source=source, field=f"grid.{key}") from None


# --------------------------------------------------------------------------------------------
# polygon helpers
# --------------------------------------------------------------------------------------------


def _area(poly: FloatArray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _closed_ring_dropped(arr: FloatArray) -> FloatArray:
    if arr.ndim == 2 and arr.shape[0] > 3 and np.allclose(arr[0], arr[-1]):
        return arr[:-1]  # closed ring given: drop the repeated vertex
    return arr


def _as_polygon(poly: Any, where: str) -> FloatArray:
    try:
        arr = np.asarray(poly, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"a polygon must be a (k >= 3, 2) array of numbers: {exc}",
                         field=where) from None
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 3:
        raise InputError(f"a polygon must be (k >= 3, 2), got shape {arr.shape}", field=where)
    if not np.all(np.isfinite(arr)):
        raise InputError("polygon has non-finite coordinates", field=where)
    return _closed_ring_dropped(arr)


def _checked_polygons(
    polygons: Iterable[Any], where: str, *, first: int = 0, vertices: int = 0
) -> list[FloatArray]:
    """``polygons`` as ``(k, 2)`` arrays, each a valid obstacle (:func:`_polygon_problem`),
    within the map's limits counting ``first`` polygons and ``vertices`` vertices already
    there; InputError naming ``where[i]`` otherwise."""
    if isinstance(polygons, np.ndarray) and polygons.ndim == 3:
        polygons = list(polygons)
    out: list[FloatArray] = []
    for i, p in enumerate(polygons, start=first):
        if i >= MAX_MAP_OBJECTS:
            raise InputError(
                f"a map holds at most {MAX_MAP_OBJECTS} obstacles", field=where
            )
        field = f"{where}[{i}]"
        arr = _as_polygon(p, field)
        vertices += len(arr)
        if vertices > MAX_MAP_VERTICES:
            raise InputError(
                f"a map holds at most {MAX_MAP_VERTICES} polygon vertices in all", field=field
            )
        problem = _polygon_problem(arr, simple=False)
        if problem is not None:
            raise InputError(problem, field=field)
        out.append(arr)
    hit = _first_not_simple(out)
    if hit is not None:
        raise InputError(hit[1], field=f"{where}[{first + hit[0]}]")
    return out


def _names_heights(
    n: int, names: Sequence[str] | None, heights: Sequence[float | None] | None
) -> tuple[tuple[str, ...], tuple[float | None, ...]]:
    """Names and heights of ``n`` polygons, checked: strings; None or finite and positive."""
    names_t = tuple(names) if names is not None else ("",) * n
    heights_t = tuple(heights) if heights is not None else (None,) * n
    if len(names_t) != n or len(heights_t) != n:
        raise InputError("names and heights need one entry per polygon", field="polygons")
    for i, name in enumerate(names_t):
        if not isinstance(name, str):
            raise InputError(f"a name must be a string, got {type(name).__name__}",
                             field=f"names[{i}]")
    out: list[float | None] = []
    for i, h in enumerate(heights_t):
        if h is not None:
            try:
                h = float(h)
            except (TypeError, ValueError):
                raise InputError(f"a height must be a number or None, got {h!r}",
                                 field=f"heights[{i}]") from None
            if not (math.isfinite(h) and h > 0.0):
                raise InputError(
                    f"a height must be finite and positive (m) or None (full height), got {h}",
                    field=f"heights[{i}]",
                )
        out.append(h)
    return names_t, tuple(out)


def _polygon_problem(arr: FloatArray, *, simple: bool = True) -> str | None:
    """Why ``arr`` (k, 2) is not a valid obstacle polygon, or None: finite, within
    :data:`MAX_MAP_COORD`, non-zero area and (``simple``) not crossing or touching itself."""
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 3:
        return f"a polygon must be (k >= 3, 2), got shape {arr.shape}"
    if not np.all(np.isfinite(arr)):
        return "polygon has non-finite coordinates"
    if float(np.max(np.abs(arr))) > MAX_MAP_COORD:
        return f"polygon coordinates must lie within {MAX_MAP_COORD:g} m of the world origin"
    if abs(_area(arr)) < 1e-12:
        return "polygon has zero area"
    return _simplicity_problem(_self_intersection(arr)) if simple else None


def _simplicity_problem(hit: tuple[int, int] | None) -> str | None:
    if hit is None:
        return None
    i, j = hit
    if i < 0:
        return (
            f"polygon is too intricate to check that it does not cross itself (more than "
            f"{_MAX_PAIR_TESTS} overlapping edge pairs); split it into smaller polygons"
        )
    return (
        f"polygon crosses or touches itself: edge {i} (from vertex {i}) meets edge {j} "
        f"(from vertex {j}); obstacles must be simple polygons"
    )


def _first_not_simple(polys: Sequence[FloatArray]) -> tuple[int, str] | None:
    """The first polygon of ``polys`` that crosses or touches itself and why, or None.
    Small polygons of one size are checked together (a map of many boxes)."""
    bad: list[tuple[int, str]] = []
    by_size: dict[int, list[int]] = {}
    for i, p in enumerate(polys):
        if 4 <= len(p) <= 16:
            by_size.setdefault(len(p), []).append(i)
        elif len(p) > 16:
            problem = _simplicity_problem(_self_intersection(p))
            if problem is not None:
                bad.append((i, problem))
                break  # later polygons cannot come first
    for k, members in by_size.items():
        V = np.stack([polys[i] for i in members])  # (m, k, 2)
        W = np.roll(V, -1, axis=1)
        dup = np.any(np.all(V == W, axis=2), axis=1)
        D = W - V
        Dn = np.roll(D, -1, axis=1)
        cross = D[..., 0] * Dn[..., 1] - D[..., 1] * Dn[..., 0]
        fold = np.any((cross == 0.0) & (np.einsum("mkj,mkj->mk", D, Dn) < 0.0), axis=1)
        ei, ej = np.triu_indices(k, 2)
        keep = ~((ei == 0) & (ej == k - 1))
        ei, ej = ei[keep], ej[keep]
        m = len(members)
        meet = _segments_meet(
            V[:, ei].reshape(-1, 2), W[:, ei].reshape(-1, 2),
            V[:, ej].reshape(-1, 2), W[:, ej].reshape(-1, 2),
        ).reshape(m, len(ei))
        for r in np.flatnonzero(dup | fold | meet.any(axis=1)):
            i = members[int(r)]
            problem = _simplicity_problem(_self_intersection(polys[i]))  # repeats dropped
            if problem is not None:
                bad.append((i, problem))
                break
    return min(bad) if bad else None


def _self_intersection(poly: FloatArray) -> tuple[int, int] | None:
    """Two edges of ``poly`` that cross, touch or fold back onto each other, as the indices
    of their first vertices (edge ``i`` runs from vertex ``i`` to ``i + 1``), or None when
    the polygon is simple; ``(-1, -1)`` when there are too many candidate pairs to test.
    Repeated consecutive vertices are ignored."""
    keep = np.any(poly != np.roll(poly, 1, axis=0), axis=1)
    ids = np.flatnonzero(keep)
    V = poly[keep]
    k = len(V)
    if k < 3:
        return None
    A, B = V, np.roll(V, -1, axis=0)
    D = B - A
    Dn = np.roll(D, -1, axis=0)
    cross = D[:, 0] * Dn[:, 1] - D[:, 1] * Dn[:, 0]
    fold = (cross == 0.0) & (np.einsum("ij,ij->i", D, Dn) < 0.0)
    if fold.any():  # an edge going straight back along the previous one
        i = int(np.flatnonzero(fold)[0])
        return int(ids[i]), int(ids[(i + 1) % k])
    if k == 3:
        return None
    for ei, ej in _candidate_pairs(A, B):
        if ei is None:
            return -1, -1
        adjacent = (np.abs(ei - ej) == 1) | (np.abs(ei - ej) == k - 1)
        ei, ej = ei[~adjacent], ej[~adjacent]
        hit = _segments_meet(A[ei], B[ei], A[ej], B[ej])
        if hit.any():
            m = int(np.flatnonzero(hit)[0])
            i, j = sorted((int(ei[m]), int(ej[m])))
            return int(ids[i]), int(ids[j])
    return None


def _candidate_pairs(A: FloatArray, B: FloatArray) -> Iterable[tuple[Any, Any]]:
    """Pairs of edges ``(ei, ej)`` whose bounding boxes overlap, in chunks (sort and sweep
    along the axis that gives fewer pairs); ``(None, None)`` when there are too many."""
    k = len(A)
    if k <= 32:
        ei, ej = np.triu_indices(k, 1)
        yield ei, ej
        return
    lo, hi = np.minimum(A, B), np.maximum(A, B)
    best = None
    for ax in (0, 1):
        order = np.argsort(lo[:, ax], kind="stable")
        end = np.searchsorted(lo[order, ax], hi[order, ax], side="right")
        cnt = np.maximum(end - np.arange(k) - 1, 0)
        total = int(cnt.sum())
        if best is None or total < best[0]:
            best = (total, ax, order, cnt)
    assert best is not None
    total, ax, order, cnt = best
    if total > _MAX_PAIR_TESTS:
        yield None, None
        return
    other = 1 - ax
    for p0, p1 in _pieces(cnt):
        c = cnt[p0:p1]
        if c.sum():
            pos = np.repeat(np.arange(p0, p1), c)
            ei, ej = order[pos], order[pos + 1 + _offsets(c)]
            ok = (lo[ei, other] <= hi[ej, other]) & (lo[ej, other] <= hi[ei, other])
            yield ei[ok], ej[ok]


def _segments_meet(
    p1: FloatArray, p2: FloatArray, p3: FloatArray, p4: FloatArray
) -> npt.NDArray[np.bool_]:
    """Whether the closed segments ``p1 p2`` and ``p3 p4`` (rows) have a point in common."""

    def orient(a: FloatArray, b: FloatArray, c: FloatArray) -> FloatArray:
        return (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])

    def on(a: FloatArray, b: FloatArray, c: FloatArray) -> npt.NDArray[np.bool_]:
        return np.all((np.minimum(a, b) <= c) & (c <= np.maximum(a, b)), axis=1)

    d1, d2 = np.sign(orient(p3, p4, p1)), np.sign(orient(p3, p4, p2))
    d3, d4 = np.sign(orient(p1, p2, p3)), np.sign(orient(p1, p2, p4))
    proper = (d1 * d2 < 0) & (d3 * d4 < 0)
    touch = (
        ((d1 == 0) & on(p3, p4, p1))
        | ((d2 == 0) & on(p3, p4, p2))
        | ((d3 == 0) & on(p1, p2, p3))
        | ((d4 == 0) & on(p1, p2, p4))
    )
    return proper | touch


def _pieces(cnt: npt.NDArray[np.intp]) -> Iterable[tuple[int, int]]:
    """Consecutive ranges ``[i, j)`` of ``cnt`` summing to at most ``_CHUNK`` (at least one
    item each): work items whose temporaries have ``cnt`` elements each, a bounded batch at
    a time."""
    cum = np.concatenate(([0], np.cumsum(cnt)))
    i, n = 0, len(cnt)
    while i < n:
        j = int(np.searchsorted(cum, cum[i] + _CHUNK, side="right")) - 1
        j = min(max(j, i + 1), n)
        yield i, j
        i = j


def _offsets(cnt: npt.NDArray[np.intp]) -> npt.NDArray[np.intp]:
    """``0 .. cnt[i] - 1`` for every ``i``, concatenated."""
    starts = np.concatenate(([0], np.cumsum(cnt)[:-1]))
    return np.arange(int(np.sum(cnt))) - np.repeat(starts, cnt)


def _groups(keys: npt.NDArray[np.intp]) -> Iterable[tuple[int, npt.NDArray[np.intp]]]:
    """``(key, positions)`` for every distinct value of ``keys``."""
    order = np.argsort(keys, kind="stable")
    k = keys[order]
    cuts = np.flatnonzero(k[1:] != k[:-1]) + 1
    for idx in np.split(order, cuts):
        if len(idx):
            yield int(keys[idx[0]]), idx


class _Buckets:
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
        starts = np.concatenate(([0], np.cumsum(cnt)[:-1]))
        bucket = np.repeat(b_lo, cnt) + (np.arange(len(item)) - np.repeat(starts, cnt))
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
        for p0, p1 in _pieces(cnt):
            c = cnt[p0:p1]
            if c.sum():
                yield (
                    np.repeat(pos[p0:p1], c),
                    self.items[np.repeat(first[p0:p1], c) + _offsets(c)],
                )


class _Samples:
    """Points along a set of edges (at most ``step`` apart along each edge, both ends
    included) in a k-d tree: a point's nearest edges are among the edges of its nearest
    samples (:meth:`_Edges.nearest`)."""

    __slots__ = ("edges", "edge", "step", "tree", "n")

    def __init__(self, edges: _Edges, ids: npt.NDArray[np.intp]) -> None:
        self.edges = ids  # ascending
        length = np.sqrt(np.einsum("ij,ij->i", edges.ab[ids], edges.ab[ids]))
        self.step = max(float(length.mean()), 1e-9)
        m = np.maximum(1, np.ceil(length / self.step)).astype(np.intp)
        cnt = m + 1
        local = np.repeat(np.arange(len(ids)), cnt)
        starts = np.concatenate(([0], np.cumsum(cnt)[:-1]))
        t = (np.arange(int(cnt.sum())) - np.repeat(starts, cnt)) / np.repeat(m, cnt)
        self.edge = ids[local]
        pts = edges.a[self.edge] + t[:, None] * edges.ab[self.edge]
        self.tree = cKDTree(pts, balanced_tree=False, compact_nodes=False)
        self.n = len(pts)


class _Edges:
    """All edges of a set of polygons, packed for vectorised distance queries."""

    __slots__ = (
        "a", "ab", "ab2", "ay", "by", "starts", "poly", "n", "sizes", "scale",
        "_samples", "_poly_samples", "_poly_buckets", "_edge_buckets", "_box",
    )

    def __init__(self, polygons: Sequence[FloatArray]) -> None:
        self.n = len(polygons)
        self._samples: _Samples | None = None
        self._poly_samples: dict[int, _Samples] = {}
        self._poly_buckets: _Buckets | None = None
        self._edge_buckets: dict[int, _Buckets] = {}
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
        if n_edges > _DENSE_EDGES:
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
        step = max(1, _CHUNK // max(len(self.a), 1))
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
        step = max(1, _CHUNK // max(len(ids), 1))
        for i in range(0, len(P), step):
            Q = P[i : i + step]
            pi = np.repeat(np.arange(len(Q)), len(ids))
            _, _, d2 = self._pair_d2(Q, pi, np.tile(ids, len(Q)))
            d2 = d2.reshape(len(Q), len(ids))
            k = np.argmin(d2, axis=1)
            e_best[i : i + step] = ids[k]
            d2_best[i : i + step] = d2[np.arange(len(Q)), k]
        return e_best, d2_best

    def _nearest(
        self, P: FloatArray, samples: _Samples
    ) -> tuple[npt.NDArray[np.intp], FloatArray]:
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
            step = max(1, _CHUNK // (4 * k))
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

    def _samples_of(self, p: int | None) -> _Samples:
        """The sample index of polygon ``p`` (None: of all edges), built on first use."""
        if p is None or self.n == 1:
            if self._samples is None:
                self._samples = _Samples(self, np.arange(len(self.a)))
            return self._samples
        s = self._poly_samples.get(p)
        if s is None:
            lo = int(self.starts[p])
            s = self._poly_samples[p] = _Samples(self, np.arange(lo, lo + int(self.sizes[p])))
        return s

    def _inside_pairs(self, P: FloatArray) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]:
        """``(point, polygon)`` pairs, sorted, of every polygon that contains a point (odd
        crossing number, as :meth:`_query_dense` counts it)."""
        if self._poly_buckets is None:
            xs, ys = self.a[:, 0], self.a[:, 1]
            self._box = tuple(
                f.reduceat(v, self.starts)
                for f, v in ((np.minimum, xs), (np.minimum, ys), (np.maximum, xs), (np.maximum, ys))
            )
            self._poly_buckets = _Buckets(self._box[1], self._box[3])
        xlo, ylo, xhi, yhi = self._box
        out_pt: list[npt.NDArray[np.intp]] = []
        out_poly: list[npt.NDArray[np.intp]] = []
        large: list[tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]] = []
        for pi, pj in self._poly_buckets.pairs(P[:, 1]):
            px, py = P[pi, 0], P[pi, 1]
            # only polygons whose box holds the point can hold it (the slack covers rounding
            # of the crossing abscissa; a point left of the box crosses an even number)
            tol = 1e-9 * (1.0 + self.scale + np.abs(px))
            ok = (ylo[pj] <= py) & (py < yhi[pj])
            ok &= (xlo[pj] - tol <= px) & (px <= xhi[pj] + tol)
            pi, pj = pi[ok], pj[ok]
            small = self.sizes[pj] <= _SMALL_POLYGON
            large.append((pi[~small], pj[~small]))
            pi, pj = pi[small], pj[small]
            cnt = self.sizes[pj]
            for i0, i1 in _pieces(cnt):  # every edge of each small polygon
                c = cnt[i0:i1]
                ei = np.repeat(self.starts[pj[i0:i1]], c) + _offsets(c)
                cross = self._crosses(P, np.repeat(pi[i0:i1], c), ei)
                seg = np.concatenate(([0], np.cumsum(c)[:-1]))
                odd = np.add.reduceat(cross, seg) % 2 == 1
                out_pt.append(pi[i0:i1][odd])
                out_poly.append(pj[i0:i1][odd])
        if large:
            lpi = np.concatenate([x[0] for x in large])
            lpj = np.concatenate([x[1] for x in large])
            for p, where in _groups(lpj):
                pts = lpi[where]
                buckets = self._edge_buckets.get(p)
                lo = int(self.starts[p])
                if buckets is None:
                    ids = slice(lo, lo + int(self.sizes[p]))
                    buckets = self._edge_buckets[p] = _Buckets(
                        np.minimum(self.ay[ids], self.by[ids]),
                        np.maximum(self.ay[ids], self.by[ids]),
                    )
                odd_count = np.zeros(len(pts), dtype=np.intp)
                for qi, qe in buckets.pairs(P[pts, 1]):
                    cross = self._crosses(P, pts[qi], qe + lo)
                    odd_count += np.bincount(qi[cross], minlength=len(pts))
                hit = pts[odd_count % 2 == 1]
                out_pt.append(hit)
                out_poly.append(np.full(len(hit), p, dtype=np.intp))
        if not out_pt:
            return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
        pt, poly = np.concatenate(out_pt), np.concatenate(out_poly)
        order = np.lexsort((poly, pt))
        return pt[order], poly[order]

    def _query_indexed(self, P: FloatArray) -> tuple[FloatArray, FloatArray]:
        """:meth:`query` through the indexes: the same numbers as :meth:`_query_dense`, with
        time and memory about linear in the points and the edges."""
        n = P.shape[0]
        e = np.empty(n, dtype=np.intp)
        ins = np.zeros(n, dtype=bool)
        pt, poly = self._inside_pairs(P)
        if len(pt):
            # the nearest edge of each containing polygon; the deepest polygon wins
            pe = np.empty(len(pt), dtype=np.intp)
            pd2 = np.empty(len(pt))
            small = self.sizes[poly] <= _SMALL_POLYGON
            big = np.flatnonzero(~small)
            for p, where in _groups(poly[big]):
                sel = big[where]
                pe[sel], pd2[sel] = self._nearest(P[pt[sel]], self._samples_of(p))
            sel_all = np.flatnonzero(small)
            cnt_all = self.sizes[poly[sel_all]]
            for i0, i1 in _pieces(cnt_all):  # every edge of each small polygon
                sel, cnt = sel_all[i0:i1], cnt_all[i0:i1]
                seg = np.concatenate(([0], np.cumsum(cnt)[:-1]))
                ei = np.repeat(self.starts[poly[sel]], cnt) + _offsets(cnt)
                _, _, d2 = self._pair_d2(P, np.repeat(pt[sel], cnt), ei)
                m = np.minimum.reduceat(d2, seg)
                first = np.flatnonzero(d2 == np.repeat(m, cnt))
                pe[sel] = ei[first[np.searchsorted(first, seg)]]
                pd2[sel] = m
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


# --------------------------------------------------------------------------------------------
# the map
# --------------------------------------------------------------------------------------------


class Map2D:
    """Obstacles in the planar world frame: polygons and/or an occupancy grid.

    ``polygons`` are ``(k, 2)`` arrays of vertices (x, y) in metres in the world frame;
    ``names`` and ``heights`` (top above the floor, ``None`` = full height) are optional, one
    per polygon.  Queries are vectorised over points; the map is immutable
    (:meth:`with_polygons` returns a new one).  A polygon that is not finite, has zero area,
    crosses or touches itself, or breaks the limits of the module docstring is an
    :class:`~imfurn.errors.InputError` naming it (``polygons[i]``).
    """

    def __init__(
        self,
        polygons: Iterable[Any] = (),
        *,
        names: Sequence[str] | None = None,
        heights: Sequence[float | None] | None = None,
        grid: OccupancyGrid | None = None,
    ) -> None:
        polys = _checked_polygons(polygons, "polygons")
        names_t, heights_t = _names_heights(len(polys), names, heights)
        if grid is not None:
            _check_grid(grid)
        self._setup(polys, names_t, heights_t, grid)

    def _setup(
        self,
        polys: list[FloatArray],
        names: tuple[str, ...],
        heights: tuple[float | None, ...],
        grid: OccupancyGrid | None,
        grid_cache: tuple[Any, Any] | None = None,
    ) -> None:
        self.polygons: tuple[FloatArray, ...] = tuple(polys)
        """Obstacle polygons, world frame, metres."""
        self.names: tuple[str, ...] = names
        self.heights: tuple[float | None, ...] = heights
        self._edges = _Edges(polys)
        self.grid: OccupancyGrid | None = grid
        self._grid_field: tuple[FloatArray, FloatArray, FloatArray] | None = None
        if grid_cache is not None:
            self._grid_field, self._grid_occ = grid_cache
        elif grid is not None:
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
        _precheck_sizes(data, source)
        try:
            doc = MapFile.model_validate(data)
        except ValidationError as exc:
            err = exc.errors()[0]
            loc = ".".join(str(p) for p in err["loc"]) or None
            raise FormatError(
                str(err["msg"]).removeprefix("Value error, "), source=source, field=loc
            ) from exc
        except RecursionError as exc:  # pragma: no cover - read_json bounds the nesting
            raise FormatError("map nested too deeply", source=source) from exc
        polys = [
            _as_polygon(o.polygon, f"obstacles.{i}.polygon") for i, o in enumerate(doc.obstacles)
        ]
        hit = _first_not_simple(polys)
        if hit is not None:
            raise FormatError(hit[1], source=source, field=f"obstacles.{hit[0]}.polygon")
        out = cls.__new__(cls)
        try:
            out._setup(
                polys,
                tuple(o.name for o in doc.obstacles),
                tuple(o.height for o in doc.obstacles),
                doc.grid,
            )
        except InputError as exc:
            raise FormatError(str(exc), source=source) from exc
        return out

    @classmethod
    def load(cls, path: str | Path) -> Map2D:
        """Read a map from a JSON file; :class:`~imfurn.errors.FormatError` on bad content."""
        return cls.from_dict(read_json(path, "map"), source=str(path))

    def to_dict(self) -> dict[str, Any]:
        """The JSON document of this map."""
        doc = MapFile.model_construct(
            format=MAP_FORMAT,
            version=MAP_VERSION,
            frame="world",
            obstacles=[
                MapObstacle.model_construct(
                    name=n, polygon=[tuple(map(float, v)) for v in p], height=h
                )
                for p, n, h in zip(self.polygons, self.names, self.heights, strict=True)
            ],
            grid=self.grid,
        )
        return doc.model_dump(mode="json", exclude_none=True)

    def save(self, path: str | Path) -> None:
        """Write the map as JSON (to a temporary file renamed into place);
        :class:`~imfurn.errors.OutputError` when ``path`` cannot be written (nothing is
        left behind)."""
        atomic_write_text(Path(path), json.dumps(self.to_dict(), indent=1), "map")

    def with_polygons(
        self,
        polygons: Iterable[Any],
        names: Sequence[str] | None = None,
        heights: Sequence[float | None] | None = None,
    ) -> Map2D:
        """A new map with extra obstacle polygons (world frame) added."""
        extra = _checked_polygons(
            polygons,
            "polygons",
            first=len(self.polygons),
            vertices=sum(len(p) for p in self.polygons),
        )
        names_t, heights_t = _names_heights(len(extra), names, heights)
        out = Map2D.__new__(Map2D)
        grid_cache = (self._grid_field, self._grid_occ) if self._grid_field is not None else None
        out._setup(
            [*self.polygons, *extra],
            (*self.names, *names_t),
            (*self.heights, *heights_t),
            self.grid,
            grid_cache,
        )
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
        sampled every ``step`` metres (at most :data:`MAX_SEGMENT_SAMPLES` samples, checked
        in pieces of bounded memory; InputError for a longer segment)."""
        a, b = _point(a, "a"), _point(b, "b")
        if not (math.isfinite(step) and step > 0.0):
            raise InputError(f"step must be finite and positive (m), got {step}", field="step")
        length = float(np.linalg.norm(b - a))
        if not math.isfinite(length) or length / step > MAX_SEGMENT_SAMPLES:
            raise InputError(
                f"a segment of {length:.4g} m sampled every {step:g} m needs more than "
                f"{MAX_SEGMENT_SAMPLES} samples",
                field="step",
            )
        n = max(2, int(math.ceil(length / step)) + 1)
        if n <= _SEGMENT_PIECE:
            t = np.linspace(0.0, 1.0, n)[:, None]
            return float(np.min(self.disc_clearance(a + t * (b - a), radius, extra)))
        # the samples of np.linspace(0, 1, n), a piece at a time
        dt = 1.0 / (n - 1)
        best = math.inf
        for i in range(0, n, _SEGMENT_PIECE):
            t = np.arange(i, min(i + _SEGMENT_PIECE, n), dtype=np.float64) * dt
            if i + _SEGMENT_PIECE >= n:
                t[-1] = 1.0
            t = t[:, None]
            best = min(best, float(np.min(self.disc_clearance(a + t * (b - a), radius, extra))))
        return best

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
        by straight segments that keep the clearance.  When that grid would exceed
        ``max_cells`` (a map much larger than the way) the grid covers start, goal and
        ``extra`` grown by 5 m (at least ``margin``) instead; InputError when even that is too
        large (or the straight line needs more than :data:`MAX_SEGMENT_SAMPLES` samples).
        """
        s = _point(np.asarray(start, dtype=np.float64).ravel()[:2], "start")
        g = _point(np.asarray(goal, dtype=np.float64).ravel()[:2], "goal")
        for name, v in (("radius", radius), ("clearance", clearance), ("margin", margin)):
            if not math.isfinite(v) or (name != "clearance" and v < 0.0):
                raise InputError(f"{name} must be finite (and >= 0), got {v}", field=name)
        if not (math.isfinite(resolution) and resolution > 0.0):
            raise InputError(
                f"resolution must be finite and positive (m), got {resolution}",
                field="resolution",
            )
        need = radius + clearance
        ends = self.signed_distance(np.stack([s, g]), extra)
        if ends[0] < need - 1e-9 or ends[1] < need - 1e-9:
            return None
        if self.segment_clearance(s, g, radius, resolution / 2, extra) >= clearance:
            return np.stack([s, g])
        pts = [s[None], g[None]]
        if extra:
            pts.extend(np.asarray(p, dtype=np.float64) for p in extra)
        near = np.concatenate(pts)
        b = self.bounds()
        if b is not None:
            pts.append(np.array([[b[0], b[1]], [b[2], b[3]]]))
        allp = np.concatenate(pts)
        lo = allp.min(axis=0) - margin - need
        hi = allp.max(axis=0) + margin + need
        nx, ny = _grid_size(lo, hi, resolution)
        if nx * ny > max_cells:
            # a map much larger than the way: search round start and goal only
            grow = max(margin, _LOCAL_MARGIN) + need
            lo_l, hi_l = near.min(axis=0) - grow, near.max(axis=0) + grow
            nx_l, ny_l = _grid_size(lo_l, hi_l, resolution)
            if nx_l * ny_l > max_cells:
                raise InputError(
                    f"path grid of {nx} x {ny} cells exceeds {max_cells}; use a coarser "
                    "resolution",
                    field="resolution",
                )
            lo, nx, ny = lo_l, nx_l, ny_l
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

_SEGMENT_PIECE = 65_536  # samples of a segment checked at once
# how far round start and goal a path is searched when the whole map is too large a grid (m)
_LOCAL_MARGIN = 5.0


def _grid_size(lo: FloatArray, hi: FloatArray, resolution: float) -> tuple[int, int]:
    """Cells ``(nx, ny)`` of a grid of ``resolution`` from ``lo`` to ``hi``; huge (not an
    error) when the span is not finite."""
    span = (hi - lo) / resolution
    if not np.all(np.isfinite(span)):
        return 1 << 62, 1 << 62
    return int(math.ceil(span[0])) + 1, int(math.ceil(span[1])) + 1


def _point(p: Any, field: str) -> FloatArray:
    """A finite world point ``(2,)``; InputError naming ``field`` otherwise."""
    try:
        arr = np.asarray(p, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{field} must be a point (x, y), got {p!r}", field=field) from None
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise InputError(
            f"{field} must be a finite point (x, y), got shape {arr.shape}", field=field
        )
    return arr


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


