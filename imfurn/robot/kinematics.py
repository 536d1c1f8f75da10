"""Kinematics of a :class:`~imfurn.robot.MobileManipulator` that the planner's inner loop needs.

In: a whole-body configuration ``q = (x, y, phi, theta)``.  Out: the hand's pose in the
**world** (``R_world_hand``, ``p_world_hand``) together with the whole-body Jacobian
``J_full(q) S(phi)`` (6, nu), world axes, from one pinocchio call; and the arm's reach from
its shoulder (base frame).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from imfurn._types import FloatArray, Vec3

if TYPE_CHECKING:
    from imfurn.robot import MobileManipulator

__all__ = ["HandKinematics", "arm_reach"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class HandKinematics:
    """Hand pose and whole-body Jacobian (world axes) of ``robot`` computed together.

    The same quantities as :meth:`MobileManipulator.hand_pose` and
    :meth:`MobileManipulator.whole_body_jacobian` for one forward pass; it shares the robot's
    pinocchio data (not thread-safe).
    """

    def __init__(self, robot: MobileManipulator) -> None:
        self.robot = robot
        self.model, self.data = robot.model, robot.data
        self.hand_id = robot.frame_id(robot.ee_frame)
        self.perm = robot.arm_columns
        self.to_model = robot.model_q  # theta -> pinocchio's q (continuous joints: cos, sin)
        self.drive = robot.drive
        self.nu = robot.nu

    def pose_jacobian(self, q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(R_world_hand (3, 3), p_world_hand (3,), J (6, nu))`` at ``q``; ``J`` as
        :meth:`MobileManipulator.whole_body_jacobian` (columns: base inputs, then joints)."""
        th = self.to_model(q[3:])
        J_arm = pin.computeFrameJacobian(self.model, self.data, th, self.hand_id, _LWA)
        if self.perm is not None:
            J_arm = J_arm[:, self.perm]
        T_base_hand = self.data.oMf[self.hand_id]
        c, s = math.cos(q[2]), math.sin(q[2])
        R_world_base = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        r_xy = R_world_base @ T_base_hand.translation  # hand from the base origin, world axes
        R_world_hand = R_world_base @ T_base_hand.rotation
        p_world_hand = r_xy + (q[0], q[1], 0.0)
        k = self.drive.nu
        J = np.empty((6, self.nu))
        J[:3, k:] = R_world_base @ J_arm[:3]
        J[3:, k:] = R_world_base @ J_arm[3:]
        if k:  # the hand moves with the base: planar velocity, then the lever arm of phi_dot
            B = self.drive.S(q[2])
            J[:, :k] = 0.0
            J[0, :k] = B[0] - r_xy[1] * B[2]
            J[1, :k] = B[1] + r_xy[0] * B[2]
            J[5, :k] = B[2]
        return R_world_hand, p_world_hand, J


def arm_reach(robot: MobileManipulator) -> tuple[Vec3, float]:
    """Shoulder position (the first arm joint, base frame) and the arm's reach from it (m):
    the sum of the distances between successive arm joints' origins and on to the hand."""
    m = robot.model
    ids = [m.getJointId(n) for n in robot.arm_joint_names]
    data = m.createData()
    pin.forwardKinematics(m, data, pin.neutral(m))
    pin.updateFramePlacements(m, data)
    shoulder = data.oMi[min(ids)].translation.copy()
    reach = 0.0
    for jid in sorted(ids)[1:]:
        reach += float(np.linalg.norm(m.jointPlacements[jid].translation))
    hid = robot.frame_id(robot.ee_frame)
    # chained from the last arm joint: the hand frame's parent placement already counted
    reach += float(np.linalg.norm(m.frames[hid].placement.translation))
    return shoulder, max(reach, 0.1)
