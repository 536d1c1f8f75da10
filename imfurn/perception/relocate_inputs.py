"""The inputs of :func:`~.relocate.relocate_board` checked, and what the prior predicts.

In: the model, the image and its camera, the poses and the optional depth, as the caller gave
them.  Out: :class:`Prior` (the checked arrays, the board's corners as the prior projects them
into the image, pixels) or an :class:`~imfurn.errors.InputError` naming the argument; the
reason the prior's board cannot be looked for in the image (:func:`unseen`); the image masks
the match uses (the handle's neighbourhood in the patch, a quadrangle's interior).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from imfurn._types import FloatArray, Points2, Pose
from imfurn.camera import CameraIntrinsics, project
from imfurn.errors import InputError
from imfurn.geometry import invert, rigid_problem, transform_points
from imfurn.models import IMModel
from imfurn.perception.image import as_uint8_image

__all__ = [
    "HANDLE_DEPTH_MARGIN",
    "HANDLE_MASK",
    "MIN_BOARD_PX",
    "MIN_IN_VIEW",
    "Prior",
    "handle_mask",
    "polygon_mask",
    "prior",
    "unseen",
]

MIN_IN_VIEW = 0.4  # the fraction of the predicted board that must be in the image
MIN_BOARD_PX = 40.0  # px: the predicted board's shorter side must be at least this long
DEPTH_MEDIAN = 5  # px: the depth image's median filter
HANDLE_MASK = (0.09, 0.045, 0.08)  # m: masked round the grasp: along, across, below (shadow)
HANDLE_DEPTH_MARGIN = 0.01  # m: the handle's box reaches this far beyond the grasp point


@dataclass(frozen=True)
class Prior:
    """The checked inputs and what the prior predicts (camera frame, pixels)."""

    model: IMModel
    image: np.ndarray
    gray: np.ndarray
    depth: FloatArray | None
    K: FloatArray
    T_world_camera: Pose
    T_world_furniture: Pose
    T_camera_furniture: Pose
    predicted: Points2
    grasp: FloatArray  # the grasp point, furniture frame


def _pose(T: object, name: str) -> Pose:
    A = np.asarray(T, dtype=np.float64) if not isinstance(T, str) else np.zeros(0)
    if A.shape != (4, 4) or not np.all(np.isfinite(A)):
        raise InputError("must be a finite 4x4 pose", field=name)
    bad = rigid_problem(A)
    if bad is not None:
        raise InputError(f"is not a rigid transform: {bad}", field=name)
    return A


def _checked(
    model: object, image: object, camera: object, depth: object
) -> tuple[IMModel, np.ndarray, np.ndarray, FloatArray | None]:
    """The model, the image (BGR or grey uint8), its grey copy and the depth, checked."""
    if not isinstance(model, IMModel):
        raise InputError(f"expected an IMModel, got {type(model).__name__}", field="model")
    b = model.board
    if b.corners is None or b.appearance_png is None:
        raise InputError(
            "the model has no front board to relocate (corners and appearance patch)",
            field="board",
        )
    if not isinstance(camera, CameraIntrinsics):
        raise InputError(f"expected CameraIntrinsics, got {type(camera).__name__}", field="camera")
    img = as_uint8_image(image)  # type: ignore[arg-type]
    if img.shape[:2] != (camera.height, camera.width):
        raise InputError(
            f"the image is {img.shape[1]}x{img.shape[0]} pixels but the camera says "
            f"{camera.width}x{camera.height}",
            field="image",
        )
    gray = img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    if depth is None:
        return model, img, gray, None
    d = np.asarray(depth, dtype=np.float64)
    if d.shape != img.shape[:2]:
        raise InputError(f"depth has shape {d.shape}, the image {img.shape[:2]}", field="depth")
    if np.any(d[np.isfinite(d)] < 0):
        raise InputError("depth must not be negative (z in the camera frame)", field="depth")
    # a 5x5 median: a depth camera's per-pixel noise averaged, the handle's silhouette kept
    smooth = cv2.medianBlur(np.nan_to_num(d, nan=0.0).astype(np.float32), DEPTH_MEDIAN)
    return model, img, gray, np.where(smooth > 0, smooth, np.nan).astype(np.float64)


def prior(
    model: object,
    image: object,
    camera: object,
    T_world_camera: object,
    T_world_furniture: object,
    depth: object,
) -> Prior:
    """The inputs checked (:class:`InputError`) and the board's predicted pixels."""
    model_, img, gray, d = _checked(model, image, camera, depth)
    T_wc = _pose(T_world_camera, "T_world_camera")
    T_wf = _pose(T_world_furniture, "T_world_furniture")
    assert isinstance(camera, CameraIntrinsics)
    K = camera.K
    T_cf = invert(T_wc) @ T_wf
    uv = project(transform_points(T_cf, np.asarray(model_.board.corners)), K)
    return Prior(
        model=model_,
        image=img,
        gray=gray,
        depth=d,
        K=K,
        T_world_camera=T_wc,
        T_world_furniture=T_wf,
        T_camera_furniture=T_cf,
        predicted=np.nan_to_num(uv, nan=-1e6),
        grasp=np.asarray(model_.grasp.T_furniture_hand, dtype=np.float64)[:3, 3],
    )


