"""The planner: the stages of paper section IV in order, and the :class:`Plan` they make.

In: a robot, a map of the world's obstacles (world frame), an :class:`~imfurn.models.IMModel`
placed at ``T_world_furniture``, the robot's start state and the opening to reach.  Out: a
:class:`~imfurn.planning.plan.Plan` (world frame) -- the approach, the handling motion of
eq. (1) and the store stream, or the stage that failed and why.  The stages live in their own
modules: :mod:`~imfurn.planning.task`, :mod:`~imfurn.planning.initial_pose`,
:mod:`~imfurn.planning.handling`, :mod:`~imfurn.planning.approach`,
:mod:`~imfurn.planning.store`.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from imfurn._types import Config, FloatArray, Pose, Poses
from imfurn.errors import ImfurnError, InputError
from imfurn.geometry import convex_signed_distance
from imfurn.models import IMModel
from imfurn.planning.approach import Approach, ApproachResult
from imfurn.planning.arm_check import arm_collision
from imfurn.planning.clearance import Footprints as _Footprints
from imfurn.planning.clearance import arm_clearance, platform_clearance
from imfurn.planning.collision import RobotCollisionModel
from imfurn.planning.config import PlannerConfig
from imfurn.planning.handling import Handling, HandlingRun
from imfurn.planning.initial_pose import Candidate, InitialPose
from imfurn.planning.inputs import (
    MAX_OPENING,
    MAX_START_DISTANCE,
    MAX_STEPS,
    MAX_WORLD_COORD,
    as_q,
    check_start,
    check_target_opening,
    furniture_pose,
)
from imfurn.planning.manipulability import Manipulability
from imfurn.planning.maps import Map2D
from imfurn.planning.model_error import model_error
from imfurn.planning.motions import unfold as _unfold
from imfurn.planning.plan import Plan, Stage
from imfurn.planning.reach import ArmReach
from imfurn.planning.store import Store, StoreResult, collision_model
from imfurn.planning.task import TaskGeometry
from imfurn.plugin.registry import KindRegistry, default_registry
from imfurn.robot import MobileManipulator
from imfurn.robot.kinematics import HandKinematics

__all__ = [
    "MAX_OPENING",
    "MAX_START_DISTANCE",
    "MAX_STEPS",
    "MAX_WORLD_COORD",
    "Planner",
    "PlannerConfig",
    "TaskGeometry",
    "check_start",
    "check_target_opening",
    "convex_signed_distance",
    "furniture_pose",
]

_REEXPORTED = (_Footprints, _unfold)  # the names of before the split, for old imports


class _Failed(Exception):
    """A stage found the plan impossible: the stage and the reason (caught in ``_plan``)."""

    def __init__(self, stage: Stage, reason: str) -> None:
        super().__init__(reason)
        self.stage, self.reason = stage, reason


class Planner:
    """Plans the whole-body motion that opens a piece of furniture from its IM-model.

    ``robot`` is a :class:`~imfurn.robot.MobileManipulator` (diff drive, omni, or ``"none"``:
    then the base stays where it starts and only the arm moves); ``world_map`` the obstacles
    (world frame; the moving board is added from the model); ``registry`` the kind registry
    (default: the process-wide one).  The planner owns the robot's pinocchio data while it
    runs: not thread-safe.
    """

    def __init__(
        self,
        robot: MobileManipulator,
        world_map: Map2D | None = None,
        config: PlannerConfig | None = None,
        registry: KindRegistry | None = None,
    ) -> None:
        if not isinstance(robot, MobileManipulator):
            raise InputError(
                f"robot must be a MobileManipulator, got {type(robot).__name__}", field="robot"
            )
        self.robot = robot
        self.map = world_map if world_map is not None else Map2D()
        cfg = self.config = config if config is not None else PlannerConfig()
        self.registry = registry if registry is not None else default_registry()
        self.kin = HandKinematics(robot)
        self.manip = Manipulability(robot, cfg.error, mode=cfg.c_mode)
        self._fast_manip = (
            self.manip if cfg.c_mode == "fast" else Manipulability(robot, cfg.error, mode="fast")
        )
        self.reach = ArmReach(robot, cfg.ik_iters)
        self.handling = Handling(
            robot, self.kin, self.manip, cfg.handling, cfg.repulsion, cfg.clearance_min
        )
        self.initial_pose = InitialPose(
            robot,
            self.manip,
            self.reach,
            cfg.initial_pose,
            clearance_min=cfg.clearance_min,
            pregrasp=cfg.approach_motion.pregrasp,
            front=cfg.initial == "front",
        )
        self._approach = Approach(robot, self.reach, cfg.approach_motion, cfg.clearance_min)
        self._store = Store(
            robot,
            self.reach,
            self._fast_manip,
            cfg.storing,
            approach=cfg.approach_motion,
            ring=cfg.initial_pose,
            clearance_min=cfg.clearance_min,
        )

    # -- public ------------------------------------------------------------------------------

    def task(self, model: IMModel, pose: Any) -> TaskGeometry:
        """The :class:`TaskGeometry` of ``model`` at ``pose`` (4x4 or ``(X, Y, YAW)``).

        Raises :class:`~imfurn.errors.UnknownKind` when no plugin provides the model's kind.
        """
        if not isinstance(model, IMModel):
            raise InputError(f"expected an IMModel, got {type(model).__name__}", field="model")
        return TaskGeometry(
            model, furniture_pose(model, pose), self.registry, self.config.board_thickness
        )

    def plan(
        self,
        model: IMModel,
        furniture: Any,
        q0: Any,
        target: float | None = None,
        *,
        q_init: Any = None,
    ) -> Plan:
        """Plan approach, opening and store for ``model`` placed at ``furniture``.

        ``furniture`` is ``T_world_furniture`` (4x4) or ``(X, Y, YAW)`` (see
        :func:`furniture_pose`); ``q0`` the robot's start state, at most
        :data:`MAX_START_DISTANCE` from the furniture (:func:`check_start`); ``target`` the
        opening to reach (default: the taught range's upper end), clipped to neither end and
        within :data:`MAX_OPENING` (:func:`check_target_opening`).  ``q_init`` forces the
        initial handling pose (its hand must be at the grasp).

        Returns a :class:`Plan`; a plan that cannot be made is a failed Plan with a reason.
        Bad inputs raise :class:`~imfurn.errors.InputError`, an unknown kind
        :class:`~imfurn.errors.UnknownKind`.
        """
        try:
            return self._plan(model, furniture, q0, target, q_init)
        except ImfurnError:
            raise
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            # a numerical failure deep in the loop must not escape as a crash: report it
            r = self.robot
            return Plan(
                success=False,
                stage="opening",
                reason=f"internal planner error ({type(exc).__name__}: {exc})",
                robot=r.name,
                base=r.base,
                kind=model.kind,
                T_world_furniture=np.eye(4).tolist(),
                target_opening=float(target or model.articulation.q_range[1]),
                q_start=np.asarray(q0, dtype=np.float64).ravel().tolist(),
            )

    # -- the stages in order -----------------------------------------------------------------

    def _plan(
        self, model: IMModel, furniture: Any, q0: Any, target: float | None, q_init: Any
    ) -> Plan:
        t_start = time.perf_counter()
        cfg, r = self.config, self.robot
        task = self.task(model, furniture)
        q0 = as_q(q0, r.nq, "q0")
        check_start(task.T_world_furniture, q0[:2], field="q0")
        if q_init is not None:
            q_init = as_q(q_init, r.nq, "q_init")
            check_start(task.T_world_furniture, q_init[:2], field="q_init")
        s_target = check_target_opening(model, target, field="target")
        error = model_error(cfg.error, model) if cfg.model_uncertainty else cfg.error
        self.manip.set_error(error)
        if self._fast_manip is not self.manip:
            self._fast_manip.set_error(error)
        obstacles = self._obstacles(task)
        header = {
            "robot": r.name,
            "base": r.base,
            "kind": model.kind,
            "joint_type": model.articulation.joint_type,
            "c_mode": cfg.c_mode,
            "T_world_furniture": task.T_world_furniture.tolist(),
            "target_opening": s_target,
            "q_start": q0.tolist(),
            "config": {**cfg.flat(), "error_used": error.model_dump()},
        }
        parts: dict[str, Any] = {}
        timings: dict[str, float] = {}
        stage: Stage = "done"
        reason: str | None = None
        try:
            self._stages(task, q0, q_init, s_target, obstacles, parts, timings)
        except _Failed as failed:
            stage, reason = failed.stage, failed.reason
        timings["total"] = time.perf_counter() - t_start
        return Plan(
            success=reason is None, stage=stage, reason=reason, timings=timings, **header, **parts
        )

    def _stages(
        self,
        task: TaskGeometry,
        q0: Config,
        q_init: Config | None,
        s_target: float,
        obstacles: Map2D,
        parts: dict[str, Any],
        timings: dict[str, float],
    ) -> None:
        """Run the stages in order, collecting each one's Plan fields in ``parts`` and its
        time in ``timings``; :class:`_Failed` at the first stage that fails."""
        cfg, r = self.config, self.robot
        c0 = float(obstacles.signed_distance(q0[:2])) - r.footprint_radius
        if r.drive.mobile and c0 < 0.0:
            raise _Failed(
                "input",
                f"the start pose is in collision (platform overlaps an "
                f"obstacle by {-c0 * 100:.1f} cm)",
            )
        targets, openings = self._hand_path(task, s_target)
        quads = task.board_quads(openings)
        blocked = self._board_blocked(task, openings)
        if blocked is not None:
            raise _Failed("opening", blocked)

        t = time.perf_counter()
        cands = self._initial(task, q0, q_init, targets, obstacles, quads)
        timings["initial_pose"] = time.perf_counter() - t

        run, chosen, tried = self._opening(cands, targets, openings, obstacles, quads, task)
        timings["opening"] = run.time
        timings["opening_per_step"] = run.time / max(1, cfg.n_steps)
        q_chosen = chosen.q
        parts.update(_handling_fields(run, q_chosen), candidates_tried=tried)
        if not run.ok:
            raise _Failed("opening", run.reason or "")

        if cfg.approach:
            t = time.perf_counter()
            app = self._approach.plan(q0, q_chosen, targets[0], obstacles, quads[0])
            timings["approach"] = time.perf_counter() - t
            parts.update(_approach_fields(app))
            if app.reason is not None:
                raise _Failed("approach", app.reason)
            hit = arm_collision(
                self.collision_model, task, app.stream, [0.0] * len(app.stream), label="approach"
            )
            if hit is not None:
                raise _Failed("approach", f"the arm runs into the furniture: {hit}")
            turns = float(app.stream[-1][2] - q_chosen[2])
            if abs(turns) > 1e-9:  # the same heading up to whole turns: keep phi continuous
                q_chosen = q_chosen.copy()
                q_chosen[2] += turns
                run.poses[:, 2] += turns
                parts.update(_handling_fields(run, q_chosen))

        if cfg.store:
            t = time.perf_counter()
            # the base drives round what it can hit: the board's part below the base's links
            # (a board swung up about a horizontal hinge may hang over it)
            low = task.board_quads(openings[-1:], below=cfg.link_z_min)[0]
            stored = self._store.plan(task, run.poses[-1], openings[-1], obstacles, low)
            timings["store"] = time.perf_counter() - t
            if stored.reason is not None:
                raise _Failed("store", stored.reason)
            parts.update(_store_fields(stored))

    def _hand_path(self, task: TaskGeometry, s_target: float) -> tuple[Poses, FloatArray]:
        """The hand targets ``T_world_hand`` along the opening and the opening at each: the
        model's (``follow="model"``) or the taught trajectory's."""
        n = self.config.n_steps + 1
        if self.config.follow == "taught":
            return task.taught_targets(n)
        openings = np.linspace(0.0, s_target, n)
        return task.hand_targets(openings), openings

    def _initial(
        self,
        task: TaskGeometry,
        q0: Config,
        q_init: Config | None,
        targets: Poses,
        obstacles: Map2D,
        quads: FloatArray,
    ) -> list[Candidate]:
        """The initial handling poses to roll out from (``q_init`` when forced)."""
        if q_init is not None:
            return [Candidate(np.asarray(q_init, dtype=np.float64), np.nan, np.nan, 0.0)]
        cands = self.initial_candidates(task, q0, targets[0], obstacles, quads[0], quads, targets)
        if cands:
            return cands
        if not self.robot.drive.mobile:
            raise _Failed(
                "initial_pose",
                "the robot has no mobile base and its arm cannot reach the grasp from "
                "where it stands",
            )
        raise _Failed(
            "initial_pose",
            "no collision-free base pose reaches the grasp: the furniture pose is "
            f"unreachable for this robot (grasp height {targets[0][2, 3]:.2f} m)",
        )

    def _opening(
        self,
        cands: list[Candidate],
        targets: Poses,
        openings: FloatArray,
        obstacles: Map2D,
        quads: FloatArray,
        task: TaskGeometry,
    ) -> tuple[HandlingRun, Candidate, int]:
        """Roll eq. (1) out from the best candidates in turn (``max_rollouts``); when every
        one loses the clearance or the handle, once more from the best few with the moving
        board repelling from farther and further ahead (``fallback_*``; costs C, so only
        when the default balance fails).  A run whose arm enters the known furniture
        (:func:`~imfurn.planning.arm_check.arm_collision`) has failed.  The run kept, its
        candidate, rollouts tried."""
        cfg = self.config
        best: tuple[HandlingRun, Candidate] | None = None
        tried = 0
        for cand in cands[: cfg.max_rollouts]:
            tried += 1
            run = self._checked(
                self.handling.run(cand.q, targets, openings, obstacles, quads), task
            )
            if best is None or run.steps_done > best[0].steps_done or (run.ok and not best[0].ok):
                best = (run, cand)
            if run.ok:
                return run, cand, tried
        assert best is not None
        if not (cfg.null_space and cfg.use_r):
            return best[0], best[1], tried
        rep, fb = cfg.repulsion, cfg.fallback
        cautious = Handling(
            self.robot,
            self.kin,
            self.manip,
            cfg.handling,
            rep.model_copy(
                update={
                    "influence_board": max(rep.influence_board, fb.influence_board),
                    "lookahead": max(rep.lookahead, fb.lookahead),
                }
            ),
            cfg.clearance_min,
        )
        for cand in cands[: fb.rollouts]:
            tried += 1
            run = self._checked(cautious.run(cand.q, targets, openings, obstacles, quads), task)
            if run.ok:
                return run, cand, tried
        return best[0], best[1], tried

    def _checked(self, run: HandlingRun, task: TaskGeometry) -> HandlingRun:
        """``run``, failed when a link of the robot enters the known furniture."""
        if not run.ok:
            return run
        hit = arm_collision(self.collision_model, task, run.poses, run.openings, label="opening")
        if hit is None:
            return run
        return dataclasses.replace(run, ok=False, reason=f"the arm runs into the furniture: {hit}")

    # -- obstacles ---------------------------------------------------------------------------

    def _obstacles(self, task: TaskGeometry) -> Map2D:
        """The map plus the assumed furniture body (static obstacles)."""
        if self.config.body_depth is None:
            return self.map
        return self.map.with_polygons(
            [task.body_polygon(self.config.body_depth)], names=["furniture_body"]
        )

    def _board_blocked(self, task: TaskGeometry, openings: FloatArray) -> str | None:
        """Why the board cannot move through the map's obstacles (None when it can): its
        outline (corners and edge midpoints, world xy: whichever edge swings out, about a
        hinge of any direction) must not enter an obstacle it was not in when closed (the
        carcass around a closed board is fine) by more than 1 cm, or, within the taught range
        (where the person moved the board, so it fits), by more than the model's own 95 %
        uncertainty of where the outline is (:func:`_outline_doubt`)."""
        if self.map.empty:
            return None
        T_wf = task.T_world_furniture
        C = task.corners_f
        edge = np.vstack([C, 0.5 * (C + np.roll(C, -1, axis=0))])
        lo, hi = sorted(task.model.articulation.q_range)
        sd0 = None
        for s in openings:
            taught = lo - 1e-9 <= s <= hi + 1e-9
            tol = 0.01 + (_outline_doubt(task.model, float(s), edge) if taught else 0.0)
            T_world_board = T_wf @ task.D(float(s))
            pts = (edge @ T_world_board[:3, :3].T + T_world_board[:3, 3])[:, :2]
            sd = self.map.signed_distance(pts)
            if sd0 is None:
                sd0 = sd
                continue
            bad = (sd < -tol) & (sd0 >= -0.01)
            if bad.any():
                return (
                    f"the board would run into an obstacle of the map at opening {s:.3f} "
                    f"(by {-float(sd[bad].min()) * 100:.1f} cm): the target opening is blocked"
                )
        return None

    def clearance(self, obstacles: Map2D, q: FloatArray, quads: FloatArray) -> FloatArray:
        """Platform clearance (m) of poses ``q`` ``(N, nq)`` to ``obstacles`` and, per pose,
        the board footprint ``quads`` ``(N, 4, 2)`` (world)."""
        return platform_clearance(self.robot, obstacles, q, quads)

    def arm_clearance(self, Q: FloatArray, obstacles: Map2D, quad: FloatArray) -> float:
        """Smallest horizontal distance (m) of the robot's link origins above the floor
        (``link_z_min``) to the obstacles and the board footprint ``quad`` over the poses
        ``Q`` (N, nq) (:func:`~imfurn.planning.clearance.arm_clearance`)."""
        return arm_clearance(self.robot, Q, obstacles, quad, self.config.link_z_min)

    @property
    def collision_model(self) -> RobotCollisionModel:
        """The robot's URDF collision shapes (built on first use, shared by the planners of
        one robot)."""
        return collision_model(self.robot)

    # -- the stages, one at a time -----------------------------------------------------------

    def initial_candidates(
        self,
        task: TaskGeometry,
        q0: Config,
        T_grasp: Pose,
        obstacles: Map2D,
        quad0: FloatArray,
        sweep: FloatArray | None = None,
        path: Poses | None = None,
    ) -> list[Candidate]:
        """Base poses that reach ``T_grasp`` (world) collision-free, best ``C`` first
        (:meth:`InitialPose.candidates <imfurn.planning.initial_pose.InitialPose.candidates>`)."""
        return self.initial_pose.candidates(task, q0, T_grasp, obstacles, quad0, sweep, path)

    def carry_prediction(
        self, bases: FloatArray, path: Poses, obstacles: Map2D, sweep: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Clearance and sideways slip of base poses carried along with the hand
        (:meth:`InitialPose.carry_prediction
        <imfurn.planning.initial_pose.InitialPose.carry_prediction>`)."""
        return self.initial_pose.carry_prediction(bases, path, obstacles, sweep)

    def track(
        self,
        q_init: Config,
        targets: Poses,
        openings: FloatArray,
        obstacles: Map2D,
        quads: FloatArray,
    ) -> HandlingRun:
        """Run eq. (1) from ``q_init`` (hand at ``targets[0]``) through ``targets``
        ``(N, 4, 4)`` (world), the board at ``openings`` with footprints ``quads``."""
        return self.handling.run(q_init, targets, openings, obstacles, quads)

    def approach(
        self, q0: Config, q_init: Config, T_grasp: Pose, obstacles: Map2D, quad0: FloatArray
    ) -> tuple[list[Config], float | None, str | None]:
        """The stream from the start state ``q0`` to ``q_init`` (hand at ``T_grasp``):
        ``(stream, min platform clearance, failure reason)``."""
        app = self._approach.plan(q0, q_init, T_grasp, obstacles, quad0)
        return app.stream, app.clearance, app.reason


