"""The front-board figure, like Fig. 10 of the paper.

In: an IM-model with its board record, and optionally the session's before and after images.
Out: a figure of the segments, 3D contour candidates, predicted contours and the selection (in
the image), or without images the candidates in the furniture frame seen from the front.
"""

from __future__ import annotations

import base64
import binascii
from pathlib import Path

import cv2
import numpy as np

from imfurn._files import MAX_IMAGE_PIXELS, atomic_write_bytes
from imfurn.errors import InputError, OutputError
from imfurn.models import png_size

__all__ = ["render_board_figure", "write_png"]

_GREEN, _RED, _YELLOW, _CYAN, _GREY = (
    (0, 200, 0),
    (0, 0, 230),
    (0, 220, 255),
    (230, 200, 0),
    (150,) * 3,
)
_MAX_PX = 1e9


def write_png(path: str | Path, image: np.ndarray, what: str = "figure") -> Path:
    """Write the BGR ``image`` as a PNG to ``path`` atomically (whatever its suffix says)."""
    try:
        ok, buf = cv2.imencode(".png", image)
    except cv2.error as exc:  # pragma: no cover - a uint8 BGR image always encodes
        raise OutputError(f"cannot encode {what} {str(path)!r}: {exc}") from exc
    if not ok:  # pragma: no cover
        raise OutputError(f"cannot encode {what} {str(path)!r}")
    return atomic_write_bytes(path, buf.tobytes(), what)


def _poly(img: np.ndarray, pts: list | None, color: tuple, width: int = 1) -> None:
    if pts is None:
        return
    p = np.asarray(pts, dtype=np.float64)
    if not np.all(np.isfinite(p)) or np.max(np.abs(p), initial=0.0) > _MAX_PX:
        return  # behind the camera, or too far off the picture for int32 pixels
    cv2.polylines(img, [np.rint(p).astype(np.int32)], True, color, width, cv2.LINE_AA)


def _label(img: np.ndarray, text: str) -> None:
    cv2.rectangle(img, (0, 0), (img.shape[1], 22), (0, 0, 0), -1)
    cv2.putText(img, text, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)


def _patch(model) -> np.ndarray | None:  # noqa: ANN001
    """The board's appearance patch (BGR), its size checked from the PNG header before it
    is decoded; None when there is none or it is not a PNG."""
    png = model.board.appearance_png
    if not png:
        return None
    try:
        raw = base64.b64decode(png, validate=True)
        w, h = png_size(raw)
    except (ValueError, binascii.Error):
        return None
    if w <= 0 or h <= 0 or w * h > MAX_IMAGE_PIXELS:
        raise InputError(
            f"the appearance patch is {w}x{h} pixels; at most {MAX_IMAGE_PIXELS} are decoded",
            field="board.appearance_png",
        )
    try:
        return cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR)
    except cv2.error:
        return None


def _bgr(image: np.ndarray) -> np.ndarray:
    """A 3-channel 8-bit copy of a session image (grey, grey with a channel axis, BGR, BGRA)."""
    im = np.asarray(image)
    channels = im.shape[2] if im.ndim == 3 else 1
    if im.dtype != np.uint8 or im.ndim not in (2, 3) or channels not in (1, 3, 4) or im.size == 0:
        raise InputError(
            f"expected an 8-bit (H, W[, 1|3|4]) image, got {im.dtype} {im.shape}", field="images"
        )
    if im.ndim == 2 or im.shape[2] == 1:
        return cv2.cvtColor(im.reshape(im.shape[:2]), cv2.COLOR_GRAY2BGR)
    if im.shape[2] == 4:
        return cv2.cvtColor(im, cv2.COLOR_BGRA2BGR)
    return im.copy()


