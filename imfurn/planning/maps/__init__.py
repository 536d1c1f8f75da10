"""2D maps of the robot's surroundings: obstacle polygons and/or an occupancy grid, in the
planar **world** frame (x, y in metres, z up; the floor is z = 0).

In: polygons, a grid or their JSON document (:mod:`~imfurn.planning.maps.format`); out: a
:class:`Map2D` answering vectorised clearance queries (signed distance to the nearest obstacle,
negative inside, and its gradient) and collision-free paths of a disc-shaped base.  One idea a
module: ``limits`` (sizes), ``format`` (the document), ``polygons`` (validation), ``index`` and
``edges`` (exact distance to polygons), ``grid`` (the grid's distance field), ``paths`` (path
search), ``map2d`` (the map)."""

from __future__ import annotations

from imfurn.planning.maps.format import (
    MAP_FORMAT,
    MAP_VERSION,
    MapFile,
    MapObstacle,
    OccupancyGrid,
)
from imfurn.planning.maps.limits import (
    MAX_GRID_CELLS,
    MAX_MAP_COORD,
    MAX_MAP_OBJECTS,
    MAX_MAP_VERTICES,
    MAX_SEGMENT_SAMPLES,
)
from imfurn.planning.maps.map2d import Map2D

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
    "MapFile",
    "OccupancyGrid",
]
