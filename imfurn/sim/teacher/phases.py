"""The five phases of a direct teaching, as a person leads the robot through them.

In: a :class:`Lead` (the robot being led, the furniture in the ``world`` frame, the grasp plan
and the recorder).  Out: the samples each phase appends to the recorder, labelled 0..4
(approach, insert, handle, release, return), and what the next phase needs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from imfurn._types import Config, FloatArray, Points3, Pose, Poses
from imfurn.camera import CameraIntrinsics
from imfurn.geometry import invert, make_pose, planar_pose, wrap_angle
from imfurn.robot import MobileManipulator
from imfurn.sim.furniture import Furniture
from imfurn.sim.teacher.clearance import Clearance
from imfurn.sim.teacher.driving import drive
from imfurn.sim.teacher.grasp import PRE_GRASP, GraspPlan
from imfurn.sim.teacher.reaching import IK_LOST, IK_OK, arm_ik, reach, whole_body
from imfurn.sim.teacher.recorder import SUBSTEPS, Recorder, Unreachable, advance, push_base
from imfurn.sim.teacher.style import (
    TeacherStyle,
    compliance_offsets,
    insert_fractions,
    speed_profile,
)
from imfurn.sim.teacher.view import in_image

__all__ = ["Lead", "approach", "handle", "insert", "release", "return_to_rest"]

_TOUCH = 0.01  # a board closer than this inside the footprint disc would hit the base
_STOP_MARGIN = 0.1  # rad (m): the teacher stops opening when a joint gets this close to a stop


@dataclass
class Lead:
    """What the five phases share: the robot being led and its recorder, the furniture, the
    grasp plan, the gripper openings (m), the arm posture held now and the hand's compliance
    offsets about the handle (drawn at the insert; each contact sample takes the next)."""

    robot: MobileManipulator
    furniture: Furniture
    rng: np.random.Generator
    style: TeacherStyle
    period: float
    rec: Recorder
    clearance: Clearance
    plan: GraspPlan
    T_board_hand: Pose
    home: Config
    g_open: float
    g_closed: float
    theta: Config = field(default_factory=lambda: np.zeros(0))
    offsets: Poses = field(default_factory=lambda: np.tile(np.eye(4), (1, 1, 1)))
    n_offset: int = 0

    def T_world_handle(self, q: float) -> Pose:
        """The grasp frame on the handle at the furniture's joint coordinate ``q``."""
        return self.furniture.board_pose_world(q) @ self.T_board_hand

    def offset(self) -> Pose:
        """The hand's current compliance offset (hand frame)."""
        return self.offsets[self.n_offset % len(self.offsets)]

    def next_offset(self) -> Pose:
        """The next compliance offset (hand frame)."""
        self.n_offset += 1
        return self.offset()

    def pushes_to(self, start: FloatArray, goal: FloatArray, distance: float) -> FloatArray:
        """(n, 3) base increments pushing the base from ``start`` to ``goal`` at the teacher's
        speed (``distance`` in m; at least three logging periods)."""
        speed = self.rng.uniform(*self.style.base_speed)
        n = max(3, int(math.ceil(distance / speed / self.period)))
        return drive(start, goal, n * SUBSTEPS, self.robot.drive)

    def pause(self, steps: int, prob: float) -> int:
        """A pause of 1..``steps - 1`` steps with probability ``prob``, else 0."""
        return int(self.rng.integers(1, steps)) if self.rng.random() < prob else 0


# -- 0: approach ---------------------------------------------------------------------------


@dataclass(frozen=True)
class _HandPath:
    """The hand's path relative to the base from rest to the pre-grasp (``T_base_hand``): a
    quadratic Bézier curve through a via point, the rotation slerped over its first 75 %."""

    p_home: FloatArray
    via: FloatArray
    T_base_pre: Pose
    slerp: Slerp

    def T_base_hand(self, s: float) -> Pose:
        p = (1 - s) ** 2 * self.p_home + 2 * (1 - s) * s * self.via + s**2 * self.T_base_pre[:3, 3]
        return make_pose(self.slerp(min(1.0, s / 0.75)).as_matrix(), p)


