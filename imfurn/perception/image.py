"""Input image -> working image (the first step of every image stage of the front-board model).

In: a grey, BGR or BGRA array of any size (``uint8``, ``uint16``, ``bool`` or float in [0, 1]).
Out: a :class:`WorkImage`, grey and colour ``uint8`` copies shrunk so that the longer side is at
most :data:`WORK_SIZE` px, and the map back to the input.  Frame: pixel coordinates, x right,
y down, origin at the centre of the top-left pixel (``image[r, c]`` covers
``[c - 0.5, c + 0.5] x [r - 0.5, r + 0.5]``), in the working and in the input image alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from imfurn._types import FloatArray
from imfurn.errors import InputError

__all__ = ["MIN_SIDE", "WORK_SIZE", "WorkImage", "as_uint8_image", "work_image"]

#: Longer side (pixels) of the working image the detectors run on; larger inputs are shrunk.
WORK_SIZE = 640
#: Images whose shorter side is below this many pixels cannot hold a quadrangle: nothing is found.
MIN_SIDE = 8


@dataclass(frozen=True)
class WorkImage:
    """A working copy of an input image and how its pixels map back.

    ``gray`` is ``(h, w)`` uint8; ``color`` is the ``(h, w, 3)`` BGR uint8 copy, or ``None`` for
    grey inputs.  A working coordinate ``p`` maps to the input frame as ``(p + 0.5) / scale - 0.5``
    (pixel-centre convention in both frames).
    """

    gray: np.ndarray
    color: np.ndarray | None
    scale: float
    input_shape: tuple[int, int]

    def to_input(self, pts: FloatArray) -> FloatArray:
        """Map working-image coordinates (any shape ``(..., 2)`` or ``(..., 4)``) to the input."""
        if self.scale == 1.0:
            return np.asarray(pts, dtype=np.float64).copy()
        return (np.asarray(pts, dtype=np.float64) + 0.5) / self.scale - 0.5


def as_uint8_image(image: np.ndarray, *, name: str = "image") -> np.ndarray:
    """Check ``image`` and return it as a C-contiguous ``uint8`` array ``(H, W)`` or ``(H, W, 3)``.

    Accepted: ``(H, W)``, ``(H, W, 1)``, ``(H, W, 3)`` (BGR) or ``(H, W, 4)`` (BGRA) arrays of
    dtype ``uint8``, ``uint16`` (scaled by 1/257), ``bool``, or float with values in ``[0, 1]``.
    ``H`` or ``W`` may be 0.  Anything else raises :class:`InputError`.
    """
    if not isinstance(image, np.ndarray):
        if image is None:
            raise InputError("expected an image array, got None", source=name)
        try:
            image = np.asarray(image)
        except (TypeError, ValueError) as exc:  # ragged nested lists and the like
            raise InputError(f"cannot be read as an array: {exc}", source=name) from exc
    if image.ndim not in (2, 3):
        raise InputError(
            f"expected shape (H, W) or (H, W, C), got {image.shape}", source=name, field="shape"
        )
    if image.ndim == 3 and image.shape[2] not in (1, 3, 4):
        raise InputError(
            f"expected 1, 3 (BGR) or 4 (BGRA) channels, got {image.shape[2]}",
            source=name,
            field="shape",
        )
    dt = image.dtype
    if dt == np.uint8:
        img = image
    elif dt == np.bool_:
        img = image.astype(np.uint8) * 255
    elif dt == np.uint16:
        img = (image.astype(np.uint32) // 257).astype(np.uint8)
    elif np.issubdtype(dt, np.floating):
        if image.size:
            if not np.isfinite(image).all():
                raise InputError("float image contains NaN or infinity", source=name)
            lo, hi = float(image.min()), float(image.max())
            if lo < -1e-6 or hi > 1.0 + 1e-6:
                raise InputError(
                    f"float image must have values in [0, 1], got [{lo:.4g}, {hi:.4g}]",
                    source=name,
                )
        img = np.clip(np.rint(image.astype(np.float32) * 255.0), 0, 255).astype(np.uint8)
    else:
        raise InputError(
            f"unsupported dtype {dt}; use uint8 (or uint16, bool, float in [0, 1])",
            source=name,
            field="dtype",
        )
    if img.ndim == 3:
        if img.shape[2] == 1 or img.size == 0:
            img = img[:, :, 0]
        elif img.shape[2] == 4:
            img = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_BGRA2BGR)
    return np.ascontiguousarray(img)


def work_image(image: np.ndarray, *, work_size: int = WORK_SIZE) -> WorkImage | None:
    """Validate ``image`` and return its working copy, or ``None`` if it is too small.

    The working copy is shrunk (area interpolation) so that its longer side is ``<= work_size``;
    images are never enlarged.  Raises :class:`InputError` for anything that is not an image.
    """
    img = as_uint8_image(image)
    h, w = img.shape[:2]
    if min(h, w) < MIN_SIDE:
        return None
    scale = min(1.0, float(work_size) / max(h, w))
    if scale < 1.0:
        nw, nh = max(1, round(w * scale)), max(1, round(h * scale))
        img = cv2.resize(img, (nw, nh), interpolation=cv2.INTER_AREA)
        # the exact per-axis scale differs from `scale` by rounding; use the mean of both
        scale = 0.5 * (nw / w + nh / h)
    if img.ndim == 3:
        color = img
        gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        if np.array_equal(color[..., 0], color[..., 1]) and np.array_equal(
            color[..., 1], color[..., 2]
        ):
            color = None  # a grey picture stored as BGR
    else:
        color, gray = None, img
    return WorkImage(gray=gray, color=color, scale=scale, input_shape=(h, w))
