"""One simulated direct teaching: a person leads the robot's hand and base to open a piece of
furniture, through the five phases of :mod:`imfurn.sim.teacher.phases`.

In: the robot, the furniture (``world`` frame), the kind's articulation (``board`` frame), the
opening and a seeded generator.  Out: the robot's :class:`~imfurn.models.TeachLog` (odometry in
the ``teach`` frame) and the :class:`~imfurn.sim.teacher.truth.TeachTruth` (``world`` frame).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from imfurn._types import Points3
from imfurn.camera import CameraIntrinsics
from imfurn.errors import InputError
from imfurn.geometry import invert
from imfurn.models import Articulation, TeachLog
from imfurn.robot import MobileManipulator, RobotSpec
from imfurn.sim.furniture import Furniture
from imfurn.sim.teacher import phases
from imfurn.sim.teacher.clearance import Clearance
from imfurn.sim.teacher.grasp import plan_grasp
from imfurn.sim.teacher.odometry import OdometryModel
from imfurn.sim.teacher.recorder import PERIOD, Recorder
from imfurn.sim.teacher.style import TeacherStyle
from imfurn.sim.teacher.truth import TeachTruth, log_and_truth

__all__ = ["simulate_teaching"]


def _as_robot(robot: MobileManipulator | RobotSpec | None) -> MobileManipulator:
    if robot is None:
        return MobileManipulator.bundled()
    if isinstance(robot, RobotSpec):
        return MobileManipulator(robot)
    if isinstance(robot, MobileManipulator):
        return robot
    raise InputError(
        f"expected a MobileManipulator or RobotSpec, got {type(robot).__name__}", field="robot"
    )


def _check(furniture: Furniture, opening: float, period: float) -> None:
    q1 = furniture.joint_range[1]
    if not (np.isfinite(opening) and 0.0 < opening <= q1 + 1e-9):
        raise InputError(
            f"opening {opening!r} must lie in (0, {q1}] (the furniture's joint range)",
            field="opening",
        )
    if period <= 0:
        raise InputError("period must be positive", field="period")


def simulate_teaching(
    robot: MobileManipulator | RobotSpec | None,
    furniture: Furniture,
    articulation: Articulation,
    *,
    opening: float,
    rng: np.random.Generator,
    period: float = PERIOD,
    start_pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
    odom_start: tuple[float, float, float] = (0.0, 0.0, 0.0),
    style: TeacherStyle | None = None,
    odometry: OdometryModel | None = None,
    robot_ref: str | None = None,
    visible_points: Points3 | None = None,
    intrinsics: CameraIntrinsics | None = None,
) -> tuple[TeachLog, TeachTruth]:
    """Simulate one direct-teaching demonstration (see :mod:`imfurn.sim.teacher`).

    ``furniture`` is placed in the WORLD frame; ``articulation`` is the kind's articulation of
    its board in the ``board`` frame (as the plugin's ``articulation_for_board`` gives it; the
    furniture's ``motion`` must be that articulation's board motion).  The robot starts at
    ``start_pose = (x, y, phi)`` (``T_world_base``) with the arm at rest; the odometry reads
    ``odom_start`` there.  ``opening`` is the joint coordinate to open to (m or rad, within the
    furniture's joint range).  ``visible_points`` (K, 3) WORLD points (e.g. the opened board's
    corners) that the camera must see once the arm is back at rest: the teacher backs the base
    off during the return until it does (default: the board's corners at the final opening),
    in an image of ``intrinsics`` (default :class:`~imfurn.sim.sensors.CameraIntrinsics`).
    ``robot_ref`` is written to :attr:`TeachLog.robot` (default: the spec's source).

    Returns the recorded :class:`TeachLog` and the :class:`TeachTruth`.  Raises
    :class:`Unreachable` when the robot cannot grasp the handle at all.
    """
    robot = _as_robot(robot)
    style = style or TeacherStyle()
    _check(furniture, opening, period)
    start = np.asarray(start_pose, dtype=np.float64)
    rec = Recorder(
        robot, start, np.asarray(odom_start, dtype=np.float64), odometry or OdometryModel(), rng
    )
    clearance = Clearance(robot, furniture)
    g_open = float(rng.uniform(*style.gripper_open))
    T_board0 = furniture.board_pose_world(0.0)
    plan = plan_grasp(robot, furniture, start, rng, clearance, opening)
    lead = phases.Lead(
        robot=robot,
        furniture=furniture,
        rng=rng,
        style=style,
        period=period,
        rec=rec,
        clearance=clearance,
        plan=plan,
        T_board_hand=invert(T_board0) @ plan.T_grasp,
        home=robot.neutral_arm(),
        g_open=g_open,
        g_closed=float(max(0.8 * furniture.spec.handle_diameter, 0.003)),
    )
    phases.approach(lead, start)
    theta_ref = phases.insert(lead)
    q_open = phases.handle(lead, theta_ref, opening)
    T_rel = phases.release(lead, theta_ref, q_open)
    points = (
        furniture.board_corners_world(q_open)
        if visible_points is None
        else np.asarray(visible_points, dtype=np.float64)
    )
    phases.return_to_rest(lead, q_open, T_rel, points, intrinsics or CameraIntrinsics())
    log, truth = log_and_truth(
        robot, rec, furniture, articulation, style, period, lead.T_board_hand, robot_ref
    )
    return log, dataclasses.replace(truth, requested_opening=float(opening))
