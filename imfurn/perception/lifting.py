"""2D quadrangles -> 3D rectangles on the scan's triangle patches (paper section III-C).

Each image quadrangle is cast through the camera onto the patches: rays through a grid of points
inside it (the corners themselves may fall on the gap around a board) hit the mesh
(``trimesh`` ray casting, Embree when installed); a robust plane is fitted to the hits; the
quadrangle is kept when the hits are many, near-planar, the plane roughly vertical and facing the
camera; its four corner rays are intersected with that plane and a gravity-aligned rectangle is
fitted to the four 3D corners (centre, outward normal, width, height).  A ring of rays just
inside the sides measures how much of the rim lies on that plane (``edge_inliers``).

Frames: image quadrangles are pixels of the camera whose pose is ``T_ref_camera`` (optical frame,
x right, y down, z forward); the mesh and every 3D result are in the reference frame ``ref`` (the
odometry frame in the pipeline), z up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from imfurn.errors import InputError

__all__ = ["Lifted", "lift_quadrangles", "pixel_rays"]

_GRID = np.linspace(0.12, 0.88, 5)  # bilinear parameters of the interior sample rays
_RING_IN, _RING_ALONG = 0.04, np.linspace(0.15, 0.85, 5)  # the ring of rays along the sides
MIN_HIT_FRACTION = 0.6  # of the interior rays that must hit the patches
MAX_PLANE_RMS = 0.008  # m: inlier residual of the board plane
INLIER_TOL = 0.012  # m: hits farther from the plane (a handle, the wall behind) are outliers
MIN_INLIER_FRACTION = 0.6
MAX_TILT_DEG = 15.0  # the board's normal is within this of horizontal
SIZE_RANGE = (0.08, 2.5)  # m: plausible width and height of a front board


@dataclass(frozen=True)
class Lifted:
    """A quadrangle lifted to 3D (reference frame).

    ``index``: the 2D candidate it comes from; ``corners`` ``(4, 3)`` the fitted rectangle's
    corners top-left, top-right, bottom-right, bottom-left as seen from the front; ``center``,
    ``normal`` (unit, outward: towards the camera), ``width`` and ``height`` (m); ``plane_rms``
    (m) and ``hit_fraction`` of the interior rays; ``raw_corners`` the corner rays' hits on
    the plane before the rectangle fit.
    """

    index: int
    corners: np.ndarray
    center: np.ndarray
    normal: np.ndarray
    width: float
    height: float
    plane_rms: float
    hit_fraction: float
    raw_corners: np.ndarray
    edge_inliers: float = 1.0


def pixel_rays(
    pixels: np.ndarray, K: np.ndarray, T_ref_camera: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Unit ray directions ``(N, 3)`` in the reference frame through pixels ``(N, 2)``, and
    the camera centre ``(3,)``."""
    uv = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    d = np.stack(
        [(uv[:, 0] - K[0, 2]) / K[0, 0], (uv[:, 1] - K[1, 2]) / K[1, 1], np.ones(len(uv))], axis=1
    )
    d = d @ T_ref_camera[:3, :3].T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return d, T_ref_camera[:3, 3].copy()


def _ring_params() -> tuple[np.ndarray, np.ndarray]:
    a, lo, hi = _RING_ALONG, np.full(len(_RING_ALONG), _RING_IN), np.full(5, 1 - _RING_IN)
    return np.concatenate([a, a, lo, hi]), np.concatenate([lo, hi, a, a])


def _interior(quads: np.ndarray, ring: bool = False) -> np.ndarray:
    """``(N, G, 2)`` bilinear grid points inside each quadrangle (TL, TR, BR, BL); ``ring``:
    instead the points just inside its sides."""
    if ring:
        s, t = _ring_params()
    else:
        s, t = np.meshgrid(_GRID, _GRID)
        s, t = s.ravel(), t.ravel()
    tl, tr, br, bl = (quads[:, k, None, :] for k in range(4))
    top = tl + s[None, :, None] * (tr - tl)
    bot = bl + s[None, :, None] * (br - bl)
    return top + t[None, :, None] * (bot - top)


