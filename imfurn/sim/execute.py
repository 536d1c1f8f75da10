"""Execution check: play a :class:`~imfurn.planning.Plan` in the simulated world.

In: a plan (world frame), the :class:`~imfurn.sim.furniture.Furniture` with its kind's **true**
motion (the plan only knows the IM-model), the robot and the map.  Out: an
:class:`ExecutionReport` -- was the handle torn, did the robot collide, was the opening reached,
did the joints stay within limits.  The scenes it is run on come from :mod:`imfurn.sim.scenes`
(re-exported here).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from imfurn._types import Config, FloatArray, Pose, Vec3
from imfurn.errors import InputError
from imfurn.geometry import invert
from imfurn.planning.collision import RobotCollisionModel
from imfurn.planning.maps import Map2D
from imfurn.planning.plan import Plan
from imfurn.robot import MobileManipulator
from imfurn.sim.furniture import Furniture
from imfurn.sim.knob_path import KnobPath, handle_axis, segment_closest
from imfurn.sim.obstacles import ExecutionWorld
from imfurn.sim.scenes import (
    PlanningScene,
    default_handle_heights,
    furniture_map,
    model_for_furniture,
    random_scene,
    scene_from_session,
)

__all__ = [
    "ExecutionReport",
    "RobotCollisionModel",
    "PlanningScene",
    "execute",
    "model_for_furniture",
    "random_scene",
    "scene_from_session",
    "furniture_map",
    "opening_required",
    "default_handle_heights",
]


class ExecutionReport(BaseModel):
    """What the execution check found (metres, radians).

    ``success`` = handle never torn, no collision, opening reached, limits held (over the
    approach and the handling streams; the store stream is reported apart in
    ``store_collisions``).  ``reasons`` lists every failed criterion in words.
    """

    model_config = ConfigDict(extra="forbid")

    success: bool
    reasons: list[str] = Field(default_factory=list)
    n_poses: int = 0
    max_handle_deviation: float = 0.0
    grasp_offset: float = 0.0
    max_approach_tilt: float = 0.0
    torn_at: int | None = None
    openings: list[float] = Field(default_factory=list)
    reached_opening: float = 0.0
    target_opening: float = 0.0
    opening_ok: bool = False
    min_base_clearance: float = math.inf
    min_link_distance: float = math.inf
    collisions: int = 0
    first_collision: str | None = None
    store_collisions: int = 0
    limits_held: bool = True


def opening_required(joint_type: str, target: float) -> float:
    """The opening the furniture must reach for a ``target``: 95 % of it; but a board that
    swings (``joint_type`` ``"revolute"``, which a kind declares exactly when its
    ``KindInfo.moves`` is ``"swings"``; or that word itself) stands square to its opening at
    90 degrees, clear of it whatever its hinge's direction, so 90 degrees is enough when the
    target is at least that."""
    swings = joint_type in ("revolute", "swings")
    if swings and target >= math.radians(90.0):
        return math.radians(90.0)
    return 0.95 * target


def execute(
    plan: Plan,
    furniture: Furniture,
    robot: MobileManipulator,
    world_map: Map2D | None = None,
    *,
    tear_tol: float = 0.005,
    tilt_tol: float = math.radians(5.0),
    grasp_tol: float | None = None,
    contact_zone: float = 0.10,
    link_margin: float = 0.0,
    check_links: bool = True,
    include_approach: bool = True,
    include_store: bool = True,
    collision_model: RobotCollisionModel | None = None,
) -> ExecutionReport:
    """Play ``plan`` in the simulated world of ``furniture`` (true motion) and ``world_map``.

    The hand must close on the handle with the board shut (within ``grasp_tol`` (m) of the
    handle's grasp line -- anywhere along a bar; default: the handle's radius + 4 mm, i.e.
    the fingers still close around it); the point of the handle it holds then
    follows the furniture's true motion, and ``tear_tol`` (m) and ``tilt_tol`` (rad) bound
    the hand's distance from that point's path and its approach axis's tilt relative to the
    board (the handle is torn beyond); ``link_margin`` (m) is the distance below
    which a robot link counts as colliding; the hand's own shapes (palm, fingers) are not
    checked against the furniture while the hand point is within ``contact_zone`` (m) of the
    held point (it grasps there: the grasp itself is assumed feasible); the arm's other
    links, the base and the map's obstacles are checked everywhere; ``check_links=False``
    keeps only the base footprint check.  Pass a ``collision_model`` to reuse one across calls.
    """
    if robot.name != plan.robot:
        raise InputError(f"plan is for robot {plan.robot!r}, not {robot.name!r}", field="robot")
    rep = ExecutionReport(success=False, target_opening=plan.target_opening)
    if not plan.poses:
        rep.reasons = [
            "the plan has no handling poses" + (f" ({plan.reason})" if plan.reason else "")
        ]
        return rep
    world = ExecutionWorld(furniture, world_map)
    col = None
    if check_links:
        col = collision_model if collision_model is not None else RobotCollisionModel(robot)
    Q = np.asarray(plan.poses, dtype=np.float64)
    reasons: list[str] = []
    grasp = _close_on_handle(furniture, robot.hand_pose(Q[0]), grasp_tol)
    rep.grasp_offset = grasp.offset
    reasons += grasp.failures()
    follow = _follow_handle(furniture, robot, grasp, Q, tear_tol, tilt_tol)
    rep.openings = follow.openings
    rep.max_handle_deviation, rep.max_approach_tilt = follow.max_deviation, follow.max_tilt
    rep.torn_at = follow.torn_at
    reasons += follow.failures()
    rep.reached_opening = float(follow.openings[-1])
    need = opening_required(plan.joint_type, plan.target_opening)
    rep.opening_ok = rep.reached_opening >= need - 1e-6
    if not rep.opening_ok:
        reasons.append(
            f"the furniture reached {rep.reached_opening:.3f} of the required {need:.3f}"
        )
    rep.limits_held = _limits_held(robot, plan, Q, include_approach)
    if not rep.limits_held:
        reasons.append("an arm joint leaves its limits")
    streams = _streams(plan, Q, follow.openings, include_approach, include_store)
    tally = _CollisionCheck(world, robot, col, grasp.knob, contact_zone, link_margin).run(streams)
    reasons += _tally_into(rep, tally)
    rep.reasons = reasons
    rep.n_poses = len(Q)
    rep.success = not reasons
    return rep


@dataclass(frozen=True)
class _Grasp:
    """How the hand closed on the handle with the board shut."""

    offset: float  # m, from the handle's grasp line
    tolerance: float  # m, the offset the fingers still close around
    approach_board: Vec3  # the hand's approach axis, in the board frame
    knob: KnobPath  # the path of the point held (slip is measured from the grasp)

    def failures(self) -> list[str]:
        if self.offset <= self.tolerance:
            return []
        return [
            f"the hand closes {self.offset * 1e3:.1f} mm away from the handle (tolerance "
            f"{self.tolerance * 1e3:.1f} mm)"
        ]


def _close_on_handle(furniture: Furniture, T_world_hand: Pose, grasp_tol: float | None) -> _Grasp:
    T_board_world = invert(furniture.board_pose_world(0.0))
    p_board = (T_board_world @ np.append(T_world_hand[:3, 3], 1.0))[:3]
    c_board, u_board, half = handle_axis(furniture)
    g_board = segment_closest(p_board, c_board, u_board, half)
    if grasp_tol is None:
        grasp_tol = 0.5 * float(furniture.spec.handle_diameter) + 0.004
    return _Grasp(
        offset=float(np.linalg.norm(p_board - g_board)),
        tolerance=grasp_tol,
        approach_board=T_board_world[:3, :3] @ T_world_hand[:3, 2],
        knob=KnobPath(furniture, p_board),
    )


@dataclass(frozen=True)
class _Following:
    """The furniture moved with the hand over the handling poses."""

    openings: list[float]  # joint coordinate at each pose
    max_deviation: float  # m, of the hand from the held point's path
    max_tilt: float  # rad, of the approach axis from the grasp's
    torn_at: int | None  # first pose beyond a tolerance

    def failures(self) -> list[str]:
        if self.torn_at is None:
            return []
        return [
            f"handle torn at step {self.torn_at}: the hand is "
            f"{self.max_deviation * 1e3:.1f} mm from the knob's path (max), approach tilted "
            f"{math.degrees(self.max_tilt):.1f} deg"
        ]


def _follow_handle(
    furniture: Furniture,
    robot: MobileManipulator,
    grasp: _Grasp,
    Q: FloatArray,
    tear_tol: float,
    tilt_tol: float,
) -> _Following:
    openings: list[float] = []
    max_dev, max_tilt = 0.0, 0.0
    torn_at: int | None = None
    for j, q in enumerate(Q):
        T_world_hand = robot.hand_pose(q)
        s, dev = grasp.knob.project(T_world_hand[:3, 3])
        z_ref = furniture.board_pose_world(s)[:3, :3] @ grasp.approach_board
        tilt = math.acos(float(np.clip(z_ref @ T_world_hand[:3, 2], -1.0, 1.0)))
        openings.append(s)
        max_dev, max_tilt = max(max_dev, dev), max(max_tilt, tilt)
        if torn_at is None and (dev > tear_tol or tilt > tilt_tol):
            torn_at = j
    return _Following(openings, max_dev, max_tilt, torn_at)


def _limits_held(
    robot: MobileManipulator, plan: Plan, Q: FloatArray, include_approach: bool
) -> bool:
    lim = all(robot.within_limits(q, 1e-9) for q in Q)
    if include_approach and plan.approach:
        lim = lim and all(robot.within_limits(np.asarray(q), 1e-9) for q in plan.approach)
    return lim


#: a stream of poses to check: its name, the configurations and the opening at each
_Stream = tuple[str, FloatArray, list[float]]


def _streams(
    plan: Plan,
    Q: FloatArray,
    openings: list[float],
    include_approach: bool,
    include_store: bool,
) -> list[_Stream]:
    """The approach (board closed), the handling (board at the hand's opening) and the store
    (board at the final opening) poses."""
    streams: list[_Stream] = []
    if include_approach and plan.approach:
        A = np.asarray(plan.approach, dtype=np.float64)
        streams.append(("approach", A, [0.0] * len(A)))
    streams.append(("handling", Q, openings))
    if include_store and plan.store:
        S = np.asarray(plan.store, dtype=np.float64)
        streams.append(("store", S, [openings[-1]] * len(S)))
    return streams


@dataclass
class _CollisionTally:
    """Collisions over the approach and handling streams; the store stream counted apart."""

    min_clearance: float = math.inf
    min_link: float = math.inf
    collisions: int = 0
    first: str | None = None
    store_collisions: int = 0


def _tally_into(rep: ExecutionReport, tally: _CollisionTally) -> list[str]:
    """Write the collision tally into ``rep``; the failure it is, in words (or none)."""
    rep.min_base_clearance, rep.min_link_distance = tally.min_clearance, tally.min_link
    rep.collisions, rep.first_collision = tally.collisions, tally.first
    rep.store_collisions = tally.store_collisions
    if tally.collisions:
        return [f"{tally.collisions} poses collide (first: {tally.first})"]
    return []


@dataclass
class _CollisionCheck:
    """Checks each pose of the streams: base footprint, then (with ``col``) the links."""

    world: ExecutionWorld
    robot: MobileManipulator
    col: RobotCollisionModel | None
    knob: KnobPath
    contact_zone: float
    link_margin: float
    tally: _CollisionTally = field(default_factory=_CollisionTally)

    def run(self, streams: list[_Stream]) -> _CollisionTally:
        t = self.tally
        for label, poses, ss in streams:
            for j, (q, s) in enumerate(zip(poses, ss, strict=True)):
                c, d_link, hit = self._pose(q, s)
                if label == "store":
                    t.store_collisions += hit is not None
                    continue
                t.min_clearance = min(t.min_clearance, c)
                t.min_link = min(t.min_link, d_link)
                if hit is not None:
                    t.collisions += 1
                    if t.first is None:
                        t.first = f"{label} pose {j}: {hit}"
        return t

    def _pose(self, q: Config, s: float) -> tuple[float, float, str | None]:
        """Base clearance, smallest link distance and what collides (None: nothing)."""
        c = self.world.base_clearance(self.robot, q, s)
        hit = "base footprint" if c < 0 else None
        d_link = math.inf
        if self.col is not None:
            # the hand is at the handle (grasping, or going in / out): it may touch it
            hand = self.robot.hand_pose(q)[:3, 3]
            near_handle = bool(np.linalg.norm(hand - self.knob.point(s)) < self.contact_zone)
            d_link, what = self.world.link_distance(self.col, q, s, self.link_margin, near_handle)
            if d_link <= self.link_margin and hit is None:
                hit = what
        return c, d_link, hit
