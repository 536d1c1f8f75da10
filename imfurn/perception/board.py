"""Teaching session + its articulation -> the front-board model (paper section III-C/D, Fig. 4/10).

In: a :class:`~imfurn.io.session.TeachSession` (before and after images, scan, camera and scan
poses in the teach frame) and the IM-model fitted to it (articulation and grasp in the furniture
frame, ``T_teach_furniture``).  Out: a :class:`~imfurn.models.FrontBoardModel` in the furniture
frame at q = 0: the selected board's corners, size, normal and appearance, every candidate with
its scores, the per-stage CPU times, or the reason nothing qualified.  Stages: patches, quadrangles,
lifting, selection (:mod:`.patches`, :mod:`.quadrangles`, :mod:`.lifting`, :mod:`.select`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from imfurn._types import FloatArray, Points2, Pose
from imfurn.camera import project
from imfurn.errors import ImfurnError, InputError
from imfurn.geometry import transform_points
from imfurn.models import BoardCandidate, FrontBoardModel, IMModel
from imfurn.perception.appearance import PATCH_SIZE, appearance_patch
from imfurn.perception.lifting import Lifted, lift_quadrangles
from imfurn.perception.patches import decimate_beams, scan_mesh
from imfurn.perception.quadrangles import QuadrangleResult, detect_quadrangles
from imfurn.perception.segments import LSD_SCALE_PRECISE
from imfurn.perception.select import (
    EDGE_CANNY,
    EdgeField,
    Selection,
    edge_field,
    select_board,
    side_contrast,
)
from imfurn.plugin.registry import KindRegistry

if TYPE_CHECKING:  # pragma: no cover
    from imfurn.io.session import TeachSession

__all__ = ["PATCH_SIZE", "QUAD_CANNY", "appearance_patch", "front_board"]

#: Canny thresholds of the before image's quadrangle search.  Lower than the default of
#: :func:`~imfurn.perception.quadrangles.quadrangles`: the scan removes what is not a board, so
#: faint board edges (a wooden front in a wooden carcass) are worth the extra candidates.
QUAD_CANNY = (20.0, 50.0)
MAX_QUADRANGLES = 200
#: Near-duplicate suppression of the before image's quadrangles: tighter than the photographs'
#: default, as the scan and the after image tell close candidates apart.
QUAD_NMS_TOL = 0.04
RIM_WEIGHT = 1.0  # ranking weight of the rim-on-plane fraction (scan evidence)
QUAD_WEIGHT = 0.3  # ranking weight of the relative quadrangle score (before-image evidence)
CONTRAST_WEIGHT = 1.0  # ranking weight of the colour contrast across the weakest side


class _StageTimer:
    """CPU time (ms) of each stage since the previous one (process time: meaningful on a shared
    machine too)."""

    def __init__(self) -> None:
        self.times: dict[str, float] = {}
        self._t0 = time.process_time()

    def tick(self, name: str) -> None:
        t1 = time.process_time()
        self.times[name] = round(1000.0 * (t1 - self._t0), 2)
        self._t0 = t1


@dataclass(frozen=True)
class _Inputs:
    """What the front board is made from, checked; poses in the teach frame."""

    before: np.ndarray
    after: np.ndarray
    K: FloatArray
    T_teach_camera_before: Pose
    T_teach_camera_after: Pose
    T_teach_furniture: Pose
    T_furniture_teach: Pose
    q: float


def _check_image(img: object, name: str, width: int, height: int) -> np.ndarray:
    if not isinstance(img, np.ndarray) or img.dtype != np.uint8 or img.ndim not in (2, 3):
        raise InputError(f"the {name!r} image must be an 8-bit (H, W[, 3]) array", field=name)
    if img.shape[:2] != (height, width):
        raise InputError(
            f"the {name!r} image is {img.shape[1]}x{img.shape[0]} pixels but the camera "
            f"intrinsics say {width}x{height}",
            field=name,
        )
    return img


def _inputs(session: TeachSession, model: IMModel) -> _Inputs:
    """The checked images, camera matrix, poses and taught joint coordinate; raises
    :class:`~imfurn.errors.InputError` for missing or wrongly sized images or captures."""
    cam = session.camera
    images = getattr(session, "images", {}) or {}
    for name in ("before", "after"):
        if name not in images:
            raise InputError(f"the session has no {name!r} image", field=f"images.{name}")
    before = _check_image(images["before"], "before", cam.width, cam.height)
    after = _check_image(images["after"], "after", cam.width, cam.height)
    q = float(model.articulation.q_range[1])
    try:
        T_teach_camera_before = session.capture_pose("before")
        T_teach_camera_after = session.capture_pose("after")
    except (KeyError, IndexError) as exc:
        raise InputError(f"cannot place the cameras: {exc}", field="captures") from exc
    T_teach_furniture = np.asarray(model.T_teach_furniture, dtype=np.float64)
    return _Inputs(
        before=before,
        after=after,
        K=cam.K,
        T_teach_camera_before=T_teach_camera_before,
        T_teach_camera_after=T_teach_camera_after,
        T_teach_furniture=T_teach_furniture,
        T_furniture_teach=np.linalg.inv(T_teach_furniture),
        q=q,
    )


def _scan_points(session: TeachSession) -> FloatArray | None:
    """The session's scan points (``(L, B, 3)`` or ``(M, 3)``), None when it holds none."""
    pts = session.scan_points
    if pts is None or np.asarray(pts).size == 0:
        return None
    pts = np.asarray(pts, dtype=np.float64)
    if pts.shape[-1] != 3 or pts.ndim not in (2, 3):
        raise InputError(f"scan points must be (L, B, 3) or (M, 3), got {pts.shape}", field="scan")
    return pts


