"""Arm-only inverse kinematics at a fixed base, as the stages choosing base poses ask it.

In: a hand pose ``T_world_hand`` (world) and a configuration whose base stays put.  Out: a
configuration whose hand is there within the joint limits, or None.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from imfurn._types import Config, FloatArray, Pose
from imfurn.robot import MobileManipulator

__all__ = ["ArmReach"]


class ArmReach:
    """Arm IK of ``robot`` with ``ik_iters`` iterations per seed."""

    def __init__(self, robot: MobileManipulator, ik_iters: int) -> None:
        self.robot, self.ik_iters = robot, ik_iters

    def solve(
        self, T: Pose, q: Config, seeds: Sequence[FloatArray], margin: float = 0.0
    ) -> Config | None:
        """Arm-only IK of ``T`` (world) at ``q``'s base from each seed; the first converged
        solution within the joint limits (``margin`` inside), else None."""
        r = self.robot
        for th in seeds:
            qs = np.concatenate((q[:3], th))
            sol, ok, _ = r.ik(T, qs, max_iter=self.ik_iters, tol=1e-5)
            if ok and r.limit_margin(sol) >= margin:
                return sol
        return None

    def seeds(self, T: Pose, q: Config) -> list[FloatArray]:
        """Arm seeds for IK near ``T``: a whole-body solution from ``q``, ``q``'s own arm and
        the rest pose.

        ``q``'s arm comes before the rest pose: a robot that already holds the grasp (a fixed
        base started where a mobile plan would stand) must not depend on whether damped least
        squares from the rest pose happens to land inside the joint limits, which varies with
        the BLAS kernel and the library versions.
        """
        r = self.robot
        seeds = [np.asarray(q[3:], dtype=np.float64).copy()]
        if not np.allclose(seeds[0], r.neutral_arm()):
            seeds.append(r.neutral_arm())
        if r.drive.mobile:
            qs, ok, _ = r.ik(T, q, move_base=True, max_iter=150)
            if ok:
                seeds.insert(0, qs[3:])
        return seeds

    def standoff(
        self, T: Pose, q: Config, distances: Sequence[float]
    ) -> tuple[Config, Pose, float] | None:
        """The arm at ``q``'s base with the hand backed off from ``T`` along its approach axis
        (z) by the first of ``distances`` it reaches (seeds: ``q``'s arm, the rest pose): the
        configuration, that hand pose and the distance; None when it reaches none."""
        for distance in distances:
            T_pre = T.copy()
            T_pre[:3, 3] -= distance * T[:3, 2]
            pre = self.solve(T_pre, q, [q[3:], self.robot.neutral_arm()])
            if pre is not None:
                return pre, T_pre, distance
        return None

    def straight_in(self, T: Pose, pre: Config, distance: float, q_end: Config) -> list[Config]:
        """Five Cartesian steps of the hand from ``distance`` back along ``T``'s approach axis
        (the configuration ``pre``) in to ``T``; the last one is ``q_end`` itself."""
        out: list[Config] = []
        q = pre
        for f in np.linspace(0.0, 1.0, 6)[1:]:
            T_k = T.copy()
            T_k[:3, 3] -= (1.0 - f) * distance * T[:3, 2]
            q, _, _ = self.robot.ik(T_k, q, max_iter=self.ik_iters, tol=1e-5)
            out.append(q)
        out[-1] = q_end.copy()
        return out

    def drive_in(
        self, q_back: Config, q_init: Config, pre: Config, T_pre: Pose
    ) -> tuple[list[Config], bool]:
        """Poses of the straight drive from the backed-off base ``q_back`` to ``q_init``'s
        base, the arm moving the hand in along its approach axis to the pre-grasp ``T_pre``
        (world) as the base closes in -- a base turned away from the handle would otherwise
        sweep the hand sideways past the board -- or, when the arm cannot, keeping the
        pre-grasp posture ``pre``.  Steps of at most 2 cm; the last pose is ``pre``.
        Returns the poses and whether the hand was kept on its approach axis."""
        d = float(np.linalg.norm(q_init[:2] - q_back[:2]))
        n = max(1, int(math.ceil(d / 0.02)))
        held = [pre]
        for i in range(n - 1, -1, -1):  # from the handling pose backwards
            qb = pre.copy()
            qb[:3] = q_back[:3] + (q_init[:3] - q_back[:3]) * (i / n)
            qb[3:] = held[-1][3:]
            T = T_pre.copy()
            T[:3, 3] -= d * (1.0 - i / n) * T_pre[:3, 2]
            sol, ok, _ = self.robot.ik(T, qb, max_iter=self.ik_iters, tol=1e-4)
            if not ok:
                return [np.concatenate((q_back[:3], pre[3:])), pre], False
            held.append(sol)
        return held[::-1], True
