"""The front-board model of a teaching session (paper section III-C/D, Fig. 4 and Fig. 10).

:func:`front_board` runs the whole chain on a :class:`~imfurn.io.session.TeachSession` and the
articulation already fitted to it (:func:`imfurn.model.build.build_model`):

1. scan -> triangle patches (:func:`.patches.scan_mesh`, the scan decimated along its beams to
   about its line spacing and culled to what the before camera sees);
2. before image -> line segments -> quadrangles (:func:`.quadrangles.detect_quadrangles`);
3. quadrangles cast onto the patches -> 3D rectangles (:func:`.lifting.lift_quadrangles`);
4. selection by the predicted motion in the after image, plus the grasp cue
   (:func:`.select.select_board`);
5. the selected board in the furniture frame, its size, an appearance patch rectified from the
   before image, and every candidate with its scores.

Nothing here names a furniture kind: the board motion comes from the kind's plugin.
"""

from __future__ import annotations

import base64
import time
from typing import TYPE_CHECKING

import cv2
import numpy as np

from imfurn.errors import ImfurnError, InputError
from imfurn.models import BoardCandidate, FrontBoardModel, IMModel
from imfurn.perception.lifting import lift_quadrangles
from imfurn.perception.patches import scan_mesh
from imfurn.perception.quadrangles import detect_quadrangles
from imfurn.perception.select import (
    EDGE_CANNY,
    EdgeField,
    edge_field,
    select_board,
    side_contrast,
)
from imfurn.plugin.registry import KindRegistry

if TYPE_CHECKING:  # pragma: no cover
    from imfurn.io.session import TeachSession

__all__ = ["QUAD_CANNY", "appearance_patch", "front_board"]

#: Canny thresholds of the before image's quadrangle search.  Lower than the default of
#: :func:`~imfurn.perception.quadrangles.quadrangles`: the scan removes what is not a board, so
#: faint board edges (a wooden front in a wooden carcass) are worth the extra candidates.
QUAD_CANNY = (20.0, 50.0)
MAX_QUADRANGLES = 200
RIM_WEIGHT = 1.0  # ranking weight of the rim-on-plane fraction (scan evidence)
QUAD_WEIGHT = 0.3  # ranking weight of the relative quadrangle score (before-image evidence)
CONTRAST_WEIGHT = 1.0  # ranking weight of the colour contrast across the weakest side
PATCH_SIZE = 160  # px: longer side of the appearance patch
_SPACING_SUBSAMPLE = 4  # the scan's spacings are medians over every 4th line and beam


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


def _lengths(X: np.ndarray) -> np.ndarray:
    """Euclidean lengths of the vectors along the last axis (``np.linalg.norm(X, axis=-1)``,
    several times faster for 3-vectors)."""
    return np.sqrt(np.einsum("...k,...k->...", X, X))


def _decimated(points: np.ndarray) -> np.ndarray:
    """An organised scan with its beams thinned to about the spacing of its lines.

    The angular spacings of beams and lines are medians over every
    :data:`_SPACING_SUBSAMPLE`-th line and beam: only their ratio, rounded, is used.
    """
    if points.ndim != 3 or min(points.shape[:2]) < 3:
        return points
    k = _SPACING_SUBSAMPLE if min(points.shape[:2]) >= 3 * _SPACING_SUBSAMPLE else 1
    with np.errstate(invalid="ignore", divide="ignore"):
        lines = points[::k]  # every k-th line, all its beams
        db = _lengths(lines[:, 1:] - lines[:, :-1]) / _lengths(lines[:, 1:])
        beams = points[:, ::k]  # every k-th beam, all lines
        dl = _lengths(beams[1:] - beams[:-1]) / _lengths(beams[1:])
    db, dl = db[np.isfinite(db)], dl[np.isfinite(dl)]
    if len(db) == 0 or len(dl) == 0:
        return points
    sb, sl = float(np.median(db)), float(np.median(dl))
    if sb <= 0:
        return points
    stride = int(max(1, np.ceil(sl / sb - 0.25)))
    return points[:, ::stride]


def appearance_patch(
    image: np.ndarray, corners_px: np.ndarray, width: float, height: float, size: int = PATCH_SIZE
) -> str | None:
    """The board rectified from ``image``: ``corners_px`` (4, 2) TL, TR, BR, BL pixels, the
    patch's aspect that of ``width`` x ``height``; returned as a base64 PNG (None if the corners
    are not usable)."""
    c = np.asarray(corners_px, dtype=np.float64)
    if c.shape != (4, 2) or not np.all(np.isfinite(c)) or width <= 0 or height <= 0:
        return None
    if width >= height:
        w, h = size, max(8, round(size * height / width))
    else:
        w, h = max(8, round(size * width / height)), size
    dst = np.array([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]], np.float32)
    try:
        H = cv2.getPerspectiveTransform(c.astype(np.float32), dst)
        patch = cv2.warpPerspective(image, H, (w, h), flags=cv2.INTER_AREA)
        ok, buf = cv2.imencode(".png", patch)
    except cv2.error:
        return None
    return base64.b64encode(buf.tobytes()).decode("ascii") if ok else None


def _project(K: np.ndarray, T_ref_camera: np.ndarray, X: np.ndarray) -> np.ndarray:
    Ti = np.linalg.inv(T_ref_camera)
    p = X @ Ti[:3, :3].T + Ti[:3, 3]
    z = p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.stack([K[0, 0] * p[:, 0] / z + K[0, 2], K[1, 1] * p[:, 1] / z + K[1, 2]], axis=1)
    uv[z <= 0] = np.nan
    return uv


def _prior(lifted: list, quad_scores: np.ndarray, contrast: np.ndarray) -> np.ndarray:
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