def _plane(P: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Least-squares plane (point, unit normal, rms) of ``P`` (k, 3)."""
    c = P.mean(axis=0)
    _, s, vt = np.linalg.svd(P - c, full_matrices=False)
    n = vt[-1]
    return c, n, float(s[-1] / np.sqrt(len(P)))


def _robust_plane(P: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, int] | None:
    """Plane through the majority of ``P``: fit, keep the closest 60 %, then iterate keeping
    the points within :data:`INLIER_TOL`.  Returns (point, normal, inlier rms, inlier count)
    or None."""
    if len(P) < 4:
        return None
    c, n, _ = _plane(P)
    r = np.abs((P - c) @ n)
    keep = r <= np.quantile(r, 0.6)  # least-squares on all, then the best 60 %
    for _ in range(3):
        if keep.sum() < 4:
            return None
        c, n, _ = _plane(P[keep])
        new = np.abs((P - c) @ n) <= INLIER_TOL
        if np.array_equal(new, keep):
            break
        keep = new
    if keep.sum() < 4:
        return None
    c, n, rms = _plane(P[keep])
    return c, n, rms, int(keep.sum())


def _rectangle(X: np.ndarray, n: np.ndarray, up: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Gravity-aligned rectangle fitted to corners ``X`` (4, 3) TL, TR, BR, BL on a plane of
    normal ``n``: returns its corners (same order), width and height."""
    v = up - (up @ n) * n
    v /= np.linalg.norm(v)
    h = np.cross(v, n)  # from left to right as seen from the front (n towards the viewer)
    c = X.mean(axis=0)
    a = (X - c) @ h
    b = (X - c) @ v
    sa = np.array([-1.0, 1.0, 1.0, -1.0])
    sb = np.array([1.0, 1.0, -1.0, -1.0])
    w2 = float(np.mean(a * sa))
    h2 = float(np.mean(b * sb))
    corners = c + np.outer(sa * w2, h) + np.outer(sb * h2, v)
    return corners, 2.0 * w2, 2.0 * h2


def lift_quadrangles(
    quads: np.ndarray,
    mesh: trimesh.Trimesh,
    K: np.ndarray,
    T_ref_camera: np.ndarray,
    *,
    up: np.ndarray | None = None,
) -> list[Lifted]:
    """3D rectangles of the image quadrangles that land on a plausible board patch.

    Parameters
    ----------
    quads
        ``(N, 4, 2)`` pixel corners (TL, TR, BR, BL) in the image of the camera at
        ``T_ref_camera``.
    mesh
        Triangle patches of the scan in the reference frame (:func:`.patches.scan_mesh`).
    K
        ``(3, 3)`` camera matrix.
    T_ref_camera
        ``(4, 4)`` optical-frame pose of the camera in the reference frame.
    up
        Unit up direction in the reference frame (default +z).

    Returns
    -------
    list of Lifted
        In the order of ``quads``, only those kept (see the module docstring).
    """
    Q = np.asarray(quads, dtype=np.float64)
    if Q.size == 0:
        return []
    if Q.ndim != 3 or Q.shape[1:] != (4, 2) or not np.all(np.isfinite(Q)):
        raise InputError(f"expected finite (N, 4, 2) quadrangles, got {Q.shape}", field="quads")
    if len(mesh.faces) == 0:
        return []
    up_v = np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, dtype=np.float64)
    up_v = up_v / np.linalg.norm(up_v)
    n = len(Q)
    inner = _interior(Q)  # (n, G, 2)
    ring = _interior(Q, ring=True)  # (n, R, 2)
    g, nr = inner.shape[1], ring.shape[1]
    samples = np.concatenate([inner, ring], axis=1)
    dirs, eye = pixel_rays(samples.reshape(-1, 2), K, T_ref_camera)
    origins = np.broadcast_to(eye, dirs.shape)
    loc, ray_idx, _ = mesh.ray.intersects_location(origins, dirs, multiple_hits=False)
    all_hits = np.full((n * (g + nr), 3), np.nan)
    if len(ray_idx):
        all_hits[ray_idx] = loc
    all_hits = all_hits.reshape(n, g + nr, 3)
    hits, ring_hits = all_hits[:, :g], all_hits[:, g:]
    corner_dirs, _ = pixel_rays(Q.reshape(-1, 2), K, T_ref_camera)
    corner_dirs = corner_dirs.reshape(n, 4, 3)
    sin_tilt = np.sin(np.radians(MAX_TILT_DEG))
    out: list[Lifted] = []
    for i in range(n):
        P = hits[i][np.isfinite(hits[i, :, 0])]
        frac = len(P) / g
        if frac < MIN_HIT_FRACTION:
            continue
        fit = _robust_plane(P)
        if fit is None:
            continue
        c, nrm, rms, n_in = fit
        if n_in < MIN_INLIER_FRACTION * g or rms > MAX_PLANE_RMS:
            continue
        if nrm @ (eye - c) < 0:
            nrm = -nrm  # outward: towards the camera
        if abs(nrm @ up_v) > sin_tilt:
            continue
        denom = corner_dirs[i] @ nrm
        if np.any(np.abs(denom) < 1e-6):
            continue
        t = ((c - eye) @ nrm) / denom
        if np.any(t <= 0):
            continue
        X = eye + t[:, None] * corner_dirs[i]
        rh = ring_hits[i]
        with np.errstate(invalid="ignore"):
            on = np.abs((rh - c) @ nrm) <= INLIER_TOL  # NaN (no hit) counts as off
        edge_in = float(on.mean())
        corners, w, h = _rectangle(X, nrm, up_v)
        if not (SIZE_RANGE[0] <= w <= SIZE_RANGE[1] and SIZE_RANGE[0] <= h <= SIZE_RANGE[1]):
            continue
        out.append(
            Lifted(
                index=i,
                corners=corners,
                center=corners.mean(axis=0),
                normal=nrm,
                width=w,
                height=h,
                plane_rms=rms,
                hit_fraction=frac,
                raw_corners=X,
                edge_inliers=edge_in,
            )
        )
    return out
