"""The stored board found again in a new image: its quadrangle, in pixels (image side of
:mod:`.relocate`).

In: the model's appearance patch (a base64 PNG of the board rectified from the teaching's
before image, corners TL, TR, BR, BL at the patch's corners), the board's corners as the prior
predicts them in the new image ``(4, 2)`` (pixels, x right, y down) and the new image.  Out:
the board's corners in the new image after a coarse search of the contour on the image's
oriented edges (:func:`~.chamfer.search_contours`) and an ECC alignment of the patch
(homography, ``cv2.findTransformECC``), with the patch's correlation and the contour's edge
match.  The correlation counts only the board both views show alike: the caller's mask (the
handle), the board's rim (:func:`_off_rim`) and, once the lighting's smooth falloff is taken
from both, the pixels far off it (:func:`_flattened`: shadows, seams) are left out.  Frames:
image pixels and patch pixels only.
"""

from __future__ import annotations

import base64
from dataclasses import dataclass

import cv2
import numpy as np

from imfurn._types import FloatArray, Points2
from imfurn.errors import InputError
from imfurn.perception.chamfer import rotate_about, search_contours
from imfurn.perception.edge_field import TRUNCATE, EdgeField
from imfurn.perception.edges import direction_bin

__all__ = ["ImageMatch", "decode_patch", "match_board", "patch_corners"]

COARSE_SHIFT = 28  # px (working image): search window of the contour round its prediction
COARSE_ROTATIONS_DEG = (-3.0, -1.5, 1.5, 3.0)
ECC_ITERATIONS = 120
ECC_EPS = 1e-5
ECC_BLUR = 5  # ECC's Gaussian pre-filter (px)
BLUR = 1.5  # px (patch): both images are smoothed this much first (noise, aliased grain)
MAX_ECC_SHIFT = 1.5  # patch px: ECC may move the contour's alignment this far
MAX_HOMOGRAPHY_MOVE = 0.03  # the full homography may move a corner this much of the board
MIN_SIDE_IN_VIEW = 0.3  # a side with less of it in the image does not count in the edge match
RIM_PX = 4.0  # image px: the board's rim left out of the correlation (contour error, gap, bevel)
OUTLIER_SIGMAS = 3.5  # robust deviations off the board's shading that mark a shadow or seam
OUTLIER_MIN = 0.08  # ... and at least this share of the board's mean brightness
RIM_PATCH = 0.04  # the same in the patch, a share of each side (the teaching view's rim)


@dataclass(frozen=True)
class ImageMatch:
    """The board's quadrangle in the new image ``corners`` (4, 2) px TL, TR, BR, BL; ``H``
    (3, 3) the homography from patch pixels to image pixels; ``ecc`` the patch's correlation
    in [-1, 1] over its unmasked pixels (NaN when ECC did not converge: then ``corners`` are
    the contour search's); ``edge`` the contour's oriented-edge match in [0, 1];
    ``coarse`` (4, 2) the contour search's corners."""

    corners: Points2
    H: FloatArray
    ecc: float
    edge: float
    coarse: Points2


def decode_patch(png_b64: str) -> np.ndarray:
    """The appearance patch as a BGR uint8 image; :class:`InputError` when it is no PNG."""
    try:
        buf = np.frombuffer(base64.b64decode(png_b64, validate=True), np.uint8)
        img = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    except (ValueError, TypeError, cv2.error) as exc:
        raise InputError(f"the appearance patch cannot be read: {exc}", field="board") from exc
    if img is None or min(img.shape[:2]) < 8:
        raise InputError("the appearance patch is not a readable PNG", field="board")
    return img


def patch_corners(patch: np.ndarray) -> Points2:
    """The patch's corners TL, TR, BR, BL (patch pixels): the board's corners."""
    h, w = patch.shape[:2]
    return np.array([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]], dtype=np.float64)


def _to_work(uv: FloatArray, ef: EdgeField) -> FloatArray:
    return (uv + 0.5) * ef.scale - 0.5


def _from_work(uv: FloatArray, ef: EdgeField) -> FloatArray:
    return (uv + 0.5) / ef.scale - 0.5


