"""Store: put an object inside the opening after the handling motion.

In: the task, the last handling configuration ``q_end`` at the final opening ``s_end``, the
static obstacles and the board's footprint at ``s_end`` (world).  Out: a
:class:`StoreResult` -- the stream from ``q_end`` (release the handle, fold the arm, drive to
a base pose that reaches a place point, unfold, go in), the place point and the hand's place
pose (world), and the stream's smallest distance to the furniture the model knows; or why
there is none.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np

from imfurn._types import Config, FloatArray, Pose
from imfurn.planning.approach import heading_shift
from imfurn.planning.clearance import platform_clearance, point_clearance, segment_clearance
from imfurn.planning.collision import Box, RobotCollisionModel
from imfurn.planning.config import ApproachConfig, InitialPoseConfig, StoreConfig
from imfurn.planning.manipulability import Manipulability
from imfurn.planning.maps import Map2D
from imfurn.planning.motions import UNFOLD_ORDERS, chain, drive, interp, unfold
from imfurn.planning.reach import ArmReach
from imfurn.planning.task import TaskGeometry
from imfurn.robot import MobileManipulator

__all__ = ["Store", "StoreResult", "collision_model", "store_clearance"]

_COLLISION_MODELS: weakref.WeakKeyDictionary[MobileManipulator, RobotCollisionModel] = (
    weakref.WeakKeyDictionary()
)


def collision_model(robot: MobileManipulator) -> RobotCollisionModel:
    """The robot's URDF collision shapes (built on first use, shared by the planners of one
    robot)."""
    col = _COLLISION_MODELS.get(robot)
    if col is None:
        col = _COLLISION_MODELS[robot] = RobotCollisionModel(robot)
    return col


def store_clearance(
    col: RobotCollisionModel, stream: list[Config], boxes: list[Box], release: int = 0
) -> float:
    """Smallest distance (m) of the robot's collision shapes over a store ``stream`` to the
    furniture the model knows (``boxes``, :meth:`TaskGeometry.known_boxes` at the final
    opening); the hand's own shapes are left out of the first ``release`` poses (letting go
    of the handle).  It stops at the first pose that collides by more than 3 cm (the distance
    is then not the deepest)."""
    d = math.inf
    # from the end (the place pose, deepest in the furniture), stopping at a collision
    for k in range(len(stream) - 1, -1, -1):
        d = min(d, col.box_distance(stream[k], boxes, skip_hand=k < release)[0])
        if d < -0.03:
            break
    return d


@dataclass(frozen=True)
class StoreResult:
    """The store stream and where it places (world), or the reason it failed."""

    reason: str | None
    stream: list[Config]
    clearance: float | None = None
    place_point: FloatArray | None = None
    T_world_place: Pose | None = None


class Store:
    """Plans store streams for ``robot`` (see :meth:`plan`)."""

    def __init__(
        self,
        robot: MobileManipulator,
        reach: ArmReach,
        fast_manip: Manipulability,
        cfg: StoreConfig,
        *,
        approach: ApproachConfig,
        ring: InitialPoseConfig,
        clearance_min: float,
    ) -> None:
        self.robot, self.reach, self.fast_manip, self.cfg = robot, reach, fast_manip, cfg
        self.approach, self.ring, self.clearance_min = approach, ring, clearance_min

    def plan(
        self,
        task: TaskGeometry,
        q_end: Config,
        s_end: float,
        obstacles: Map2D,
        quad: FloatArray,
    ) -> StoreResult:
        """Release the handle, drive to a base pose that reaches a place point inside the
        opening and put the hand there.  ``quad`` is the board's footprint at the final
        opening ``s_end`` (world)."""
        places = task.place_targets(s_end, self.cfg.place_depth)
        if not places:
            return StoreResult("the opening leaves no room to place an object", [])
        search = _StoreSearch(self, task, q_end, s_end, obstacles, quad)
        for p_w, T_place in places:
            if search.best is not None and search.tried >= self.cfg.store_max_candidates:
                break  # the best so far: it does not keep the clearance (store_clearance)
            if self.robot.drive.mobile:
                search.place_driving(p_w, T_place)
            else:
                done = search.place_fixed(p_w, T_place)
                if done:
                    break
            if search.cleared:
                break
        if search.best is None:
            return StoreResult(search.why, [])
        d, stream, p_w, T_place = search.best
        return StoreResult(None, stream, d, p_w, T_place)

    def place_candidates(
        self,
        T_place: Pose,
        q: Config,
        obstacles: Map2D,
        quad: FloatArray,
        T_world_furniture: Pose,
    ) -> list[Config]:
        """Base poses (with arms) whose hand is at ``T_place`` (world), lowest ``C`` first: a
        whole-body solution from ``q`` or from the best ring pose when it keeps clear, and up
        to two on a ring around the place point facing it."""
        cfg, r = self.ring, self.robot
        n_b = T_world_furniture[:2, 0] / np.linalg.norm(T_world_furniture[:2, 0])
        rad = np.asarray(cfg.candidate_radii)
        bea = np.radians(self.cfg.place_bearings_deg)
        R_, B_ = np.meshgrid(rad, bea, indexing="ij")
        R_, B_ = R_.ravel(), B_.ravel()
        ang = math.atan2(n_b[1], n_b[0]) + B_
        P = T_place[:2, 3] + R_[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        face = ang + np.pi
        clear = point_clearance(obstacles, P, quad, r.footprint_radius)
        idx = np.flatnonzero(clear >= self.clearance_min + 0.01)
        idx = idx[np.argsort(np.abs(B_[idx]) + 0.3 * np.abs(R_[idx] - 0.6))][:10]
        starts = [q] + ([r.configuration(*P[idx[0]], face[idx[0]])] if len(idx) else [])
        out, seeds = self._whole_body(T_place, starts, obstacles, quad)
        seeds.append(r.neutral_arm())
        for i in idx:
            qc = r.configuration(P[i, 0], P[i, 1], face[i], r.neutral_arm())
            sol = self.reach.solve(T_place, qc, [*seeds, q[3:]])
            if sol is not None:
                out.append(sol)
                seeds = [sol[3:], *seeds]
            if len(out) >= 2:
                break
        if out:
            Cs = self.fast_manip.costs(np.array([o[3:] for o in out]))
            out = [out[i] for i in np.argsort(Cs)]
        return out

    def _whole_body(
        self, T_place: Pose, starts: list[Config], obstacles: Map2D, quad: FloatArray
    ) -> tuple[list[Config], list[FloatArray]]:
        """Whole-body solutions from ``starts`` (the current pose, whose arm is stretched out
        to the furniture, and the best ring pose): where one puts the base is a candidate of
        its own when it keeps clear (the ring's bases face the place point; an arm mounted
        off-centre may want the base turned); their arm postures seed the ring's IK."""
        r = self.robot
        out: list[Config] = []
        seeds: list[FloatArray] = []
        for q_start in starts:
            q_wb, ok, _ = r.ik(T_place, q_start, move_base=True, max_iter=150)
            if not ok:
                continue
            seeds.append(q_wb[3:])
            c_wb = float(platform_clearance(r, obstacles, q_wb[None], quad[None])[0])
            if c_wb >= self.clearance_min + 0.01 and r.limit_margin(q_wb) >= 0.0:
                out.append(q_wb)
                break
        return out, seeds


