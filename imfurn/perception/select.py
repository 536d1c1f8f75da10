"""Front-board selection by predicted motion (paper section III-D, Fig. 4 right, Fig. 10 III-IV).

Every 3D contour candidate is moved the way the kind's plugin says the board moved while it was
taught (``registry.board_motion(articulation, q_taught)``), projected into the image taken after
teaching and scored against that image's edges with an **oriented, truncated chamfer distance**:
for samples along each predicted side, the distance (OpenCV distance transform) to the nearest
Canny edge pixel of about the same direction, truncated at :data:`TRUNCATE` px.  A small search
over image shifts (and rotations of a degree or two) absorbs the error of the after-capture's
camera pose (odometry drift while the robot was led around).  The match of a candidate is the
mean of its mean side match and its weakest side's match (over the sides at least
:data:`MIN_SIDE_VISIBLE` inside the image; at least two): a contour is only as good as its
worst side.

Cues the paper did not use: the grasp point must lie on the board (inside the rectangle, a
handle's standoff in front of it) and so move with it, and the board faces the robot (its normal
is the furniture frame's x axis).  Candidates are ranked by
``match + BEFORE_WEIGHT * match_before + GRASP_WEIGHT * grasp + NORMAL_WEIGHT * facing + prior``
(``match_before``: the same chamfer score of the unmoved contour in the before image; ``prior``:
scores of the earlier stages, see :func:`imfurn.perception.board.front_board`); those
whose match reaches :data:`KEEP_MATCH` and that carry the grasp are kept; the best-scored kept
candidate is the board.

Frames: candidates and the articulation are in the FURNITURE frame (board closed, q = 0);
``T_ref_furniture`` and ``T_ref_camera`` place it and the after-camera (optical frame) in a common
reference frame (the odometry frame).  Pixels are those of the after image.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from imfurn.errors import InputError
from imfurn.models import Articulation
from imfurn.perception.segments import (
    N_BINS,
    canny_image,
    direction_bin,
    edge_bins,
    near_bin_lut,
    work_image,
)
from imfurn.plugin.registry import KindRegistry, default_registry

__all__ = [
    "CONTRAST_OFFSET",
    "EdgeField",
    "Selection",
    "edge_field",
    "grasp_support",
    "grasp_supports",
    "select_board",
    "side_contrast",
]

TRUNCATE = 5.0  # px (working image): chamfer distances are truncated here
SAMPLE_STEP = 5.0  # px between contour samples
MAX_SAMPLES_PER_SIDE = 30
SHIFT_RANGE = 12  # px: +- search window for the after-camera's pose error
SHIFT_COARSE = 4  # px: coarse step of the shift search (then +-2 px at 1 px)
SHIFT_PENALTY = 0.004  # match lost per px of shift (prefers the unshifted prediction on ties)
ROTATIONS_DEG = (-1.5, 0.0, 1.5)  # image rotations tried (camera roll / yaw error)
MAX_AFTER = 12  # the after image is searched for this many candidates, best prior first
ROTATION_PENALTY = 2.0  # px of shift one degree of rotation costs as much as
MIN_VISIBLE = 0.5  # fraction of the predicted contour that must fall inside the image
MIN_SIDE_VISIBLE = 0.3  # a side with less of it inside the image is left out of the match
BEFORE_SHIFT = 1  # px: search window in the before image (the candidates come from it)
BEFORE_WEIGHT = 1.0
KEEP_MATCH = 0.45  # a candidate is kept when its match reaches this ...
#: ... less where the after image sees the moved board obliquely: below this |cos| between
#: the board's normal and the line of sight, its sides crowd together and the edges show
#: little of it, so the threshold falls in proportion, to at most this fraction of itself
OBLIQUE_COS = 0.5
OBLIQUE_MIN = 0.5
KEEP_GRASP = 0.5  # ... and its grasp support this
GRASP_WEIGHT = 0.5
NORMAL_WEIGHT = 0.1
GRASP_STANDOFF = (-0.015, 0.09)  # m: the grasp point's distance in front of the board face
GRASP_MARGIN = 0.02  # m: how far outside the rectangle the grasp may lie
GRASP_SIGMA = 0.02  # m: soft fall-off of the grasp support beyond the limits
EDGE_CANNY = (20.0, 50.0)  # Canny thresholds of the after image's edges


class EdgeField:
    """Oriented distance maps of an image (working frame, see :mod:`.segments`), computed per
    direction bin when first needed and, for the matching, only over the boxes asked for.

    :meth:`distance` ``(b)`` (``(h, w)`` float32) is the distance in px (OpenCV distance
    transform) to the nearest Canny edge pixel whose direction bin is within one of ``b``;
    ``scale`` maps input pixels to working pixels (``p_work = (p + 0.5) * scale - 0.5``);
    ``bins`` holds the direction bin of each edge pixel (255 elsewhere).
    """

    def __init__(self, bins: np.ndarray, scale: float) -> None:
        self.bins = bins
        self.scale = float(scale)
        self._dist = np.empty((N_BINS, *bins.shape), np.float32)
        self._box = np.zeros((N_BINS, 4), np.intp)  # x0, y0, x1, y1 computed (x1, y1 past)

    @property
    def shape(self) -> tuple[int, int]:
        return self.bins.shape  # type: ignore[return-value]

    @property
    def canny(self) -> np.ndarray:
        """``(h, w)`` uint8 edge image (255 on edges)."""
        return canny_image(self.bins)

    def ensure(self, bins: np.ndarray, boxes: np.ndarray | None = None) -> np.ndarray:
        """Compute the distance maps of direction ``bins`` (any ints) over ``boxes`` (one
        ``x0, y0, x1, y1`` pixel-index box per bin, ``x1, y1`` past the end; default the
        whole image) where not done yet; returns the ``(N_BINS, h, w)`` stack, valid only
        inside the boxes computed so far."""
        h, w = self.shape
        bins = np.asarray(bins).reshape(-1) % N_BINS
        if boxes is None:
            boxes = np.broadcast_to(np.array([0, 0, w, h]), (len(bins), 4))
        for b, box in zip(bins.tolist(), np.asarray(boxes, dtype=np.intp), strict=True):
            have = self._box[b]
            if np.all(have[:2] <= box[:2]) and np.all(have[2:] >= box[2:]):
                continue
            if have[2] > have[0]:  # grow what is there rather than keep two boxes
                box = np.r_[np.minimum(box[:2], have[:2]), np.maximum(box[2:], have[2:])]
            self._fill(b, box)
        return self._dist

    def _fill(self, b: int, box: np.ndarray) -> None:
        """Distance map of bin ``b`` inside ``box``, from the edges within
        :data:`TRUNCATE` + 1 px around it: exact wherever it is below :data:`TRUNCATE` (the
        chamfer path to the nearest such edge stays inside that margin), at least
        :data:`TRUNCATE` elsewhere, which the matching truncates to the same."""
        h, w = self.shape
        x0, y0, x1, y1 = (int(v) for v in box)
        m = int(np.ceil(TRUNCATE)) + 1
        cx0, cy0, cx1, cy1 = max(0, x0 - m), max(0, y0 - m), min(w, x1 + m), min(h, y1 + m)
        src = cv2.LUT(self.bins[cy0:cy1, cx0:cx1], _far_lut(b))  # 0 on edges of bin b +- 1
        out = self._dist[b, y0:y1, x0:x1]
        if src.size and cv2.countNonZero(src) < src.size:
            d = cv2.distanceTransform(src, cv2.DIST_L2, cv2.DIST_MASK_3)
            out[...] = d[y0 - cy0 : y1 - cy0, x0 - cx0 : x1 - cx0]
        else:
            out[...] = 1e3
        self._box[b] = box

    def distance(self, b: int) -> np.ndarray:
        """Distance map to the edges of direction bin ``b`` +- 1 (whole image)."""
        return self.ensure(np.array([b]))[int(b) % N_BINS]


def _far_lut(b: int) -> np.ndarray:
    """``cv2.LUT`` table of an edge bin image: 0 on edges of bin ``b`` +- 1, 255 elsewhere
    (the sources of a distance transform)."""
    return np.where(near_bin_lut(b), 0, 255).astype(np.uint8)


def edge_field(image: np.ndarray, canny: tuple[float, float] = EDGE_CANNY) -> EdgeField:
    """The :class:`EdgeField` of a BGR or grey image (any size); raises
    :class:`~imfurn.errors.InputError` for a non-image or one too small to hold edges."""
    wi = work_image(image)
    if wi is None:
        raise InputError("image too small for edge detection", field="image")
    return EdgeField(edge_bins(wi, canny), wi.scale)


def _contour_samples(uvs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Samples along the closed polygons ``uvs`` (n, 4, 2) (working px), every
    :data:`SAMPLE_STEP` px (3 to :data:`MAX_SAMPLES_PER_SIDE` per side), ordered by polygon
    and side: points (m, 2), direction bins (m,), polygon index (m,), side index (m,)."""
    a = uvs
    d = np.roll(uvs, -1, axis=1) - a  # (n, 4, 2): side k runs from corner k to k + 1
    L = np.hypot(d[..., 0], d[..., 1])
    side_ok = L >= 1e-6
    cand, side = np.nonzero(side_ok)
    a, d, L = a[cand, side], d[cand, side], L[cand, side]
    m = np.clip(L / SAMPLE_STEP, 3, MAX_SAMPLES_PER_SIDE).astype(np.intp)
    g = np.repeat(np.arange(len(m)), m)
    t = (np.arange(int(m.sum())) - np.repeat(np.cumsum(m) - m, m) + 0.5) / m[g]
    bins = direction_bin(d / np.maximum(L, 1e-12)[:, None])
    return a[g] + t[:, None] * d[g], bins[g], cand[g], side[g]


