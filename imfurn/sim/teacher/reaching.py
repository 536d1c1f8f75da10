"""Reaching: the arm posture (and, when the arm alone cannot, the base push) that puts the hand
where the person leads it.

In: a target ``T_world_hand`` and the :class:`~imfurn.sim.teacher.recorder.Recorder` (true base
in the ``world`` frame).  Out: arm postures and IK errors (norm of the 6-vector, m and rad); a
whole-body step moves the base through the recorder, so the odometry sees every motion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from imfurn._types import FloatArray, Pose, Vec3
from imfurn.robot import MobileManipulator
from imfurn.sim.teacher.clearance import Clearance
from imfurn.sim.teacher.recorder import Recorder, advance, body_push

__all__ = ["IK_LOST", "IK_OK", "ArmReach", "arm_ik", "arm_reach", "reach", "whole_body"]

IK_OK = 2e-3
"""Accepted IK error (norm of the 6-vector log error: ~2 mm / 0.1 degree)."""
IK_LOST = 8e-3
"""Beyond this IK error the teacher gives up following the handle."""
CLEAR = 0.08
"""The teacher keeps the base this far (m) from the furniture when it can."""


@dataclass(frozen=True)
class ArmReach:
    """Where the arm starts and how far it reaches: ``shoulder`` (the first arm joint in the
    ``base`` frame, arm at rest) and ``radius`` (m), the largest hand distance from it."""

    shoulder: Vec3
    radius: float

    def can_reach(self, p_base: Vec3, margin: float = 0.0) -> bool:
        """Whether the ``base``-frame point is within the reach (a necessary condition)."""
        return not float(np.linalg.norm(p_base - self.shoulder)) > self.radius - margin


def arm_reach(robot: MobileManipulator, n: int = 256, seed: int = 12345) -> ArmReach:
    """The arm's reach from ``n`` random arm postures within the joint limits (seeded: the
    same robot gives the same reach): a cheap necessary condition for reaching a point."""
    rng = np.random.default_rng(seed)
    jid = robot.model.getJointId(robot.arm_joint_names[0])
    th = rng.uniform(robot.lower, robot.upper, (n, robot.n_arm))
    P = np.array([robot.hand_pose_base(t)[:3, 3] for t in th])
    pin.forwardKinematics(robot.model, robot.data, robot.model_q(robot.neutral_arm()))
    shoulder = np.asarray(robot.data.oMi[jid].translation, dtype=np.float64).copy()
    return ArmReach(shoulder, float(np.max(np.linalg.norm(P - shoulder, axis=1))))


def pose_error(T: Pose, T_target: Pose) -> FloatArray:
    """6-vector (position, rotation vector) from T to T_target, world axes."""
    e = np.empty(6)
    e[:3] = T_target[:3, 3] - T[:3, 3]
    e[3:] = pin.log3(T_target[:3, :3] @ T[:3, :3].T)
    return e


def arm_ik(
    robot: MobileManipulator, base: FloatArray, seeds: list[FloatArray], T: Pose
) -> tuple[FloatArray, float]:
    """Arm-only IK for ``T_world_hand = T`` with the base at ``base``: best of the seeds."""
    best_th, best_err = seeds[0], math.inf
    for th0 in seeds:
        q, _, err = robot.ik(T, np.concatenate((base, th0)), max_iter=80)
        if err < best_err:
            best_th, best_err = q[3:].copy(), err
        if err < IK_OK:
            break
    return best_th, best_err


def reach(
    robot: MobileManipulator,
    rec: Recorder,
    seeds: list[FloatArray],
    T: Pose,
    clearance: Clearance,
    iters: int,
    theta_ref: FloatArray,
    base_weight: float,
) -> FloatArray:
    """The arm posture that puts the hand at ``T``: the arm alone from ``seeds`` when it can,
    else the whole body (the base moves through ``rec``, as a person leading the robot would
    push it along).  The first seed is the current posture."""
    th, err = arm_ik(robot, rec.base, seeds, T)
    if err <= IK_OK:
        return th
    rec.theta = seeds[0]
    whole_body(robot, rec, T, clearance, iters, theta_ref, base_weight, 0.3)
    return rec.theta


def _posture_task(
    robot: MobileManipulator, th: FloatArray, theta_ref: FloatArray, gain: float
) -> FloatArray:
    """(nu,) secondary task: pull the arm towards ``theta_ref``, push it away from its joint
    limits (norm at most 0.05; nothing for the base)."""
    k = robot.drive.nu
    z = np.zeros(robot.nu)
    span = np.maximum(robot.upper - robot.lower, 1e-6)
    m = np.minimum(0.15 * span, 0.3)
    g = (th - theta_ref) - 3.0 * np.maximum(0.0, m - (th - robot.lower))
    g += 3.0 * np.maximum(0.0, m - (robot.upper - th))
    z[k:] = -gain * g
    zn = float(np.linalg.norm(z))
    if zn > 0.05:
        z *= 0.05 / zn
    return z


def _clearance_task(rec: Recorder, clearance: Clearance, phi: float) -> FloatArray:
    """(k,) base inputs that back the base off the furniture (the moving board included)
    while it is closer than :data:`CLEAR`; zero otherwise."""
    drive = rec.drive
    out = np.zeros(drive.nu)
    c0 = clearance(rec.base)
    if c0 >= CLEAR:
        return out
    push = min(0.02, 0.02 * (CLEAR - c0) / CLEAR + 0.005)
    dirs = [(1.0, 0.0), (0.0, 1.0)] if drive.holonomic else [(1.0, 0.0)]
    for col, (f, lft) in enumerate(dirs):
        gp = clearance(advance(rec.base, 0.01 * f, 0.01 * lft, 0.0, drive))
        gm = clearance(advance(rec.base, -0.01 * f, -0.01 * lft, 0.0, drive))
        grad = (gp - gm) / 0.02
        if drive.holonomic:  # the inputs are in world axes
            c, sn = math.cos(phi), math.sin(phi)
            out[0] += push * grad * (c * f - sn * lft)
            out[1] += push * grad * (sn * f + c * lft)
        else:
            out[col] += push * float(np.sign(grad)) * min(1.0, abs(grad))
    return out


def _limited_step(
    robot: MobileManipulator,
    J: FloatArray,
    e: FloatArray,
    z: FloatArray,
    w: FloatArray,
    th: FloatArray,
) -> FloatArray:
    """(nu,) weighted damped least-squares step towards the hand error ``e`` with ``z`` in
    the task's null space; joints at (or that would pass) a limit are dropped from it."""
    k = robot.drive.nu
    blocked = np.zeros(robot.nu, dtype=bool)
    blocked[k:] = ((th <= robot.lower + 1e-6) & (z[k:] <= 0)) | (
        (th >= robot.upper - 1e-6) & (z[k:] >= 0)
    )
    for _ in range(3):
        Wb = np.where(blocked, 0.0, w)
        JW = J * Wb
        A = JW @ J.T + 1e-4 * np.eye(6)
        Jp = JW.T @ np.linalg.inv(A)  # weighted damped pseudo-inverse (nu, 6)
        zb = np.where(blocked, 0.0, z)
        u = Jp @ e + (zb - Jp @ (J @ zb))
        u[blocked] = 0.0
        th_new = th + u[k:]
        over = ((th_new < robot.lower) & (u[k:] < 0)) | ((th_new > robot.upper) & (u[k:] > 0))
        if not over.any():
            break
        blocked[k:] |= over
    norm = float(np.linalg.norm(u))
    if norm > 0.1:
        u *= 0.1 / norm
    return u


