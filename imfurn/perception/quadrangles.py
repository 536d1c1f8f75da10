"""Image -> quadrangles: 2D contour candidates of a front board (paper section III-C, Fig. 4/10).

In: a grey or BGR image.  Out: :class:`QuadrangleResult`, candidates best first, corners
top-left, top-right, bottom-right, bottom-left (clockwise on screen) in the input image's pixel
frame (x right, y down, origin at the centre of the top-left pixel).  The chain: segments of a
working copy (:mod:`.segments`), corners of near-horizontal with near-vertical lines
(:mod:`.corners`), sides supported by oriented edges (:mod:`.families`), the search
(:mod:`.quad_search`) and the scores (:mod:`.quad_score`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from imfurn._types import FloatArray
from imfurn.errors import ImfurnError, InputError
from imfurn.perception.edges import EdgeMaps
from imfurn.perception.image import WORK_SIZE, work_image
from imfurn.perception.quad_search import NMS_TOL, find_quadrangles
from imfurn.perception.segments import LSD_SCALE, segments_work

__all__ = ["PHOTO_CANNY", "QuadrangleResult", "detect_quadrangles", "quad_iou", "quadrangles"]

#: Default Canny thresholds of the quadrangle search.  Lower than the edge stages' default
#: ``(CANNY_LOW, CANNY_HIGH)``: fronts in real photographs are often separated from their
#: neighbours by faint seams and shadow gaps only (the per-pixel ranking keeps the extra lines
#: from crowding them out).
PHOTO_CANNY = (20.0, 50.0)


@dataclass(frozen=True)
class QuadrangleResult:
    """Quadrangle candidates of one image, best first (input pixel frame, see module doc).

    Attributes
    ----------
    corners
        ``(N, 4, 2)`` float64: top-left, top-right, bottom-right, bottom-left ``(x, y)``.
    scores
        ``(N,)`` in ``[0, 1]``, descending.
    support
        ``(N, 4)`` edge support of the top, right, bottom and left side, each in ``[0, 1]``.
    segments
        ``(K, 4)`` the merged line segments ``x1, y1, x2, y2`` the candidates were built from.
    edges
        The working image's oriented Canny edges (None when the image was blank or too small);
        ``scale`` maps input to working pixels (``p_work = (p + 0.5) * scale - 0.5``).
    """

    corners: FloatArray
    scores: FloatArray
    support: FloatArray
    segments: FloatArray = field(repr=False)
    edges: EdgeMaps | None = field(default=None, repr=False, compare=False)
    scale: float = 1.0

    def __len__(self) -> int:
        return len(self.corners)

    def as_list(self) -> list[FloatArray]:
        """The candidates as a list of ``(4, 2)`` arrays (what :func:`quadrangles` returns)."""
        return [c.copy() for c in self.corners]


def _empty(
    segs: np.ndarray | None = None, edges: EdgeMaps | None = None, scale: float = 1.0
) -> QuadrangleResult:
    return QuadrangleResult(
        corners=np.zeros((0, 4, 2)),
        scores=np.zeros(0),
        support=np.zeros((0, 4)),
        segments=np.zeros((0, 4)) if segs is None else segs,
        edges=edges,
        scale=scale,
    )


def quadrangles(
    image: np.ndarray,
    *,
    max_candidates: int = 200,
    canny: tuple[float, float] | None = None,
    border: bool = True,
) -> list[FloatArray]:
    """Quadrangles in an image that may be the contour of a drawer or door front, best first.

    Parameters
    ----------
    image
        ``(H, W)`` grey, ``(H, W, 3)`` BGR or ``(H, W, 4)`` BGRA array of any size; ``uint8`` or
        float with values in ``[0, 1]`` (``uint16`` and ``bool`` are accepted too).
    max_candidates
        At most this many candidates are returned.
    canny
        ``(low, high)`` Canny thresholds of the edge evidence (default :data:`PHOTO_CANNY`);
        lower values find fainter edges at the cost of more candidates and time.
    border
        Whether a side may lie on the image border (a front cut by the border is then a
        candidate, with the border as that side).

    Returns
    -------
    list of np.ndarray
        Each ``(4, 2)`` float64, corners top-left, top-right, bottom-right, bottom-left as
        ``(x, y)`` pixel coordinates of ``image`` (x right, y down, origin at the centre of the
        top-left pixel).  Empty when nothing quadrangular is seen (blank image, no straight edges,
        image smaller than 8 px).

    Raises
    ------
    InputError
        ``image`` is not an image (wrong number of dimensions or channels, unsupported dtype,
        float values outside ``[0, 1]`` or NaN).
    """
    return detect_quadrangles(
        image, max_candidates=max_candidates, canny=canny, border=border
    ).as_list()


def detect_quadrangles(
    image: np.ndarray,
    *,
    max_candidates: int = 200,
    work_size: int = WORK_SIZE,
    canny: tuple[float, float] | None = None,
    lsd_scale: float = LSD_SCALE,
    border: bool = True,
    nms_tol: float = NMS_TOL,
) -> QuadrangleResult:
    """Like :func:`quadrangles` but also returns scores, side supports and the segments used.

    ``lsd_scale``: the line segment detector's internal scale in ``(0, 1]``
    (:data:`~.segments.LSD_SCALE` by default; :data:`~.segments.LSD_SCALE_PRECISE` places the
    lines more exactly on a clean image, at about twice the cost of the LSD).  ``nms_tol``: a
    candidate whose four corners all lie within this fraction of its diagonal of a better one is
    dropped (:data:`~.quad_search.NMS_TOL` by default: a loose bound, for coverage in a
    photograph; a stage that tells near-duplicates apart by other evidence may want them kept).
    """
    if not isinstance(max_candidates, int | np.integer) or max_candidates < 0:
        raise InputError(f"max_candidates must be an int >= 0, got {max_candidates!r}")
    lo, hi = PHOTO_CANNY if canny is None else canny
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo <= hi):
        raise InputError(f"canny thresholds must be 0 < low <= high, got {canny!r}", field="canny")
    if not (isinstance(lsd_scale, float | int) and 0.0 < lsd_scale <= 1.0):
        raise InputError(f"lsd_scale must be in (0, 1], got {lsd_scale!r}", field="lsd_scale")
    if not (isinstance(nms_tol, float | int) and 0.0 <= nms_tol <= 1.0):
        raise InputError(f"nms_tol must be in [0, 1], got {nms_tol!r}", field="nms_tol")
    wi = work_image(image, work_size=work_size)
    if wi is None or max_candidates == 0:
        return _empty()
    try:
        segs, edges = segments_work(wi, canny=(float(lo), float(hi)), lsd_scale=float(lsd_scale))
    except cv2.error as exc:  # pragma: no cover - inputs are validated before
        raise ImfurnError(f"segment or edge detection failed: {exc}") from exc
    corners, scores, support = find_quadrangles(
        segs, edges.maps, max_candidates, border=border, nms_tol=float(nms_tol)
    )
    segs_in = wi.to_input(segs) if len(segs) else np.zeros((0, 4))
    if len(corners) == 0:
        return _empty(segs_in, edges, wi.scale)
    return QuadrangleResult(
        corners=wi.to_input(corners),
        scores=scores,
        support=support,
        segments=segs_in,
        edges=edges,
        scale=wi.scale,
    )


# ----------------------------------------------------------------------------- evaluation


def quad_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two convex quadrangles ``(4, 2)`` (any consistent frame).

    Uses exact convex polygon clipping; returns 0 for degenerate inputs.
    """
    pa = np.asarray(a, dtype=np.float32).reshape(-1, 1, 2)
    pb = np.asarray(b, dtype=np.float32).reshape(-1, 1, 2)
    try:
        ha = cv2.convexHull(pa)
        hb = cv2.convexHull(pb)
        area_a = float(cv2.contourArea(ha))
        area_b = float(cv2.contourArea(hb))
        inter, _ = cv2.intersectConvexConvex(ha, hb)
    except cv2.error:
        return 0.0
    union = area_a + area_b - float(inter)
    return float(inter) / union if union > 0 else 0.0
