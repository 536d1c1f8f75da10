"""Image + the board's image corners -> the board's appearance patch (a rectified PNG).

In: the before image and the board's corners ``(4, 2)`` TL, TR, BR, BL in its pixels, with the
board's width and height.  Out: a base64 PNG of the board warped to a rectangle of that aspect
(longer side :data:`PATCH_SIZE` px), or None.
"""

from __future__ import annotations

import base64

import cv2
import numpy as np

from imfurn._types import Points2

__all__ = ["PATCH_SIZE", "appearance_patch"]

PATCH_SIZE = 160  # px: longer side of the appearance patch


def appearance_patch(
    image: np.ndarray, corners_px: Points2, width: float, height: float, size: int = PATCH_SIZE
) -> str | None:
    """The board rectified from ``image``: ``corners_px`` (4, 2) TL, TR, BR, BL pixels, the
    patch's aspect that of ``width`` x ``height``; returned as a base64 PNG (None if the corners
    are not usable)."""
    c = np.asarray(corners_px, dtype=np.float64)
    if c.shape != (4, 2) or not np.all(np.isfinite(c)) or width <= 0 or height <= 0:
        return None
    if width >= height:
        w, h = size, max(8, round(size * height / width))
    else:
        w, h = max(8, round(size * width / height)), size
    dst = np.array([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]], np.float32)
    try:
        homography = cv2.getPerspectiveTransform(c.astype(np.float32), dst)
        patch = cv2.warpPerspective(image, homography, (w, h), flags=cv2.INTER_AREA)
        ok, buf = cv2.imencode(".png", patch)
    except cv2.error:
        return None
    return base64.b64encode(buf.tobytes()).decode("ascii") if ok else None