def _handling_fields(run: HandlingRun, q_init: Config) -> dict[str, Any]:
    """The Plan's fields of the handling motion."""
    return {
        "q_init": list(map(float, q_init)),
        "poses": run.poses.tolist(),
        "openings": run.openings.tolist(),
        "hand_error": run.err_p.tolist(),
        "hand_error_rot": run.err_r.tolist(),
        "clearance": run.clearance.tolist(),
        "manipulability": run.C.tolist(),
        "limit_margin": run.margin.tolist(),
        "subiterations": [int(v) for v in run.iters],
        "best_trial": [int(v) for v in run.best],
        "reached_opening": float(run.openings[-1]) if len(run.openings) else 0.0,
    }


def _outline_doubt(model: IMModel, s: float, edge: FloatArray) -> float:
    """How far (m, 95 %) the board's outline ``edge`` (furniture frame) may be from where the
    model puts it at opening ``s``, from the model's uncertainty (0 without one): a hinge's
    error moves the swung outline by as much, an axis' turns it by the angle times the
    travel."""
    unc = model.uncertainty
    if unc is None:
        return 0.0
    k = 2.0  # about a 95 % half-width per coordinate
    if unc.hinge is not None:
        return k * float(np.sqrt(np.linalg.eigvalsh(unc.hinge).max()))
    if unc.axis is not None:
        reach = abs(s) + float(np.linalg.norm(edge, axis=1).max())
        return k * float(np.sqrt(np.linalg.eigvalsh(unc.axis).max())) * reach
    return 0.0


def _approach_fields(app: ApproachResult) -> dict[str, Any]:
    """The Plan's fields of the approach."""
    return {
        "approach": [list(map(float, q)) for q in app.stream],
        "approach_clearance": app.clearance,
    }


def _store_fields(stored: StoreResult) -> dict[str, Any]:
    """The Plan's fields of the store stream."""
    assert stored.place_point is not None and stored.T_world_place is not None
    return {
        "store_clearance": stored.clearance,
        "store": [list(map(float, v)) for v in stored.stream],
        "place_point": stored.place_point.tolist(),
        "T_world_place": stored.T_world_place.tolist(),
    }
