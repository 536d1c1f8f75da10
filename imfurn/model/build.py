"""From a teaching session to an IM-model (paper section III).

In: a :class:`~imfurn.io.session.TeachSession` (joint angles, odometry, gripper, images, scan).
Out: an :class:`~imfurn.models.IMModel` in the furniture frame (articulation, grasp, instructed
trajectory, front board), with ``T_teach_furniture`` the furniture's pose in the teach frame.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from pydantic import ValidationError

from imfurn import __version__
from imfurn._files import read_model_file
from imfurn._types import Points3, Pose, Vec3
from imfurn.errors import InputError, NoKindFits
from imfurn.geometry import invert, make_pose, matrix_to_quat, unit, wrap_angle
from imfurn.model.analysis import TrackAnalysis, analyse_track
from imfurn.model.drift import HeadingDrift
from imfurn.model.registration import corrected_odometry
from imfurn.model.uncertainty import model_uncertainty
from imfurn.models import Grasp, HandTrajectory, IMModel, ModelUncertainty
from imfurn.plugin.registry import KindRegistry, default_registry

if TYPE_CHECKING:  # pragma: no cover
    from imfurn.io.session import TeachSession

UP = np.array([0.0, 0.0, 1.0])


def hand_trajectory(session: TeachSession) -> HandTrajectory:
    """Hand poses ``T_teach_hand`` at every sample, by forward kinematics on the recorded
    odometry, in the teach frame (floor at z = 0; named ``"odom"`` in ``frame``, as before)."""
    robot = session.manipulator()
    Q = session.configurations()
    poses = np.array([robot.hand_pose(q) for q in Q])
    return HandTrajectory(
        frame="odom", times=session.times(), poses=poses, gripper=session.gripper()
    )


def furniture_frame(analysis: TrackAnalysis, positions: Points3) -> Pose:
    """``T_track_furniture``: origin at the grasp point with the furniture closed (the hand at
    the first handling sample, placed on the fitted curve), x = −approach (horizontal), z = up."""
    art = analysis.articulation
    s = analysis.phases.handle[0]
    grasp = np.median(positions[s : s + 2], axis=0)
    if art.joint_type == "revolute" and art.radius is not None:
        rel = grasp - art.origin
        rel -= (rel @ art.axis) * art.axis
        direction = _closed_direction(analysis, positions)
        grasp = art.origin + (unit(rel) if direction is None else direction) * art.radius
    else:  # the line's point at q = 0
        grasp = art.origin.copy()
    approach = analysis.track.approach
    if approach is None:  # no better guess than the hand's own approach axis at the grasp
        approach = np.array([1.0, 0.0, 0.0])
    x = -(approach - (approach @ UP) * UP)
    x = unit(x)
    R = np.column_stack([x, np.cross(UP, x), UP])
    return make_pose(R, grasp)


def _closed_direction(analysis: TrackAnalysis, positions: Points3) -> Vec3 | None:
    """For a revolute fit: the unit direction from the hinge to the grasp with the furniture
    closed, from every inlier of the handling phase carried back by its own fitted joint
    coordinate (a circular median), rather than from the first samples alone; None without
    per-sample coordinates."""
    art = analysis.articulation
    best = next((c for c in analysis.candidates if c.articulation is art), None)
    if best is None or best.q is None or best.inliers.sum() < 3:
        return None
    s = analysis.phases.handle[0]
    idx = np.flatnonzero(best.inliers)
    axis = unit(art.axis)
    rel = positions[s + idx] - art.origin
    rel -= np.outer(rel @ axis, axis)
    ref = unit(rel[0])
    ortho = np.cross(axis, ref)
    back = np.arctan2(rel @ ortho, rel @ ref) - best.q[idx]  # each sample's angle at q = 0
    phi = float(np.median(wrap_angle(back)))
    return np.cos(phi) * ref + np.sin(phi) * ortho


def _uncertainty(
    analysis: TrackAnalysis,
    positions: Points3,
    drift: HeadingDrift,
    T_furniture_teach: Pose,
    footprint_radius: float,
) -> ModelUncertainty:
    """The chosen fit's covariances (furniture frame), from its own inliers."""
    art = analysis.articulation
    best = next((c for c in analysis.candidates if c.articulation is art), None)
    inliers = None if best is None else best.inliers
    return model_uncertainty(
        art,
        positions,
        analysis.phases.handle,
        inliers,
        drift,
        T_furniture_teach,
        footprint_radius=footprint_radius,
    )


