"""3D board candidates + the after image -> the front board (paper section III-D, Fig. 4 and 10).

In: candidate rectangles ``(N, 4, 3)`` in the furniture frame (board closed), the articulation,
the taught joint coordinate, the after image (and optionally the before image) with the
cameras' poses.  Out: :class:`Selection`, every candidate's scores, which are kept and their
ranking; the board is the best-scored kept one.  ``T_ref_*`` poses share one reference frame
(the teach frame in the pipeline); pixels are those of the after image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imfurn._types import BoolArray, FloatArray, Pose
from imfurn.camera import project
from imfurn.errors import InputError
from imfurn.geometry import transform_points
from imfurn.models import Articulation
from imfurn.perception.chamfer import (
    MAX_SAMPLES_PER_SIDE,
    MIN_SIDE_VISIBLE,
    ROTATION_PENALTY,
    SAMPLE_STEP,
    SHIFT_COARSE,
    SHIFT_PENALTY,
    rotate_about,
    search_contours,
)
from imfurn.perception.contrast import (
    CONTRAST_OFFSET,
    CONTRAST_SCALE,
    CONTRAST_SIGMA,
    side_contrast,
)
from imfurn.perception.edge_field import EDGE_CANNY, TRUNCATE, EdgeField, edge_field
from imfurn.perception.grasp import (
    GRASP_MARGIN,
    GRASP_SIGMA,
    GRASP_STANDOFF,
    grasp_support,
    grasp_supports,
)
from imfurn.plugin.registry import KindRegistry, default_registry

# the stage's own names, then those of its cues, importable from here as before the split
__all__ = [
    "CONTRAST_OFFSET",
    "CONTRAST_SCALE",
    "CONTRAST_SIGMA",
    "EDGE_CANNY",
    "GRASP_MARGIN",
    "GRASP_SIGMA",
    "GRASP_STANDOFF",
    "MAX_SAMPLES_PER_SIDE",
    "MIN_SIDE_VISIBLE",
    "ROTATION_PENALTY",
    "SAMPLE_STEP",
    "SHIFT_COARSE",
    "SHIFT_PENALTY",
    "TRUNCATE",
    "EdgeField",
    "Selection",
    "edge_field",
    "grasp_support",
    "grasp_supports",
    "select_board",
    "side_contrast",
]

SHIFT_RANGE = 12  # px: +- search window for the after-camera's pose error
ROTATIONS_DEG = (-1.5, 0.0, 1.5)  # image rotations tried (camera roll / yaw error)
MAX_AFTER = 12  # the after image is searched for this many candidates, best prior first
MIN_VISIBLE = 0.5  # fraction of the predicted contour that must fall inside the image
BEFORE_SHIFT = 1  # px: search window in the before image (the candidates come from it)
BEFORE_WEIGHT = 1.0
KEEP_MATCH = 0.45  # a candidate is kept when its match reaches this ...
#: ... less where the after image sees the moved board obliquely: below this |cos| between
#: the board's normal and the line of sight, its sides crowd together and the edges show
#: little of it, so the threshold falls in proportion, to at most this fraction of itself
OBLIQUE_COS = 0.5
OBLIQUE_MIN = 0.5
KEEP_GRASP = 0.5  # ... and its grasp support this
#: kept by the before image alone when the after image does not see where the board went
KEEP_BEFORE = 0.6
GRASP_WEIGHT = 0.5
NORMAL_WEIGHT = 0.1


def _view_factor(
    corners: FloatArray,
    normals: FloatArray,
    T_furniture_board: Pose,
    T_ref_camera: Pose,
    T_ref_furniture: Pose,
) -> FloatArray:
    """Per candidate, how far the after-image match may be trusted to show the moved board:
    ``|cos|`` of the angle between its normal (``normals``, furniture frame, board closed; moved
    by ``T_furniture_board``) and the after camera's line of sight to its centre, over
    :data:`OBLIQUE_COS`, clipped to ``[OBLIQUE_MIN, 1]``."""
    T_ref_board = T_ref_furniture @ T_furniture_board
    centres = transform_points(T_ref_board, corners.mean(axis=1))
    normals_ref = normals @ T_ref_board[:3, :3].T
    sight = centres - T_ref_camera[:3, 3]
    sight /= np.maximum(np.linalg.norm(sight, axis=1, keepdims=True), 1e-12)
    cos = np.abs(np.einsum("ij,ij->i", normals_ref, sight))
    return np.clip(cos / OBLIQUE_COS, OBLIQUE_MIN, 1.0)


def _project_corners(corners: FloatArray, K: FloatArray, T_camera_x: Pose) -> FloatArray:
    """Pixels ``(N, 4, 2)`` of ``corners`` (N, 4, 3) in frame x; NaN behind the camera (or
    closer than 5 cm to it)."""
    P = transform_points(T_camera_x, corners.reshape(-1, 3))
    uv = project(P, K)
    uv[P[:, 2] <= 0.05] = np.nan
    return uv.reshape(len(corners), 4, 2)


def _to_work(uv: FloatArray, ef: EdgeField) -> FloatArray:
    """Input-image pixels -> the working pixels of ``ef``."""
    return (uv + 0.5) * ef.scale - 0.5


def _board_normals(corners: FloatArray) -> FloatArray:
    """Unit normals ``(N, 3)`` of rectangles ``(N, 4, 3)`` TL, TR, BR, BL (towards the viewer)."""
    nrm = np.cross(corners[:, 1] - corners[:, 0], corners[:, 0] - corners[:, 3])
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    return nrm


def _before_match(
    corners: FloatArray,
    carries: BoolArray,
    before: np.ndarray | EdgeField,
    K: FloatArray,
    T_camera_furniture: Pose,
) -> FloatArray:
    """The chamfer match ``(N,)`` of the unmoved contours in the before image (within
    :data:`BEFORE_SHIFT` px), for the grasp carriers ``carries``; 0 elsewhere."""
    efb = before if isinstance(before, EdgeField) else edge_field(before)
    uvb = _project_corners(corners, K, T_camera_furniture)
    match_before = np.zeros(len(corners))
    idx = np.flatnonzero(carries & np.isfinite(uvb).all(axis=(1, 2)))
    if len(idx):
        found = search_contours(efb, _to_work(uvb[idx], efb), BEFORE_SHIFT, (0.0,))
        good = found.visible >= MIN_VISIBLE
        match_before[idx] = np.where(good, np.maximum(found.match, 0.0), 0.0)
    return match_before


@dataclass(frozen=True)
class _AfterMatch:
    """The after image's search: match ``(N,)``, shift ``(N, 2)`` (input px), visible fraction
    ``(N,)`` and the predicted corners ``(N, 4, 2)`` with that shift and rotation applied."""

    match: FloatArray
    shift: FloatArray
    visible: FloatArray
    predicted: FloatArray


def _after_match(ef: EdgeField, uv: FloatArray, idx: np.ndarray) -> _AfterMatch:
    """Search the after image ``ef`` for the predicted contours ``uv`` ``(N, 4, 2)`` (input
    pixels) of the candidates ``idx``; the others keep match 0 and their unshifted prediction."""
    n = len(uv)
    out = _AfterMatch(np.zeros(n), np.zeros((n, 2)), np.zeros(n), uv.copy())
    if len(idx) == 0:
        return out
    uvw = _to_work(uv[idx], ef)
    found = search_contours(ef, uvw, SHIFT_RANGE, ROTATIONS_DEG)
    out.visible[idx] = found.visible
    good = found.visible >= MIN_VISIBLE
    out.match[idx] = np.where(good, np.maximum(found.match, 0.0), 0.0)
    out.shift[idx] = np.where(good[:, None], found.shift / ef.scale, 0.0)
    for j, i in enumerate(idx):
        if good[j]:
            moved = rotate_about(uvw[j], uvw[j].mean(axis=0), float(found.angle[j]))
            out.predicted[i] = (moved + found.shift[j] + 0.5) / ef.scale - 0.5
    return out


def _checked_corners(corners_furniture: FloatArray) -> FloatArray:
    corners = np.asarray(corners_furniture, dtype=np.float64)
    if corners.ndim != 3 or corners.shape[1:] != (4, 3):
        raise InputError(f"expected (N, 4, 3) corners, got {corners.shape}", field="corners")
    return corners


def _checked_prior(prior: FloatArray, n: int) -> FloatArray:
    pr = np.asarray(prior, dtype=np.float64)
    if pr.shape != (n,):
        raise InputError(f"prior must have shape ({n},), got {pr.shape}", field="prior")
    return pr


def _most_promising(carries: BoolArray, uv: FloatArray, pre: FloatArray) -> np.ndarray:
    """The candidates the (expensive) after-image search is for: the :data:`MAX_AFTER` grasp
    carriers of highest score ``pre`` whose predicted contour ``uv`` is in front of the camera."""
    ok = carries & np.isfinite(uv).all(axis=(1, 2))
    return np.array([i for i in np.argsort(-pre, kind="stable") if ok[i]][:MAX_AFTER], np.intp)


def _no_selection() -> Selection:
    empty = np.zeros(0)
    return Selection(
        empty, empty, empty, empty, empty, np.zeros(0, bool), np.zeros((0, 4, 2)),
        np.zeros((0, 2)), empty, np.zeros(0, np.intp),
    )  # fmt: skip


@dataclass(frozen=True)
class Selection:
    """Scores of the candidates, in their input order.

    ``score`` the ranking score; ``match`` the edge match of the predicted contour in the after
    image; ``match_before`` that of the unmoved contour in the before image (0 when not
    given); ``grasp`` the grasp support; ``facing`` the cosine between the candidate's normal and
    the furniture frame's x axis; ``kept`` the selection (the after image is searched only
    for the :data:`MAX_AFTER` grasp-carrying candidates of highest other score, the rest have
    ``match`` 0); ``predicted`` ``(N, 4, 2)`` the
    predicted corners in after-image pixels, the best shift and rotation applied (NaN behind
    the camera); ``shift`` ``(N, 2)`` that shift (px); ``visible`` the contour's fraction
    inside the image; ``order`` the indices by descending score (the board is the first kept one).
    """

    score: np.ndarray
    match: np.ndarray
    match_before: np.ndarray
    grasp: np.ndarray
    facing: np.ndarray
    kept: np.ndarray
    predicted: np.ndarray
    shift: np.ndarray
    visible: np.ndarray
    order: np.ndarray


def _kept(
    after: _AfterMatch, view: FloatArray, gs: FloatArray, match_before: FloatArray | None
) -> BoolArray:
    """The candidates kept: matched in the after image (against the view factor) and holding
    the grasp; or, when the after camera does not see where any board holding the grasp went
    (it opened out of view), those the before image matches (``match_before``, None without
    the before image) that hold the grasp."""
    holds = gs >= KEEP_GRASP
    if match_before is not None and holds.any() and not (after.visible[holds] >= MIN_VISIBLE).any():
        return holds & (match_before >= KEEP_BEFORE)
    return (after.match >= KEEP_MATCH * view) & holds


def select_board(
    corners_furniture: FloatArray,
    articulation: Articulation,
    q: float,
    after: np.ndarray | EdgeField,
    K: FloatArray,
    T_ref_camera: Pose,
    T_ref_furniture: Pose,
    *,
    grasp: FloatArray | None = None,
    registry: KindRegistry | None = None,
    before: np.ndarray | EdgeField | None = None,
    T_ref_camera_before: Pose | None = None,
    prior: FloatArray | None = None,
) -> Selection:
    """Score, rank and select front-board candidates by their predicted motion.

    Parameters
    ----------
    corners_furniture
        ``(N, 4, 3)`` candidate rectangles (TL, TR, BR, BL as seen from the front) in the
        FURNITURE frame with the board closed.
    articulation
        The taught articulation, in the furniture frame.
    q
        Joint coordinate of the furniture when ``after`` was taken (the taught opening).
    after
        The after-teaching image (BGR/grey) or its :class:`EdgeField`.
    K, T_ref_camera
        The after-camera's matrix and optical-frame pose in the reference frame.
    T_ref_furniture
        The furniture frame in the reference frame.
    grasp
        Grasp point (3,) in the furniture frame (default: its origin).
    registry
        Kind registry giving the board motion (default: :func:`default_registry`).
    before, T_ref_camera_before
        The before image (or its :class:`EdgeField`) and its camera pose: the unmoved contour
        is scored there too (within +-:data:`BEFORE_SHIFT` px), which separates the board
        from near-duplicates (the opening, the board plus a strip of carcass) that the
        after image cannot tell apart when the board is seen edge-on.
    """
    corners = _checked_corners(corners_furniture)
    n = len(corners)
    ef = after if isinstance(after, EdgeField) else edge_field(after)
    grasp_furniture = np.zeros(3) if grasp is None else np.asarray(grasp, dtype=np.float64)
    if n == 0:
        return _no_selection()
    T_furniture_board = (registry or default_registry()).board_motion(articulation, float(q))
    T_ref_camera = np.asarray(T_ref_camera, dtype=np.float64)
    T_ref_furniture = np.asarray(T_ref_furniture, dtype=np.float64)
    gs = grasp_supports(corners, grasp_furniture)
    normals = _board_normals(corners)
    facing = normals[:, 0]
    pre, match_before = GRASP_WEIGHT * gs + NORMAL_WEIGHT * np.clip(facing, 0.0, 1.0), np.zeros(n)
    if before is not None and T_ref_camera_before is not None:
        T_camera_furniture = np.linalg.inv(T_ref_camera_before) @ T_ref_furniture
        match_before = _before_match(corners, gs >= KEEP_GRASP, before, K, T_camera_furniture)
        pre = pre + BEFORE_WEIGHT * match_before
    if prior is not None:
        pre = pre + _checked_prior(prior, n)
    T_camera_board = np.linalg.inv(T_ref_camera) @ T_ref_furniture @ T_furniture_board
    uv = _project_corners(corners, K, T_camera_board)
    after_match = _after_match(ef, uv, _most_promising(gs >= KEEP_GRASP, uv, pre))
    score = after_match.match + pre
    view = _view_factor(corners, normals, T_furniture_board, T_ref_camera, T_ref_furniture)
    kept = _kept(after_match, view, gs, match_before if before is not None else None)
    order = np.argsort(-score, kind="stable")
    return Selection(
        score=score,
        match=after_match.match,
        match_before=match_before,
        grasp=gs,
        facing=facing,
        kept=kept,
        predicted=after_match.predicted,
        shift=after_match.shift,
        visible=after_match.visible,
        order=order.astype(np.intp),
    )
