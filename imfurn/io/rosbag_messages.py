"""Decoding the ROS messages a teaching bag holds — images (raw and compressed), point clouds
and camera intrinsics — with every field checked before it is used (sizes, strides, offsets,
finiteness), so a damaged message is a FormatError naming the topic and message, never a crash.
"""

from __future__ import annotations

import io
import math
import warnings
from typing import Any

import cv2
import numpy as np

from imfurn._files import MAX_IMAGE_PIXELS
from imfurn.camera import CameraIntrinsics
from imfurn.errors import FormatError
from imfurn.io.session_format import MAX_SCAN_POINTS, check_points


def _check_size(w: int, h: int, k: CameraIntrinsics, source: str, field: str, index: int) -> None:
    if w <= 0 or h <= 0 or w * h > MAX_IMAGE_PIXELS:
        raise FormatError(
            f"image of {w}x{h} pixels: need 1 to {MAX_IMAGE_PIXELS} pixels",
            source=source,
            field=field,
            index=index,
        )
    if (w, h) != (k.width, k.height):
        raise FormatError(
            f"image is {w}x{h} pixels but the camera intrinsics say {k.width}x{k.height}",
            source=source,
            field=field,
            index=index,
        )


def _image(msg: Any, source: str, topic: str, index: int, k: CameraIntrinsics) -> np.ndarray:
    """The image of an Image or CompressedImage message, its size checked before decoding."""
    if hasattr(msg, "format"):  # CompressedImage
        from PIL import Image, UnidentifiedImageError  # matplotlib's dependency

        data = np.asarray(msg.data, dtype=np.uint8)
        try:
            with warnings.catch_warnings():  # the size is checked below
                warnings.simplefilter("ignore", Image.DecompressionBombWarning)
                with Image.open(io.BytesIO(data.tobytes())) as im:
                    w, h = im.size
        except (
            UnidentifiedImageError,
            OSError,
            ValueError,
            SyntaxError,
            Image.DecompressionBombError,
        ) as exc:
            raise FormatError(
                f"a CompressedImage that does not decode: {exc}",
                source=source,
                field=f"{topic}.data",
                index=index,
            ) from exc
        _check_size(w, h, k, source, f"{topic}.data", index)
        img = cv2.imdecode(data, cv2.IMREAD_COLOR)
        if img is None or img.shape[:2] != (h, w):
            raise FormatError(
                "a CompressedImage that does not decode",
                source=source,
                field=f"{topic}.data",
                index=index,
            )
        return img
    enc = str(msg.encoding).lower()
    channels = {"bgr8": 3, "rgb8": 3, "mono8": 1}.get(enc)
    if channels is None:
        raise FormatError(
            f"image encoding {msg.encoding!r} is not bgr8, rgb8 or mono8",
            source=source,
            field=f"{topic}.encoding",
            index=index,
        )
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    _check_size(w, h, k, source, f"{topic}.width", index)
    if step < w * channels:
        raise FormatError(
            f"step {step} is less than width x {channels} = {w * channels} bytes",
            source=source,
            field=f"{topic}.step",
            index=index,
        )
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    if data.size < h * step:
        raise FormatError(
            f"data holds {data.size} bytes but height x step is {h * step}",
            source=source,
            field=f"{topic}.data",
            index=index,
        )
    rows = data[: h * step].reshape(h, step)[:, : w * channels]
    img = rows.reshape(h, w, channels)
    if enc == "rgb8":
        img = img[..., ::-1]
    return np.ascontiguousarray(img if channels == 3 else img[..., 0])


def _cloud(msg: Any, source: str, topic: str) -> np.ndarray:
    """(height, width, 3) points of an organised cloud, (M, 3) of an unorganised one."""
    types = {7: np.float32, 8: np.float64}
    fields = {f.name: f for f in msg.fields}
    if not {"x", "y", "z"} <= set(fields):
        raise FormatError(
            "a PointCloud2 without x, y, z fields", source=source, field=f"{topic}.fields"
        )
    h, w = int(msg.height), int(msg.width)
    ps, rs = int(msg.point_step), int(msg.row_step)
    if h <= 0 or w <= 0:
        raise FormatError(f"an empty point cloud ({w}x{h})", source=source, field=f"{topic}.width")
    if h * w > MAX_SCAN_POINTS:
        raise FormatError(
            f"a cloud of {h * w} points; at most {MAX_SCAN_POINTS} are read",
            source=source,
            field=f"{topic}.width",
        )
    if ps <= 0:
        raise FormatError(
            f"point_step {ps} must be positive", source=source, field=f"{topic}.point_step"
        )
    if rs == 0 and h == 1:  # some drivers leave it unset for a single row
        rs = w * ps
    if rs < w * ps:
        raise FormatError(
            f"row_step {rs} is less than width x point_step = {w * ps}",
            source=source,
            field=f"{topic}.row_step",
        )
    raw = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    need = (h - 1) * rs + w * ps
    if raw.size < need:
        raise FormatError(
            f"data holds {raw.size} bytes but height, width, point_step and row_step need {need}",
            source=source,
            field=f"{topic}.data",
        )
    out = np.empty((h, w, 3))
    for k, name in enumerate("xyz"):
        f = fields[name]
        if f.datatype not in types:
            raise FormatError(
                f"field {name} is not float32 or float64",
                source=source,
                field=f"{topic}.fields.{name}",
            )
        dt = np.dtype(types[f.datatype]).newbyteorder(">" if msg.is_bigendian else "<")
        off = int(f.offset)
        if off < 0 or off + dt.itemsize > ps:
            raise FormatError(
                f"field {name} at offset {off} does not fit in a point of {ps} bytes",
                source=source,
                field=f"{topic}.fields.{name}.offset",
            )
        out[..., k] = np.ndarray((h, w), dtype=dt, buffer=raw, offset=off, strides=(rs, ps))
    if h > 1:
        return check_points(out, source)
    pts = out[0]
    return check_points(pts[~np.isnan(pts).all(axis=1)], source)


def _intrinsics(info: Any, source: str, topic: str) -> CameraIntrinsics:
    """The intrinsics of a CameraInfo (ROS 2 ``k``, ROS 1 ``K``), every value checked."""
    K = info.k if hasattr(info, "k") else getattr(info, "K", None)
    try:
        K = np.asarray(K, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise FormatError(f"K is not 9 numbers: {exc}", source=source, field=f"{topic}.k") from exc
    if K.size != 9:
        raise FormatError(f"K has {K.size} values, not 9", source=source, field=f"{topic}.k")
    fx, fy, cx, cy = (float(K[i]) for i in (0, 4, 2, 5))
    if not all(math.isfinite(v) for v in (fx, fy, cx, cy)):
        raise FormatError(f"K = {K.tolist()} is not finite", source=source, field=f"{topic}.k")
    if not (fx > 0 and fy > 0):
        raise FormatError(
            f"focal lengths K[0] = {fx:g}, K[4] = {fy:g} must be positive (is the "
            "camera calibrated?)",
            source=source,
            field=f"{topic}.k",
        )
    w, h = int(info.width), int(info.height)
    if w <= 0 or h <= 0 or w * h > MAX_IMAGE_PIXELS:
        raise FormatError(
            f"image size {w}x{h}: need 1 to {MAX_IMAGE_PIXELS} pixels",
            source=source,
            field=f"{topic}.width",
        )
    return CameraIntrinsics(fx=fx, fy=fy, cx=cx, cy=cy, width=w, height=h)