def _paste(canvas: np.ndarray, patch: np.ndarray | None) -> None:
    if patch is None:
        return
    h, w = patch.shape[:2]
    H, W = canvas.shape[:2]
    s = min(1.0, 0.3 * W / w, 0.3 * H / h)
    p = cv2.resize(patch, (max(1, int(w * s)), max(1, int(h * s))))
    ph, pw = p.shape[:2]
    canvas[H - ph - 4 : H - 4, W - pw - 4 : W - 4] = p
    cv2.rectangle(canvas, (W - pw - 5, H - ph - 5), (W - 4, H - 4), (255, 255, 255), 1)


def render_board_figure(
    model,
    images: tuple[np.ndarray, np.ndarray] | None = None,  # noqa: ANN001
) -> np.ndarray:
    """The figure (BGR uint8) of ``model.board``; ``images`` = (before, after) BGR images of
    the session, or None for the furniture-frame view."""
    b = model.board
    cands = b.candidates
    if images is not None:
        from imfurn.perception import segments
        from imfurn.perception.select import EDGE_CANNY, edge_field

        before, after = (_bgr(im) for im in images)
        if before.shape != after.shape:
            raise InputError(
                f"the before image is {before.shape[1]}x{before.shape[0]} pixels, the after "
                f"image {after.shape[1]}x{after.shape[0]}; they must be the same size",
                field="images",
            )
        p1 = before.copy()
        for x1, y1, x2, y2 in segments(before, min_length=8.0):
            cv2.line(p1, (int(x1), int(y1)), (int(x2), int(y2)), _RED, 1, cv2.LINE_AA)
        _label(p1, "I  line segments (before)")
        p2 = before.copy()
        for c in cands:
            _poly(p2, c.image_corners, _YELLOW)
        _label(p2, f"II  {b.n_candidates} candidates ({b.n_quadrangles} quadrangles)")
        edges = cv2.resize(edge_field(after, EDGE_CANNY).canny, (after.shape[1], after.shape[0]))
        p3 = (0.35 * after).astype(np.uint8)
        p3[edges > 0] = (255, 255, 255)
        for c in cands:
            _poly(p3, c.predicted_corners, _GREEN if c.kept else _CYAN)
        _label(p3, "III  predicted contours on the after image's edges")
        p4 = after.copy()
        for c in cands:
            if c.kept:
                _poly(p4, c.predicted_corners, _GREEN)
        board = next((c for c in cands if c.kept), None)
        if board is not None:
            _poly(p4, board.predicted_corners, _RED, 3)
        _label(p4, f"IV  {b.n_kept} kept, the board in red")
        _paste(p4, _patch(model))
        return np.vstack([np.hstack([p1, p2]), np.hstack([p3, p4])])
    # furniture-frame front view (y to the right as seen from the front is -y_f ... keep y_f)
    size = 800
    canvas = np.full((size, size, 3), 255, np.uint8)
    pts = [c.corners for c in cands] + ([b.corners] if b.corners is not None else [])
    if pts:
        P = np.concatenate(pts)[:, 1:]
        lo, hi = P.min(axis=0), P.max(axis=0)
        span = float(max(hi - lo)) or 1.0
        s = 0.8 * size / span
        mid = 0.5 * (lo + hi)

        def to_px(X: np.ndarray) -> np.ndarray:
            yz = np.asarray(X)[:, 1:]
            return np.stack(
                [size / 2 + s * (yz[:, 0] - mid[0]), size / 2 - s * (yz[:, 1] - mid[1])], axis=1
            )

        for c in cands:
            _poly(canvas, to_px(c.corners), _GREEN if c.kept else _GREY)
        if b.corners is not None:
            _poly(canvas, to_px(b.corners), _RED, 3)
        g = to_px(np.zeros((1, 3)))[0]
        cv2.drawMarker(canvas, (int(g[0]), int(g[1])), (255, 0, 0), cv2.MARKER_CROSS, 16, 2)
    _label(
        canvas,
        f"{b.n_candidates} candidates, {b.n_kept} kept (furniture frame, front view; + grasp)",
    )
    _paste(canvas, _patch(model))
    return canvas
