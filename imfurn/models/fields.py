"""The checks and field types every imfurn data model shares: finite numbers, lengths and poses
within the bounds, kind names, PNG patches and shaped NumPy array fields (JSON: nested lists).

In: raw values.  Out: the value, or a ``ValueError`` / pydantic ``ValidationError`` at the
exact field.  Frame-agnostic: the models using these name the frame.
"""

from __future__ import annotations

import base64
import binascii
import math
import re
import struct
from collections.abc import Sequence
from typing import Annotated, Any

import numpy as np
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    PlainSerializer,
    ValidationError,
    WithJsonSchema,
)
from pydantic_core import InitErrorDetails, PydanticCustomError

from imfurn._files import MAX_IMAGE_PIXELS
from imfurn.geometry import rigid_problem
from imfurn.limits import MAX_COORDINATE

SCHEMA_VERSION = "1.1"

#: largest hinge radius (m) of a revolute articulation in an IM-model
MAX_RADIUS = 100.0
#: largest |q| (m) of a prismatic articulation's taught range in an IM-model
MAX_TRAVEL = 100.0
#: largest |q| and span (rad) of a revolute articulation's taught range in an IM-model
MAX_TURN = 2 * math.pi
#: largest |coordinate| (pixels) of an image point of a board candidate
MAX_PIXEL = 1e9
#: longest base64 text of the board's appearance patch
MAX_APPEARANCE_CHARS = 32 * 1024 * 1024

_KIND_NAME = re.compile(r"[a-z][a-z0-9_]*")
_SCHEMA = re.compile(r"(\d{1,9})\.(\d{1,9})")
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _short(value: Any, n: int = 40) -> str:
    text = repr(value)
    return text if len(text) <= n else text[: n - 3] + "..."


def check_kind_name(name: Any) -> str:
    """``name`` if it is a kind name (``[a-z][a-z0-9_]*``); ValueError otherwise."""
    if not isinstance(name, str) or not _KIND_NAME.fullmatch(name):
        raise ValueError(
            f"a kind name is lower-case letters, digits and '_', starting with a letter; "
            f"got {_short(name)}"
        )
    return name


def _error(
    title: str, loc: Sequence[str | int], message: str, value: Any = None
) -> ValidationError:
    """A ValidationError at ``loc`` (pydantic keeps it, prefixed by the outer fields, so the
    reader names the exact field)."""
    return ValidationError.from_exception_data(
        title,
        [
            InitErrorDetails(
                type=PydanticCustomError("value_error", "{message}", {"message": message}),
                loc=tuple(loc),
                input=value,
            )
        ],
    )


def _finite(value: float | None, what: str = "number") -> float | None:
    if value is not None and not math.isfinite(value):
        raise ValueError(f"must be a finite {what}, got {value}")
    return value


def _length(value: float | None) -> float | None:
    """A finite length (m) within :data:`MAX_COORDINATE`, or None."""
    _finite(value, "length in metres")
    if value is not None and abs(value) > MAX_COORDINATE:
        raise ValueError(f"is {value:.6g} m; at most {MAX_COORDINATE:g} m is allowed")
    return value


def _rigid_pose(v: np.ndarray) -> np.ndarray:
    """``v`` if it is a rigid 4x4 transform whose translation is within MAX_COORDINATE."""
    why = rigid_problem(v)
    if why is not None:
        raise ValueError(f"must be a rigid transform: {why}")
    _bounded(v[:3, 3], MAX_COORDINATE, "m")
    return v


def _bounded(arr: np.ndarray, bound: float, unit: str) -> None:
    big = float(np.max(np.abs(arr))) if arr.size else 0.0
    if big > bound:
        raise ValueError(f"holds {big:.6g} {unit}; at most {bound:g} {unit} is allowed")


def _corner_rows(arr: np.ndarray) -> np.ndarray:
    if arr.shape[0] != 4:
        raise ValueError(
            f"expected 4 corners (top-left, top-right, bottom-right, bottom-left), "
            f"got {arr.shape[0]}"
        )
    _bounded(arr, MAX_COORDINATE, "m")
    return arr


def _image_points(value: list[tuple[float, float]] | None) -> list[tuple[float, float]] | None:
    if value is None:
        return None
    if len(value) != 4:
        raise ValueError(f"expected 4 image points, got {len(value)}")
    arr = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise ValueError("contains NaN or infinite values")
    _bounded(arr, MAX_PIXEL, "pixels")
    return value


def png_size(data: bytes) -> tuple[int, int]:
    """``(width, height)`` of PNG ``data`` from its header; ValueError when it is not a PNG."""
    if len(data) < 24 or data[:8] != _PNG_SIGNATURE or data[12:16] != b"IHDR":
        raise ValueError("not a PNG image")
    w, h = struct.unpack(">II", data[16:24])
    return int(w), int(h)


def check_appearance_png(text: str) -> bytes:
    """The PNG bytes of a base64 appearance patch, its size checked from the header before
    anything is decoded; ValueError otherwise."""
    if len(text) > MAX_APPEARANCE_CHARS:
        raise ValueError(f"is {len(text)} characters; at most {MAX_APPEARANCE_CHARS} are read")
    try:
        data = base64.b64decode(text, validate=True)
    except (binascii.Error, ValueError):
        raise ValueError("is not base64 text") from None
    try:
        w, h = png_size(data)
    except ValueError:
        raise ValueError("is not a base64 PNG image") from None
    if w <= 0 or h <= 0 or w * h > MAX_IMAGE_PIXELS:
        raise ValueError(f"is a {w}x{h} pixel image; at most {MAX_IMAGE_PIXELS} pixels are read")
    return data


def _array_type(shape: tuple[int | None, ...], description: str) -> Any:
    """An ``Annotated`` NumPy float64 array type with a fixed shape (None = any length)."""

    def validate(value: Any) -> np.ndarray:
        try:
            arr = np.array(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"expected numbers of shape {shape}: {exc}") from None
        if arr.ndim != len(shape) or any(
            want is not None and got != want for got, want in zip(arr.shape, shape, strict=True)
        ):
            raise ValueError(f"expected shape {shape}, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError("contains NaN or infinite values")
        return arr

    def nested(dim: int) -> dict[str, Any]:
        if dim == len(shape):
            return {"type": "number"}
        schema: dict[str, Any] = {"type": "array", "items": nested(dim + 1)}
        if shape[dim] is not None:
            schema["minItems"] = schema["maxItems"] = shape[dim]
        return schema

    json_schema = nested(0)
    json_schema["description"] = description
    return Annotated[
        np.ndarray,
        BeforeValidator(validate),
        PlainSerializer(lambda a: np.asarray(a).tolist(), return_type=list),
        WithJsonSchema(json_schema),
    ]


Vec3 = _array_type((3,), "3-vector, metres or unit direction")
Pose = _array_type((4, 4), "4x4 homogeneous transform T_a_b (row-major)")
Poses = _array_type((None, 4, 4), "sequence of 4x4 homogeneous transforms")
Points = _array_type((None, 3), "sequence of 3D points, metres")
Series = _array_type((None,), "sequence of numbers")


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", arbitrary_types_allowed=True, frozen=False)


Cov2 = _array_type((2, 2), "2x2 covariance matrix")
Cov3 = _array_type((3, 3), "3x3 covariance matrix")
Basis2 = _array_type((2, 3), "two unit directions (rows)")
