"""The corrected pose of the furniture frame from the board found in the image (and the depth
image), the step between :mod:`.relocate_image` and :func:`~.relocate.relocate_board`.

In: the checked :class:`~.relocate_inputs.Prior`, the image match (the homography of the
appearance patch into the image), optionally the depth image.  Out: ``T_camera_furniture``
(**camera** frame) and the handle's kind, or the reason none is given.  The point of the board
under the grasp is put where the image shows it: on the prior's board plane from the image
alone (the prior's rotation kept), on the plane the depth image shows with depth (turned about
the world's vertical to face as that plane does), and then the grasp is moved onto the handle
the depth image shows (:func:`~.relocate_pose.handle_from_depth`).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from imfurn._types import FloatArray, Pose
from imfurn.geometry import transform_points
from imfurn.perception.relocate_image import ImageMatch
from imfurn.perception.relocate_inputs import Prior, polygon_mask
from imfurn.perception.relocate_pose import board_plane_depth, handle_from_depth, on_plane

__all__ = ["MAX_DEPTH_GAP", "MAX_SIZE_ERROR", "place"]

MAX_SIZE_ERROR = 0.25  # depth: the seen board's sides may differ this much from the model's
MAX_DEPTH_GAP = 0.05  # m: depth: the grasp's place vs the image alone's


def _patch_px(C: FloatArray, b: FloatArray, patch: np.ndarray) -> FloatArray:
    """Patch pixels (2,) of the point ``b`` of the board's plane (furniture frame; the patch's
    corners are the board's ``C``, TL, TR, BR, BL)."""
    e1, e2 = C[1] - C[0], C[3] - C[0]
    h, w = patch.shape[:2]
    return np.array([(b - C[0]) @ e1 / (e1 @ e1) * (w - 1), (b - C[0]) @ e2 / (e2 @ e2) * (h - 1)])


def _moved(p: Prior, R_camera_furniture: FloatArray, b: FloatArray, X: FloatArray) -> Pose:
    """``T_camera_furniture`` with that rotation and the furniture point ``b`` at ``X``."""
    T = np.eye(4)
    T[:3, :3] = R_camera_furniture
    T[:3, 3] = X - R_camera_furniture @ b
    return T


def _yawed(p: Prior, n_prior: FloatArray, n_seen: FloatArray) -> FloatArray:
    """The prior's ``R_camera_furniture`` turned about the WORLD vertical so that the board's
    normal ``n_prior`` (camera frame) faces as ``n_seen`` does (the furniture stands upright:
    its tilt is kept)."""
    R_wc = p.T_world_camera[:3, :3]
    a, b = R_wc @ n_prior, R_wc @ n_seen
    yaw = math.atan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1])
    c, s = math.cos(yaw), math.sin(yaw)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return R_wc.T @ Rz @ R_wc @ p.T_camera_furniture[:3, :3]


def place(
    p: Prior, m: ImageMatch, patch: np.ndarray, mask: np.ndarray
) -> tuple[Pose, str | None] | str:
    """The corrected ``T_camera_furniture`` and the handle's kind (None: not seen), or why
    there is none.  The point of the board under the grasp is put where the image match
    sees it, on the prior's board plane (image alone) or on the plane the depth image shows
    (turned to face as that plane does); with depth the grasp then moves onto the handle."""
    C = np.asarray(p.model.board.corners)
    c = C.mean(axis=0)
    n_f = np.cross(C[1] - C[0], C[0] - C[3])
    n_f /= np.linalg.norm(n_f)
    foot = p.grasp - ((p.grasp - c) @ n_f) * n_f
    ph = m.H @ np.append(_patch_px(C, foot, patch), 1.0)
    foot_px = (ph[:2] / ph[2])[None]
    T0 = p.T_camera_furniture
    n0 = T0[:3, :3] @ n_f
    X = on_plane(foot_px, p.K, n0, float(n0 @ transform_points(T0, c[None])[0]))
    if X is None:
        return "the board's plane is not in front of the camera"
    T_image = _moved(p, T0[:3, :3], foot, X[0])
    if p.depth is None:
        return T_image, None
    return _with_depth(p, m, mask, T_image, (foot, foot_px, n0))


def _with_depth(
    p: Prior,
    m: ImageMatch,
    patch_mask: np.ndarray,
    T_image: Pose,
    foot: tuple[FloatArray, FloatArray, FloatArray],
) -> tuple[Pose, str] | str:
    """The board's plane from the depth image, then the grasp moved onto the handle seen
    there: (``T_camera_furniture``, the handle's kind) or the reason it failed.  ``T_image``
    is the image's estimate, which the depth one must agree with; ``foot`` the board's point
    under the grasp (furniture frame), its pixel and the prior's normal (camera frame)."""
    assert p.depth is not None
    h, w = p.gray.shape
    on_board = cv2.warpPerspective(patch_mask, m.H, (w, h), flags=cv2.INTER_NEAREST) > 0
    inside = on_board & polygon_mask((h, w), m.corners, 0.08)
    C = np.asarray(p.model.board.corners)
    got = board_plane_depth(C, m.corners, p.K, p.depth, inside)
    if got is None:
        return "the depth image shows no plane on the board"
    n, d, size_error = got
    if size_error > MAX_SIZE_ERROR:
        return f"the board seen in depth is {size_error:.0%} off the model's size"
    b, b_px, n0 = foot
    X = on_plane(b_px, p.K, n, d)
    if X is None:
        return "the depth plane is not in front of the camera"
    T_depth = _moved(p, _yawed(p, n0, n), b, X[0])
    gap = float(np.linalg.norm((T_depth - T_image)[:3] @ np.append(p.grasp, 1.0)))
    if gap > MAX_DEPTH_GAP:
        return f"the depth image and the image place the board {gap * 1e3:.0f} mm apart"
    near = polygon_mask((h, w), m.corners, -0.15)
    g_cam = transform_points(T_depth, p.grasp[None])[0]
    fix = handle_from_depth(p.depth, p.K, (n, d), T_depth[:3, :3] @ (C[1] - C[0]), g_cam, near)
    if fix is None:
        return "no handle stands off the board near the grasp in the depth image"
    T = T_depth.copy()
    T[:3, 3] += fix.point - g_cam
    return T, fix.kind
