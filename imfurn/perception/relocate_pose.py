"""Geometry of re-sensing (3D side of :mod:`.relocate`): rays, planes and the handle.

In: pixels and the camera matrix, the depth image (z in the **camera** optical frame, m), the
board's corners in the model's **furniture** frame ``(4, 3)``.  Out: where pixels' rays meet a
plane (camera frame), the board's plane fitted robustly to its depth pixels and how far the
board seen there is from the model's size, and the handle's grasp point (camera frame) from
the depth points standing off that plane near the predicted grasp (:class:`HandleFix`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imfurn._types import FloatArray, Points2, Points3, Pose, Vec3

__all__ = ["HandleFix", "board_plane_depth", "handle_from_depth", "on_plane", "rays"]

PLANE_INLIER = 0.004  # m: depth points this far from the board's plane are not the board
MIN_PLANE_POINTS = 200
HANDLE_WINDOW = 0.10  # m: the handle is searched this far round the predicted grasp, in-plane
HANDLE_BELOW = 0.015  # m: ... from this much below the grasp's standoff from the board
HANDLE_ABOVE = 0.03  # m: ... to this much above it
MIN_HANDLE_POINTS = 25
BAR_ELONGATION = 2.5  # a handle this many times longer than wide is a bar
KNOB_DEPTH = 0.3  # a knob is held this many head radii behind its front face


def _rigid(R: FloatArray, t: FloatArray) -> Pose:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, np.ravel(t)
    return T


def rays(px: Points2, K: FloatArray) -> FloatArray:
    """Camera-frame rays (z = 1) through pixels ``(N, 2)``."""
    px = np.asarray(px, dtype=np.float64)
    return np.c_[(px[:, 0] - K[0, 2]) / K[0, 0], (px[:, 1] - K[1, 2]) / K[1, 1], np.ones(len(px))]


def _cloud(depth: FloatArray, K: FloatArray, sel: np.ndarray) -> Points3:
    """Camera-frame points of the depth pixels ``sel`` (bool mask)."""
    v, u = np.nonzero(sel & np.isfinite(depth) & (depth > 0))
    return rays(np.c_[u, v], K) * depth[v, u][:, None]


def _plane(P: Points3) -> tuple[Vec3, float, int] | None:
    """Robust plane ``n . x = d`` through ``P`` (two refits on inliers); n towards the camera."""
    sel = np.ones(len(P), bool)
    for _ in range(3):
        if sel.sum() < MIN_PLANE_POINTS:
            return None
        c = P[sel].mean(axis=0)
        n = np.linalg.svd(P[sel] - c, full_matrices=False)[2][2]
        n = -n if n @ c > 0 else n
        r = (P - c) @ n
        sel = np.abs(r - np.median(r[sel])) < PLANE_INLIER
    return n, float(n @ c), int(sel.sum())


def on_plane(px: Points2, K: FloatArray, n: Vec3, d: float) -> Points3 | None:
    """Where the rays of pixels ``px`` (N, 2) meet the plane ``n . x = d`` (CAMERA frame);
    None when a ray misses it or meets it behind the camera."""
    r = rays(px, K)
    denom = r @ n
    if np.any(np.abs(denom) < 1e-6):
        return None
    X = r * (d / denom)[:, None]
    return None if np.any(X[:, 2] <= 0) else X


def board_plane_depth(
    corners_furniture: Points3,
    corners_px: Points2,
    K: FloatArray,
    depth: FloatArray,
    inside: np.ndarray,
) -> tuple[Vec3, float, float] | None:
    """The board's plane ``n . x = d`` (CAMERA frame, ``n`` towards the camera) fitted
    robustly to the depth pixels ``inside`` (bool mask: the board's interior, the handle left
    out), and the largest relative difference of the sides of the quadrangle ``corners_px``
    met on that plane from the model's ``corners_furniture``.  None without a plane."""
    plane = _plane(_cloud(depth, K, inside))
    if plane is None:
        return None
    n, d, _ = plane
    X = on_plane(corners_px, K, n, d)
    if X is None:
        return None
    size = np.linalg.norm(np.diff(np.vstack([X, X[:1]]), axis=0), axis=1)
    C = np.asarray(corners_furniture)
    model = np.linalg.norm(np.diff(np.vstack([C, C[:1]]), axis=0), axis=1)
    return n, d, float(np.max(np.abs(size / model - 1)))


@dataclass(frozen=True)
class HandleFix:
    """The handle as the depth image shows it: ``point`` the grasp point (camera frame, m) on
    its axis (a bar: the point of the axis nearest the predicted grasp), ``kind`` ``"bar"`` or
    ``"knob"``, ``n_points`` the depth points it rests on."""

    point: Vec3
    kind: str
    n_points: int


