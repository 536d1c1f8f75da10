"""From a teaching session to an IM-model (section III of the paper).

Pipeline: the recorded joint angles and odometry give the hand trajectory by forward kinematics
(``T_odom_hand = T_odom_base(x, y, φ) · T_base_hand(θ)``); the trajectory is segmented and
fitted (:func:`imfurn.model.analysis.analyse_track`, with the gripper signal and the hand's
orientation); the result is expressed in the **furniture frame** — origin at the grasp point with
the furniture closed, z up, x the board's outward normal (opposite to the approach), y = z × x —
so the model does not depend on where the robot stood while it was taught.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from pydantic import ValidationError

from imfurn import __version__
from imfurn.errors import NoKindFits
from imfurn.geometry import invert, make_pose, matrix_to_quat, unit
from imfurn.model.analysis import TrackAnalysis, analyse_track
from imfurn.models import Grasp, HandTrajectory, IMModel
from imfurn.plugin.registry import KindRegistry, default_registry

if TYPE_CHECKING:  # pragma: no cover
    from imfurn.io.session import TeachSession

UP = np.array([0.0, 0.0, 1.0])


def hand_trajectory(session: TeachSession) -> HandTrajectory:
    """Hand poses ``T_odom_hand`` at every sample, by forward kinematics and the recorded
    odometry; frame ``odom`` (the odometry frame, floor at z = 0)."""
    robot = session.manipulator()
    Q = session.configurations()
    poses = np.array([robot.hand_pose(q) for q in Q])
    return HandTrajectory(
        frame="odom", times=session.times(), poses=poses, gripper=session.gripper()
    )


def furniture_frame(analysis: TrackAnalysis, positions: np.ndarray) -> np.ndarray:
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


def _closed_direction(analysis: TrackAnalysis, positions: np.ndarray) -> np.ndarray | None:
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
    back = np.angle(np.exp(1j * back))
    phi = float(np.median(back))
    return np.cos(phi) * ref + np.sin(phi) * ortho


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
    traj = hand_trajectory(session)
    P = traj.positions
    quats = matrix_to_quat(traj.poses[:, :3, :3])
    analysis = analyse_track(
        P,
        times=traj.times,
        orientations=quats,
        gripper=traj.gripper,
        up=UP,
        kind=kind or session.kind,
        registry=reg,
        source=source,
    )
    T_odom_f = furniture_frame(analysis, P)
    T_f_odom = invert(T_odom_f)
    art = analysis.articulation.transformed(T_f_odom, "furniture")
    s = analysis.phases.handle[0]
    T_f_hand = T_f_odom @ traj.poses[s]
    grasp = Grasp(T_furniture_hand=T_f_hand, approach=np.array([-1.0, 0.0, 0.0]))
    a, b = analysis.phases.insert[0], analysis.phases.release[1]
    instructed = HandTrajectory(
        frame="furniture",
        times=traj.times[a:b],
        poses=np.einsum("ij,njk->nik", T_f_odom, traj.poses[a:b]),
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
    }
    try:
        model = IMModel(
            kind=art.kind,
            articulation=art,
            grasp=grasp,
            trajectory=instructed,
            T_teach_furniture=T_odom_f,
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