def unseen(p: Prior) -> str | None:
    """Why the prior's board cannot be looked for in the image (None: it can): behind the
    camera, less than :data:`MIN_IN_VIEW` of it in the image, too small, or its grasp point
    outside the image."""
    C = transform_points(p.T_camera_furniture, np.asarray(p.model.board.corners))
    if np.any(C[:, 2] <= 0.05):
        return "the board is behind the camera at its predicted place"
    h, w = p.gray.shape
    uv = p.predicted.astype(np.float32)
    frame = np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float32) - 0.5
    area = abs(cv2.contourArea(uv))
    seen = cv2.intersectConvexConvex(uv, frame)[0] if area > 0 else 0.0
    if area <= 0 or seen < MIN_IN_VIEW * area:
        return f"less than {MIN_IN_VIEW:.0%} of the board is in the image at its predicted place"
    sides = np.linalg.norm(p.predicted - np.roll(p.predicted, -1, axis=0), axis=1)
    if sides.min() < MIN_BOARD_PX:
        return f"the board is too small in the image ({sides.min():.0f} px < {MIN_BOARD_PX:.0f})"
    g = project(transform_points(p.T_camera_furniture, p.grasp[None]), p.K)[0]
    if not (10 <= g[0] <= w - 11 and 10 <= g[1] <= h - 11):
        return "the grasp is outside the image at its predicted place"
    return None


def _handle_frame(model: IMModel) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, float]:
    """The handle's place on the board (furniture frame): the board's point under the grasp,
    the bar's direction and the direction across it (both in the board's plane), the board's
    outward normal and how far the grasp stands off the board along it (m)."""
    C = np.asarray(model.board.corners, dtype=np.float64)
    T = np.asarray(model.grasp.T_furniture_hand, dtype=np.float64)
    g = T[:3, 3]
    n = np.cross(C[1] - C[0], C[3] - C[0])
    n /= np.linalg.norm(n)
    off = float((g - C.mean(axis=0)) @ n)
    if off < 0:  # the normal out of the board, towards the handle
        n, off = -n, -off
    bar = T[:3, 1] - (T[:3, 1] @ n) * n  # fingers close across it
    if np.linalg.norm(bar) < 1e-6:
        bar = C[1] - C[0]
    bar /= np.linalg.norm(bar)
    return g - off * n, bar, np.cross(n, bar), n, off


