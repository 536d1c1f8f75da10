"""2D quadrangles + the scan's triangle patches -> 3D board rectangles (paper section III-C).

In: image quadrangles ``(N, 4, 2)`` (TL, TR, BR, BL pixels of the camera at ``T_ref_camera``,
optical frame) and the patches (:func:`.patches.scan_mesh`) in the reference frame ``ref`` (the
teach frame in the pipeline), z up.  Out: a :class:`Lifted` per quadrangle that lands on a
near-planar, near-vertical patch facing the camera: a gravity-aligned rectangle, its normal,
size, plane fit and rim evidence, in the reference frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import trimesh

from imfurn._types import BoolArray, FloatArray, Points3, Pose, Vec3
from imfurn.errors import InputError
from imfurn.geometry import transform_points

__all__ = ["Lifted", "lift_quadrangles", "pixel_rays"]

_GRID = np.linspace(0.12, 0.88, 5)  # bilinear parameters of the interior sample rays
_RING_IN, _RING_ALONG = 0.04, np.linspace(0.15, 0.85, 5)  # the ring of rays along the sides
MIN_HIT_FRACTION = 0.6  # of the interior rays that must hit the patches
MAX_PLANE_RMS = 0.008  # m: inlier residual of the board plane
INLIER_TOL = 0.012  # m: hits farther from the plane (a handle, the wall behind) are outliers
MIN_INLIER_FRACTION = 0.6
MAX_TILT_DEG = 15.0  # the board's normal is within this of horizontal
SIZE_RANGE = (0.08, 2.5)  # m: plausible width and height of a front board
_MAX_HITMAP = 1 << 24  # px: beyond this box of sample pixels, ray-cast on the whole mesh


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


def _planes(P: np.ndarray, W: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares planes of point sets ``P`` (n, k, 3) restricted to ``W`` (n, k) bool, all
    at once: centroids (n, 3), unit normals (n, 3) (either sign) and rms residuals (n,).

    One batched ``eigh`` of the 3 x 3 scatter matrices instead of an SVD per set; rows with
    no point give zeros.
    """
    k = np.maximum(W.sum(axis=1), 1).astype(np.float64)
    c = np.where(W[..., None], P, 0.0).sum(axis=1) / k[:, None]
    D = np.where(W[..., None], P - c[:, None, :], 0.0)  # points outside W may be NaN
    lam, vec = np.linalg.eigh(np.einsum("nij,nik->njk", D, D))
    return c, vec[:, :, 0], np.sqrt(np.maximum(lam[:, 0], 0.0) / k)


def _quantile_rows(r: np.ndarray, W: np.ndarray, q: float) -> np.ndarray:
    """Per row, the ``q`` quantile of ``r`` (n, k) over the entries where ``W`` (n, k) holds
    (numpy's default linear interpolation); ``np.nanquantile`` with an axis loops in Python."""
    a = np.sort(np.where(W, r, np.inf), axis=1)
    m = W.sum(axis=1)
    pos = q * np.maximum(m - 1, 0)
    lo = np.floor(pos).astype(np.intp)
    hi = np.minimum(lo + 1, np.maximum(m - 1, 0))
    t = pos - lo
    rows = np.arange(len(a))
    va, vb = a[rows, lo], a[rows, hi]
    with np.errstate(invalid="ignore"):  # rows with no entry: inf - inf
        return np.where(t >= 0.5, vb - (vb - va) * (1.0 - t), va + (vb - va) * t)


