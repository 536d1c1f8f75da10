"""Sense the handle again before the grasp: the camera at the pre-grasp pose relocates the board.

In: a :class:`~imfurn.planning.Plan` (its approach and the grasp configuration), the IM-model,
the simulated furniture (what the camera truly sees), the robot and a generator for the
camera's noise.  Out: a :class:`Resensed` -- the corrected ``T_world_furniture`` (world frame)
and the grasp configuration that puts the hand on the model's grasp there, or the plan's when
the board was not found again (with the reason).  A robot whose spec names ``head_joints``
turns its head to the posture nearest its default gaze that sees the board
(:class:`~imfurn.robot.gaze.HeadGaze`).  The relocation itself is
:func:`imfurn.perception.relocate.relocate_board`; this module only takes the picture in the
simulated world and moves the hand.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imfurn._types import Config, FloatArray, Pose
from imfurn.camera import CameraIntrinsics
from imfurn.control.opening import arm_steps
from imfurn.errors import ImfurnError
from imfurn.geometry import invert
from imfurn.models import IMModel
from imfurn.perception.relocate import relocate_board
from imfurn.planning.plan import Plan
from imfurn.robot import MobileManipulator
from imfurn.robot.gaze import HeadGaze, Posture
from imfurn.robot.kinematics import HandKinematics
from imfurn.sim.furniture import Furniture
from imfurn.sim.look import camera_view

__all__ = ["Resensed", "pregrasp_configuration", "pregrasp_look", "resense_grasp"]

#: how far (m) before the grasp the hand is when the camera looks
PREGRASP_DISTANCE = 0.25
#: the share of the board the camera must see from there
MIN_SEEN = 0.7


@dataclass(frozen=True)
class Resensed:
    """The grasp after re-sensing (world frame): the furniture frame and the grasp
    configuration to use, whether the board was found again (``ok``), why not, and how far the
    model's grasp point moved (m); ``head`` is the head posture the camera looked with (the
    spec's ``head_joints``; empty without them)."""

    T_world_furniture: Pose
    q_grasp: Config
    ok: bool
    reason: str | None
    shift: float
    head: Posture | None = None


def pregrasp_configuration(
    plan: Plan,
    robot: MobileManipulator,
    q_grasp: Config,
    model: IMModel,
    intrinsics: CameraIntrinsics,
) -> Config:
    """Where to look from (see :func:`pregrasp_look`), the head as the spec locks it."""
    gaze = HeadGaze(robot, turn=False) if robot.camera_frame else None
    return pregrasp_look(plan, robot, q_grasp, model, intrinsics, gaze)[0]


def pregrasp_look(
    plan: Plan,
    robot: MobileManipulator,
    q_grasp: Config,
    model: IMModel,
    intrinsics: CameraIntrinsics,
    gaze: HeadGaze | None = None,
) -> tuple[Config, Posture]:
    """Where to look from and how: the approach configuration nearest the grasp (and at least
    :data:`PREGRASP_DISTANCE` before it) whose camera sees the grasp and :data:`MIN_SEEN` of
    the board where the model and the plan's ``T_world_furniture`` put it -- with the head
    at the posture nearest its default that does, when ``gaze`` lets it turn; else the
    configuration and posture that see most of it (nearer is sharper: the handle is a few
    pixels wide from afar)."""
    gaze = gaze or HeadGaze(robot, turn=False)
    default = gaze.default
    g = robot.hand_pose(q_grasp)[:3, 3]
    T_wf = np.asarray(plan.T_world_furniture, dtype=np.float64)
    corners = model.board.corners
    if corners is None or not plan.approach:
        q = plan.approach[0] if plan.approach else q_grasp
        return np.asarray(q, dtype=np.float64), dict(default)
    C = np.asarray(corners, dtype=np.float64)
    a, b = np.meshgrid(np.linspace(0.05, 0.95, 7), np.linspace(0.05, 0.95, 7))
    a, b = a.ravel()[:, None], b.ravel()[:, None]
    grid = (1 - a) * (1 - b) * C[0] + a * (1 - b) * C[1] + a * b * C[2] + (1 - a) * b * C[3]
    W = grid @ T_wf[:3, :3].T + T_wf[:3, 3]
    best, best_seen = np.asarray(plan.approach[0], dtype=np.float64), -1.0
    best_head = dict(default)

    def sees(T_wc: Pose) -> bool:
        return _seen(W, T_wc, intrinsics) >= MIN_SEEN and _seen(g[None], T_wc, intrinsics) == 1.0

    for q in reversed(plan.approach):
        q = np.asarray(q, dtype=np.float64)
        if float(np.linalg.norm(robot.hand_pose(q)[:3, 3] - g)) < PREGRASP_DISTANCE:
            continue
        head = gaze.aim(q, sees)
        if head is not None:
            return q, head
        seen = _seen(W, gaze.camera_pose(q), intrinsics)
        if seen > best_seen:
            best, best_seen = q, seen
    return best, best_head


def _seen(C: FloatArray, T_world_camera: Pose, k: CameraIntrinsics, margin: float = 0.05) -> float:
    """The share of the points ``C`` (world) in front of the camera and inside the image
    (less a margin)."""
    T_cw = invert(T_world_camera)
    P = C @ T_cw[:3, :3].T + T_cw[:3, 3]
    front = P[:, 2] > 0.2
    z = np.where(front, P[:, 2], 1.0)
    u, v = k.fx * P[:, 0] / z + k.cx, k.fy * P[:, 1] / z + k.cy
    mu, mv = margin * k.width, margin * k.height
    inside = front & (u > mu) & (u < k.width - mu) & (v > mv) & (v < k.height - mv)
    return float(inside.mean())


def _reach(robot: MobileManipulator, q: Config, T: Pose) -> Config | None:
    """The arm moved (base fixed) until the hand is on ``T`` (world) within 0.5 mm and 0.5 deg,
    or None when it does not get there."""
    tol = (5e-4, 0.009)
    q, ep, er = arm_steps(robot, HandKinematics(robot), q, T, steps=40, max_joint_step=0.1, tol=tol)
    return q if ep < tol[0] and er < tol[1] else None


def resense_grasp(
    plan: Plan,
    model: IMModel,
    furniture: Furniture,
    robot: MobileManipulator,
    q_grasp: Config,
    rng: np.random.Generator,
) -> Resensed:
    """Look at the board from the pre-grasp pose, relocate it and move the grasp with it."""
    T_wf = np.asarray(plan.T_world_furniture, dtype=np.float64)
    if robot.camera_frame is None:
        return Resensed(T_wf, q_grasp, False, "the robot has no camera", 0.0)
    try:
        k = CameraIntrinsics()
        gaze = HeadGaze(robot)
        q_look, head = pregrasp_look(plan, robot, q_grasp, model, k, gaze)
        view = camera_view(gaze.robot(head), q_look, furniture, intrinsics=k, rng=rng)
        rel = relocate_board(
            model, view.image, view.intrinsics, view.T_world_camera, T_wf, depth=view.depth
        )
    except ImfurnError as exc:
        return Resensed(T_wf, q_grasp, False, f"no relocation: {exc}", 0.0)
    if not rel.ok:
        return Resensed(T_wf, q_grasp, False, rel.reason, 0.0, head)
    T_fh = np.asarray(model.grasp.T_furniture_hand, dtype=np.float64)
    q = _reach(robot, q_grasp, rel.T_world_furniture @ T_fh)
    if q is None:
        why = "the arm cannot reach the relocated grasp"
        return Resensed(T_wf, q_grasp, False, why, 0.0, head)
    return Resensed(rel.T_world_furniture, q, True, None, rel.translation, head)