def _prior(lifted: list[Lifted], quad_scores: FloatArray, contrast: FloatArray) -> FloatArray:
    """Score of each lifted candidate from the earlier stages: its rim lies on its plane
    (:attr:`~.lifting.Lifted.edge_inliers`), its quadrangle's relative image score and the
    colour contrast across its weakest side (:func:`~.select.side_contrast`)."""
    qs = np.array([quad_scores[lf.index] for lf in lifted], dtype=np.float64)
    top = float(qs.max()) if len(qs) and qs.max() > 0 else 1.0
    rim = np.array([lf.edge_inliers for lf in lifted], dtype=np.float64)
    return (
        RIM_WEIGHT * rim
        + QUAD_WEIGHT * np.clip(qs / top, 0.0, 1.0)
        + CONTRAST_WEIGHT * np.asarray(contrast, dtype=np.float64)
    )


def _pix(a: Points2) -> list[tuple[float, float]] | None:
    a = np.asarray(a, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        return None
    return [(float(x), float(y)) for x, y in a]


def front_board(
    session: TeachSession, model: IMModel, *, registry: KindRegistry | None = None
) -> FrontBoardModel:
    """The front board of the furniture taught in ``session``, in the furniture frame at q = 0.

    ``model`` gives the articulation (furniture frame), the grasp and ``T_teach_furniture``
    (the furniture frame in the teach frame, in which the session's camera and scan poses
    are).  The taught joint coordinate ``model.articulation.q_range[1]`` predicts where the board
    is in the after image.

    Returns a :class:`~imfurn.models.FrontBoardModel`; when nothing qualifies (no quadrangle in
    the before image, none lands on the scan, a scan with no points, a camera that does not see
    the board) its ``candidates`` are empty or none is kept, ``corners`` is None and ``reason``
    says why.  Raises :class:`~imfurn.errors.InputError` for missing or wrongly sized images or a
    malformed scan.
    """
    timer = _StageTimer()
    inp = _inputs(session, model)
    base = {"q": inp.q}
    points_laser = _scan_points(session)
    if points_laser is None:
        return FrontBoardModel(reason="the session holds no scan points", **base)
    cam = session.camera
    view = (inp.K, inp.T_teach_camera_before, cam.width, cam.height)
    mesh = scan_mesh(decimate_beams(points_laser), session.scan_pose(), view=view)
    timer.tick("patches")
    if len(mesh.faces) == 0:
        return FrontBoardModel(
            reason="no scan surface in the before camera's view", timings_ms=timer.times, **base
        )
    # the board is measured in metres from these corners: the precise line detector, no side
    # on the image border (a board cut by the border has no measurable size)
    quads = detect_quadrangles(
        inp.before,
        max_candidates=MAX_QUADRANGLES,
        canny=QUAD_CANNY,
        lsd_scale=LSD_SCALE_PRECISE,
        border=False,
        nms_tol=QUAD_NMS_TOL,
    )
    timer.tick("quadrangles")
    if len(quads) == 0:
        return FrontBoardModel(
            reason="no quadrangle in the before image", timings_ms=timer.times, **base
        )
    lifted = lift_quadrangles(quads.corners, mesh, inp.K, inp.T_teach_camera_before)
    timer.tick("lifting")
    if not lifted:
        return FrontBoardModel(
            reason="no quadrangle lands on a plausible board patch of the scan",
            n_quadrangles=len(quads),
            timings_ms=timer.times,
            **base,
        )
    ranked = _rank(inp, model, quads, lifted, registry)
    timer.tick("selection")
    out = _board_model(inp, quads, lifted, ranked)
    timer.tick("model")
    out.timings_ms = timer.times
    return out


@dataclass(frozen=True)
class _Ranked:
    """The lifted candidates in the furniture frame ``(N, 4, 3)``, the colour contrast across
    their weakest side ``(N,)`` and their :class:`~.select.Selection`."""

    corners_furniture: FloatArray
    contrast: FloatArray
    selection: Selection


def _rank(
    inp: _Inputs,
    model: IMModel,
    quads: QuadrangleResult,
    lifted: list[Lifted],
    registry: KindRegistry | None,
) -> _Ranked:
    """Score and select the lifted candidates (:func:`~.select.select_board`), the earlier
    stages' evidence as the prior."""
    contrast = side_contrast(inp.before, np.stack([quads.corners[lf.index] for lf in lifted]))
    corners_teach = np.stack([c.corners for c in lifted])
    corners_furniture = transform_points(inp.T_furniture_teach, corners_teach)
    grasp = np.asarray(model.grasp.T_furniture_hand, dtype=np.float64)[:3, 3]
    ef = edge_field(inp.after, EDGE_CANNY)
    if quads.edges is not None and QUAD_CANNY == EDGE_CANNY:
        efb = EdgeField(quads.edges.bins, quads.scale)  # the before image's edges, once
    else:
        efb = edge_field(inp.before, EDGE_CANNY)
    selection = select_board(
        corners_furniture,
        model.articulation,
        inp.q,
        ef,
        inp.K,
        inp.T_teach_camera_after,
        inp.T_teach_furniture,
        grasp=grasp,
        registry=registry,
        before=efb,
        T_ref_camera_before=inp.T_teach_camera_before,
        prior=_prior(lifted, quads.scores, contrast),
    )
    return _Ranked(corners_furniture, contrast, selection)


def _candidate(quads: QuadrangleResult, lf: Lifted, ranked: _Ranked, i: int) -> BoardCandidate:
    """The :class:`~imfurn.models.BoardCandidate` of lifted candidate ``i``."""
    sel = ranked.selection
    return BoardCandidate(
        corners=ranked.corners_furniture[i],
        score=float(sel.score[i]),
        kept=bool(sel.kept[i]),
        width=lf.width,
        height=lf.height,
        match=float(sel.match[i]),
        match_before=float(sel.match_before[i]),
        grasp=float(sel.grasp[i]),
        quad_score=float(quads.scores[lf.index]),
        plane_rms=lf.plane_rms,
        rim=lf.edge_inliers,
        contrast=float(ranked.contrast[i]),
        image_corners=_pix(quads.corners[lf.index]),
        predicted_corners=_pix(sel.predicted[i]),
    )


def _board_model(
    inp: _Inputs, quads: QuadrangleResult, lifted: list[Lifted], ranked: _Ranked
) -> FrontBoardModel:
    """Every candidate, best first, and the best kept one as the board (or the reason none)."""
    sel = ranked.selection
    cands = [_candidate(quads, lifted[i], ranked, i) for i in sel.order.tolist()]
    n_kept = int(sel.kept.sum())
    out = FrontBoardModel(
        candidates=cands,
        n_quadrangles=len(quads),
        n_candidates=len(cands),
        n_kept=n_kept,
        q=inp.q,
    )
    if n_kept == 0:
        out.reason = "no candidate matches the after image where the taught motion puts it"
        return out
    best = int(next(i for i in sel.order if sel.kept[i]))
    lf = lifted[best]
    out.corners = ranked.corners_furniture[best]
    out.width, out.height = lf.width, lf.height
    out.center = ranked.corners_furniture[best].mean(axis=0)
    out.normal = inp.T_furniture_teach[:3, :3] @ lf.normal
    out.appearance_png = _appearance(inp, lf)
    return out


def _appearance(inp: _Inputs, lf: Lifted) -> str | None:
    """The board's appearance patch, rectified from the before image."""
    try:
        T_camera_teach = np.linalg.inv(inp.T_teach_camera_before)
        uv = project(transform_points(T_camera_teach, lf.corners), inp.K)
        return appearance_patch(inp.before, uv, lf.width, lf.height)
    except (ImfurnError, np.linalg.LinAlgError):  # pragma: no cover - defensive
        return None
