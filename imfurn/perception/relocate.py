"""A stored board found again: the furniture's pose from one image at the pre-grasp pose.

In: an :class:`~imfurn.models.IMModel` with its front board (corners in the **furniture**
frame, ``appearance_png``), a new image with its :class:`~imfurn.camera.CameraIntrinsics` and
optical-frame pose ``T_world_camera``, the prior ``T_world_furniture`` (where the model's
furniture frame is believed to be, **world**), optionally a depth image (z in the **camera**
optical frame, m, NaN or 0 where unknown).  Out: :class:`Relocation`, the corrected
``T_world_furniture`` or the prior with the reason it was kept.  Steps: the board's predicted
quadrangle, the contour searched on the image's edges and the patch aligned by ECC
(:mod:`.relocate_image`); the board's point under the grasp placed on the prior's board plane,
or on the plane the depth image shows; with depth, the handle's grasp point (:mod:`.relocate_pose`,
:mod:`.relocate_place`); the inputs' checks (:mod:`.relocate_inputs`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import cv2
import numpy as np

from imfurn._types import FloatArray, Points2, Pose
from imfurn.camera import CameraIntrinsics
from imfurn.models import IMModel
from imfurn.perception.edge_field import edge_field
from imfurn.perception.relocate_image import (
    ImageMatch,
    colour_change,
    decode_patch,
    match_board,
)
from imfurn.perception.relocate_inputs import Prior, handle_mask, prior, unseen
from imfurn.perception.relocate_place import place

__all__ = ["MAX_ROTATION", "MAX_TRANSLATION", "MIN_ECC", "MIN_EDGE", "Relocation", "relocate_board"]

MIN_ECC = 0.3  # the patch's correlation below which the board is not taken as found
MIN_EDGE = 0.45  # the contour's edge match below which the board is not taken as found
MAX_CHROMA = 0.03  # the board's mean chromaticity may differ this much from the patch's
MAX_TRANSLATION = 0.08  # m: a larger move of the grasp point is refused as implausible
MAX_ROTATION = math.radians(10.0)  # rad: a larger turn of the furniture frame is refused
SEARCH = 0.03  # m: the patch may move this far from the prediction in the board's plane


@dataclass
class Relocation:
    """The board relocated in one image (SI units, WORLD frame).

    ``T_world_furniture`` (4, 4): the corrected pose of the model's furniture frame when
    ``ok``, else the prior unchanged; ``ok`` whether the board (and, with depth, its handle)
    was found and the correction is plausible; ``reason`` why not (None when ok); ``score``
    the appearance patch's ECC correlation in [-1, 1] (NaN: no ECC); ``edge_match`` the
    board contour's oriented edge match in [0, 1]; ``translation`` (m) how far the model's
    grasp point moves, ``rotation`` (rad) how far the frame turns; ``handle`` ``"bar"`` or
    ``"knob"`` when the depth image placed the grasp on the handle itself, else None (the
    grasp keeps its place on the board); ``corners_px`` (4, 2) the board's corners found in
    the image (TL, TR, BR, BL; None when not found); ``time_s`` the call's wall time.
    """

    T_world_furniture: Pose
    ok: bool
    reason: str | None = None
    score: float = float("nan")
    edge_match: float = 0.0
    translation: float = 0.0
    rotation: float = 0.0
    handle: str | None = None
    used_depth: bool = False
    corners_px: Points2 | None = None
    time_s: float = 0.0


def _angle(R: FloatArray) -> float:
    return float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))


def _found(m: ImageMatch) -> str | None:
    """Why the image match does not show the board (None: it does)."""
    if not math.isfinite(m.ecc):
        return "too little of the appearance patch is in the image"
    if m.ecc < MIN_ECC:
        return f"the appearance patch matches weakly (ECC {m.ecc:.2f} < {MIN_ECC})"
    if m.edge < MIN_EDGE:
        return f"the board's contour is not on the image's edges (match {m.edge:.2f} < {MIN_EDGE})"
    return None


def _same_colour(
    colour: np.ndarray, mask: np.ndarray, image: np.ndarray, m: ImageMatch
) -> str | None:
    """Why the board found is not the model's by its colour (None: it may be)."""
    change = colour_change(colour, mask, image, m.H)
    if change > MAX_CHROMA:
        return f"the board's colour differs from the model's ({change:.3f} > {MAX_CHROMA})"
    return None


