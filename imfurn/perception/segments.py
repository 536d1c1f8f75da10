"""Image -> straight line segments (stage 2a of the front-board model, paper section III-C).

In: a grey or BGR image (see :func:`.image.as_uint8_image`).  Out: ``(K, 4)`` float64 segments
``x1, y1, x2, y2``, longest first, in the input image's pixel frame (x right, y down, origin at
the centre of the top-left pixel).  LSD and probabilistic Hough on a working copy
(:mod:`.image`, :mod:`.edges`), then the collinear pieces of one edge joined (:mod:`.collinear`)
and grown along the edges (:mod:`.profiles`).
"""

from __future__ import annotations

import cv2
import numpy as np

from imfurn._types import FloatArray
from imfurn.errors import ImfurnError
from imfurn.perception.collinear import collinear_lines, drop_covered, merge_collinear
from imfurn.perception.edges import (
    CANNY_HIGH,
    CANNY_LOW,
    EDGE_TOL,
    N_BINS,
    EdgeMaps,
    canny_image,
    direction_bin,
    edge_bins,
    near_bin_lut,
    oriented_edges,
)
from imfurn.perception.image import MIN_SIDE, WORK_SIZE, WorkImage, as_uint8_image, work_image
from imfurn.perception.profiles import (
    LineProfiles,
    extend_segments,
    line_profiles,
    refine_on_edges,
)

# the stage's own names, then those of its steps, importable from here as before the split
__all__ = [
    "CANNY_HIGH",
    "CANNY_LOW",
    "EDGE_TOL",
    "LSD_SCALE",
    "LSD_SCALE_PRECISE",
    "MIN_SIDE",
    "N_BINS",
    "WORK_SIZE",
    "EdgeMaps",
    "LineProfiles",
    "WorkImage",
    "as_uint8_image",
    "canny_image",
    "collinear_lines",
    "direction_bin",
    "drop_covered",
    "edge_bins",
    "extend_segments",
    "hough_segments",
    "line_profiles",
    "merge_collinear",
    "near_bin_lut",
    "oriented_edges",
    "refine_on_edges",
    "segments",
    "segments_work",
    "work_image",
]

#: LSD's internal down-scaling for the quadrangle search of photographs (OpenCV's default is
#: 0.8): at 0.5 the lines of real photographs are kept while much wood grain and clutter is
#: dropped, at under half the cost.  :data:`LSD_SCALE_PRECISE` keeps OpenCV's default for
#: segments whose position matters to the pixel (a board measured in metres).
LSD_SCALE = 0.5
LSD_SCALE_PRECISE = 0.8


def hough_segments(edges: EdgeMaps) -> FloatArray:
    """Long straight runs of Canny edge pixels (probabilistic Hough), refined on the edges.

    Complements LSD, which works on the grey image only and breaks low-contrast or colour edges
    into pieces.  Working frame, ``(K, 4)``.
    """
    h, w = edges.bins.shape
    size = max(h, w)
    min_len = max(15, round(0.04 * size))
    lines = cv2.HoughLinesP(
        edges.canny,
        1.0,
        np.pi / 180.0,
        threshold=max(10, round(0.6 * min_len)),
        minLineLength=min_len,
        maxLineGap=max(3, round(0.006 * size)),
    )
    if lines is None or len(lines) == 0:
        return np.zeros((0, 4))
    return refine_on_edges(lines.reshape(-1, 4).astype(np.float64), edges)


def _lsd(gray: np.ndarray, scale: float = LSD_SCALE) -> FloatArray:
    """Raw LSD segments ``(K, 4)`` float64 in the pixel-centre frame of ``gray``, the detector
    running on a copy scaled by ``scale``."""
    try:
        det = cv2.createLineSegmentDetector(cv2.LSD_REFINE_NONE, scale)
        lines = det.detect(gray)[0]
    except cv2.error as exc:  # pragma: no cover - inputs are validated before
        raise ImfurnError(f"line segment detection failed: {exc}") from exc
    if lines is None or len(lines) == 0:
        return np.zeros((0, 4))
    # LSD reports coordinates of its scaled copy divided by the scale; in the pixel-centre
    # convention the exact mapping adds 0.5 / scale - 0.5
    return lines.reshape(-1, 4).astype(np.float64) + (0.5 / scale - 0.5)


def segments_work(
    wi: WorkImage,
    *,
    merge: bool = True,
    canny: tuple[float, float] | None = None,
    lsd_scale: float = LSD_SCALE,
) -> tuple[FloatArray, EdgeMaps]:
    """Segments of a working image and its edge maps (working frame).

    LSD on the grey copy plus probabilistic Hough on the (colour) Canny edges, collinear merging,
    growth along oriented edges, a second merge of the grown pieces, and long line hypotheses
    through collinear groups.  Returns ``(segments (K, 4), edges)``, longest first.
    """
    edges = oriented_edges(wi, canny)
    segs = _lsd(wi.gray, lsd_scale)
    if merge:
        segs = np.concatenate([segs, hough_segments(edges)])
    if merge and len(segs):
        segs = merge_collinear(extend_segments(segs, edges.maps))
        long = collinear_lines(segs)
        if len(long):
            segs = np.concatenate([segs, long])
        order = np.argsort(-np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]))
        segs = drop_covered(segs[order])
    return segs, edges


def segments(
    image: np.ndarray,
    *,
    min_length: float = 0.0,
    merge: bool = True,
    work_size: int = WORK_SIZE,
) -> FloatArray:
    """Straight line segments of an image.

    Parameters
    ----------
    image
        ``(H, W)`` grey or ``(H, W, 3)`` BGR (or BGRA) image, ``uint8`` or float in ``[0, 1]``.
    min_length
        Drop segments shorter than this (input pixels).
    merge
        Join collinear pieces and grow them along edges (see :func:`merge_collinear`,
        :func:`extend_segments`); ``False`` returns the raw LSD output (at
        :data:`LSD_SCALE_PRECISE`).
    work_size
        The detector runs on a copy whose longer side is at most this many pixels.

    Returns
    -------
    np.ndarray
        ``(K, 4)`` float64 rows ``x1, y1, x2, y2`` in the input image's pixel frame (x right,
        y down, origin at the centre of the top-left pixel), longest first.  Empty ``(0, 4)`` for
        a blank or tiny (shorter side < 8 px) image.

    Raises
    ------
    InputError
        ``image`` is not an image array (wrong shape, dtype, or float values outside [0, 1]).
    """
    wi = work_image(image, work_size=work_size)
    if wi is None:
        return np.zeros((0, 4))
    segs, _ = segments_work(wi, merge=merge, lsd_scale=LSD_SCALE_PRECISE)
    if len(segs) == 0:
        return np.zeros((0, 4))
    segs = wi.to_input(segs)
    length = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
    order = np.argsort(-length, kind="stable")
    segs, length = segs[order], length[order]
    return segs[length >= min_length]