def build_model(
    session: TeachSession,
    *,
    kind: str | None = None,
    registry: KindRegistry | None = None,
    source: str = "session",
    board: bool = True,
) -> IMModel:
    """The IM-model of the furniture taught in ``session``: articulation, grasp and instructed
    trajectory in the furniture frame, and (``board=True``) the front board found by
    :func:`imfurn.perception.front_board` from the two images and the scan."""
    reg = registry or default_registry()
    drift, fix = corrected_odometry(session)
    if fix.applied:  # everything below (hand, captures, board) through the corrected odometry
        session = session.with_odometry(drift.odometry)
    traj = hand_trajectory(session)
    positions = traj.positions
    quats = matrix_to_quat(traj.poses[:, :3, :3])
    analysis = analyse_track(
        positions,
        times=traj.times,
        orientations=quats,
        gripper=traj.gripper,
        up=UP,
        kind=kind or session.kind,
        registry=reg,
        source=source,
    )
    T_teach_furniture = furniture_frame(analysis, positions)
    T_furniture_teach = invert(T_teach_furniture)
    art = analysis.articulation.transformed(T_furniture_teach, "furniture")
    s = analysis.phases.handle[0]
    T_furniture_hand = T_furniture_teach @ traj.poses[s]
    grasp = Grasp(T_furniture_hand=T_furniture_hand, approach=np.array([-1.0, 0.0, 0.0]))
    a, b = analysis.phases.insert[0], analysis.phases.release[1]
    instructed = HandTrajectory(
        frame="furniture",
        times=traj.times[a:b],
        poses=np.einsum("ij,njk->nik", T_furniture_teach, traj.poses[a:b]),
        gripper=None if traj.gripper is None else traj.gripper[a:b],
    )
    provenance: dict[str, Any] = {
        "imfurn": __version__,
        "source": source,
        "plugin": reg.owner(art.kind),
        "phases": analysis.phases.model_dump(by_alias=True),
        "approach_source": analysis.approach_source,
        "candidates": [
            {"kind": c.kind, "score": c.score, "reason": c.reason} for c in analysis.candidates
        ],
        "robot": session.log.robot,
        "odometry_fix": fix.provenance(),
    }
    radius = session.manipulator().footprint_radius
    uncertainty = _uncertainty(analysis, positions, drift, T_furniture_teach, radius)
    try:
        model = IMModel(
            kind=art.kind,
            uncertainty=uncertainty,
            articulation=art,
            grasp=grasp,
            trajectory=instructed,
            T_teach_furniture=T_teach_furniture,
            provenance=provenance,
        )
    except ValidationError as exc:  # an absurd fit (a forced kind that does not fit)
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"])
        reason = f"the fit gives no valid IM-model ({where}: {err['msg']})"
        raise NoKindFits(f"{art.kind}: {reason}", candidates=[(art.kind, reason)]) from exc
    if board and session.images and session.scan_points is not None:
        from imfurn.perception import front_board

        model.board = front_board(session, model, registry=reg)
    return model


def model_from_path(
    path: str | Path, session_path: str | Path | None = None
) -> tuple[IMModel, TeachSession | None]:
    """The IM-model at ``path`` — a model JSON file, or a session bundle folder whose model is
    built (board included) — and the session whose images go with it: the one at
    ``session_path``, else the bundle, else None."""
    from imfurn.io.session import MANIFEST, TeachSession

    path = Path(path)
    session = TeachSession.load(session_path) if session_path else None
    if path.is_dir() and (path / MANIFEST).exists():
        session = session or TeachSession.load(path)
        return build_model(session, source=str(path)), session
    if not path.is_file():
        raise InputError("no such model file or session folder", source=str(path))
    return read_model_file(IMModel, path, "IM-model"), session
