"""Working image -> oriented Canny edges (the edge evidence every image stage scores against).

In: a :class:`~.image.WorkImage`.  Out: per edge pixel its direction bin (:func:`edge_bins`, one
of :data:`N_BINS` bins of 180 / N_BINS deg, 255 where no edge) and, per bin, the dilated map of
the edges of about that direction (:func:`oriented_edges`).  Frame: the working image's pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from imfurn.perception.image import WorkImage

__all__ = [
    "CANNY_HIGH",
    "CANNY_LOW",
    "EDGE_TOL",
    "N_BINS",
    "EdgeMaps",
    "canny_image",
    "direction_bin",
    "edge_bins",
    "near_bin_lut",
    "oriented_edges",
]

#: Orientation bins of the edge maps (180 / 8 = 22.5 deg each).
N_BINS = 8
#: Hysteresis thresholds of Canny on the Sobel gradient (L2) of the 5x5-blurred working image.
CANNY_LOW, CANNY_HIGH = 40.0, 100.0
#: A line within this many pixels of an edge pixel (of its direction) is supported by it.
EDGE_TOL = 2


@dataclass(frozen=True)
class EdgeMaps:
    """Edge evidence of a working image (see :func:`oriented_edges`).

    ``bins``: ``(h, w)`` uint8, the direction bin of each Canny edge pixel (255 where none);
    ``maps``: ``(N_BINS, h, w)`` uint8 0/1, edge pixels within one bin of ``b``, dilated by
    :data:`EDGE_TOL` pixels; ``density``: ``(N_BINS,)`` fraction of pixels set in each map.
    """

    bins: np.ndarray
    maps: np.ndarray

    @property
    def density(self) -> np.ndarray:
        """``(N_BINS,)`` fraction of pixels set in each map."""
        return np.array([cv2.countNonZero(m) for m in self.maps]) / max(1, self.bins.size)

    @property
    def canny(self) -> np.ndarray:
        """``(h, w)`` uint8 Canny edge image (255 on edges)."""
        return canny_image(self.bins)


def _sobel(img: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(gx, gy)`` int16 3 x 3 Sobel gradients of a grey or BGR image; for BGR, per pixel
    those of the channel with the largest L1 gradient (the first of equals).

    Channel by channel with OpenCV masked copies: numpy over interleaved channels costs
    several times more."""
    if img.ndim == 2:
        return cv2.Sobel(img, cv2.CV_16S, 1, 0, ksize=3), cv2.Sobel(img, cv2.CV_16S, 0, 1, ksize=3)
    chans = cv2.split(img)
    xs = [cv2.Sobel(c, cv2.CV_16S, 1, 0, ksize=3) for c in chans]
    ys = [cv2.Sobel(c, cv2.CV_16S, 0, 1, ksize=3) for c in chans]
    m0, m1, m2 = (np.abs(x) + np.abs(y) for x, y in zip(xs, ys, strict=True))
    s1 = cv2.compare(m1, m0, cv2.CMP_GT)
    s2 = cv2.compare(m2, cv2.max(m0, m1), cv2.CMP_GT)
    gx, gy = xs[0], ys[0]
    for m, k in ((s1, 1), (s2, 2)):
        cv2.copyTo(xs[k], m, gx)
        cv2.copyTo(ys[k], m, gy)
    return gx, gy


def edge_bins(wi: WorkImage, canny: tuple[float, float] | None = None) -> np.ndarray:
    """``(h, w)`` uint8 direction bin of each Canny edge pixel of a working image (255 where
    none); see :func:`oriented_edges`."""
    lo, hi = (CANNY_LOW, CANNY_HIGH) if canny is None else canny
    src = wi.gray if wi.color is None else wi.color
    gx, gy = _sobel(cv2.GaussianBlur(src, (5, 5), 1.0))
    edges = cv2.Canny(gx, gy, lo, hi, L2gradient=True)
    b = np.full(edges.shape, 255, np.uint8)
    on = np.flatnonzero(edges)  # the direction is only needed on edge pixels
    if len(on):
        ang = cv2.phase(
            gx.reshape(-1)[on].astype(np.float32), gy.reshape(-1)[on].astype(np.float32)
        ).reshape(-1)  # [0, 2 pi)
        k = np.floor(ang * np.float32(N_BINS / np.pi) + np.float32(N_BINS / 2 + 0.5))
        b.reshape(-1)[on] = k.astype(np.uint8) % N_BINS
    return b


_CANNY_LUT = np.where(np.arange(256) == 255, 0, 255).astype(np.uint8)


def canny_image(bins: np.ndarray) -> np.ndarray:
    """``(h, w)`` uint8 edge image (255 on edges) of an edge bin image (see :func:`edge_bins`)."""
    return cv2.LUT(bins, _CANNY_LUT)


def near_bin_lut(b: int) -> np.ndarray:
    """``(256,)`` uint8 table mapping an edge bin image (see :func:`edge_bins`) to 1 where the
    pixel's bin is within one of ``b`` and 0 elsewhere (for ``cv2.LUT``)."""
    lut = np.zeros(256, np.uint8)
    lut[[(b - 1) % N_BINS, b % N_BINS, (b + 1) % N_BINS]] = 1
    return lut


def oriented_edges(wi: WorkImage, canny: tuple[float, float] | None = None) -> EdgeMaps:
    """Canny edges of a working image, split by direction (working frame).

    The edge direction of a pixel is its gradient direction + 90 deg, binned into :data:`N_BINS`
    bins of ``180 / N_BINS`` deg.  For colour images the gradient of each pixel is taken from the
    BGR channel where it is strongest, so edges between equally bright colours are kept.
    ``canny`` = ``(low, high)`` hysteresis thresholds (default ``(CANNY_LOW, CANNY_HIGH)``).
    """
    b = edge_bins(wi, canny)
    kernel = np.ones((2 * EDGE_TOL + 1, 2 * EDGE_TOL + 1), np.uint8)
    out = np.empty((N_BINS, *b.shape), np.uint8)
    for k in range(N_BINS):
        cv2.dilate(cv2.LUT(b, near_bin_lut(k)), kernel, dst=out[k])
    return EdgeMaps(bins=b, maps=out)


def direction_bin(u: np.ndarray) -> np.ndarray:
    """Orientation bin (see :func:`oriented_edges`) of unit direction vectors ``(K, 2)``."""
    ang = np.arctan2(u[:, 1], u[:, 0]) % np.pi
    return (np.floor(ang * (N_BINS / np.pi) + 0.5).astype(np.intp)) % N_BINS