class _Contours:
    """Contour samples of many quadrangles, concatenated (working px), for batched matching."""

    def __init__(self, uvs: np.ndarray) -> None:
        uvs = np.asarray(uvs, dtype=np.float64).reshape(-1, 4, 2)
        self.n = len(uvs)
        self.pts, self.bins, self.cand, side = _contour_samples(uvs)
        self.group = np.cumsum(np.r_[0, (np.diff(self.cand) != 0) | (np.diff(side) != 0)])
        self.g_start = np.flatnonzero(np.r_[True, self.group[1:] != self.group[:-1]])
        self.g_count = np.diff(np.r_[self.g_start, len(self.group)])
        self.g_cand = self.cand[self.g_start]
        self.c_gstart = np.flatnonzero(np.r_[True, self.g_cand[1:] != self.g_cand[:-1]])
        self.c_start = np.flatnonzero(np.r_[True, self.cand[1:] != self.cand[:-1]])
        self.c_count = np.diff(np.r_[self.c_start, len(self.cand)])
        self.present = np.unique(self.cand)  # candidates with samples, in order
        self.centroid = uvs.mean(axis=1)
        self.by_bin = np.argsort(self.bins, kind="stable")
        sb = self.bins[self.by_bin]
        self.bin_start = np.flatnonzero(np.r_[True, sb[1:] != sb[:-1]]) if len(sb) else sb
        self.bin_values = sb[self.bin_start]

    def rotated(self, angle: float) -> np.ndarray:
        """The samples (m, 2) rotated by ``angle`` (rad) about their contour's centroid."""
        if not angle:
            return self.pts
        c = self.centroid[self.cand]
        ca, sa = np.cos(angle), np.sin(angle)
        r = self.pts - c
        return c + np.stack([ca * r[:, 0] - sa * r[:, 1], sa * r[:, 0] + ca * r[:, 1]], 1)

    def boxes(
        self, shape: tuple[int, int], pts: np.ndarray, reach: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per direction bin present, the pixel-index box (``x0, y0, x1, y1``, past the end)
        that samples ``pts`` (m, 2) shifted by up to ``reach`` px look up in an image of
        ``shape``: ``(bins, boxes)``."""
        h, w = shape
        p = pts[self.by_bin]
        lo = np.minimum.reduceat(p, self.bin_start, axis=0) - reach
        hi = np.maximum.reduceat(p, self.bin_start, axis=0) + reach
        # the lookups' rounding (see match), monotonic in the coordinate
        ilo = np.clip((lo + 0.5).astype(np.intp), 0, [w - 1, h - 1])
        ihi = np.clip((hi + 0.5).astype(np.intp), 0, [w - 1, h - 1]) + 1
        return self.bin_values, np.concatenate([ilo, ihi], axis=1)

    def match(
        self,
        ef: EdgeField,
        grid: np.ndarray,
        offset: np.ndarray | None = None,
        angle: float = 0.0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Match and visible fraction, both (n, S), of the contours rotated by ``angle`` (rad)
        about their centroids, moved by ``offset`` (n, 2) per candidate (default none) and then
        by each of the shifts ``grid`` (S, 2) (working px)."""
        S = len(grid)
        m_out = np.zeros((self.n, S))
        v_out = np.zeros((self.n, S))
        if len(self.pts) == 0:
            return m_out, v_out
        pts = self.rotated(angle)
        if offset is not None:
            pts = pts + offset[self.cand]
        h, w = ef.shape
        reach = float(np.abs(grid).max()) if grid.size else 0.0
        dist = ef.ensure(*self.boxes(ef.shape, pts, reach))
        x = pts[:, 0, None] + grid[None, :, 0]  # (M, S)
        y = pts[:, 1, None] + grid[None, :, 1]
        inside = (x > -0.5) & (x < w - 0.5) & (y > -0.5) & (y < h - 0.5)
        u = np.clip((x + 0.5).astype(np.intp), 0, w - 1)
        v = np.clip((y + 0.5).astype(np.intp), 0, h - 1)
        d = dist[self.bins[:, None], v, u]
        s = np.where(inside, 1.0 - np.minimum(d, TRUNCATE) * (1.0 / TRUNCATE), 0.0)
        # per side, over its samples inside the image; a side mostly outside is not judged
        n_in = np.add.reduceat(inside.astype(np.float64), self.g_start, axis=0)  # (G, S)
        per_side = np.add.reduceat(s, self.g_start, axis=0) / np.maximum(n_in, 1.0)
        judged = n_in >= MIN_SIDE_VISIBLE * self.g_count[:, None]
        n_judged = np.add.reduceat(judged.astype(np.float64), self.c_gstart, axis=0)
        mean = np.add.reduceat(np.where(judged, per_side, 0.0), self.c_gstart, axis=0)
        mean = mean / np.maximum(n_judged, 1.0)
        low = np.minimum.reduceat(np.where(judged, per_side, np.inf), self.c_gstart, axis=0)
        low = np.where(np.isfinite(low), low, 0.0)
        vis = np.add.reduceat(n_in, self.c_gstart, axis=0)
        m_out[self.present] = np.where(n_judged >= 2, 0.5 * (mean + low), 0.0)
        v_out[self.present] = vis / self.c_count[:, None]
        return m_out, v_out


def _grid(r: int, step: int) -> np.ndarray:
    a = np.arange(-r, r + 1, step, dtype=np.float64)
    return np.stack(np.meshgrid(a, a), axis=-1).reshape(-1, 2)


def _prepare(ef: EdgeField, cont: _Contours, reach: float, rotations: tuple[float, ...]) -> None:
    """Compute the distance maps, once, over all that a search of ``cont`` with shifts up to
    ``reach`` px and ``rotations`` (deg) will look up (rather than growing them per call)."""
    if len(cont.pts) == 0:
        return
    boxes = [cont.boxes(ef.shape, cont.rotated(float(np.radians(d))), reach) for d in rotations]
    ub = boxes[0][0]
    b = np.stack([bx for _, bx in boxes])
    ef.ensure(ub, np.concatenate([b[:, :, :2].min(axis=0), b[:, :, 2:].max(axis=0)], axis=1))


def _search(
    ef: EdgeField, uvs: np.ndarray, search: int, rotations: tuple[float, ...]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Batched best (match, shift (n, 2), rotation (n,) rad, visible) of contours ``uvs``
    (n, 4, 2) (working px): a coarse shift grid, then +-2 px at 1 px for each rotation."""
    n = len(uvs)
    cont = _Contours(uvs)
    if search <= 0:
        m, v = cont.match(ef, np.zeros((1, 2)))
        return m[:, 0], np.zeros((n, 2)), np.zeros(n), v[:, 0]
    _prepare(ef, cont, float(search + min(2, search)), (0.0, *rotations))
    coarse = _grid(search, SHIFT_COARSE)
    m, _ = cont.match(ef, coarse)
    m = m - SHIFT_PENALTY * np.hypot(coarse[:, 0], coarse[:, 1])[None]
    best = coarse[np.argmax(m, axis=1)]  # (n, 2)
    local = _grid(min(2, search), 1)
    fine = best[:, None, :] + local[None]  # (n, F, 2)
    out_m = np.full(n, -np.inf)
    out_s, out_a, out_v = np.zeros((n, 2)), np.zeros(n), np.zeros(n)
    rows = np.arange(n)
    for deg in rotations:
        a = float(np.radians(deg))
        m2, v2 = cont.match(ef, local, best, a)
        m2 = m2 - SHIFT_PENALTY * (
            np.hypot(fine[..., 0], fine[..., 1]) + ROTATION_PENALTY * abs(deg)
        )
        k = np.argmax(m2, axis=1)
        better = m2[rows, k] > out_m
        out_m = np.where(better, m2[rows, k], out_m)
        out_s[better] = fine[rows, k][better]
        out_a[better] = a
        out_v = np.where(better, v2[rows, k], out_v)
    return out_m, out_s, out_a, out_v


def _view_factor(
    C: np.ndarray,
    nrm: np.ndarray,
    D: np.ndarray,
    T_ref_camera: np.ndarray,
    T_ref_furniture: np.ndarray,
) -> np.ndarray:
    """Per candidate, how far the after-image match may be trusted to show the moved board:
    ``|cos|`` of the angle between its normal (``nrm``, furniture frame, board closed; moved by
    ``D``) and the after camera's line of sight to its centre, over :data:`OBLIQUE_COS`,
    clipped to ``[OBLIQUE_MIN, 1]``."""
    M = T_ref_furniture @ D
    centres = C.mean(axis=1) @ M[:3, :3].T + M[:3, 3]
    normals = nrm @ M[:3, :3].T
    sight = centres - T_ref_camera[:3, 3]
    sight /= np.maximum(np.linalg.norm(sight, axis=1, keepdims=True), 1e-12)
    cos = np.abs(np.einsum("ij,ij->i", normals, sight))
    return np.clip(cos / OBLIQUE_COS, OBLIQUE_MIN, 1.0)


def _rotate(P: np.ndarray, c: np.ndarray, a: float) -> np.ndarray:
    ca, sa = np.cos(a), np.sin(a)
    R = np.array([[ca, -sa], [sa, ca]])
    return (P - c) @ R.T + c


def _project_corners(C: np.ndarray, K: np.ndarray, T_cam_x: np.ndarray) -> np.ndarray:
    """Pixels ``(N, 4, 2)`` of corners ``C`` (N, 4, 3) in frame x; NaN behind the camera."""
    P = C.reshape(-1, 3) @ T_cam_x[:3, :3].T + T_cam_x[:3, 3]
    z = P[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.stack([K[0, 0] * P[:, 0] / z + K[0, 2], K[1, 1] * P[:, 1] / z + K[1, 2]], axis=1)
    uv[z <= 0.05] = np.nan
    return uv.reshape(len(C), 4, 2)


def grasp_support(
    corners: np.ndarray, grasp: np.ndarray, normal: np.ndarray | None = None
) -> float:
    """How well the grasp point ``grasp`` (3,) sits on the board rectangle ``corners`` (4, 3)
    (TL, TR, BR, BL, same frame): 1 inside the rectangle (plus :data:`GRASP_MARGIN`) and within
    a handle's standoff (:data:`GRASP_STANDOFF`) in front of it, falling off smoothly outside."""
    C = np.asarray(corners, dtype=np.float64)[None]
    n = None if normal is None else np.asarray(normal, dtype=np.float64)[None]
    return float(grasp_supports(C, grasp, n)[0])


def grasp_supports(
    corners: np.ndarray, grasp: np.ndarray, normals: np.ndarray | None = None
) -> np.ndarray:
    """:func:`grasp_support` of many rectangles ``corners`` (N, 4, 3) at once (normals
    (N, 3) or, by default, those of the rectangles): (N,)."""
    C = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 3)
    c = C.mean(axis=1)
    hx = C[:, 1] - C[:, 0]
    vx = C[:, 0] - C[:, 3]
    wd, ht = np.linalg.norm(hx, axis=1), np.linalg.norm(vx, axis=1)
    flat = (wd < 1e-9) | (ht < 1e-9)
    hx = hx / np.where(flat, 1.0, wd)[:, None]
    vx = vx / np.where(flat, 1.0, ht)[:, None]
    n = np.cross(hx, vx) if normals is None else np.asarray(normals, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = n / np.linalg.norm(n, axis=1, keepdims=True)
    off = np.asarray(grasp, dtype=np.float64)[None] - c
    a = np.abs(np.einsum("ij,ij->i", off, hx))
    b = np.abs(np.einsum("ij,ij->i", off, vx))
    dn = np.einsum("ij,ij->i", off, n)
    ex = np.maximum(0.0, a - wd / 2 - GRASP_MARGIN) + np.maximum(0.0, b - ht / 2 - GRASP_MARGIN)
    ex += np.maximum(0.0, GRASP_STANDOFF[0] - dn) + np.maximum(0.0, dn - GRASP_STANDOFF[1])
    return np.where(flat, 0.0, np.exp(-0.5 * (ex / GRASP_SIGMA) ** 2))


CONTRAST_OFFSET = 5.0  # px: colour is compared this far inside and outside each side
CONTRAST_SCALE = 30.0  # BGR distance at which the contrast cue reaches 1/2
CONTRAST_SIGMA = 2.0  # px: the image is blurred this much before colours are compared


def side_contrast(image: np.ndarray, quads: np.ndarray) -> np.ndarray:
    """Colour contrast across the sides of quadrangles ``(N, 4, 2)`` (TL, TR, BR, BL pixels of
    ``image``): per side the median BGR distance between the (blurred) image
    :data:`CONTRAST_OFFSET` px inside and outside it; per quadrangle its weakest side, mapped to
    ``[0, 1)`` by ``c / (c + CONTRAST_SCALE)``.

    A board's outline separates the board from something else; a line of the board's own
    texture (wood grain, a groove) has the same material on both sides.
    """
    Q = np.asarray(quads, dtype=np.float64)
    if Q.size == 0:
        return np.zeros(0)
    h, w = image.shape[:2]
    t = np.linspace(0.1, 0.9, 12)
    a = Q
    b = np.roll(Q, -1, axis=1)
    d = b - a  # (N, 4, 2)
    L = np.maximum(np.hypot(d[..., 0], d[..., 1]), 1e-9)
    nrm = np.stack([d[..., 1], -d[..., 0]], axis=-1) / L[..., None]  # outward (clockwise)
    P = a[:, :, None, :] + t[None, None, :, None] * d[:, :, None, :]  # (N, 4, T, 2)
    off = CONTRAST_OFFSET * nrm[:, :, None, :]
    X = np.stack([P - off, P + off])  # (2, N, 4, T, 2): inside, outside
    ij = np.rint(X).astype(np.intp)
    np.clip(ij[..., 0], 0, w - 1, out=ij[..., 0])
    np.clip(ij[..., 1], 0, h - 1, out=ij[..., 1])
    # blur only the box the samples lie in, plus the kernel's reach: the same values there
    reach = int(np.ceil(4.0 * CONTRAST_SIGMA)) + 1
    lo = np.maximum(ij.reshape(-1, 2).min(axis=0) - reach, 0)
    hi = np.minimum(ij.reshape(-1, 2).max(axis=0) + reach + 1, [w, h])
    blur = cv2.GaussianBlur(image[lo[1] : hi[1], lo[0] : hi[0]], (0, 0), CONTRAST_SIGMA)
    if blur.ndim == 2:
        blur = blur[..., None]
    bgr = blur[ij[..., 1] - lo[1], ij[..., 0] - lo[0]].astype(np.float32)
    diff = np.linalg.norm(bgr[0] - bgr[1], axis=-1)  # (N, 4, T)
    c = np.median(diff, axis=2).min(axis=1)
    return c / (c + CONTRAST_SCALE)


@dataclass(frozen=True)
class Selection:
    """Scores of the candidates, in their input order.

    ``score`` the ranking score; ``match`` the edge match of the predicted contour in the after
    image; ``match_before`` that of the unmoved contour in the before image (0 when not
    given); ``grasp`` the grasp support; ``facing`` the cosine between the candidate's normal and
    the furniture frame's x axis; ``kept`` the selection (the after image is searched only
    for the :data:`MAX_AFTER` grasp-carrying candidates of highest other score, the rest have
    ``match`` 0); ``predicted`` ``(N, 4, 2)`` the
    predicted corners in after-image pixels, the best shift and rotation applied (NaN behind
    the camera); ``shift`` ``(N, 2)`` that shift (px); ``visible`` the contour's fraction
    inside the image; ``order`` the indices by descending score (the board is the first kept one).
    """

    score: np.ndarray
    match: np.ndarray
    match_before: np.ndarray
    grasp: np.ndarray
    facing: np.ndarray
    kept: np.ndarray
    predicted: np.ndarray
    shift: np.ndarray
    visible: np.ndarray
    order: np.ndarray


def select_board(
    corners_furniture: np.ndarray,
    articulation: Articulation,
    q: float,
    after: np.ndarray | EdgeField,
    K: np.ndarray,
    T_ref_camera: np.ndarray,
    T_ref_furniture: np.ndarray,
    *,
    grasp: np.ndarray | None = None,
    registry: KindRegistry | None = None,
    before: np.ndarray | EdgeField | None = None,
    T_ref_camera_before: np.ndarray | None = None,
    prior: np.ndarray | None = None,
) -> Selection:
    """Score, rank and select front-board candidates by their predicted motion.

    Parameters
    ----------
    corners_furniture
        ``(N, 4, 3)`` candidate rectangles (TL, TR, BR, BL as seen from the front) in the
        FURNITURE frame with the board closed.
    articulation
        The taught articulation, in the furniture frame.
    q
        Joint coordinate of the furniture when ``after`` was taken (the taught opening).
    after
        The after-teaching image (BGR/grey) or its :class:`EdgeField`.
    K, T_ref_camera
        The after-camera's matrix and optical-frame pose in the reference frame.
    T_ref_furniture
        The furniture frame in the reference frame.
    grasp
        Grasp point (3,) in the furniture frame (default: its origin).
    registry
        Kind registry giving the board motion (default: :func:`default_registry`).
    before, T_ref_camera_before
        The before image (or its :class:`EdgeField`) and its camera pose: the unmoved contour
        is scored there too (within +-:data:`BEFORE_SHIFT` px), which separates the board
        from near-duplicates (the opening, the board plus a strip of carcass) that the
        after image cannot tell apart when the board is seen edge-on.
    """
    C = np.asarray(corners_furniture, dtype=np.float64)
    if C.ndim != 3 or C.shape[1:] != (4, 3):
        raise InputError(f"expected (N, 4, 3) corners, got {C.shape}", field="corners")
    n = len(C)
    reg = registry or default_registry()
    ef = after if isinstance(after, EdgeField) else edge_field(after)
    g = np.zeros(3) if grasp is None else np.asarray(grasp, dtype=np.float64)
    empty = np.zeros(0)
    if n == 0:
        return Selection(
            empty, empty, empty, empty, empty, np.zeros(0, bool), np.zeros((0, 4, 2)),
            np.zeros((0, 2)), empty, np.zeros(0, np.intp),
        )  # fmt: skip
    D = reg.board_motion(articulation, float(q))
    T_ref_camera = np.asarray(T_ref_camera, dtype=np.float64)
    T_ref_furniture = np.asarray(T_ref_furniture, dtype=np.float64)
    gs = grasp_supports(C, g)
    nrm = np.cross(C[:, 1] - C[:, 0], C[:, 0] - C[:, 3])
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    facing = nrm[:, 0]
    match_before = np.zeros(n)
    pre = GRASP_WEIGHT * gs + NORMAL_WEIGHT * np.clip(facing, 0.0, 1.0)
    if before is not None and T_ref_camera_before is not None:
        efb = before if isinstance(before, EdgeField) else edge_field(before)
        uvb = _project_corners(C, K, np.linalg.inv(T_ref_camera_before) @ T_ref_furniture)
        idx = np.flatnonzero((gs >= KEEP_GRASP) & np.isfinite(uvb).all(axis=(1, 2)))
        if len(idx):
            m, _, _, f = _search(efb, (uvb[idx] + 0.5) * efb.scale - 0.5, BEFORE_SHIFT, (0.0,))
            match_before[idx] = np.where(f >= MIN_VISIBLE, np.maximum(m, 0.0), 0.0)
        pre = pre + BEFORE_WEIGHT * match_before
    if prior is not None:
        pr = np.asarray(prior, dtype=np.float64)
        if pr.shape != (n,):
            raise InputError(f"prior must have shape ({n},), got {pr.shape}", field="prior")
        pre = pre + pr
    # the expensive search of the after image: only for the most promising grasp carriers
    uv = _project_corners(C, K, np.linalg.inv(T_ref_camera) @ T_ref_furniture @ D)
    match = np.zeros(n)
    shift = np.zeros((n, 2))
    vis = np.zeros(n)
    pred = uv.copy()
    ok = (gs >= KEEP_GRASP) & np.isfinite(uv).all(axis=(1, 2))
    idx = np.array([i for i in np.argsort(-pre, kind="stable") if ok[i]][:MAX_AFTER], np.intp)
    if len(idx):
        uvw = (uv[idx] + 0.5) * ef.scale - 0.5
        m, s, a, f = _search(ef, uvw, SHIFT_RANGE, ROTATIONS_DEG)
        vis[idx] = f
        good = f >= MIN_VISIBLE
        match[idx] = np.where(good, np.maximum(m, 0.0), 0.0)
        shift[idx] = np.where(good[:, None], s / ef.scale, 0.0)
        for j, i in enumerate(idx):
            if good[j]:
                c = uvw[j].mean(axis=0)
                pred[i] = (_rotate(uvw[j], c, float(a[j])) + s[j] + 0.5) / ef.scale - 0.5
    score = match + pre
    kept = (match >= KEEP_MATCH * _view_factor(C, nrm, D, T_ref_camera, T_ref_furniture)) & (
        gs >= KEEP_GRASP
    )
    order = np.argsort(-score, kind="stable")
    return Selection(
        score=score,
        match=match,
        match_before=match_before,
        grasp=gs,
        facing=facing,
        kept=kept,
        predicted=pred,
        shift=shift,
        visible=vis,
        order=order.astype(np.intp),
    )