def handle_from_depth(
    depth: FloatArray,
    K: FloatArray,
    plane: tuple[Vec3, float],
    width_axis: Vec3,
    grasp: Vec3,
    near: np.ndarray,
) -> HandleFix | None:
    """The handle near the predicted ``grasp`` (CAMERA frame) in the depth pixels ``near``
    (bool mask): the points standing off the board's ``plane`` (``n . x = d``, camera frame,
    ``n`` out of the board) about as far as the grasp does.  ``width_axis`` is the board's
    width direction (camera frame).  A bar (elongated) is held on its axis, found by a circle
    fit across it; a knob at its front face's centre, :data:`KNOB_DEPTH` head radii behind
    it.  None when too few points stand off the board there."""
    n, d = np.asarray(plane[0], dtype=np.float64), float(plane[1])
    e1 = np.asarray(width_axis, dtype=np.float64) - (np.asarray(width_axis) @ n) * n
    e1 /= np.linalg.norm(e1)
    B = np.column_stack([e1, np.cross(n, e1), n])  # in-plane axes and the normal, camera frame
    o = d * n  # the plane's point nearest the camera centre
    L = (_cloud(depth, K, near) - o) @ B
    g = (np.asarray(grasp, dtype=np.float64) - o) @ B
    sel = (np.hypot(L[:, 0] - g[0], L[:, 1] - g[1]) < HANDLE_WINDOW) & (
        L[:, 2] > g[2] - HANDLE_BELOW
    )
    sel &= (L[:, 2] < g[2] + HANDLE_ABOVE) & (L[:, 2] > 0.006)
    if sel.sum() < MIN_HANDLE_POINTS:
        return None
    H = L[sel]
    fix = _bar(H, g) if _elongated(H) else _knob(H)
    if fix is None:
        return None
    point_l, kind = fix
    return HandleFix(o + B @ point_l, kind, int(sel.sum()))


def _elongated(H: FloatArray) -> bool:
    xy = H[:, :2] - np.median(H[:, :2], axis=0)
    ev = np.linalg.eigvalsh(np.cov(xy.T))
    return bool(ev[1] > (BAR_ELONGATION**2) * max(ev[0], 1e-12) and 4 * np.sqrt(ev[1]) > 0.05)


def _bar(H: FloatArray, g: FloatArray) -> tuple[FloatArray, str] | None:
    """Grasp on a bar: its axis in-plane by PCA, the cross-section circle (across, standoff)
    fitted to its middle half (the posts stand at its ends), the along coordinate from ``g``."""
    m = np.median(H[:, :2], axis=0)
    u = np.linalg.eigh(np.cov((H[:, :2] - m).T))[1][:, 1]
    w = np.array([-u[1], u[0]])
    a = (H[:, :2] - m) @ u
    lo, hi = np.percentile(a, [2, 98])
    mid = np.abs(a - 0.5 * (lo + hi)) < 0.25 * (hi - lo)
    if mid.sum() < MIN_HANDLE_POINTS // 2:
        return None
    x, y = (H[mid, :2] - m) @ w, H[mid, 2]
    A = np.c_[2 * x, 2 * y, np.ones(len(x))]
    sol = np.linalg.lstsq(A, x**2 + y**2, rcond=None)[0]
    r = np.sqrt(max(sol[2] + sol[0] ** 2 + sol[1] ** 2, 0.0))
    if not 0.002 < r < 0.03:  # no circle: the middle of the silhouette, one radius behind
        sol = np.array([0.5 * (x.min() + x.max()), y.max() - 0.5 * (x.max() - x.min())])
    along = float(np.clip((g[:2] - m) @ u, lo + 0.01, hi - 0.01))
    p2 = m + along * u + sol[0] * w
    return np.array([p2[0], p2[1], sol[1]]), "bar"


def _knob(H: FloatArray) -> tuple[FloatArray, str] | None:
    """Grasp on a knob: the centre of its front face (the points within 2 mm of the most
    standing-off ones), :data:`KNOB_DEPTH` face radii behind it."""
    top = np.percentile(H[:, 2], 98)
    face = H[H[:, 2] > top - 0.002]
    if len(face) < MIN_HANDLE_POINTS // 2:
        return None
    centre = 0.5 * (face[:, :2].min(axis=0) + face[:, :2].max(axis=0))
    r = float(np.percentile(np.hypot(*(face[:, :2] - centre).T), 95))
    return np.array([centre[0], centre[1], float(np.median(face[:, 2])) - KNOB_DEPTH * r]), "knob"