def handle_mask(model: IMModel, patch: np.ndarray, p: Prior | None = None) -> np.ndarray:
    """uint8 mask of the patch, 0 where the handle may hide the board (the grasp's
    neighbourhood: it stands off the board, so it moves against it between views).

    Always masked: the handle's footprint and the shadow below it, :data:`HANDLE_MASK` round
    the board's point under the grasp (as the teaching's near-frontal view shows it in the
    patch).  With ``p`` also where the new view shows the handle: the box from the board's
    plane to :data:`HANDLE_DEPTH_MARGIN` beyond the grasp's stand-off, projected into the
    image at the prior's pose and mapped onto the patch through the board's predicted
    quadrangle.  Seen obliquely from close by (the pre-grasp pose), a handle 3-6 cm off the
    board covers parts of it far from its footprint, and that dark bar and its edges weigh
    more in the ECC correlation than the faint grain of a plain board.
    """
    C = np.asarray(model.board.corners)
    h, w = patch.shape[:2]
    e1, e2 = C[1] - C[0], C[3] - C[0]  # along the width (patch x), down (patch y)
    W, Hh = np.linalg.norm(e1), np.linalg.norm(e2)
    foot, bar, across, n, off = _handle_frame(model)
    s1, s2 = (foot - C[0]) @ e1 / (e1 @ e1), (foot - C[0]) @ e2 / (e2 @ e2)
    along_width = abs(bar @ e1) / W > abs(bar @ e2) / Hh
    a, c, below = HANDLE_MASK
    dx, dy = (a, c) if along_width else (c, a)
    x0, x1 = (s1 - dx / W) * (w - 1), (s1 + dx / W) * (w - 1)
    y0, y1 = (s2 - dy / Hh) * (h - 1), (s2 + (dy + below) / Hh) * (h - 1)
    mask = np.full((h, w), 255, np.uint8)
    cv2.rectangle(mask, (round(x0), round(y0)), (round(x1), round(y1)), 0, -1)
    if p is not None:
        hull = _handle_in_view(p, (foot, bar, across, n, off), (a, c), (w, h))
        if hull is not None:
            cv2.fillConvexPoly(mask, np.round(hull).astype(np.int32), 0)
    if (mask > 0).mean() < 0.3:  # a small board: keep what is left of it
        mask[:] = 255
    return mask


def _handle_in_view(
    p: Prior,
    frame: tuple[FloatArray, FloatArray, FloatArray, FloatArray, float],
    half: tuple[float, float],
    size: tuple[int, int],
) -> FloatArray | None:
    """The handle's box as the prior's view shows it, in patch pixels (a convex polygon), or
    None when it is not in front of the camera."""
    foot, bar, across, n, off = frame
    m = HANDLE_DEPTH_MARGIN
    box = np.array(
        [
            foot + s * half[0] * bar + t * half[1] * across + d * n
            for s in (-1, 1)
            for t in (-1, 1)
            for d in (0.0, off + m)
        ]
    )
    X = transform_points(p.T_camera_furniture, box)
    if np.any(X[:, 2] <= 0.05):
        return None
    uv = project(X, p.K).astype(np.float32)
    w, h = size
    pc = np.array([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]], np.float32)
    H = cv2.getPerspectiveTransform(pc, p.predicted.astype(np.float32))
    hull = cv2.convexHull(uv).reshape(-1, 1, 2)
    try:
        return cv2.perspectiveTransform(hull, np.linalg.inv(H)).reshape(-1, 2)
    except (cv2.error, np.linalg.LinAlgError):
        return None


def polygon_mask(shape: tuple[int, int], corners: Points2, shrink: float) -> np.ndarray:
    """bool mask of the quadrangle ``corners`` shrunk towards its centre by ``shrink``."""
    c = corners.mean(axis=0)
    q = c + (1.0 - shrink) * (corners - c)
    m = np.zeros(shape, np.uint8)
    cv2.fillConvexPoly(m, np.round(q).astype(np.int32), 1)
    return m.astype(bool)
