"""Image + quadrangles -> the colour contrast across their weakest side (a board-outline cue).

In: a BGR or grey image and quadrangles ``(N, 4, 2)`` TL, TR, BR, BL in its pixels.  Out:
``(N,)`` in ``[0, 1)``, the weakest side's median colour distance between just inside and just
outside, squashed by ``c / (c + CONTRAST_SCALE)``.
"""

from __future__ import annotations

import cv2
import numpy as np

from imfurn._types import FloatArray

__all__ = ["CONTRAST_OFFSET", "CONTRAST_SCALE", "CONTRAST_SIGMA", "side_contrast"]

CONTRAST_OFFSET = 5.0  # px: colour is compared this far inside and outside each side
CONTRAST_SCALE = 30.0  # BGR distance at which the contrast cue reaches 1/2
CONTRAST_SIGMA = 2.0  # px: the image is blurred this much before colours are compared


def side_contrast(image: np.ndarray, quads: FloatArray) -> FloatArray:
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