def _push_if_clear(rec: Recorder, clearance: Clearance, u: FloatArray, phi: float) -> None:
    """Push the base by its part of the step ``u`` unless that runs it into the furniture."""
    fwd, lft, dphi = body_push(rec.drive, phi, u)
    nxt = advance(rec.base, fwd, lft, dphi, rec.drive)
    if abs(fwd) + abs(lft) + abs(dphi) > 0.0 and clearance(nxt) >= min(0.0, clearance(rec.base)):
        rec.move(fwd, lft, dphi)


def whole_body(
    robot: MobileManipulator,
    rec: Recorder,
    T: Pose,
    clearance: Clearance,
    iters: int = 40,
    theta_ref: FloatArray | None = None,
    base_weight: float = 1.0,
    posture_gain: float = 0.3,
    tol: float = 0.5 * IK_OK,
) -> float:
    """Weighted damped least squares over base + arm towards ``T_world_hand = T``.

    The base moves only as its strategy allows (``J = J_full S(phi)``, paper eq. 2) and
    through ``rec``; ``base_weight`` scales how readily it moves for the hand task.  With
    ``theta_ref``, a secondary task in the null space of the hand task pulls the arm towards
    that posture and away from its joint limits, which moves the base whenever the arm gets
    stretched or cramped — what a person leading the robot does — and keeps the base clear of
    the furniture.  Returns the final error (norm of the 6-vector, m and rad).
    """
    k = robot.drive.nu
    q = rec.q_now
    err = math.inf
    w = np.ones(robot.nu)
    w[:k] = base_weight
    for it in range(iters):
        e = pose_error(robot.hand_pose(q), T)
        err = float(np.linalg.norm(e))
        th = q[3:]
        z = np.zeros(robot.nu)
        if theta_ref is not None:
            z = _posture_task(robot, th, theta_ref, posture_gain)
            if k:
                z[:k] += _clearance_task(rec, clearance, q[2])
        if err < tol and (theta_ref is None or float(np.linalg.norm(z)) < 1e-3 or it >= 3):
            break
        J = robot.whole_body_jacobian(q).copy()
        u = _limited_step(robot, J, e, z, w, th)
        if k:
            _push_if_clear(rec, clearance, u, q[2])
        q = np.concatenate((rec.base, np.clip(th + u[k:], robot.lower, robot.upper)))
    rec.theta = q[3:].copy()
    return err
