"""The front board as perceived: :class:`BoardCandidate` (one contour and its scores) and
:class:`FrontBoardModel` (the selected board, its appearance patch and timings), corners in
the **furniture** frame at ``q = 0``, image points in pixels (x right, y down).

In: perception's results.  Out: validated models (four corners, bounded coordinates, a PNG
patch of bounded size).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field, field_validator

from imfurn.limits import MAX_COORDINATE
from imfurn.models.fields import (
    Points,
    Vec3,
    _bounded,
    _corner_rows,
    _finite,
    _image_points,
    _length,
    _Model,
    _short,
    check_appearance_png,
)

__all__ = ["BoardCandidate", "FrontBoardModel"]


class BoardCandidate(_Model):
    """One 3D front-board contour candidate and its selection scores (perception fills it).

    ``corners`` (4, 3): the fitted rectangle's corners top-left, top-right, bottom-right,
    bottom-left as seen from the front, in the furniture frame at ``q = 0``; ``width`` and
    ``height`` in metres.  ``score`` ranks the candidates (higher is better); ``match`` in
    [0, 1] is how well the contour, moved by the taught motion and projected into the after
    image, lies on that image's edges; ``grasp`` in [0, 1] whether the grasp point sits on it;
    ``kept`` whether it was selected.  ``image_corners``: its quadrangle in the before image and
    ``predicted_corners``: the predicted contour in the after image (pixels, x right, y down).
    """

    corners: Points
    score: float
    kept: bool = False
    width: float | None = Field(None, gt=0)
    height: float | None = Field(None, gt=0)
    match: float | None = None
    match_before: float | None = Field(None, description="edge match in the before image")
    grasp: float | None = None
    quad_score: float | None = Field(None, description="score of the 2D quadrangle")
    plane_rms: float | None = Field(None, ge=0, description="scan residual of its plane (m)")
    rim: float | None = Field(
        None, description="fraction of scan rays just inside its sides that hit its plane"
    )
    contrast: float | None = Field(
        None, description="colour contrast across its weakest side in the before image, [0, 1)"
    )
    image_corners: list[tuple[float, float]] | None = None
    predicted_corners: list[tuple[float, float]] | None = None

    @field_validator("corners")
    @classmethod
    def _four_corners(cls, v: np.ndarray) -> np.ndarray:
        return _corner_rows(v)

    @field_validator("score", "match", "match_before", "grasp", "quad_score", "rim", "contrast")
    @classmethod
    def _finite_score(cls, v: float | None) -> float | None:
        return _finite(v)

    @field_validator("width", "height", "plane_rms")
    @classmethod
    def _finite_length(cls, v: float | None) -> float | None:
        return _length(v)

    @field_validator("image_corners", "predicted_corners")
    @classmethod
    def _pixels(cls, v: list[tuple[float, float]] | None) -> list[tuple[float, float]] | None:
        return _image_points(v)


class FrontBoardModel(_Model):
    """Size, shape and appearance of the front board, in the furniture frame at ``q = 0``.

    ``corners`` are the outer-face corners (top-left, top-right, bottom-right, bottom-left as
    seen from the front) of the selected board, ``center`` its centre and ``normal`` its outward
    normal; ``appearance_png`` is the board rectified from the before image (base64 PNG).
    ``candidates`` holds every 3D candidate by descending score (the board is the first kept
    one); the counts say how many quadrangles the before image gave (``n_quadrangles``), how
    many landed on the scan as 3D candidates (``n_candidates``, the paper's 81) and how many
    were kept (``n_kept``, the paper's 5).  ``q`` is the joint coordinate used for the
    prediction; ``reason`` says why no board was selected; ``timings_ms`` the time of each
    stage.  All fields are optional until perception ran.
    """

    corners: Points | None = None
    width: float | None = Field(None, gt=0)
    height: float | None = Field(None, gt=0)
    center: Vec3 | None = None
    normal: Vec3 | None = None
    appearance_png: str | None = None
    candidates: list[BoardCandidate] = Field(default_factory=list)
    n_quadrangles: int = Field(0, ge=0)
    n_candidates: int = Field(0, ge=0)
    n_kept: int = Field(0, ge=0)
    q: float | None = None
    reason: str | None = None
    timings_ms: dict[str, float] = Field(default_factory=dict, description="time per stage")

    @field_validator("corners")
    @classmethod
    def _four_corners(cls, v: np.ndarray | None) -> np.ndarray | None:
        return None if v is None else _corner_rows(v)

    @field_validator("width", "height", "q")
    @classmethod
    def _finite_length(cls, v: float | None) -> float | None:
        return _length(v)

    @field_validator("center", "normal")
    @classmethod
    def _bounded_vector(cls, v: np.ndarray | None) -> np.ndarray | None:
        if v is not None:
            _bounded(v, MAX_COORDINATE, "m")
        return v

    @field_validator("appearance_png")
    @classmethod
    def _png(cls, v: str | None) -> str | None:
        if v is not None:
            check_appearance_png(v)
        return v

    @field_validator("timings_ms")
    @classmethod
    def _finite_timings(cls, v: dict[str, float]) -> dict[str, float]:
        for stage, ms in v.items():
            if not math.isfinite(ms):
                raise ValueError(f"stage {_short(stage)}: {ms} is not a finite time")
        return v