def edge_match(ef: EdgeField, corners: Points2) -> float:
    """The oriented edge support in [0, 1] of the quadrangle ``corners`` (input px): per side,
    the mean over its samples inside the image of ``1 - d / TRUNCATE`` (``d`` the distance to
    the nearest edge of the side's direction), averaged over the sides at least
    :data:`MIN_SIDE_IN_VIEW` in the image (0 when fewer than two are)."""
    uv = _to_work(np.asarray(corners, dtype=np.float64), ef)
    h, w = ef.shape
    scores = []
    for k in range(4):
        a, b = uv[k], uv[(k + 1) % 4]
        n = int(np.clip(np.hypot(*(b - a)) / 3.0, 4, 400))
        t = (np.arange(n) + 0.5) / n
        P = a + t[:, None] * (b - a)
        inside = (P[:, 0] >= 2) & (P[:, 1] >= 2) & (P[:, 0] <= w - 3) & (P[:, 1] <= h - 3)
        if inside.mean() < MIN_SIDE_IN_VIEW:
            continue
        bin_ = int(direction_bin(((b - a) / max(np.hypot(*(b - a)), 1e-9))[None])[0])
        x0, y0 = np.floor(P[inside].min(axis=0)).astype(int)
        x1, y1 = np.ceil(P[inside].max(axis=0)).astype(int) + 1
        dist = ef.ensure(np.array([bin_]), np.array([[x0, y0, x1, y1]]))[bin_]
        ij = np.round(P[inside]).astype(np.intp)
        d = dist[ij[:, 1], ij[:, 0]]
        scores.append(float(np.mean(np.clip(1.0 - d / TRUNCATE, 0.0, 1.0))))
    return float(np.mean(scores)) if len(scores) >= 2 else 0.0


def _rectified(gray: np.ndarray, H: FloatArray, size: tuple[int, int]) -> np.ndarray:
    """The image resampled into patch pixels through ``H`` (patch -> image), pre-blurred to
    the patch's resolution so that it does not alias."""
    J = np.linalg.norm(H[:2, :2] / H[2, 2], axis=0).mean()  # image px per patch px, roughly
    src = gray.astype(np.float32)
    if J > 1.5:
        src = cv2.GaussianBlur(src, (0, 0), 0.5 * J)
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    return cv2.warpPerspective(src, H, size, flags=flags, borderValue=0.0)


def _shift(T: tuple[float, float]) -> FloatArray:
    return np.array([[1.0, 0.0, T[0]], [0.0, 1.0, T[1]], [0.0, 0.0, 1.0]])


def chromaticity(img: np.ndarray, mask: np.ndarray) -> FloatArray | None:
    """The mean colour's chromaticity (3,) (B, G, R over their sum) of the BGR ``img``
    where ``mask`` (uint8 or bool) is set; None for a grey image or an empty mask."""
    if img.ndim != 3 or not np.any(mask):
        return None
    v = img.reshape(-1, 3)[np.asarray(mask).reshape(-1) > 0].astype(np.float64).mean(axis=0)
    return v / max(float(v.sum()), 1e-9)


def colour_change(patch: np.ndarray, mask: np.ndarray, image: np.ndarray, H: FloatArray) -> float:
    """The largest change of chromaticity between the BGR ``patch`` (over ``mask``) and the
    ``image`` where ``H`` (patch px -> image px) puts it, its inner 80 % (0 for grey
    images: no colour to compare)."""
    h, w = image.shape[:2]
    inner = np.zeros(patch.shape[:2], np.uint8)
    ph, pw = patch.shape[:2]
    inner[round(0.1 * ph) : round(0.9 * ph), round(0.1 * pw) : round(0.9 * pw)] = 255
    inner = cv2.bitwise_and(inner, mask)
    seen = cv2.warpPerspective(inner, H, (w, h), flags=cv2.INTER_NEAREST)
    a, b = chromaticity(patch, inner), chromaticity(image, seen)
    return 0.0 if a is None or b is None else float(np.max(np.abs(a - b)))


def _coarse(ef: EdgeField, predicted: Points2) -> Points2 | None:
    """The predicted contour moved by the best shift and rotation on the image's oriented
    edges (:func:`~.chamfer.search_contours`, +-:data:`COARSE_SHIFT` px), None when too
    little of it is in the image."""
    uvw = _to_work(np.asarray(predicted, dtype=np.float64)[None], ef)
    found = search_contours(ef, uvw, COARSE_SHIFT, COARSE_ROTATIONS_DEG)
    if found.visible[0] < 0.25:
        return None
    moved = rotate_about(uvw[0], uvw[0].mean(axis=0), float(found.angle[0])) + found.shift[0]
    return _from_work(moved, ef)


def _smooth(img: np.ndarray) -> np.ndarray:
    """float32 copy smoothed by :data:`BLUR` px (none at 0)."""
    out = img.astype(np.float32)
    return cv2.GaussianBlur(out, (0, 0), BLUR) if BLUR > 0 else out


