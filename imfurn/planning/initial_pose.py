"""The initial handling pose: base poses from which the arm holds the grasp, ranked by ``C``.

In: the task, the robot's start ``q0``, the grasp ``T_world_hand`` (world), the static
obstacles, the board's footprint when closed and, optionally, its footprints and the hand
targets over the whole opening.  Out: :class:`Candidate` configurations (hand at the grasp),
best first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from imfurn._types import Config, FloatArray, Pose, Poses
from imfurn.geometry import convex_signed_distance
from imfurn.planning.clearance import platform_clearance, point_clearance
from imfurn.planning.config import InitialPoseConfig
from imfurn.planning.manipulability import Manipulability
from imfurn.planning.maps import Map2D
from imfurn.planning.reach import ArmReach
from imfurn.planning.task import TaskGeometry, planar_hand
from imfurn.robot import MobileManipulator
from imfurn.robot.kinematics import arm_reach

__all__ = ["Candidate", "InitialPose"]


@dataclass
class Candidate:
    """An initial handling pose ``q``, its ``C``, platform clearance (m), score (lower is
    better) and ring position ``(radius, bearing, heading offset)``."""

    q: Config
    C: float
    clearance: float
    score: float
    tag: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass
class _Ring:
    """Base poses on the ring around the grasp that are worth an IK, in IK order."""

    qs: list[Config]
    tags: list[tuple[float, float, float]]
    penalties: list[float]


class InitialPose:
    """Chooses initial handling poses for ``robot`` (see :meth:`candidates`).

    ``front`` keeps the one straight in front of the grasp (a baseline); ``pregrasp`` is the
    approach's standoff a candidate should leave room for.
    """

    def __init__(
        self,
        robot: MobileManipulator,
        manip: Manipulability,
        reach: ArmReach,
        cfg: InitialPoseConfig,
        *,
        clearance_min: float,
        pregrasp: float,
        front: bool,
    ) -> None:
        self.robot, self.manip, self.reach, self.cfg = robot, manip, reach, cfg
        self.clearance_min, self.pregrasp, self.front = clearance_min, pregrasp, front
        self.shoulder, self.arm_length = arm_reach(robot)

    def candidates(
        self,
        task: TaskGeometry,
        q0: Config,
        T_grasp: Pose,
        obstacles: Map2D,
        quad0: FloatArray,
        sweep: FloatArray | None = None,
        path: Poses | None = None,
    ) -> list[Candidate]:
        """Base poses that reach ``T_grasp`` (world) collision-free, best ``C`` first.

        ``sweep`` (L, 4, 2): the board's footprints over the whole opening; ``path``
        (L, 4, 4): the hand targets over the opening (``path[0]`` at the grasp), with which
        each candidate is scored by its carried motion (:meth:`carry_prediction`).  A
        fixed-base robot has one candidate: where it stands.
        """
        if self.robot.drive.mobile:
            ring = self._ring(task, T_grasp, obstacles, quad0, sweep, path)
        else:
            ring = _Ring([q0.copy()], [(0.0, 0.0, 0.0)], [0.0])
        if not ring.qs:
            return []
        solved = self._solve(ring, T_grasp, obstacles, quad0)
        if not solved:
            return []
        out = self._scored(solved, sweep)
        if self.front:
            out.sort(key=lambda c: (abs(c.tag[2]), abs(c.tag[0] - 0.6)))
        else:
            out.sort(key=lambda c: c.score)
        return out

    def _ring(
        self,
        task: TaskGeometry,
        T_grasp: Pose,
        obstacles: Map2D,
        quad0: FloatArray,
        sweep: FloatArray | None,
        path: Poses | None,
    ) -> _Ring:
        """Candidates on a ring around the grasp (``candidate_radii`` x
        ``candidate_bearings_deg`` from the board normal) facing the grasp give or take
        ``candidate_headings_deg``, with clearance (board closed) and in reach of the
        shoulder, ordered by a comfortable reach, small offsets and their carried motion;
        at most ``max_ik_candidates``."""
        cfg, r = self.cfg, self.robot
        n_b = task.T_world_furniture[:2, 0]
        n_b = n_b / np.linalg.norm(n_b)
        rad = np.asarray(cfg.candidate_radii)
        bea = np.radians(cfg.candidate_bearings_deg)
        hed = np.radians(cfg.candidate_headings_deg)
        R_, B_, H_ = np.meshgrid(rad, bea, hed, indexing="ij")
        R_, B_, H_ = R_.ravel(), B_.ravel(), H_.ravel()
        ang = math.atan2(n_b[1], n_b[0]) + B_
        P = T_grasp[:2, 3] + R_[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        face = ang + np.pi + H_
        clear = point_clearance(obstacles, P, quad0, r.footprint_radius)
        dist = self._shoulder_distance(P, face, T_grasp)
        keep = (clear >= self.clearance_min + 0.01) & (dist <= 0.97 * self.arm_length)
        if self.front:
            keep &= np.abs(B_) < 1e-9  # straight in front of the grasp, as a person stands
        idx = np.flatnonzero(keep)
        carry = np.zeros(len(P))
        if path is not None and sweep is not None and not self.front and idx.size:
            c_clear, c_slip = self.carry_prediction(
                np.column_stack((P[idx], face[idx])), path, obstacles, sweep
            )
            carry[idx] = self.carry_penalty(c_clear, c_slip)
        # prefer a comfortable reach, small bearings / heading offsets and a base the
        # carried motion keeps clear for the IK budget
        pref = (
            np.abs(dist[idx] / self.arm_length - 0.6)
            + 0.1 * np.abs(B_[idx])
            + 0.1 * np.abs(H_[idx])
            + 4.0 * carry[idx]
        )
        idx = idx[np.argsort(pref)][: cfg.max_ik_candidates]
        return _Ring(
            [r.configuration(P[i, 0], P[i, 1], face[i], r.neutral_arm()) for i in idx],
            [(float(R_[i]), float(B_[i]), float(H_[i])) for i in idx],
            [float(carry[i]) for i in idx],
        )

    def _shoulder_distance(self, P: FloatArray, face: FloatArray, T_grasp: Pose) -> FloatArray:
        """Distance (m) from the shoulder of a base at ``P`` (N, 2) facing ``face`` (N,) to
        the grasp."""
        sh = self.shoulder
        cs, sn = np.cos(face), np.sin(face)
        shx = P[:, 0] + cs * sh[0] - sn * sh[1]
        shy = P[:, 1] + sn * sh[0] + cs * sh[1]
        return np.sqrt(
            (shx - T_grasp[0, 3]) ** 2 + (shy - T_grasp[1, 3]) ** 2 + (sh[2] - T_grasp[2, 3]) ** 2
        )

    def _solve(
        self, ring: _Ring, T_grasp: Pose, obstacles: Map2D, quad0: FloatArray
    ) -> list[tuple[Config, float, float, tuple[float, float, float]]]:
        """Arm IK at each ring pose (seeded by the last solutions); the converged with
        clearance, as ``(q, clearance, penalty, tag)``."""
        r = self.robot
        seeds = self.reach.seeds(T_grasp, ring.qs[0])
        out = []
        for q, tag, pen in zip(ring.qs, ring.tags, ring.penalties, strict=True):
            sol = self.reach.solve(T_grasp, q, seeds)
            if sol is None:
                continue
            seeds = [sol[3:], *seeds[:2]]
            c = float(platform_clearance(r, obstacles, sol[None], quad0[None])[0])
            if r.drive.mobile and c < self.clearance_min:
                continue
            if not self._pregrasp_reachable(T_grasp, sol):
                pen += 1.0  # the approach could not come in along the hand's axis: last
            out.append((sol, c, pen, tag))
        return out

    def _scored(
        self,
        solved: list[tuple[Config, float, float, tuple[float, float, float]]],
        sweep: FloatArray | None,
    ) -> list[Candidate]:
        """Candidates scored by ``C`` (configured mode), a penalty for small clearance and,
        with ``sweep``, for standing inside the board's sweep (``sweep_penalty``)."""
        r, cm = self.robot, self.clearance_min
        Cs = self.manip.costs(np.array([q[3:] for q, _, _, _ in solved]))
        out = []
        for (q, c, pen, tag), Cv in zip(solved, Cs, strict=True):
            score = pen + (float(Cv) + 2.0 * max(0.0, 0.15 - c))
            if sweep is not None and r.drive.mobile:
                d, _ = convex_signed_distance(np.broadcast_to(q[:2], (len(sweep), 2)), sweep)
                swept_clear = float(d.min()) - r.footprint_radius
                if swept_clear < cm:
                    score += self.cfg.sweep_penalty * (cm - swept_clear)
            out.append(Candidate(q, float(Cv), c, score, tag))
        return out

    def carry_prediction(
        self, bases: FloatArray, path: Poses, obstacles: Map2D, sweep: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Where base poses ``bases`` ``(M, 3)`` (world x, y, heading) would go if each kept
        its pose relative to the hand while the hand follows ``path`` ``(L, 4, 4)`` (world,
        ``path[0]`` the grasp) -- the motion that holds the arm's posture, and so ``C``,
        unchanged.  Returns per base the smallest platform clearance ``(M,)`` (m) to
        ``obstacles`` and the board at each opening (footprints ``sweep`` ``(L, 4, 2)``) and,
        for a nonholonomic base, the sideways slip ``(M,)`` (m) it cannot drive (summed
        lateral displacement in the base frame; zero for omni and fixed bases)."""
        B = np.asarray(bases, dtype=np.float64)
        path = planar_hand(path)  # the hand's motion over the floor, as carried_bases has it
        M, L = len(B), len(path)
        T_world_hand0 = path[0]
        R_hand0_world = T_world_hand0[:3, :3].T
        # base in the grasp frame: T_world_hand0^-1 T_world_base (planar T_world_base)
        c, s = np.cos(B[:, 2]), np.sin(B[:, 2])
        rel_p = (np.column_stack((B[:, :2], np.zeros(M))) - T_world_hand0[:3, 3]) @ R_hand0_world.T
        rel_x = np.column_stack((c, s, np.zeros(M))) @ R_hand0_world.T  # base x, grasp frame
        P = np.einsum("lij,mj->mli", path[:, :3, :3], rel_p) + path[None, :, :3, 3]
        X = np.einsum("lij,mj->mli", path[:, :3, :3], rel_x)
        phi = np.arctan2(X[..., 1], X[..., 0])  # (M, L)
        pts = P[..., :2].reshape(-1, 2)
        sd_map = obstacles.signed_distance(pts).reshape(M, L)
        sd_b, _ = convex_signed_distance(
            pts, np.broadcast_to(sweep[None], (M, L, 4, 2)).reshape(-1, 4, 2)
        )
        clear = np.minimum(sd_map, sd_b.reshape(M, L)).min(axis=1) - self.robot.footprint_radius
        slip = np.zeros(M)
        if not self.robot.drive.holonomic and L > 1:
            d = np.diff(P[..., :2], axis=1)  # (M, L-1, 2)
            h = phi[:, :-1]
            slip = np.abs(-np.sin(h) * d[..., 0] + np.cos(h) * d[..., 1]).sum(axis=1)
        return clear, slip

    def carry_penalty(self, clear: FloatArray, slip: FloatArray) -> FloatArray:
        """Score added for the carried motion's clearance shortfall and sideways slip."""
        cfg = self.cfg
        short = np.maximum(0.0, self.clearance_min + cfg.carry_margin - clear)
        return cfg.carry_clear_weight * short + cfg.carry_slip_weight * slip

    def _pregrasp_reachable(self, T_grasp: Pose, q: Config) -> bool:
        """Whether the arm alone, at ``q``'s base, reaches the pre-grasp ``pregrasp`` back
        along the hand's approach axis from ``T_grasp`` (world)."""
        if self.pregrasp <= 0.0:
            return True
        T_pre = T_grasp.copy()
        T_pre[:3, 3] -= self.pregrasp * T_grasp[:3, 2]
        return self.reach.solve(T_pre, q, [q[3:]]) is not None