def _match(p: Prior) -> tuple[ImageMatch, np.ndarray, np.ndarray] | tuple[str, ImageMatch | None]:
    """The board found in the image (the match, the grey patch, its mask) or why not: the
    best alignment that passes the checks, else the best one's reason."""
    colour = decode_patch(str(p.model.board.appearance_png))
    patch = cv2.cvtColor(colour, cv2.COLOR_BGR2GRAY)
    mask = handle_mask(p.model, patch, p)
    C = np.asarray(p.model.board.corners)
    search = SEARCH / (np.linalg.norm(C[1] - C[0]) / (patch.shape[1] - 1))
    found = match_board(patch, mask, p.gray, edge_field(p.image), p.predicted, search)
    if not found:
        return "too little of the board's contour is in the image", None
    reasons = [_found(m) or _same_colour(colour, mask, p.image, m) for m in found]
    for m, why in zip(found, reasons, strict=True):
        if why is None:
            return m, patch, mask
    return reasons[0], found[0]


def relocate_board(
    model: IMModel,
    image: np.ndarray,
    camera: CameraIntrinsics,
    T_world_camera: Pose,
    T_world_furniture: Pose,
    depth: FloatArray | None = None,
) -> Relocation:
    """Find the model's front board (and, with depth, its handle) in ``image`` near where the
    prior puts it, and correct the pose of the model's furniture frame.

    Frames and units: ``T_world_camera`` (4, 4) the image's camera optical frame (x right, y
    down, z forward) in the WORLD; ``T_world_furniture`` (4, 4) the prior: where the model's
    furniture frame (at the grasp, x out of the board) is believed to be; ``image`` (H, W[, 3])
    BGR or grey, the size ``camera`` says, undistorted; ``depth`` (H, W) z in the camera frame
    (m; NaN or 0: unknown), optional.  The returned ``T_world_furniture`` puts the model's
    board where the image shows it.  From the image alone only its translation changes (the
    board's point under the grasp moves along its ray, on the prior's board plane; the prior's
    rotation is kept), and the grasp keeps its place on the board.  With depth the board's
    plane is the depth image's (the frame turns about the world's vertical to face as it does)
    and the grasp (``model.grasp``) moves onto the handle the depth image shows.

    It refuses (``ok=False``, ``reason`` says why, the prior returned unchanged) when less
    than :data:`~.relocate_inputs.MIN_IN_VIEW` of the board or not its grasp is in the image at
    the predicted place, the patch's ECC correlation is below :data:`MIN_ECC`, the contour's
    edge match below :data:`MIN_EDGE` or the board's colour off the patch's by more than
    :data:`MAX_CHROMA`; with depth when no board plane or no handle is found or they disagree
    with the image; and when the grasp would move more than :data:`MAX_TRANSLATION` or the
    frame turn more than :data:`MAX_ROTATION`.  Raises :class:`~imfurn.errors.InputError` for
    a model without a board (corners and appearance patch), an image or depth of the wrong
    shape or type, or poses that are not rigid.
    """
    t0 = time.perf_counter()
    p = prior(model, image, camera, T_world_camera, T_world_furniture, depth)

    def refuse(reason: str, m: ImageMatch | None = None) -> Relocation:
        out = Relocation(p.T_world_furniture.copy(), False, reason, used_depth=p.depth is not None)
        if m is not None:
            out.score, out.edge_match = m.ecc, m.edge
        out.time_s = time.perf_counter() - t0
        return out

    why = unseen(p)
    if why is not None:
        return refuse(why)
    found = _match(p)
    if isinstance(found[0], str):
        return refuse(found[0], found[1])
    m, patch, mask = found
    got = place(p, m, patch, mask)
    if isinstance(got, str):
        return refuse(got, m)
    T_new = p.T_world_camera @ got[0]
    g = np.append(p.grasp, 1.0)
    moved = float(np.linalg.norm((T_new @ g - p.T_world_furniture @ g)[:3]))
    turned = _angle(T_new[:3, :3].T @ p.T_world_furniture[:3, :3])
    out = refuse(_implausible(moved, turned) or "", m)
    out.translation, out.rotation, out.corners_px = moved, turned, m.corners
    if out.reason:
        return out
    out.T_world_furniture, out.ok, out.reason, out.handle = T_new, True, None, got[1]
    return out


def _implausible(moved: float, turned: float) -> str | None:
    """Why a correction of ``moved`` m and ``turned`` rad is not believed (None: it is)."""
    if moved <= MAX_TRANSLATION and turned <= MAX_ROTATION:
        return None
    return (
        f"implausibly large correction ({moved * 1e3:.0f} mm, {math.degrees(turned):.1f} deg; "
        f"at most {MAX_TRANSLATION * 1e3:.0f} mm, {math.degrees(MAX_ROTATION):.0f} deg)"
    )
