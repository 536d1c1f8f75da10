"""The 2D map of the robot's surroundings: obstacle polygons and/or an occupancy grid.

In: polygons ``(k, 2)`` and/or an :class:`~imfurn.planning.maps.format.OccupancyGrid`, or
their JSON document, all in the planar **world** frame (x, y in metres, z up, the floor at
z = 0); out: vectorised clearance queries -- signed distance of world points ``(N, 2)`` to the
nearest obstacle (negative inside) and its gradient (world axes) -- and collision-free paths
of a disc (:meth:`Map2D.shortest_path`)."""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from imfurn._files import atomic_write_text, read_json
from imfurn._types import BoolArray, FloatArray
from imfurn.errors import FormatError, InputError
from imfurn.planning.maps import limits, paths
from imfurn.planning.maps.edges import Edges
from imfurn.planning.maps.format import (
    MAP_FORMAT,
    MAP_VERSION,
    MapFile,
    MapObstacle,
    OccupancyGrid,
    check_grid,
    precheck_sizes,
)
from imfurn.planning.maps.grid import FAR, GridField, grid_field, grid_query
from imfurn.planning.maps.polygons import (
    as_polygon,
    checked_polygons,
    first_not_simple,
    names_heights,
    point,
)

__all__ = ["Map2D"]

_SEGMENT_PIECE = 65_536  # samples of a segment checked at once


class Map2D:
    """Obstacles in the planar world frame: polygons and/or an occupancy grid.

    ``polygons`` are ``(k, 2)`` arrays of vertices (x, y) in metres in the world frame;
    ``names`` and ``heights`` (top above the floor, ``None`` = full height) are optional, one
    per polygon.  Queries are vectorised over points; the map is immutable
    (:meth:`with_polygons` returns a new one).  A polygon that is not finite, has zero area,
    crosses or touches itself, or breaks the limits of
    :mod:`imfurn.planning.maps.limits` is an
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
        polys = checked_polygons(polygons, "polygons")
        names_t, heights_t = names_heights(len(polys), names, heights)
        if grid is not None:
            check_grid(grid)
        self._setup(polys, names_t, heights_t, grid)

    def _setup(
        self,
        polys: list[FloatArray],
        names: tuple[str, ...],
        heights: tuple[float | None, ...],
        grid: OccupancyGrid | None,
        grid_cache: tuple[GridField, BoolArray] | None = None,
    ) -> None:
        self.polygons: tuple[FloatArray, ...] = tuple(polys)
        """Obstacle polygons, world frame, metres."""
        self.names: tuple[str, ...] = names
        self.heights: tuple[float | None, ...] = heights
        self._edges = Edges(polys)
        self.grid: OccupancyGrid | None = grid
        self._grid_field: GridField | None = None
        if grid_cache is not None:
            self._grid_field, self._grid_occ = grid_cache
        elif grid is not None:
            try:
                occ = grid.occupied()
            except ValueError as exc:
                raise InputError(str(exc), field="grid") from exc
            self._grid_field = grid_field(occ, grid.resolution)
            self._grid_occ = occ

    # -- construction / IO -------------------------------------------------------------------

    @classmethod
    def from_dict(cls, data: Any, *, source: str = "<map>") -> Map2D:
        """Validate a JSON-like mapping (:mod:`imfurn.planning.maps.format`); raises
        :class:`~imfurn.errors.FormatError` naming the field."""
        precheck_sizes(data, source)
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
            as_polygon(o.polygon, f"obstacles.{i}.polygon") for i, o in enumerate(doc.obstacles)
        ]
        hit = first_not_simple(polys)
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
        extra = checked_polygons(
            polygons,
            "polygons",
            first=len(self.polygons),
            vertices=sum(len(p) for p in self.polygons),
        )
        names_t, heights_t = names_heights(len(extra), names, heights)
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
        sd = np.full(n, FAR)
        grad = np.zeros((n, 2))
        grad[:, 0] = 1.0
        edge_sets = [self._edges] if self._edges.n else []
        if extra:
            edge_sets.append(Edges([as_polygon(p, "extra") for p in extra]))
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
            assert self.grid is not None
            gs, gg = grid_query(self._grid_field, self.grid.origin, self.grid.resolution, P)
            better = gs < sd
            sd = np.where(better, gs, sd)
            grad = np.where(better[:, None], gg, grad)
        if single:
            return sd[0], grad[0]
        return sd, grad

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
        sampled every ``step`` metres (at most
        :data:`~imfurn.planning.maps.limits.MAX_SEGMENT_SAMPLES` samples, checked in pieces of
        bounded memory; InputError for a longer segment)."""
        a, b = point(a, "a"), point(b, "b")
        if not (math.isfinite(step) and step > 0.0):
            raise InputError(f"step must be finite and positive (m), got {step}", field="step")
        length = float(np.linalg.norm(b - a))
        if not math.isfinite(length) or length / step > limits.MAX_SEGMENT_SAMPLES:
            raise InputError(
                f"a segment of {length:.4g} m sampled every {step:g} m needs more than "
                f"{limits.MAX_SEGMENT_SAMPLES} samples",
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

    #: :func:`imfurn.planning.maps.paths.shortest_path`, the map being ``self``
    shortest_path = paths.shortest_path
