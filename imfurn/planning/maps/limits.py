"""The size limits of a 2D map, checked before anything is built from it.

Read them as ``limits.MAX_...`` (attributes of this module) so that a test or an application
that lowers one sees it applied everywhere."""

from __future__ import annotations

from imfurn.limits import MAX_WORLD_COORD

#: most obstacles in one map
MAX_MAP_OBJECTS = 100_000
#: most polygon vertices in one map, all obstacles together
MAX_MAP_VERTICES = 1_000_000
#: most cells of a map's occupancy grid
MAX_GRID_CELLS = 10_000_000
#: largest absolute coordinate (m) of a map (polygon vertices, the grid's extent)
MAX_MAP_COORD = MAX_WORLD_COORD
#: most points :meth:`~imfurn.planning.maps.Map2D.segment_clearance` samples along one segment
MAX_SEGMENT_SAMPLES = 2_000_000

__all__ = [
    "MAX_GRID_CELLS",
    "MAX_MAP_COORD",
    "MAX_MAP_OBJECTS",
    "MAX_MAP_VERTICES",
    "MAX_SEGMENT_SAMPLES",
]
