"""Laser scan -> triangle patches (stage 1 of the front-board model, paper section III-C).

In: an organised ``(lines, beams, 3)`` or unorganised ``(M, 3)`` scan in the LASER frame (ranges
from its origin).  Out: a ``trimesh.Trimesh`` of the surfaces, triangles across a depth
discontinuity (:data:`DISCONTINUITY`) dropped, in the frame ``T_out_scan`` maps to (the teach
frame in the pipeline).  :func:`decimate_beams` thins an organised scan's beams beforehand.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import Delaunay, QhullError

from imfurn._types import FloatArray
from imfurn.errors import InputError
from imfurn.geometry import transform_points

__all__ = ["DISCONTINUITY", "decimate_beams", "scan_mesh"]

#: an edge longer than this many median cell sizes (at its range) breaks the surface: at the
#: default a step of more than ~4 degrees x range, while surfaces seen down to ~15 degrees of
#: grazing incidence stay whole
DISCONTINUITY = 4.0
_MIN_EDGE = 0.01  # m: edges shorter than this are never a discontinuity
_SPACING_SUBSAMPLE = 4  # the scan's spacings are medians over every 4th line and beam


def _lengths(X: np.ndarray) -> np.ndarray:
    """Euclidean lengths of the vectors along the last axis (``np.linalg.norm(X, axis=-1)``,
    several times faster for 3-vectors)."""
    return np.sqrt(np.einsum("...k,...k->...", X, X))


def decimate_beams(points: FloatArray) -> FloatArray:
    """An organised scan with its beams thinned to about the spacing of its lines.

    The angular spacings of beams and lines are medians over every
    :data:`_SPACING_SUBSAMPLE`-th line and beam: only their ratio, rounded, is used.
    """
    if points.ndim != 3 or min(points.shape[:2]) < 3:
        return points
    k = _SPACING_SUBSAMPLE if min(points.shape[:2]) >= 3 * _SPACING_SUBSAMPLE else 1
    with np.errstate(invalid="ignore", divide="ignore"):
        lines = points[::k]  # every k-th line, all its beams
        db = _lengths(lines[:, 1:] - lines[:, :-1]) / _lengths(lines[:, 1:])
        beams = points[:, ::k]  # every k-th beam, all lines
        dl = _lengths(beams[1:] - beams[:-1]) / _lengths(beams[1:])
    db, dl = db[np.isfinite(db)], dl[np.isfinite(dl)]
    if len(db) == 0 or len(dl) == 0:
        return points
    sb, sl = float(np.median(db)), float(np.median(dl))
    if sb <= 0:
        return points
    stride = int(max(1, np.ceil(sl / sb - 0.25)))
    return points[:, ::stride]


def _keep_triangles(P: np.ndarray, F: np.ndarray, ratio: float) -> np.ndarray:
    """Mask of triangles ``F`` (indices into ``P``, scan frame) with no edge across a depth
    discontinuity (see :func:`_continuous`)."""
    a, b, c = P[F[:, 0]], P[F[:, 1]], P[F[:, 2]]
    ab, bc, ca = (np.einsum("ij,ij->i", d, d) for d in (a - b, b - c, c - a))
    r2 = np.einsum("ij,ij->i", P, P)
    return _continuous((ab, bc, ca), (r2[F[:, 0]], r2[F[:, 1]], r2[F[:, 2]]), ratio)


def _continuous(
    edges2: tuple[np.ndarray, ...], ranges2: tuple[np.ndarray, ...], ratio: float
) -> np.ndarray:
    """Mask of triangles, given their three squared edge lengths and squared vertex ranges
    (arrays of any one shape), whose longest edge is shorter than ``ratio`` x range x the
    median over all of them of longest edge / range (the angular size of a cell)."""
    e_ab, e_bc, e_ca = edges2
    r_a, r_b, r_c = ranges2
    rmin = np.sqrt(np.maximum(np.minimum(np.minimum(r_a, r_b), r_c), 1e-12))
    emin = np.sqrt(np.minimum(np.minimum(e_ab, e_bc), e_ca))
    emax = np.sqrt(np.maximum(np.maximum(e_ab, e_bc), e_ca))
    rel = emax / rmin  # on a smooth surface facing the laser: the cell's diagonal
    spacing = float(np.median(rel)) if rel.size else 0.0
    limit = np.maximum(_MIN_EDGE, ratio * spacing * rmin)
    return (emax <= limit) & (emin > 1e-9)


def _grid_faces(valid: np.ndarray) -> np.ndarray:
    """Two triangles per grid cell whose three vertices are valid; indices into the flat grid:
    all cells' ``(00, 10, 01)`` triangles, then all cells' ``(01, 10, 11)`` ones."""
    n_l, n_b = valid.shape
    idx = np.arange(n_l * n_b).reshape(n_l, n_b)
    i00, i01 = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    i10, i11 = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    t1 = np.stack([i00, i10, i01], axis=1)
    t2 = np.stack([i01, i10, i11], axis=1)
    return np.concatenate([t1, t2])[_grid_cells_valid(valid).ravel()]


def _grid_cells_valid(valid: np.ndarray) -> np.ndarray:
    """``(2, L - 1, B - 1)`` whether the two triangles of each cell (see :func:`_grid_faces`)
    have three valid vertices."""
    v00, v01, v10, v11 = valid[:-1, :-1], valid[:-1, 1:], valid[1:, :-1], valid[1:, 1:]
    return np.stack([v00 & v10 & v01, v01 & v10 & v11])


def _grid_keep(P: np.ndarray, valid: np.ndarray, ratio: float) -> np.ndarray:
    """:func:`_grid_faces` restricted to the triangles without a depth discontinuity, computed
    on the grid ``P`` (L, B, 3) (scan frame): each edge once, no gathers."""

    def d2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        d = a - b
        return np.einsum("...k,...k->...", d, d)

    down = d2(P[:-1], P[1:])  # (L - 1, B): 00 - 10
    right = d2(P[:, :-1], P[:, 1:])  # (L, B - 1): 00 - 01
    diag = d2(P[1:, :-1], P[:-1, 1:])  # (L - 1, B - 1): 10 - 01
    r2 = np.einsum("...k,...k->...", P, P)
    r00, r01, r10, r11 = r2[:-1, :-1], r2[:-1, 1:], r2[1:, :-1], r2[1:, 1:]
    e1 = (down[:, :-1], diag, right[:-1])  # triangle (00, 10, 01)
    e2 = (diag, right[1:], down[:, 1:])  # triangle (01, 10, 11)
    cells = _grid_cells_valid(valid)
    edges = tuple(np.stack([a, b])[cells] for a, b in zip(e1, e2, strict=True))
    ranges = tuple(np.stack([a, b])[cells] for a, b in ((r00, r01), (r10, r10), (r01, r11)))
    keep = np.zeros(cells.shape, bool)
    keep[cells] = _continuous(edges, ranges, ratio)
    return keep.ravel()[cells.ravel()]


def _direction_faces(P: np.ndarray) -> np.ndarray:
    """Delaunay triangulation of the viewing directions (azimuth, elevation) of ``P``."""
    az = np.arctan2(P[:, 1], P[:, 0])
    el = np.arctan2(P[:, 2], np.hypot(P[:, 0], P[:, 1]))
    try:
        return Delaunay(np.stack([az, el], axis=1)).simplices.astype(np.int64)
    except (QhullError, ValueError):
        return np.zeros((0, 3), np.int64)


def scan_mesh(
    points: np.ndarray,
    T_out_scan: np.ndarray | None = None,
    *,
    discontinuity: float = DISCONTINUITY,
    view: tuple[np.ndarray, np.ndarray, int, int] | None = None,
) -> trimesh.Trimesh:
    """Triangle patches of a laser scan, in the frame of ``T_out_scan`` (default: scan frame).

    Parameters
    ----------
    points
        ``(L, B, 3)`` organised scan (scan line x beam; NaN = no return) or ``(M, 3)`` points,
        metres, in the SCAN frame (ranges are measured from its origin).
    T_out_scan
        ``(4, 4)`` pose of the scan frame in the output frame (e.g. ``T_odom_scan``).
    discontinuity
        Edge-length limit in median sample spacings; see the module docstring.
    view
        ``(K, T_out_camera, width, height)``: keep only points a camera with that matrix and
        pose (optical frame, in the output frame) sees inside its image (plus a 5 % margin);
        the rest cannot carry an image quadrangle.  Needs ``T_out_scan``.

    Returns
    -------
    trimesh.Trimesh
        Not processed (vertex order kept); may be empty (0 faces) when nothing is measured.

    Raises
    ------
    InputError
        ``points`` has the wrong shape or ``T_out_scan`` is not a 4x4 transform.
    """
    P = np.asarray(points, dtype=np.float64)
    if P.ndim not in (2, 3) or P.shape[-1] != 3:
        raise InputError(
            f"expected (lines, beams, 3) or (M, 3) points, got shape {P.shape}", field="scan_points"
        )
    T_out_laser = None
    if T_out_scan is not None:
        T_out_laser = np.asarray(T_out_scan, dtype=np.float64)
        if T_out_laser.shape != (4, 4) or not np.all(np.isfinite(T_out_laser)):
            raise InputError("T_out_scan must be a finite 4x4 transform", field="T_out_scan")
    flat = P.reshape(-1, 3)
    with np.errstate(invalid="ignore"):
        r2 = np.einsum("ij,ij->i", flat, flat)
        valid = np.isfinite(r2) & (r2 > 1e-12)  # NaN or inf in any coordinate: not finite
    V = np.where(valid[:, None], flat, 0.0)
    Vout = V if T_out_laser is None else transform_points(T_out_laser, V)
    if view is not None:
        valid &= _in_view(Vout, *view)
    if P.ndim == 3:
        grid = valid.reshape(P.shape[:2])
        F = _grid_faces(grid) if min(P.shape[:2]) >= 2 else np.zeros((0, 3), np.int64)
        if len(F):
            F = F[_grid_keep(V.reshape(P.shape), grid, discontinuity)]
    else:
        idx = np.flatnonzero(valid)
        F = idx[_direction_faces(V[idx])] if len(idx) >= 3 else np.zeros((0, 3), np.int64)
        if len(F):
            F = F[_keep_triangles(V, F, discontinuity)]
    if len(F) == 0:
        return trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), np.int64), process=False)
    used = np.zeros(len(V), bool)
    used[F.ravel()] = True
    remap = np.cumsum(used) - 1
    return trimesh.Trimesh(Vout[used], remap[F], process=False)


def _in_view(X: np.ndarray, K: np.ndarray, T_out_camera: np.ndarray, w: int, h: int) -> np.ndarray:
    """Mask of points ``X`` (output frame) in front of the camera and inside its image + 5 %."""
    T_camera_out = np.linalg.inv(np.asarray(T_out_camera, dtype=np.float64))
    p = transform_points(T_camera_out, X)
    z = p[:, 2]
    ok = z > 0.05
    zs = np.where(ok, z, 1.0)
    u = K[0, 0] * p[:, 0] / zs + K[0, 2]
    v = K[1, 1] * p[:, 1] / zs + K[1, 2]
    mu, mv = 0.05 * w, 0.05 * h
    return ok & (u >= -mu) & (u <= w - 1 + mu) & (v >= -mv) & (v <= h - 1 + mv)
