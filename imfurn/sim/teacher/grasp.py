"""Where the teacher grasps the handle from: the hand's roll about the approach axis, the base
pose and the arm postures at the pre-grasp and the grasp.

In: the furniture (``world`` frame), the robot's start pose ``(x, y, phi)`` (``T_world_base``)
and the opening to teach.  Out: a :class:`GraspPlan` (``T_world_hand`` poses, base pose, arm
postures), or :class:`~imfurn.sim.teacher.recorder.Unreachable`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from imfurn._types import Config, FloatArray, Pose
from imfurn.geometry import invert, make_pose, planar_pose, wrap_angle
from imfurn.robot import MobileManipulator
from imfurn.sim.furniture import Furniture
from imfurn.sim.teacher.clearance import Clearance
from imfurn.sim.teacher.reaching import CLEAR, IK_OK, arm_ik, arm_reach
from imfurn.sim.teacher.recorder import Unreachable

__all__ = ["PRE_GRASP", "GraspPlan", "plan_grasp"]

PRE_GRASP = 0.04
"""Distance (m) of the pre-grasp / post-release pose from the grasp, along the approach axis."""


@dataclass
class GraspPlan:
    """The grasp the teacher leads the hand to (furniture closed)."""

    T_grasp: Pose  # T_world_hand at the grasp (roll chosen)
    T_pre: Pose  # T_world_hand at the pre-grasp, PRE_GRASP back along the approach axis
    base: FloatArray  # base pose at grasping (x, y, phi)
    theta_pre: Config
    theta_grasp: Config
    moved: bool  # whether the base must be pushed there from the start


def _drive_cost(
    robot: MobileManipulator,
    start: FloatArray,
    base: FloatArray,
    clearance: Clearance,
    opening: float,
) -> float:
    """How much a person dislikes pushing the base from ``start`` to ``base``: sideways (dear
    for a base that cannot move sideways), forward and turning, and standing where the opening
    board would hit the robot."""
    g = invert(planar_pose(*start)) @ np.array([base[0], base[1], 0.0, 1.0])
    lateral = 1.0 if robot.drive.holonomic else 4.0
    cost = lateral * abs(g[1]) + abs(g[0]) + 0.3 * abs(wrap_angle(base[2] - start[2]))
    for f in (0.5, 1.0):
        cost += 3.0 * max(0.0, CLEAR - clearance(base, f * opening))
    return cost


def _candidate_bases(
    robot: MobileManipulator,
    G: Pose,
    start: FloatArray,
    clearance: Clearance,
    opening: float,
) -> list[FloatArray]:
    """Base poses to try, cheapest first: where the robot stands, then (a mobile base) poses
    facing the board in front of the grasp ``G`` (``T_world_hand``)."""
    cands: list[tuple[float, FloatArray]] = [(0.0, start.copy())]
    if robot.drive.mobile:
        z = G[:3, 2]
        phi_f = math.atan2(z[1], z[0])
        p = G[:2, 3]
        for dphi in (0.0, 0.2, -0.2, 0.4, -0.4):
            phi = phi_f + dphi
            c, sn = math.cos(phi), math.sin(phi)
            for y in (0.0, 0.08, -0.08, 0.16, -0.16, 0.24, -0.24):
                for d in np.arange(0.25, 1.3, 0.06):
                    xy = p - np.array([c * d - sn * y, sn * d + c * y])
                    base = np.array([xy[0], xy[1], phi])
                    cost = _drive_cost(robot, start, base, clearance, opening)
                    cands.append((cost + 0.05 * abs(dphi), base))
    cands.sort(key=lambda cb: cb[0])
    return [b for _, b in cands]


def _ik_seeds(robot: MobileManipulator, rng: np.random.Generator) -> list[Config]:
    """Starting postures for the IK: the rest pose, then other ones (the natural one may end
    on a joint limit)."""
    home = robot.neutral_arm()
    lo, hi = robot.lower, robot.upper
    seeds = [np.clip(home + rng.normal(0.0, 0.6, home.shape), lo, hi) for _ in range(2)]
    seeds += [np.clip(rng.uniform(lo, hi), lo, hi) for _ in range(2)]
    return [home, *seeds]


def _grasp_at(
    robot: MobileManipulator, base: FloatArray, Tg: Pose, seeds: list[Config], moved: bool
) -> tuple[float, GraspPlan] | None:
    """(joint-limit margin, plan) of grasping at ``Tg`` with the base at ``base``, or None.

    The first seed is the natural posture: when it does not reach, the base pose is given up.
    """
    Tp = Tg @ make_pose(t=(0.0, 0.0, -PRE_GRASP))
    best: tuple[float, Config] | None = None
    for n_seed, seed in enumerate(seeds):
        th_g, e_g = arm_ik(robot, base, [seed], Tg)
        if e_g > IK_OK:
            if n_seed == 0:
                break
            continue
        m = robot.limit_margin(np.concatenate((base, th_g)))
        if best is None or m > best[0]:
            best = (m, th_g)
        if m > 0.4:
            break
    if best is None:
        return None
    th_g = best[1]
    th_p, e_p = arm_ik(robot, base, [th_g], Tp)
    if e_p > IK_OK:
        return None
    margin = min(best[0], robot.limit_margin(np.concatenate((base, th_p))))
    return margin, GraspPlan(Tg, Tp, base.copy(), th_p, th_g, moved)


def plan_grasp(
    robot: MobileManipulator,
    furniture: Furniture,
    start: FloatArray,
    rng: np.random.Generator,
    clearance: Clearance,
    opening: float,
) -> GraspPlan:
    """Choose the hand's roll about the approach axis and where the base stands to grasp.

    The fingers must close across the handle: the hand's x (closing direction) is the grasp
    frame's ±y.  The base stays where it is when the arm reaches comfortably; otherwise the
    teacher pushes it to the cheapest base pose (little sideways offset for a base that cannot
    move sideways, little turning) facing the board from which the arm grasps the handle
    comfortably.
    """
    G = furniture.grasp_pose_world(0.0)
    rolls = [G @ planar_pose(0.0, 0.0, a) for a in (math.pi / 2, -math.pi / 2)]
    reach = arm_reach(robot)
    cands = _candidate_bases(robot, G, start, clearance, opening)
    seeds = _ik_seeds(robot, rng)
    fallback: tuple[float, GraspPlan] | None = None
    tried = 0
    for base in cands:
        rel = (invert(planar_pose(*base)) @ G)[:3, 3]
        if not reach.can_reach(rel, 0.03) or clearance(base) < 0.04:
            continue
        tried += 1
        if tried > 60:
            break
        for Tg in rolls:
            found = _grasp_at(robot, base, Tg, seeds, bool(np.any(base != start)))
            if found is None:
                continue
            if found[0] > 0.3:
                return found[1]
            if fallback is None or found[0] > fallback[0]:
                fallback = found
        if fallback is not None and fallback[0] > 0.15 and tried >= 8:
            break
    if fallback is not None:
        return fallback[1]
    raise Unreachable(
        f"{robot.name}: no base pose in front of the furniture lets the arm grasp the handle"
    )