def _hand_path(lead: Lead, T_world_base_end: Pose) -> tuple[_HandPath, FloatArray]:
    """The hand path to the pre-grasp seen from where the base ends, and its progress per
    sample (with an optional pause)."""
    rng, robot = lead.rng, lead.robot
    T_base_home = robot.hand_pose_base(lead.home)
    T_base_pre = invert(T_world_base_end) @ lead.plan.T_pre
    z_pre = T_base_pre[:3, 2]
    via = T_base_pre[:3, 3] - rng.uniform(0.08, 0.14) * z_pre + rng.normal(0.0, 0.025, 3)
    via[2] += rng.uniform(0.0, 0.05)
    p_home = T_base_home[:3, 3]
    path_len = float(np.linalg.norm(via - p_home) + np.linalg.norm(T_base_pre[:3, 3] - via))
    speed = rng.uniform(*lead.style.approach_speed)
    n_arm = max(5, int(math.ceil(path_len / speed / lead.period)))
    pause = lead.pause(3, lead.style.pause_prob)
    s_arm = speed_profile(n_arm + pause, rng, lead.style, pause)[1:]
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix([T_base_home[:3, :3], T_base_pre[:3, :3]]))
    return _HandPath(p_home, via, T_base_pre, slerp), s_arm


def approach(lead: Lead, start: FloatArray) -> None:
    """Phase 0: rest, then the hand to the pre-grasp, pushing the base first if it must move
    (the arm follows once the base is under way)."""
    rng, robot, rec, plan, home = lead.rng, lead.robot, lead.rec, lead.plan, lead.home
    T_handle0 = lead.T_world_handle(0.0)
    for _ in range(int(rng.integers(2, 4))):
        rec.record(home, lead.g_open, 0, 0.0, T_handle0)
    base_incs = np.zeros((0, 3))
    if plan.moved:
        dist = float(np.linalg.norm(plan.base[:2] - start[:2]))
        base_incs = lead.pushes_to(
            start, plan.base, dist + 0.2 * abs(wrap_angle(plan.base[2] - start[2]))
        )
    n_base_samples = len(base_incs) // SUBSTEPS
    base_end = start
    for inc in base_incs:  # where the pushes take the base (exactly, no odometry)
        base_end = push_base(robot.drive, base_end, *inc)
    path, s_arm = _hand_path(lead, planar_pose(*base_end))
    arm_start = int(round(rng.uniform(0.4, 0.7) * n_base_samples)) if n_base_samples else 0
    theta = home.copy()
    for k in range(max(n_base_samples, arm_start + len(s_arm))):
        for inc in base_incs[k * SUBSTEPS : (k + 1) * SUBSTEPS]:
            rec.move(*inc)
        j = k - arm_start
        if j < 0:
            rec.record(home, lead.g_open, 0, 0.0, T_handle0)
            continue
        s = float(s_arm[min(j, len(s_arm) - 1)])
        if s >= 1.0 - 1e-12 and k >= n_base_samples - 1:
            break  # this sample is at the pre-grasp pose: it opens the insert phase
        T = planar_pose(*rec.base) @ path.T_base_hand(s)
        th, err = arm_ik(robot, rec.base, [theta, home + s * (plan.theta_pre - home)], T)
        if err > 5 * IK_OK:  # a person would not force it: take the joint-space blend
            th = np.clip(theta + 0.5 * (plan.theta_pre - theta), robot.lower, robot.upper)
        theta = th
        rec.record(theta, lead.g_open, 0, 0.0, T_handle0)
    lead.theta = theta


# -- 1: insert -----------------------------------------------------------------------------


def insert(lead: Lead) -> Config:
    """Phase 1: the hand from the pre-grasp onto the handle, then the gripper closes.  Returns
    the posture in which the teacher grasped (comfortable: the reference of what follows)."""
    rng, robot, rec, plan = lead.rng, lead.robot, lead.rec, lead.plan
    fr = np.concatenate(([0.0], insert_fractions(rng, int(rng.integers(2, 4)))))
    n_settle = int(rng.integers(0, 2))
    n_close = int(rng.integers(1, 3))
    lead.offsets = compliance_offsets(rng, 400, lead.style)
    lead.n_offset = 0
    T_handle0 = lead.T_world_handle(0.0)
    theta = lead.theta
    for k, f in enumerate(fr):
        T = plan.T_grasp @ make_pose(t=(0.0, 0.0, -PRE_GRASP * (1.0 - f)))
        if k == len(fr) - 1:
            T = T @ lead.offset()
        theta = reach(
            robot, rec, [theta, plan.theta_grasp], T, lead.clearance, 40, plan.theta_grasp, 0.3
        )
        rec.record(theta, lead.g_open, 1, 0.0, T_handle0)
    g_open, g_closed = lead.g_open, lead.g_closed
    for j in range(n_settle + n_close):
        theta, _ = arm_ik(robot, rec.base, [theta], plan.T_grasp @ lead.next_offset())
        if j < n_settle:
            g = g_open
        else:
            a = (j - n_settle + 1) / (n_close + 1)
            g = g_open + a * (g_closed - g_open) + rng.normal(0.0, 0.003)
        rec.record(theta, float(np.clip(g, g_closed + 0.002, g_open)), 1, 0.0, T_handle0)
    lead.theta = theta
    return theta.copy()