def _flattened(img: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``img`` (patch pixels, float32) less its shading, and the uint8 mask of the pixels
    where ``valid`` is set that are near that shading.  The shading is a plane fitted over
    ``valid``: the lighting's smooth falloff across the board, which differs between views
    (the headlight's distance, the key light's angle) and which a correlation invariant only
    to gain and offset takes for the board's pattern.  Left out are the pixels more than
    :data:`OUTLIER_SIGMAS` robust deviations (and :data:`OUTLIER_MIN` of the mean) off it:
    what the two views do not share -- a shadow cast by the handle (it moves with the light),
    the handle where its mask misses it, a seam of the gap.  A textured board's own pattern
    is its spread and stays."""
    h, w = img.shape
    yy, xx = np.mgrid[0:h, 0:w]
    sel = valid.ravel() > 0
    A = np.c_[np.ones(h * w), xx.ravel() / w, yy.ravel() / h]
    v = img.ravel().astype(np.float64)
    keep = sel.copy()
    r = v - float(np.mean(v[sel]))
    for _ in range(2):
        coef, *_ = np.linalg.lstsq(A[keep], v[keep], rcond=None)
        r = v - A @ coef
        mad = 1.4826 * float(np.median(np.abs(r[keep])))
        tol = max(OUTLIER_SIGMAS * mad, OUTLIER_MIN * float(np.mean(v[sel])))
        keep = sel & (np.abs(r) <= tol)
    flat = r.reshape(h, w).astype(np.float32)
    return flat, (keep.reshape(h, w) * 255).astype(np.uint8)


def _off_rim(H: FloatArray, image_shape: tuple[int, ...], size: tuple[int, int]) -> np.ndarray:
    """uint8 mask of the patch (``size`` = (w, h)), 0 on the board's rim: within
    :data:`RIM_PX` image pixels of the board's quadrangle as ``H`` (patch px -> image px)
    puts it, or within :data:`RIM_PATCH` of a side in the patch.  There the image shows the
    gap, the carcass or the room beside the board as soon as the alignment is a few pixels
    off -- in an oblique view a few image pixels are many patch pixels, and that bright or
    dark seam outweighs a plain board's grain in the correlation."""
    w, h = size
    pc = patch_corners(np.zeros((h, w), np.uint8)).reshape(-1, 1, 2)
    quad = cv2.perspectiveTransform(pc, H).reshape(-1, 2)
    lo = np.floor(quad.min(axis=0)).astype(int) - 2
    hi = np.ceil(quad.max(axis=0)).astype(int) + 3
    if not np.all(np.isfinite(quad)) or np.any(hi - lo > 8 * max(image_shape[:2])):
        return np.full((h, w), 255, np.uint8)
    region = np.zeros((hi[1] - lo[1], hi[0] - lo[0]), np.uint8)
    cv2.fillConvexPoly(region, np.round(quad - lo).astype(np.int32), 255)
    far = (cv2.distanceTransform(region, cv2.DIST_L2, 3) > RIM_PX).astype(np.uint8) * 255
    shift = np.array([[1.0, 0.0, -lo[0]], [0.0, 1.0, -lo[1]], [0.0, 0.0, 1.0]])
    flags = cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP
    out = cv2.warpPerspective(far, shift @ H, (w, h), flags=flags, borderValue=0)
    mx, my = round(RIM_PATCH * w), round(RIM_PATCH * h)
    out[:my], out[h - my :], out[:, :mx], out[:, w - mx :] = 0, 0, 0, 0
    return out


def _refine(
    patch: np.ndarray, mask: np.ndarray, gray: np.ndarray, H0: FloatArray, max_shift: float
) -> tuple[FloatArray, float]:
    """The patch's sub-pixel shift in the board's plane (ECC, a translation, on both images
    smoothed by :data:`BLUR`) from the alignment ``H0`` (patch px -> image px), kept only
    within ``max_shift`` patch px of it (a board's grain slides along itself); the
    homography and the patch's ECC correlation there (NaN when too little of the board is in
    the image)."""
    h, w = patch.shape[:2]
    rect = _rectified(gray, H0, (w, h))
    inv = cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP
    inside = cv2.warpPerspective(np.full(gray.shape, 255, np.uint8), H0, (w, h), flags=inv)
    valid = cv2.bitwise_and(cv2.erode(inside, np.ones((5, 5), np.uint8)), mask)
    valid = cv2.bitwise_and(valid, _off_rim(H0, gray.shape, (w, h)))
    if cv2.countNonZero(valid) < 0.2 * w * h:
        return H0, float("nan")
    fill = float(rect[inside > 0].mean())
    img, typical_img = _flattened(_smooth(np.where(inside > 0, rect, fill)), valid)
    tpl, typical_tpl = _flattened(_smooth(patch), valid)
    valid = cv2.bitwise_and(valid, cv2.bitwise_and(typical_tpl, typical_img))
    if cv2.countNonZero(valid) < 0.2 * w * h:
        return H0, float("nan")
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, ECC_ITERATIONS, ECC_EPS)
    W = np.eye(2, 3, dtype=np.float32)
    try:
        cv2.findTransformECC(tpl, img, W, cv2.MOTION_TRANSLATION, crit, valid, ECC_BLUR)
    except cv2.error:
        W = np.eye(2, 3, dtype=np.float32)
    H = H0
    if np.all(np.isfinite(W)) and np.hypot(*W[:, 2]) <= max_shift:
        H = H0 @ _shift((float(W[0, 2]), float(W[1, 2])))
    H = H / H[2, 2]
    rect = _rectified(gray, H, (w, h))
    img = _flattened(_smooth(np.where(inside > 0, rect, fill)), valid)[0]
    cc = float(cv2.computeECC(tpl, img, valid))
    if cv2.countNonZero(inside) < 0.98 * w * h:
        return H, cc
    # the whole board in view: the full homography (the board's turn), on the image itself
    Hh = _homography(patch, mask, gray, H)
    if Hh is not None:
        rect = _rectified(gray, Hh, (w, h))
        flat = _flattened(_smooth(np.where(inside > 0, rect, fill)), valid)[0]
        cch = float(cv2.computeECC(tpl, flat, valid))
        if cch > cc:
            H, cc = Hh, cch
    return H / H[2, 2], cc


