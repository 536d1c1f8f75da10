"""The JSON document of a 2D map (:class:`MapFile`), validated; errors name the field.

In: a JSON-like mapping; out: pydantic models of obstacle polygons and an occupancy grid, all
in the planar **world** frame (x, y in metres, z up, the floor at z = 0)::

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
``>= 0.5`` is occupied.  A ``height`` is the obstacle's top above the floor (none: floor to
ceiling).  The sizes are bounded by :mod:`imfurn.planning.maps.limits`.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from imfurn.errors import FormatError, InputError
from imfurn.planning.maps import limits
from imfurn.planning.maps.polygons import closed_ring_dropped, polygon_problem

__all__ = [
    "MAP_FORMAT",
    "MAP_VERSION",
    "MapFile",
    "MapObstacle",
    "OccupancyGrid",
    "check_grid",
    "precheck_sizes",
]

MAP_FORMAT = "imfurn-map2d"
MAP_VERSION = "1.0"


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
        arr = closed_ring_dropped(np.asarray(pts, dtype=np.float64))
        problem = polygon_problem(arr, simple=False)  # simplicity: checked by the map
        if problem is not None:
            raise ValueError(problem)
        return pts


class OccupancyGrid(BaseModel):
    """An occupancy grid in the world frame; see :mod:`imfurn.planning.maps.format` for the
    layout.

    Exactly one of ``rows`` and ``data``; at most
    :data:`~imfurn.planning.maps.limits.MAX_GRID_CELLS` cells; the grid lies within
    :data:`~imfurn.planning.maps.limits.MAX_MAP_COORD` of the origin."""

    model_config = ConfigDict(extra="forbid")

    origin: tuple[float, float]
    resolution: float = Field(gt=0, allow_inf_nan=False)
    rows: list[str] | None = None
    data: list[list[float]] | None = None

    @field_validator("origin")
    @classmethod
    def _finite_origin(cls, origin: tuple[float, float]) -> tuple[float, float]:
        if not all(math.isfinite(v) and abs(v) <= limits.MAX_MAP_COORD for v in origin):
            raise ValueError(
                f"origin must be finite and within {limits.MAX_MAP_COORD:g} m of the world origin, "
                f"got {list(origin)}"
            )
        return origin

    @field_validator("rows")
    @classmethod
    def _rectangular_rows(cls, rows: list[str] | None) -> list[str] | None:
        if rows is not None:
            _check_rectangular(rows, "all rows must have the same, non-zero length")
        return rows

    @field_validator("data")
    @classmethod
    def _rectangular_data(cls, data: list[list[float]] | None) -> list[list[float]] | None:
        if data is None:
            return data
        _check_rectangular(data, "data must be a non-empty rectangular array of finite numbers")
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
        if not far <= limits.MAX_MAP_COORD:
            raise ValueError(
                f"the grid ({nx} x {ny} cells of {self.resolution:g} m) reaches beyond "
                f"{limits.MAX_MAP_COORD:g} m of the world origin"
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
    obstacles: list[MapObstacle] = Field(default_factory=list, max_length=limits.MAX_MAP_OBJECTS)
    grid: OccupancyGrid | None = None


def _check_rectangular(table: list[str] | list[list[float]], problem: str) -> None:
    """ValueError: too many cells, or ``problem`` when the rows are not all as long."""
    _check_cells(len(table), max((len(r) for r in table), default=0))
    widths = {len(r) for r in table}
    if len(widths) != 1 or 0 in widths:
        raise ValueError(problem)


def _check_cells(ny: int, nx: int) -> None:
    if ny * nx > limits.MAX_GRID_CELLS:
        raise ValueError(
            f"the grid has {ny} x {nx} cells, more than the {limits.MAX_GRID_CELLS} allowed"
        )


def check_grid(grid: Any) -> None:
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
        raise InputError(
            f"resolution must be finite and positive (m), got {r!r}", field="grid.resolution"
        )
    try:
        for key in ("rows", "data"):
            val = getattr(grid, key)
            if val is not None:
                _check_cells(len(val), max((len(v) for v in val), default=0))
        grid._one_layout()
    except (TypeError, ValueError) as exc:
        raise InputError(str(exc), field="grid") from None


def precheck_sizes(data: Any, source: str) -> None:
    """Refuse a map document that is too large before anything is validated or built."""
    if not isinstance(data, dict):
        return
    obs = data.get("obstacles")
    if isinstance(obs, list):
        if len(obs) > limits.MAX_MAP_OBJECTS:
            raise FormatError(
                f"the map has {len(obs)} obstacles, more than the {limits.MAX_MAP_OBJECTS} allowed",
                source=source,
                field="obstacles",
            )
        total = 0
        for i, ob in enumerate(obs):
            poly = ob.get("polygon") if isinstance(ob, dict) else None
            if isinstance(poly, list):
                total += len(poly)
                if total > limits.MAX_MAP_VERTICES:
                    raise FormatError(
                        f"the map's polygons have more than the {limits.MAX_MAP_VERTICES} vertices "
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