def _pix(a: np.ndarray) -> list[tuple[float, float]] | None:
    a = np.asarray(a, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        return None
    return [(float(x), float(y)) for x, y in a]


def front_board(
    session: TeachSession, model: IMModel, *, registry: KindRegistry | None = None
) -> FrontBoardModel:
    """The front board of the furniture taught in ``session``, in the furniture frame at q = 0.

    ``model`` gives the articulation (furniture frame), the grasp and ``T_teach_furniture``
    (the furniture frame in the odometry frame, in which the session's camera and scan poses
    are).  The taught joint coordinate ``model.articulation.q_range[1]`` predicts where the board
    is in the after image.

    Returns a :class:`~imfurn.models.FrontBoardModel`; when nothing qualifies (no quadrangle in
    the before image, none lands on the scan, a scan with no points, a camera that does not see
    the board) its ``candidates`` are empty or none is kept, ``corners`` is None and ``reason``
    says why.  Raises :class:`~imfurn.errors.InputError` for missing or wrongly sized images or a
    malformed scan.
    """
    t0 = time.process_time()  # CPU time: meaningful on a shared machine too
    times: dict[str, float] = {}

    def tick(name: str) -> None:
        nonlocal t0
        t1 = time.process_time()
        times[name] = round(1000.0 * (t1 - t0), 2)
        t0 = t1

    k = session.camera
    K = k.K
    images = getattr(session, "images", {}) or {}
    for name in ("before", "after"):
        if name not in images:
            raise InputError(f"the session has no {name!r} image", field=f"images.{name}")
    before = _check_image(images["before"], "before", k.width, k.height)
    after = _check_image(images["after"], "after", k.width, k.height)
    art = model.articulation
    q = float(art.q_range[1])
    base = {"q": q}
    try:
        T_before = session.capture_pose("before")
        T_after = session.capture_pose("after")
    except (KeyError, IndexError) as exc:
        raise InputError(f"cannot place the cameras: {exc}", field="captures") from exc
    T_odom_f = np.asarray(model.T_teach_furniture, dtype=np.float64)
    T_f_odom = np.linalg.inv(T_odom_f)
    pts = session.scan_points
    if pts is None or np.asarray(pts).size == 0:
        return FrontBoardModel(reason="the session holds no scan points", **base)
    pts = np.asarray(pts, dtype=np.float64)
    if pts.shape[-1] != 3 or pts.ndim not in (2, 3):
        raise InputError(f"scan points must be (L, B, 3) or (M, 3), got {pts.shape}", field="scan")
    mesh = scan_mesh(_decimated(pts), session.scan_pose(), view=(K, T_before, k.width, k.height))
    tick("patches")
    if len(mesh.faces) == 0:
        return FrontBoardModel(
            reason="no scan surface in the before camera's view", timings_ms=times, **base
        )
    quads = detect_quadrangles(before, max_candidates=MAX_QUADRANGLES, canny=QUAD_CANNY)
    tick("quadrangles")
    n_quads = len(quads)
    if n_quads == 0:
        return FrontBoardModel(reason="no quadrangle in the before image", timings_ms=times, **base)
    lifted = lift_quadrangles(quads.corners, mesh, K, T_before)
    tick("lifting")
    if not lifted:
        return FrontBoardModel(
            reason="no quadrangle lands on a plausible board patch of the scan",
            n_quadrangles=n_quads,
            timings_ms=times,
            **base,
        )
    contrast = side_contrast(before, np.stack([quads.corners[lf.index] for lf in lifted]))
    C_odom = np.stack([c.corners for c in lifted])
    C_f = C_odom @ T_f_odom[:3, :3].T + T_f_odom[:3, 3]
    grasp = np.asarray(model.grasp.T_furniture_hand, dtype=np.float64)[:3, 3]
    ef = edge_field(after, EDGE_CANNY)
    if quads.edges is not None and QUAD_CANNY == EDGE_CANNY:
        efb = EdgeField(quads.edges.bins, quads.scale)  # the before image's edges, once
    else:
        efb = edge_field(before, EDGE_CANNY)
    sel = select_board(
        C_f,
        art,
        q,
        ef,
        K,
        T_after,
        T_odom_f,
        grasp=grasp,
        registry=registry,
        before=efb,
        T_ref_camera_before=T_before,
        prior=_prior(lifted, quads.scores, contrast),
    )
    tick("selection")
    cands = []
    for i in sel.order.tolist():
        lf = lifted[i]
        cands.append(
            BoardCandidate(
                corners=C_f[i],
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
                contrast=float(contrast[i]),
                image_corners=_pix(quads.corners[lf.index]),
                predicted_corners=_pix(sel.predicted[i]),
            )
        )
    n_kept = int(sel.kept.sum())
    out = FrontBoardModel(
        candidates=cands,
        n_quadrangles=n_quads,
        n_candidates=len(cands),
        n_kept=n_kept,
        q=q,
    )
    if n_kept == 0:
        out.reason = "no candidate matches the after image where the taught motion puts it"
        tick("model")
        out.timings_ms = times
        return out
    best = int(next(i for i in sel.order if sel.kept[i]))
    lf = lifted[best]
    out.corners = C_f[best]
    out.width, out.height = lf.width, lf.height
    out.center = C_f[best].mean(axis=0)
    out.normal = T_f_odom[:3, :3] @ lf.normal
    try:
        uv = _project(K, T_before, lf.corners)
        out.appearance_png = appearance_patch(before, uv, lf.width, lf.height)
    except (ImfurnError, np.linalg.LinAlgError):  # pragma: no cover - defensive
        out.appearance_png = None
    tick("model")
    out.timings_ms = times
    return out