class _StoreSearch:
    """One store search: the stream that lets go and folds the arm, then place poses tried
    in turn, keeping the stream farthest from the furniture (:attr:`best`)."""

    def __init__(
        self,
        store: Store,
        task: TaskGeometry,
        q_end: Config,
        s_end: float,
        obstacles: Map2D,
        quad: FloatArray,
    ) -> None:
        self.s, self.task, self.obstacles, self.quad = store, task, obstacles, quad
        r = store.robot
        self.col = collision_model(r)
        self.boxes = task.known_boxes(s_end)
        self.stream, self.release = self._release(q_end)
        q = self.q = self.stream[-1]
        self.rest = np.concatenate((q[:3], r.neutral_arm()))
        self.folded, self.d_fold = self._fold() if r.drive.mobile else ([], -math.inf)
        c_now = float(platform_clearance(r, obstacles, q[None], quad[None])[0])
        self.need = min(store.clearance_min, max(0.0, c_now - 1e-3))
        self.best: tuple[float, list[Config], FloatArray, Pose] | None = None
        self.why = "no collision-free base pose reaches the place point inside the opening"
        self.tried = 0  # place poses whose streams were checked: the search is bounded

    @property
    def cleared(self) -> bool:
        return self.best is not None and self.best[0] >= self.s.cfg.store_link_clearance

    def _offer(self, d: float, stream: list[Config], p_w: FloatArray, T_place: Pose) -> None:
        if self.best is None or d > self.best[0]:
            self.best = (d, stream, p_w, T_place)

    def _release(self, q_end: Config) -> tuple[list[Config], int]:
        """Back off along the hand's approach axis, in Cartesian steps of <= 2 cm; the
        stream and how many of its poses have the hand at the handle."""
        r, pregrasp = self.s.robot, self.s.approach.pregrasp
        T_hand = r.hand_pose(q_end)
        stream = [q_end.copy()]
        n_rel = max(1, int(math.ceil(pregrasp / 0.02)))
        for k in range(1, n_rel + 1):
            T_rel = T_hand.copy()
            T_rel[:3, 3] -= pregrasp * (k / n_rel) * T_hand[:3, 2]
            sol, ok, _ = r.ik(T_rel, stream[-1], max_iter=self.s.reach.ik_iters, tol=1e-4)
            if not ok:
                break
            stream.append(sol)
        return stream, len(stream)

    def _fold(self) -> tuple[list[Config], float]:
        """Fold the arm to rest where it let go: the joints together unless that sweeps a
        link into the open board, then one after the other."""
        folded: list[Config] = []
        d_fold = -math.inf
        for order in UNFOLD_ORDERS:
            fold = [*self.stream, *unfold(self.q, self.rest, 0.05, order)[1:]]
            d = store_clearance(self.col, fold, self.boxes, release=self.release)
            if d > d_fold:
                folded, d_fold = fold, d
            if d >= self.s.cfg.store_link_clearance:
                break
        return folded, d_fold

    def place_fixed(self, p_w: FloatArray, T_place: Pose) -> bool:
        """A fixed base: the arm alone moves to ``T_place``; True when that stream clears."""
        r, q = self.s.robot, self.q
        q_place = self.s.reach.solve(T_place, q, [q[3:], r.neutral_arm()])
        if q_place is None:
            self.why = "the arm cannot reach the place point inside the opening"
            return False
        out = self.stream + interp(self.stream[-1], q_place, 0.05)[1:]
        d = store_clearance(self.col, out, self.boxes, release=self.release)
        self._offer(d, out, p_w, T_place)
        return d >= self.s.cfg.store_link_clearance

    def place_driving(self, p_w: FloatArray, T_place: Pose) -> None:
        """A mobile base: each base pose that reaches ``T_place``, pre-place first."""
        s = self.s
        cands = s.place_candidates(
            T_place, self.q, self.obstacles, self.quad, self.task.T_world_furniture
        )
        for cand in cands:
            # pre-place: backed off along the hand's approach, reached by the arm alone
            p = s.cfg.place_standoff
            found = s.reach.standoff(T_place, cand, (p, 0.5 * p, 0.0))
            if found is None:
                self.why = "the arm cannot reach the pre-place pose in front of the opening"
                continue
            pre, T_pre, standoff = found
            going_in = chain(pre, s.reach.straight_in(T_place, pre, standoff, cand), 0.02)
            d_in = store_clearance(self.col, going_in, self.boxes)
            self.tried += 1
            if self.best is not None and d_in <= self.best[0]:
                continue
            if not self._drive_to(cand, pre, T_pre, going_in, d_in, p_w, T_place):
                self.why = "no collision-free base path to a pose that reaches the place point"
            if self.cleared:
                break

    def _drive_to(
        self,
        cand: Config,
        pre: Config,
        T_pre: Pose,
        going_in: list[Config],
        d_in: float,
        p_w: FloatArray,
        T_place: Pose,
    ) -> bool:
        """Fold the arm to rest, drive to a pose backed off along ``cand``'s heading, unfold
        there (away from the furniture), drive in, go straight in; the joints unfold together
        unless that sweeps a link into the furniture.  False when no base path was found."""
        s, r = self.s, self.s.robot
        h = np.array([math.cos(cand[2]), math.sin(cand[2])])
        found_path = False
        for back in (s.approach.approach_backoff, 0.0):
            q_back = cand.copy()
            q_back[:2] -= back * h
            path = self.obstacles.shortest_path(
                self.q[:2],
                q_back[:2],
                r.footprint_radius,
                clearance=self.need,
                resolution=s.approach.path_resolution,
                extra=[self.quad],
            )
            if path is None or (
                back and segment_clearance(r, q_back, cand, self.obstacles, self.quad) < self.need
            ):
                continue
            found_path = True
            drive_in = s.reach.drive_in(q_back, cand, pre, T_pre)[0] if back else [pre]
            head = self.folded + drive(r.drive, self.rest, path, cand[2])[1:]
            shift = heading_shift(head[-1][2], cand[2], len(cand))
            drive_in = [v + shift for v in drive_in]  # keep phi continuous
            driving_in = chain(drive_in[0], drive_in[1:], 0.02)
            d_head = min(
                d_in,
                self.d_fold,
                store_clearance(self.col, head[len(self.folded) :] + driving_in, self.boxes),
            )
            tail_end = driving_in + [v + shift for v in going_in]
            unfold_to = np.concatenate((head[-1][:3], drive_in[0][3:]))
            for order in UNFOLD_ORDERS:
                unfolding = unfold(head[-1], unfold_to, 0.05, order)[1:]
                d = min(d_head, store_clearance(self.col, unfolding, self.boxes))
                self._offer(d, head + unfolding + tail_end, p_w, T_place)
                if d >= min(s.cfg.store_link_clearance, d_head):
                    break  # clear, or as clear as the rest of the stream lets it be
            if self.cleared:
                break
        return found_path