def _homography(
    patch: np.ndarray, mask: np.ndarray, gray: np.ndarray, H: FloatArray
) -> FloatArray | None:
    """ECC homography (patch px -> image px) from ``H``, the patch's ``mask`` carried into
    the image; None when it does not converge or moves a corner more than
    :data:`MAX_HOMOGRAPHY_MOVE` of the board's size."""
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, ECC_ITERATIONS, ECC_EPS)
    hidden = cv2.warpPerspective(255 - mask, H, gray.shape[::-1], flags=cv2.INTER_NEAREST)
    m = cv2.bitwise_not(cv2.dilate(hidden, np.ones((9, 9), np.uint8)))
    W = H.astype(np.float32)
    try:
        _, W = cv2.findTransformECC(
            patch.astype(np.float32), gray.astype(np.float32), W, cv2.MOTION_HOMOGRAPHY, crit, m, 5
        )
    except cv2.error:
        return None
    pc = np.c_[patch_corners(patch), np.ones(4)]
    a, b = pc @ H.T, pc @ W.astype(np.float64).T
    a, b = a[:, :2] / a[:, 2:3], b[:, :2] / b[:, 2:3]
    size = np.linalg.norm(a[1] - a[0]) + np.linalg.norm(a[3] - a[0])
    if not np.all(np.isfinite(b)) or np.abs(b - a).max() > MAX_HOMOGRAPHY_MOVE * size:
        return None
    return W.astype(np.float64) / float(W[2, 2])


def match_board(
    patch: np.ndarray,
    mask: np.ndarray,
    gray: np.ndarray,
    ef: EdgeField,
    predicted: Points2,
    search: float,
) -> list[ImageMatch]:
    """Find the board in the new image near its ``predicted`` corners (input px): two
    alignments, the contour searched on the oriented edges ``ef`` then the patch's ECC
    shift within :data:`MAX_ECC_SHIFT` patch px, and the patch's ECC shift from the
    prediction within ``search`` patch px; returned best first by ECC correlation plus edge
    match (the caller keeps the first it accepts: a slide along the grain may correlate
    better yet leave the board's contour).  ``mask`` (uint8, patch-sized, 0: ignore, e.g. the
    handle and its shadow) is where the grey ``patch`` counts.  Empty when too little of the
    contour is in the image."""
    pc = patch_corners(patch).astype(np.float32)
    starts = [(np.asarray(predicted, dtype=np.float64), search)]
    coarse = _coarse(ef, predicted)
    if coarse is not None:
        starts.append((coarse, MAX_ECC_SHIFT))
    found: list[ImageMatch] = []
    for start, shift in starts:
        H0 = cv2.getPerspectiveTransform(pc, start.astype(np.float32)).astype(np.float64)
        H, cc = _refine(patch, mask, gray, H0, shift)
        ph = np.c_[pc, np.ones(4)] @ H.T
        corners = ph[:, :2] / ph[:, 2:3]
        m = ImageMatch(corners, H, cc, edge_match(ef, corners), start)
        if m.edge > 0:
            found.append(m)
    return sorted(found, key=_total, reverse=True)


def _total(m: ImageMatch) -> float:
    return (m.ecc if np.isfinite(m.ecc) else -1.0) + m.edge
