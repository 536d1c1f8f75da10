"""The approach: from the robot's start state to the initial handling pose, hand at the grasp.

In: the start ``q0``, the initial handling pose ``q_init`` and the grasp ``T_world_hand``
(world), the static obstacles and the closed board's footprint.  Out: an
:class:`ApproachResult` -- the stream of configurations (the base drives, the arm unfolds,
the hand goes in), its smallest platform clearance, or why there is none.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from imfurn._types import Config, FloatArray, Pose
from imfurn.errors import InputError
from imfurn.planning.clearance import arm_clearance, platform_clearance, segment_clearance
from imfurn.planning.config import ApproachConfig
from imfurn.planning.maps import Map2D
from imfurn.planning.motions import UNFOLD_ORDERS, chain, drive, interp, unfold
from imfurn.planning.reach import ArmReach
from imfurn.robot import MobileManipulator

__all__ = ["Approach", "ApproachResult", "heading_shift"]


@dataclass(frozen=True)
class ApproachResult:
    """The approach stream (from ``q0``), its smallest platform clearance (m; None for a
    fixed base or when it failed early) and the failure reason (None when it worked)."""

    stream: list[Config]
    clearance: float | None
    reason: str | None


@dataclass(frozen=True)
class _DriveIn:
    """Where the arm unfolds (``goal``, backed off from the handling pose), the drive in
    from there and the order the joints unfold in."""

    goal: Config
    poses: list[Config]
    order: str


class Approach:
    """Plans approach streams for ``robot`` (see :meth:`plan`)."""

    def __init__(
        self,
        robot: MobileManipulator,
        reach: ArmReach,
        cfg: ApproachConfig,
        clearance_min: float,
    ) -> None:
        self.robot, self.reach, self.cfg, self.clearance_min = robot, reach, cfg, clearance_min

    def plan(
        self, q0: Config, q_init: Config, T_grasp: Pose, obstacles: Map2D, quad0: FloatArray
    ) -> ApproachResult:
        """The stream from the start state ``q0`` to ``q_init`` (hand at ``T_grasp``): drive
        (arm as at the start), move the arm to a pre-grasp ``pregrasp`` back along the
        approach, go in."""
        p = self.cfg.pregrasp
        found = self.reach.standoff(T_grasp, q_init, (p, 0.5 * p, 0.02))
        if found is None:
            return ApproachResult(
                [q0.copy()], None, "the arm cannot reach the pre-grasp pose in front of the handle"
            )
        pre, T_pre, pregrasp = found
        if not self.robot.drive.mobile:
            stream = [q0.copy(), *interp(q0, pre, 0.05)[1:]]
            stream += self.reach.straight_in(T_grasp, pre, pregrasp, q_init)
            return ApproachResult(stream, None, None)
        head = self._drive_and_unfold(q0, q_init, pre, T_pre, obstacles, quad0)
        if isinstance(head, ApproachResult):
            return head
        stream, q_init, pre = head
        stream += self.reach.straight_in(T_grasp, pre, pregrasp, q_init)
        S = np.array(stream)
        clear = platform_clearance(self.robot, obstacles, S, np.broadcast_to(quad0, (len(S), 4, 2)))
        return ApproachResult(stream, float(np.min(clear)), None)

    def _drive_and_unfold(
        self,
        q0: Config,
        q_init: Config,
        pre: Config,
        T_pre: Pose,
        obstacles: Map2D,
        quad0: FloatArray,
    ) -> tuple[list[Config], Config, Config] | ApproachResult:
        """The drive from ``q0`` to the back-off, the unfolding there and the drive in to the
        pre-grasp; with ``q_init`` and ``pre`` turned by the whole turns the drive ends with
        (headings stay continuous).  A failed :class:`ApproachResult` when no path is found."""
        r = self.robot
        c0 = float(platform_clearance(r, obstacles, q0[None], quad0[None])[0])
        need = min(self.clearance_min, max(0.0, c0 - 1e-3))
        way_in = self._way_in(q0, q_init, pre, T_pre, obstacles, quad0)
        try:
            path = obstacles.shortest_path(
                q0[:2],
                way_in.goal[:2],
                r.footprint_radius,
                clearance=need,
                resolution=self.cfg.path_resolution,
                extra=[quad0],
            )
        except InputError as exc:  # the grid between start and goal would be too large
            return ApproachResult([q0.copy()], c0, f"no base path searched: {exc}")
        if path is None:
            return ApproachResult(
                [q0.copy()],
                c0,
                "no collision-free base path from the start pose to the handling pose "
                "(the robot is boxed in or the way is blocked)",
            )
        stream = [q0.copy(), *drive(r.drive, q0, path, q_init[2])[1:]]
        # the drive ends at q_init's heading up to whole turns: keep phi continuous
        shift = heading_shift(stream[-1][2], q_init[2], len(q_init))
        drive_in = [d + shift for d in way_in.poses]
        # unfold the arm to the drive-in's first posture, then drive in
        qa = np.concatenate((stream[-1][:3], drive_in[0][3:]))
        stream += unfold(stream[-1], qa, 0.05, way_in.order)[1:]
        stream += chain(stream[-1], drive_in[1:], 0.02)
        return stream, q_init + shift, pre + shift

    def _way_in(
        self,
        q0: Config,
        q_init: Config,
        pre: Config,
        T_pre: Pose,
        obstacles: Map2D,
        quad0: FloatArray,
    ) -> _DriveIn:
        """Stand back along the heading, unfold the arm there (away from the furniture), then
        drive straight in to the handling pose: the back-off whose unfolding and drive-in
        keep the arm's links clear of the obstacles wins (links clear first; then a drive-in
        that keeps the hand on its approach axis; then the larger back-off; the joints move
        together unless that sweeps a link into the furniture)."""
        cfg, r = self.cfg, self.robot
        h = np.array([math.cos(q_init[2]), math.sin(q_init[2])])
        best: tuple[tuple, _DriveIn] | None = None
        for back in (cfg.approach_backoff, 0.5 * cfg.approach_backoff, 0.0):
            cand = q_init.copy()
            cand[:2] = q_init[:2] - back * h
            if segment_clearance(r, cand, q_init, obstacles, quad0) < self.clearance_min:
                continue
            drive_in, held = self.reach.drive_in(cand, q_init, pre, T_pre)
            arm0 = np.concatenate((cand[:3], q0[3:]))
            moved_in = held and back > 0.0
            for order in UNFOLD_ORDERS:
                sub = unfold(arm0, drive_in[0], 0.1, order) + drive_in[1:]
                arm_c = arm_clearance(r, np.array(sub), obstacles, quad0, cfg.link_z_min)
                rank = (arm_c >= cfg.arm_clearance_min, moved_in, back, arm_c)
                if best is None or rank > best[0]:
                    best = (rank, _DriveIn(cand, drive_in, order))
                if arm_c >= cfg.arm_clearance_min:
                    if moved_in:
                        return best[1]
                    break
        return best[1] if best is not None else _DriveIn(q_init.copy(), [pre], "together")


def heading_shift(phi_reached: float, phi_planned: float, nq: int) -> FloatArray:
    """The ``(nq,)`` shift of a configuration's heading by the whole turns between
    ``phi_planned`` and the heading a drive reached (zeros elsewhere)."""
    turns = 2 * math.pi * round((phi_reached - phi_planned) / (2 * math.pi))
    return np.r_[0.0, 0.0, turns, np.zeros(nq - 3)]
