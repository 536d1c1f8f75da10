"""Image -> oriented distance maps to its edges (what the chamfer matching of :mod:`.select` reads).

In: a grey or BGR image, or the edge bins of its working copy (:func:`.edges.edge_bins`).
Out: :class:`EdgeField`, per direction bin the distance (px, working image) to the nearest Canny
edge pixel of about that direction, computed lazily over the boxes asked for.  Frame: the
working image's pixels (``p_work = (p + 0.5) * scale - 0.5`` from input pixels).
"""

from __future__ import annotations

import cv2
import numpy as np

from imfurn.errors import InputError
from imfurn.perception.edges import N_BINS, canny_image, edge_bins, near_bin_lut
from imfurn.perception.image import work_image

__all__ = ["EDGE_CANNY", "TRUNCATE", "EdgeField", "edge_field"]

TRUNCATE = 5.0  # px (working image): chamfer distances are truncated here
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
