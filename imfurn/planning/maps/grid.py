"""The distance field of an occupancy grid: signed distance at the cell centres, bilinearly
interpolated.

In: the grid's occupied cells ``(ny, nx)``, its resolution and origin (world frame, metres;
see :mod:`imfurn.planning.maps.format` for the layout) and world points ``(N, 2)``; out: the
signed distance ``(N,)`` (negative inside an occupied region) and its unit gradient
``(N, 2)`` (world axes)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from imfurn._types import FloatArray

__all__ = ["FAR", "GridField", "grid_field", "grid_query"]

#: distance (m) reported when a map has no obstacle at all
FAR = 1e6


class GridField(NamedTuple):
    """The signed distance (m) at a grid's cell centres, positive in free cells, and its
    gradient along x and y, all ``(ny, nx)``."""

    field: FloatArray
    gx: FloatArray
    gy: FloatArray


def grid_field(occ: npt.NDArray[np.bool_], res: float) -> GridField:
    """The :class:`GridField` of the occupied cells ``occ`` of size ``res`` (m): the Euclidean
    distance transform of the cells, the boundary half a cell from either centre."""
    if not occ.any():
        field = np.full(occ.shape, FAR)
        return GridField(field, np.zeros(occ.shape), np.zeros(occ.shape))
    outside = ndimage.distance_transform_edt(~occ) * res
    inside = ndimage.distance_transform_edt(occ) * res
    # boundary between cells lies half a cell from either centre
    field = np.where(occ, -(inside - 0.5 * res), outside - 0.5 * res)
    if min(occ.shape) >= 2:
        gy, gx = np.gradient(field, res)
    else:
        gy = gx = np.zeros(occ.shape)
    return GridField(field, gx, gy)


def grid_query(
    sdf: GridField, origin: tuple[float, float], res: float, P: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Signed distance ``(N,)`` and unit gradient ``(N, 2)`` at world points ``P`` of the grid
    whose first cell's corner is at ``origin``; outside the grid, free space whose distance
    grows with the distance to the grid's edge."""
    field, gx, gy = sdf
    x0, y0 = origin
    ny, nx = field.shape
    # cell centres at x0 + (j + 0.5) r
    u = (P[:, 0] - x0) / res - 0.5
    v = (P[:, 1] - y0) / res - 0.5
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
    out = np.hypot((u - uc) * res, (v - vc) * res)
    sd = sd + out
    norm = np.linalg.norm(g, axis=1)
    g = np.where(norm[:, None] > 1e-9, g / np.maximum(norm, 1e-12)[:, None], [1.0, 0.0])
    return sd, g