def _robust_planes(
    P: np.ndarray, valid: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Planes through the majority of each point set ``P`` (n, k, 3) (points where ``valid``):
    fit, keep the closest 60 %, then iterate keeping the points within :data:`INLIER_TOL`.

    Returns centroids (n, 3), unit normals (n, 3), inlier rms (n,) and inlier counts (n,);
    a count of 0 marks a set with too few points.
    """
    ok = valid.sum(axis=1) >= 4
    c, nrm, _ = _planes(P, valid)
    with np.errstate(invalid="ignore"):
        r = np.abs(np.einsum("nkj,nj->nk", P - c[:, None, :], nrm))
    keep = valid & (r <= _quantile_rows(r, valid, 0.6)[:, None])
    active = ok.copy()
    for _ in range(3):
        ok &= keep.sum(axis=1) >= 4
        active &= ok
        if not active.any():
            break
        c, nrm, _ = _planes(P, keep)
        with np.errstate(invalid="ignore"):
            new = valid & (np.abs(np.einsum("nkj,nj->nk", P - c[:, None, :], nrm)) <= INLIER_TOL)
        moved = active & (new != keep).any(axis=1)
        keep = np.where(moved[:, None], new, keep)
        active = moved
    count = keep.sum(axis=1)
    ok &= count >= 4
    c, nrm, rms = _planes(P, keep)
    return c, nrm, rms, np.where(ok, count, 0)


def _rectangles(
    X: np.ndarray, n: np.ndarray, up: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gravity-aligned rectangles fitted to corners ``X`` (m, 4, 3) TL, TR, BR, BL on planes of
    normals ``n`` (m, 3): returns their corners (same order), widths and heights."""
    v = up[None, :] - (n @ up)[:, None] * n
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    h = np.cross(v, n)  # from left to right as seen from the front (n towards the viewer)
    c = X.mean(axis=1)
    a = np.einsum("mkj,mj->mk", X - c[:, None, :], h)
    b = np.einsum("mkj,mj->mk", X - c[:, None, :], v)
    sa = np.array([-1.0, 1.0, 1.0, -1.0])
    sb = np.array([1.0, 1.0, -1.0, -1.0])
    w2 = (a * sa).mean(axis=1)
    h2 = (b * sb).mean(axis=1)
    corners = (
        c[:, None, :]
        + (sa[None, :] * w2[:, None])[..., None] * h[:, None, :]
        + (sb[None, :] * h2[:, None])[..., None] * v[:, None, :]
    )
    return corners, 2.0 * w2, 2.0 * h2


def _faces_under(
    mesh: trimesh.Trimesh, pixels: np.ndarray, K: np.ndarray, T_ref_camera: np.ndarray
) -> np.ndarray:
    """Indices of the faces of ``mesh`` (reference frame) whose image in the camera may contain
    one of ``pixels`` (m, 2): those whose projected bounding box holds a pixel, and those not
    wholly in front of the camera.

    A ray through a pixel can only hit such a face, and building the ray-casting structure
    costs about as much per face as all the rays together: the scan covers the whole image,
    the quadrangles a part of it.
    """
    F = mesh.faces
    px = np.rint(pixels)
    o = px.min(axis=0)
    size = (px.max(axis=0) - o + 1).astype(np.intp)
    if float(size[0]) * float(size[1]) > _MAX_HITMAP:  # pixels far outside any image
        return np.arange(len(F))
    p = transform_points(np.linalg.inv(T_ref_camera), mesh.vertices)
    z = p[:, 2]
    front = z > 1e-6
    zs = np.where(front, z, 1.0)
    uv = np.stack([K[0, 0] * p[:, 0] / zs + K[0, 2], K[1, 1] * p[:, 1] / zs + K[1, 2]], axis=1)
    a, b, c = uv[F[:, 0]], uv[F[:, 1]], uv[F[:, 2]]
    lo = np.floor(np.minimum(np.minimum(a, b), c))
    hi = np.ceil(np.maximum(np.maximum(a, b), c))
    hitmap = np.zeros((size[1], size[0]), np.uint8)
    ij = (px - o).astype(np.intp)
    hitmap[ij[:, 1], ij[:, 0]] = 1
    S = cv2.integral(hitmap)  # (h + 1, w + 1) inclusive prefix sums
    a = np.clip(lo - o, 0, size).astype(np.intp)  # clipped to the pixels' box
    b = np.clip(hi - o + 1, 0, size).astype(np.intp)
    inside = (a[:, 0] < b[:, 0]) & (a[:, 1] < b[:, 1])
    n_px = S[b[:, 1], b[:, 0]] - S[a[:, 1], b[:, 0]] - S[b[:, 1], a[:, 0]] + S[a[:, 1], a[:, 0]]
    behind = ~(front[F[:, 0]] & front[F[:, 1]] & front[F[:, 2]])
    return np.flatnonzero((inside & (n_px > 0)) | behind)


def _cast(
    mesh: trimesh.Trimesh, pixels: np.ndarray, K: np.ndarray, T_ref_camera: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """First hits (m, 3) (NaN for none) on ``mesh`` of the rays through ``pixels`` (m, 2), and
    the camera centre (3,); reference frame."""
    dirs, eye = pixel_rays(pixels, K, T_ref_camera)
    hits = np.full((len(dirs), 3), np.nan)
    faces = _faces_under(mesh, pixels, K, T_ref_camera)
    if len(faces) == 0:
        return hits, eye
    F = mesh.faces[faces]
    used, F = np.unique(F, return_inverse=True)  # Embree's build time grows with the vertices
    sub = trimesh.Trimesh(mesh.vertices[used], F.reshape(-1, 3), process=False)
    loc, ray_idx, _ = sub.ray.intersects_location(
        np.broadcast_to(eye, dirs.shape), dirs, multiple_hits=False
    )
    if len(ray_idx):
        hits[ray_idx] = loc
    return hits, eye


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
    T_ref_camera = np.asarray(T_ref_camera, dtype=np.float64)
    up_v = np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, dtype=np.float64)
    up_v = up_v / np.linalg.norm(up_v)
    hits, ring_hits, eye = _sample_hits(Q, mesh, K, T_ref_camera)
    planes = _board_planes(hits, eye, up_v)
    corner_dirs, _ = pixel_rays(Q.reshape(-1, 2), K, T_ref_camera)
    corner_dirs = corner_dirs.reshape(len(Q), 4, 3)
    denom = np.einsum("nkj,nj->nk", corner_dirs, planes.normal)
    ok = planes.ok & (np.abs(denom) >= 1e-6).all(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.einsum("nj,nj->n", planes.center - eye, planes.normal)[:, None] / denom
    ok &= (t > 0).all(axis=1)
    idx = np.flatnonzero(ok)
    if len(idx) == 0:
        return []
    X = eye + t[idx, :, None] * corner_dirs[idx]
    c, nrm = planes.center[idx], planes.normal[idx]
    with np.errstate(invalid="ignore"):  # NaN (no hit) counts as off
        on = np.abs(np.einsum("nkj,nj->nk", ring_hits[idx] - c[:, None, :], nrm)) <= INLIER_TOL
    edge_in = on.mean(axis=1)
    corners, w, h = _rectangles(X, nrm, up_v)
    lo, hi = SIZE_RANGE
    size_ok = (w >= lo) & (w <= hi) & (h >= lo) & (h <= hi)
    return [
        Lifted(
            index=int(idx[j]),
            corners=corners[j],
            center=corners[j].mean(axis=0),
            normal=nrm[j],
            width=float(w[j]),
            height=float(h[j]),
            plane_rms=float(planes.rms[idx[j]]),
            hit_fraction=float(planes.hit_fraction[idx[j]]),
            raw_corners=X[j],
            edge_inliers=float(edge_in[j]),
        )
        for j in np.flatnonzero(size_ok).tolist()
    ]


def _sample_hits(
    Q: FloatArray, mesh: trimesh.Trimesh, K: FloatArray, T_ref_camera: Pose
) -> tuple[FloatArray, FloatArray, Vec3]:
    """The hits ``(N, G, 3)`` of the interior rays and ``(N, R, 3)`` of the ring rays of each
    quadrangle (NaN for none), and the camera centre; reference frame."""
    n = len(Q)
    inner = _interior(Q)  # (n, G, 2)
    ring = _interior(Q, ring=True)  # (n, R, 2)
    g, nr = inner.shape[1], ring.shape[1]
    samples = np.concatenate([inner, ring], axis=1)
    all_hits, eye = _cast(mesh, samples.reshape(-1, 2), K, T_ref_camera)
    all_hits = all_hits.reshape(n, g + nr, 3)
    return all_hits[:, :g], all_hits[:, g:], eye


@dataclass(frozen=True)
class _Planes:
    """Robust planes of the interior hits ``(N,)``: centre, outward normal, inlier rms, the
    fraction of rays that hit, and whether the plane may be a board's (``ok``)."""

    center: Points3
    normal: Points3
    rms: FloatArray
    hit_fraction: FloatArray
    ok: BoolArray


def _board_planes(hits: FloatArray, eye: Vec3, up: Vec3) -> _Planes:
    """Planes through the interior hits ``(N, G, 3)``; ``ok`` where enough rays hit, the plane
    fits the majority of them within :data:`MAX_PLANE_RMS` and is within
    :data:`MAX_TILT_DEG` of vertical; normals turned towards the camera at ``eye``."""
    g = hits.shape[1]
    valid = np.isfinite(hits[..., 0])
    frac = valid.sum(axis=1) / g
    c, nrm, rms, n_in = _robust_planes(hits, valid & (frac >= MIN_HIT_FRACTION)[:, None])
    ok = (frac >= MIN_HIT_FRACTION) & (n_in >= MIN_INLIER_FRACTION * g) & (rms <= MAX_PLANE_RMS)
    nrm = np.where((np.einsum("nj,nj->n", nrm, eye - c) < 0)[:, None], -nrm, nrm)  # outward
    ok &= np.abs(nrm @ up) <= np.sin(np.radians(MAX_TILT_DEG))
    return _Planes(center=c, normal=nrm, rms=rms, hit_fraction=frac, ok=ok)