# -- 2: handle -----------------------------------------------------------------------------


def _opening_schedule(lead: Lead, opening: float) -> tuple[FloatArray, int]:
    """The furniture's joint coordinate at every integration step of the opening (holds at
    both ends, a bell-shaped speed, maybe a pause), and the logging periods held at the end."""
    rng, style = lead.rng, lead.style
    pts = np.array([lead.T_world_handle(float(q))[:3, 3] for q in np.linspace(0.0, opening, 60)])
    L = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
    n_open = max(4, int(math.ceil(L / rng.uniform(*style.opening_speed) / lead.period)))
    pause = lead.pause(3, style.pause_prob) * SUBSTEPS
    prof = speed_profile((n_open + pause // SUBSTEPS) * SUBSTEPS, rng, style, pause)
    n_hold0, n_hold1 = int(rng.integers(1, 3)), int(rng.integers(1, 3))
    q_sub = np.concatenate(
        (np.zeros(n_hold0 * SUBSTEPS), opening * prof[1:], np.full(n_hold1 * SUBSTEPS, opening))
    )
    return q_sub, n_hold1


class _Pull:
    """The teacher pulling the handle along the schedule, one logging period at a time, and
    holding it where the arm cannot follow or the board would hit the robot."""

    def __init__(self, lead: Lead, theta_ref: Config, n_hold: int) -> None:
        self.lead = lead
        self.theta_ref = theta_ref
        self.n_hold = n_hold
        self.q_reached = 0.0
        self.lost = False
        self.n_left = 0

    def _follow(self, q: float, iters: int, T_offset: Pose | None) -> float:
        lead = self.lead
        lead.clearance.set_q(q)
        T = lead.T_world_handle(q) if T_offset is None else lead.T_world_handle(q) @ T_offset
        return whole_body(lead.robot, lead.rec, T, lead.clearance, iters, self.theta_ref, 0.3, 0.3)

    def _blocked(self, qf: float, q_good: Config) -> bool:
        """A person stops when the board would hit the robot or the arm is at its stops."""
        robot, rec, clearance = self.lead.robot, self.lead.rec, self.lead.clearance
        return qf > self.q_reached and (
            clearance(rec.base) < -_TOUCH
            or robot.limit_margin(rec.q_now) < min(_STOP_MARGIN, robot.limit_margin(q_good))
        )

    def period(self, q_steps: FloatArray, theta: Config) -> tuple[Config, bool]:
        """Follow one logging period's ``SUBSTEPS`` joint coordinates and record its sample.
        Returns the arm posture and whether the teacher is done."""
        lead = self.lead
        rec = lead.rec
        rec.journal = []
        theta_good = theta.copy()
        q_good = rec.q_now
        for q in q_steps[:-1]:
            self._follow(float(q) if not self.lost else self.q_reached, 4, None)
        qf = float(q_steps[-1]) if not self.lost else self.q_reached
        err = self._follow(qf, 40, lead.next_offset())
        th = rec.theta.copy()
        blocked = self._blocked(qf, q_good)
        if (err > IK_LOST or blocked) and not self.lost:
            # the teacher cannot pull further (the arm cannot follow, or the board would hit
            # the robot): back to where the hand was last held
            self.lost = True
            qf = self.q_reached
            lead.clearance.set_q(qf)
            rec.undo(rec.journal)
            T = lead.T_world_handle(qf) @ lead.offset()
            th, err = arm_ik(lead.robot, rec.base, [theta_good], T)
            self.n_left = self.n_hold
        elif not self.lost:
            self.q_reached = max(self.q_reached, qf)
        rec.record(th, lead.g_closed, 2, qf, lead.T_world_handle(qf))
        if self.lost:
            self.n_left -= 1
            return th, self.n_left <= 0
        return th, False


def handle(lead: Lead, theta_ref: Config, opening: float) -> float:
    """Phase 2: open the furniture towards ``opening`` holding the handle, the base pushed or
    pulled along whenever the arm gets stretched or cramped.  Returns the joint coordinate the
    furniture is left at."""
    q_sub, n_hold1 = _opening_schedule(lead, opening)
    lead.next_offset()
    lead.rec.record(lead.theta, lead.g_closed, 2, 0.0, lead.T_world_handle(0.0))
    pull = _Pull(lead, theta_ref, n_hold1)
    theta = lead.theta
    for k in range(len(q_sub) // SUBSTEPS):
        theta, done = pull.period(q_sub[k * SUBSTEPS : (k + 1) * SUBSTEPS], theta)
        if done:
            break
    lead.theta = theta
    if max(lead.rec.furniture_q) <= 0.0:
        raise Unreachable(f"{lead.robot.name}: the teacher could not open the furniture at all")
    return float(lead.rec.furniture_q[-1])


# -- 3: release ----------------------------------------------------------------------------


def release(lead: Lead, theta_ref: Config, q_open: float) -> Pose:
    """Phase 3: open the gripper, then pull the hand :data:`PRE_GRASP` back out.  Returns the
    handle's pose ``T_world_handle`` the furniture is left at."""
    rng, robot, rec, clearance = lead.rng, lead.robot, lead.rec, lead.clearance
    g_open, g_closed = lead.g_open, lead.g_closed
    clearance.set_q(q_open)
    T_rel = lead.T_world_handle(q_open)
    theta = lead.theta
    n_gopen = int(rng.integers(1, 3))
    for j in range(n_gopen):
        a = (j + 1) / (n_gopen + 1)
        T = T_rel @ lead.next_offset()
        theta = reach(robot, rec, [theta], T, clearance, 40, theta_ref, 0.3)
        g = g_closed + a * (g_open - g_closed) + rng.normal(0.0, 0.003)
        rec.record(theta, float(np.clip(g, g_closed + 0.002, g_open - 0.002)), 3, q_open, T_rel)
    for f in insert_fractions(rng, int(rng.integers(2, 4))):
        T = T_rel @ make_pose(t=(0.0, 0.0, -PRE_GRASP * f))
        theta = reach(robot, rec, [theta], T, clearance, 60, theta_ref, 0.5)
        rec.record(theta, g_open, 3, q_open, T_rel)
    lead.theta = theta
    return T_rel


# -- 4: return -----------------------------------------------------------------------------


def _backoff(lead: Lead, points: Points3, intrinsics: CameraIntrinsics) -> float:
    """How far (m) to back the base off for the camera to see ``points`` (WORLD) with the arm
    at rest, keeping clear of the furniture (0 when it need not or cannot move)."""
    robot, rec = lead.robot, lead.rec
    if not robot.drive.mobile or robot.camera_frame is None:
        return 0.0
    for d in np.arange(0.0, 1.21, 0.1):
        b = advance(rec.base, -d, 0.0, 0.0, robot.drive)
        T_world_camera = robot.camera_pose(np.concatenate((b, lead.home)))
        margin = 15.0 * intrinsics.width / 640
        if in_image(intrinsics, T_world_camera, points, margin) and lead.clearance(b) > 0.0:
            return float(d)
    return 0.0


def return_to_rest(
    lead: Lead, q_open: float, T_rel: Pose, points: Points3, intrinsics: CameraIntrinsics
) -> None:
    """Phase 4: the hand a little further out, then the arm back to rest, the base backed off
    meanwhile until the camera sees ``points`` (WORLD, the opened furniture)."""
    rng, robot, rec, home, g_open = lead.rng, lead.robot, lead.rec, lead.home, lead.g_open
    theta = lead.theta
    T = T_rel @ make_pose(t=(0.0, 0.0, -PRE_GRASP - rng.uniform(0.02, 0.06)))
    th, err = arm_ik(robot, rec.base, [theta], T)
    if err < 5 * IK_OK:
        theta = th
    rec.record(theta, g_open, 4, q_open, T_rel)
    back = _backoff(lead, points, intrinsics)
    n_ret = max(6, int(math.ceil(rng.uniform(2.4, 4.0) / lead.period)))
    back_incs = np.zeros((0, 3))
    if back > 0.0:
        goal = advance(rec.base, -back, 0.0, 0.0, robot.drive)
        back_incs = lead.pushes_to(rec.base, goal, back)
    pause = lead.pause(2, 0.5 * lead.style.pause_prob)
    s_ret = speed_profile(n_ret + pause, rng, lead.style, pause)[1:]
    th_start = theta.copy()
    for k in range(max(len(s_ret), len(back_incs) // SUBSTEPS)):
        for inc in back_incs[k * SUBSTEPS : (k + 1) * SUBSTEPS]:
            rec.move(*inc)
        s = float(s_ret[min(k, len(s_ret) - 1)])
        s = 3 * s**2 - 2 * s**3 if s < 1.0 else 1.0
        theta = th_start + s * (home - th_start)
        rec.record(theta, g_open, 4, q_open, T_rel)
    for _ in range(int(rng.integers(1, 3))):
        rec.record(home, g_open, 4, q_open, T_rel)
    lead.theta = theta
