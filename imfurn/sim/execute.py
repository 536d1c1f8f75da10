"""Execution check: play a :class:`~imfurn.planning.Plan` in the simulated world.

The furniture is a :class:`~imfurn.sim.furniture.Furniture` driven by its kind's **true**
motion; the plan only knows the IM-model.  At every pose of the plan the furniture is moved
with the hand -- the hand is projected onto the knob's path to get the joint coordinate ``s``
-- and the check asks:

* is the handle torn?  The hand must stay within ``tear_tol`` of the knob's path and its
  approach axis within ``tilt_tol`` of the grasp's;
* does any robot link collide with the furniture (coal, the URDF's collision shapes against
  the furniture's meshes at ``s``; the grasped handle excluded) or with an obstacle of the map
  (extruded to its height)?  And the minimum: the base footprint disc against the furniture's
  and the map's footprints;
* does the furniture reach the target opening, and do the arm joints stay within limits?

:func:`random_scene` makes the benchmark's and the tests' scenes: a random board of any
registered kind in a carcass at a random pose against a wall, a random obstacle near it, the
kind's ground-truth articulation and an :class:`~imfurn.models.IMModel` built from it (as a
perfect teaching session would), and a random collision-free start state of the robot.

Frames: ``world`` (z up, floor z = 0), ``F`` (the simulated furniture frame at the closed
board's outer-face centre), ``furniture`` (the IM-model's frame at the grasp), ``base`` and
``hand`` of the robot (:mod:`imfurn.robot`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import coal
import numpy as np
import numpy.typing as npt
import pinocchio as pin
import trimesh
from pydantic import BaseModel, ConfigDict, Field
from scipy.spatial import ConvexHull

from imfurn.errors import InputError
from imfurn.geometry import convex_signed_distance, invert, make_pose
from imfurn.models import (
    BoardGeometry,
    FrontBoardModel,
    Grasp,
    HandTrajectory,
    IMModel,
)
from imfurn.planning.collision import Obstacle, RobotCollisionModel
from imfurn.planning.maps import Map2D
from imfurn.planning.plan import Plan
from imfurn.plugin.registry import KindRegistry, default_registry
from imfurn.robot import MobileManipulator
from imfurn.sim.furniture import Furniture, FurnitureSpec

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

FloatArray = npt.NDArray[np.float64]


# --------------------------------------------------------------------------------------------
# robot collision geometry
# --------------------------------------------------------------------------------------------


def _bvh(mesh: trimesh.Trimesh) -> coal.BVHModelOBBRSS:
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(mesh.faces), len(mesh.vertices))
    bvh.addVertices(np.asarray(mesh.vertices, dtype=np.float64))
    bvh.addTriangles(np.asarray(mesh.faces, dtype=np.int32))
    bvh.endModel()
    return bvh


# --------------------------------------------------------------------------------------------
# report
# --------------------------------------------------------------------------------------------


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
    """The opening the furniture must reach for a target: 95 % of a prismatic target; for a
    revolute one 90 degrees when the target is at least that, else 95 % of it."""
    if joint_type == "revolute" and target >= math.radians(90.0):
        return math.radians(90.0)
    return 0.95 * target


# --------------------------------------------------------------------------------------------
# the check
# --------------------------------------------------------------------------------------------


@dataclass
class _World:
    furniture: Furniture
    parts: dict[str, tuple[coal.BVHModelOBBRSS, bool]]  # name -> (shape in F, moving)
    hull_pts: dict[str, FloatArray]  # name -> (k, 3) convex-hull vertices in F
    box_lo: dict[str, FloatArray]
    box_hi: dict[str, FloatArray]
    map_shapes: list[tuple[str, coal.BVHModelOBBRSS, FloatArray, FloatArray]] = field(
        default_factory=list
    )


def _world(furniture: Furniture, world_map: Map2D | None) -> _World:
    parts: dict[str, tuple[coal.BVHModelOBBRSS, bool]] = {}
    hulls: dict[str, FloatArray] = {}
    lo: dict[str, FloatArray] = {}
    hi: dict[str, FloatArray] = {}
    moving = set(furniture.moving_parts)
    for name, mesh in furniture.meshes_furniture(0.0).items():
        if name == "handle":
            continue
        parts[name] = (_bvh(mesh), name in moving)
        hulls[name] = np.asarray(mesh.convex_hull.vertices, dtype=np.float64)
        lo[name], hi[name] = mesh.bounds[0].copy(), mesh.bounds[1].copy()
    w = _World(furniture, parts, hulls, lo, hi)
    if world_map is not None:
        # the furniture's own footprint in the map stands for the meshes above: a solid prism
        # there would put the cavity the arm reaches into (store) inside an obstacle
        own = furniture.footprint_world(0.0)[0]
        for k, (poly, h) in enumerate(zip(world_map.polygons, world_map.heights, strict=True)):
            if _inside(poly, own, tol=0.01):
                continue
            height = 2.5 if h is None else float(h)
            try:
                hull = poly[ConvexHull(poly).vertices]
            except Exception:  # degenerate polygon
                continue
            mesh = _prism(hull, height)
            name = world_map.names[k] or f"obstacle_{k}"
            w.map_shapes.append((name, _bvh(mesh), mesh.bounds[0].copy(), mesh.bounds[1].copy()))
    return w


def _inside(poly: FloatArray, convex: FloatArray, tol: float) -> bool:
    """Whether every vertex of ``poly`` (k, 2) lies within ``tol`` (m) of the convex polygon
    ``convex`` (m, 2) or inside it."""
    P = np.asarray(poly, dtype=np.float64)
    sd, _ = convex_signed_distance(P, np.broadcast_to(convex, (len(P), *np.shape(convex))))
    return bool(np.all(sd <= tol))


def _prism(poly: FloatArray, height: float) -> trimesh.Trimesh:
    """A convex prism over a convex polygon (k, 2), floor to ``height``."""
    k = len(poly)
    v = np.vstack([np.c_[poly, np.zeros(k)], np.c_[poly, np.full(k, height)]])
    return trimesh.Trimesh(v, ConvexHull(v).simplices, process=True).convex_hull


def _segment_closest(p: FloatArray, c: FloatArray, u: FloatArray, half: float) -> FloatArray:
    """Closest point to ``p`` on the segment ``c +- half u``."""
    t = float(np.clip((p - c) @ u, -half, half))
    return c + t * u


def _handle_axis(furniture: Furniture) -> tuple[FloatArray, FloatArray, float]:
    """The handle's grasp line in the board frame B: centre, unit direction, half length
    (0 for a knob)."""
    spec = furniture.spec
    c = furniture.handle_point_board
    hy, hz = spec.handle_half_extent
    if hy >= hz:
        return c, np.array([0.0, 1.0, 0.0]), float(hy - spec.handle_diameter / 2)
    return c, np.array([0.0, 0.0, 1.0]), float(hz - spec.handle_diameter / 2)


class _KnobPath:
    """The path of the point of the handle the hand holds (B frame point ``g_B``) over the
    furniture's joint range: a dense table plus golden-section refinement."""

    def __init__(self, furniture: Furniture, g_B: FloatArray, n: int = 400) -> None:
        self.furniture = furniture
        self.g = np.append(g_B, 1.0)
        lo, hi = furniture.joint_range
        self.s = np.linspace(lo, hi, n)
        self.pts = np.array([self.point(float(v)) for v in self.s])

    def point(self, s: float) -> FloatArray:
        return (self.furniture.board_pose_world(s) @ self.g)[:3]

    def project(self, p: FloatArray) -> tuple[float, float]:
        """Joint coordinate whose knob point is nearest to ``p`` and that distance (m)."""
        d = np.linalg.norm(self.pts - p, axis=1)
        i = int(np.argmin(d))
        a = self.s[max(0, i - 1)]
        b = self.s[min(len(self.s) - 1, i + 1)]
        gr = 0.5 * (math.sqrt(5) - 1)

        def f(v: float) -> float:
            return float(np.linalg.norm(self.point(v) - p))

        c, e = b - gr * (b - a), a + gr * (b - a)
        fc, fe = f(c), f(e)
        for _ in range(30):
            if fc < fe:
                b, e, fe = e, c, fc
                c = b - gr * (b - a)
                fc = f(c)
            else:
                a, c, fc = c, e, fe
                e = a + gr * (b - a)
                fe = f(e)
        s = 0.5 * (a + b)
        return float(s), f(s)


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
    reasons: list[str] = []
    if not plan.poses:
        rep.reasons = [
            "the plan has no handling poses" + (f" ({plan.reason})" if plan.reason else "")
        ]
        return rep
    world = _world(furniture, world_map)
    col = None
    if check_links:
        col = collision_model if collision_model is not None else RobotCollisionModel(robot)
    Q = np.asarray(plan.poses, dtype=np.float64)
    # the grasp: the hand must close on the handle (anywhere along a bar) with the board shut
    T_h0 = robot.hand_pose(Q[0])
    B0i = invert(furniture.board_pose_world(0.0))
    p0_B = (B0i @ np.append(T_h0[:3, 3], 1.0))[:3]
    c_B, u_B, half = _handle_axis(furniture)
    g_B = _segment_closest(p0_B, c_B, u_B, half)
    miss = float(np.linalg.norm(p0_B - g_B))
    if grasp_tol is None:
        grasp_tol = 0.5 * float(furniture.spec.handle_diameter) + 0.004
    rep.grasp_offset = miss
    if miss > grasp_tol:
        reasons.append(
            f"the hand closes {miss * 1e3:.1f} mm away from the handle (tolerance "
            f"{grasp_tol * 1e3:.1f} mm)"
        )
    z0_B = B0i[:3, :3] @ T_h0[:3, 2]  # approach axis held, in the board frame
    knob = _KnobPath(furniture, p0_B)  # the point held: slip is measured from the grasp
    openings: list[float] = []
    max_dev, max_tilt = 0.0, 0.0
    torn_at: int | None = None
    for j, q in enumerate(Q):
        T_h = robot.hand_pose(q)
        s, dev = knob.project(T_h[:3, 3])
        z_ref = furniture.board_pose_world(s)[:3, :3] @ z0_B
        tilt = math.acos(float(np.clip(z_ref @ T_h[:3, 2], -1.0, 1.0)))
        openings.append(s)
        max_dev, max_tilt = max(max_dev, dev), max(max_tilt, tilt)
        if torn_at is None and (dev > tear_tol or tilt > tilt_tol):
            torn_at = j
    rep.openings = openings
    rep.max_handle_deviation, rep.max_approach_tilt, rep.torn_at = max_dev, max_tilt, torn_at
    if torn_at is not None:
        reasons.append(
            f"handle torn at step {torn_at}: the hand is {max_dev * 1e3:.1f} mm from the knob's "
            f"path (max), approach tilted {math.degrees(max_tilt):.1f} deg"
        )
    # opening reached
    rep.reached_opening = float(openings[-1])
    need = opening_required(plan.joint_type, plan.target_opening)
    rep.opening_ok = rep.reached_opening >= need - 1e-6
    if not rep.opening_ok:
        reasons.append(
            f"the furniture reached {rep.reached_opening:.3f} of the required {need:.3f}"
        )
    # joint limits
    lim = all(robot.within_limits(q, 1e-9) for q in Q)
    if include_approach and plan.approach:
        lim = lim and all(robot.within_limits(np.asarray(q), 1e-9) for q in plan.approach)
    rep.limits_held = lim
    if not lim:
        reasons.append("an arm joint leaves its limits")
    # collisions: approach (board closed) and handling (board at the hand's opening)
    streams: list[tuple[str, FloatArray, list[float]]] = []
    if include_approach and plan.approach:
        A = np.asarray(plan.approach, dtype=np.float64)
        streams.append(("approach", A, [0.0] * len(A)))
    streams.append(("handling", Q, openings))
    if include_store and plan.store:
        S = np.asarray(plan.store, dtype=np.float64)
        streams.append(("store", S, [openings[-1]] * len(S)))
    min_clear, min_link = math.inf, math.inf
    n_col, n_store_col = 0, 0
    first: str | None = None
    for label, poses, ss in streams:
        for j, (q, s) in enumerate(zip(poses, ss, strict=True)):
            c = _base_clearance(world, world_map, robot, q, s)
            hit = None
            if c < 0:
                hit = "base footprint"
            d_link, what = (math.inf, None)
            if col is not None:
                # the hand is at the handle (grasping, or going in / out): it may touch it
                near_handle = bool(
                    np.linalg.norm(robot.hand_pose(q)[:3, 3] - knob.point(s)) < contact_zone
                )
                d_link, what = _link_distance(world, col, q, s, link_margin, near_handle)
                if d_link <= link_margin and hit is None:
                    hit = what
            if label == "store":
                n_store_col += hit is not None
                continue
            min_clear = min(min_clear, c)
            min_link = min(min_link, d_link)
            if hit is not None:
                n_col += 1
                if first is None:
                    first = f"{label} pose {j}: {hit}"
    rep.min_base_clearance, rep.min_link_distance = min_clear, min_link
    rep.collisions, rep.first_collision, rep.store_collisions = n_col, first, n_store_col
    if n_col:
        reasons.append(f"{n_col} poses collide (first: {first})")
    rep.reasons = reasons
    rep.n_poses = len(Q)
    rep.success = not reasons
    return rep


def _base_clearance(
    world: _World, world_map: Map2D | None, robot: MobileManipulator, q: FloatArray, s: float
) -> float:
    """Base footprint disc clearance to the furniture parts' footprints and the map."""
    F = world.furniture
    T_wf = F.T_world_furniture
    D = F.displacement(s)
    best = math.inf
    p = q[:2]
    for name, pts in world.hull_pts.items():
        M = T_wf @ D if world.parts[name][1] else T_wf
        xy = (pts @ M[:3, :3].T + M[:3, 3])[:, :2]
        hull = xy[ConvexHull(xy).vertices]
        sd, _ = convex_signed_distance(p[None], hull[None])
        best = min(best, float(sd[0]))
    if world_map is not None and not world_map.empty:
        best = min(best, float(world_map.signed_distance(p)))
    return best - robot.footprint_radius


def _link_distance(
    world: _World,
    col: RobotCollisionModel,
    q: FloatArray,
    s: float,
    margin: float,
    grasped: bool = False,
) -> tuple[float, str | None]:
    """Smallest distance between a robot collision shape and the furniture / map shapes;
    ``grasped``: the hand's shapes are not checked against the furniture (it grasps it)."""
    F = world.furniture
    T_wf = F.T_world_furniture
    M_mov = T_wf @ F.displacement(s)
    objects = [
        Obstacle(
            name, shape, M_mov if moving else T_wf, world.box_lo[name], world.box_hi[name], grasped
        )
        for name, (shape, moving) in world.parts.items()
    ]
    objects += [
        Obstacle(name, shape, np.eye(4), lo, hi) for name, shape, lo, hi in world.map_shapes
    ]
    return col.distance(q, objects, reach=0.05 + margin)


# --------------------------------------------------------------------------------------------
# scenes
# --------------------------------------------------------------------------------------------


@dataclass
class PlanningScene:
    """One benchmark / test scene (world frame).

    ``furniture`` is the simulated furniture with the kind's true motion, ``model`` the
    IM-model a perfect teaching would give (frame ``furniture`` at the grasp),
    ``T_world_furniture`` that frame in the world, ``world_map`` the carcass, the wall behind
    it and an obstacle, ``q0`` the robot's start state.
    """

    kind: str
    board: BoardGeometry
    furniture: Furniture
    model: IMModel
    T_world_furniture: FloatArray
    world_map: Map2D
    q0: FloatArray
    T_F_furniture: FloatArray


def model_for_furniture(
    kind: str,
    furniture: Furniture,
    board: BoardGeometry,
    q_taught: float,
    *,
    registry: KindRegistry | None = None,
    rng: np.random.Generator | None = None,
    noise: float = 0.003,
    n_samples: int = 30,
    with_board: bool = True,
) -> tuple[IMModel, FloatArray]:
    """The IM-model of a simulated furniture, as a perfect teaching session would give it.

    The furniture frame is F translated to the grasp point ``(standoff, handle y, handle
    z)``; the articulation is the kind's ground truth (registry) with the taught range
    ``(0, q_taught)``; the grasp holds the handle with the approach into the board (hand z =
    -x_F) and the fingers closing across a horizontal bar (hand x = z_F) or along the board's
    width (vertical bar, knob); the instructed trajectory is the grasp carried along the true
    motion with ``noise`` (m, per axis) -- a person's hand is not a robot's.  Returns the model
    and ``T_F_furniture``.
    """
    reg = registry or default_registry()
    spec = furniture.spec
    art_b = reg.articulation_for_board(kind, board)
    g_b = np.array([spec.handle_standoff, spec.handle_position[0], spec.handle_position[1]])
    T_bf = make_pose(t=g_b)
    art_f = art_b.transformed(invert(T_bf), "furniture").model_copy(
        update={"q_range": (0.0, float(q_taught))}
    )
    z_h = np.array([-1.0, 0.0, 0.0])
    horizontal_bar = spec.handle_type == "bar" and spec.handle_orientation == "horizontal"
    x_h = np.array([0.0, 0.0, 1.0]) if horizontal_bar else np.array([0.0, 1.0, 0.0])
    G = make_pose(np.column_stack([x_h, np.cross(z_h, x_h), z_h]))
    rng = rng if rng is not None else np.random.default_rng(0)
    s = np.sort(np.concatenate(([0.0, q_taught], rng.uniform(0.0, q_taught, n_samples - 2))))
    poses = np.array([reg.board_motion(art_f, float(v)) @ G for v in s])
    poses[:, :3, 3] += rng.normal(0.0, noise, (len(s), 3))
    corners = furniture.board_corners_board - g_b
    T_wf = furniture.T_world_furniture @ T_bf
    model = IMModel(
        kind=kind,
        articulation=art_f,
        grasp=Grasp(T_furniture_hand=G, approach=z_h),
        trajectory=HandTrajectory(frame="furniture", times=np.arange(len(s)) * 0.3, poses=poses),
        board=FrontBoardModel(corners=corners, width=spec.board_width, height=spec.board_height)
        if with_board
        else FrontBoardModel(),
        T_teach_furniture=T_wf,
        provenance={"source": "imfurn.sim.execute.model_for_furniture"},
    )
    return model, T_bf


def default_handle_heights(robot: MobileManipulator) -> tuple[float, float]:
    """Handle heights (m above the floor) a robot's arm reaches with a level approach:
    from 0.45 below to 0.3 above its shoulder (the second arm joint) in units of the arm's
    length from there, at least 0.3 m."""
    m = robot.model
    data = m.createData()
    pin.forwardKinematics(m, data, pin.neutral(m))
    ids = sorted(m.getJointId(n) for n in robot.arm_joint_names)
    z = float(data.oMi[ids[1] if len(ids) > 1 else ids[0]].translation[2])
    length = sum(float(np.linalg.norm(m.jointPlacements[j].translation)) for j in ids[2:])
    length += float(np.linalg.norm(m.frames[robot.frame_id(robot.ee_frame)].placement.translation))
    return (max(0.3, z - 0.45 * length), z + 0.3 * length)


def random_scene(
    kind: str,
    rng: np.random.Generator,
    robot: MobileManipulator,
    *,
    registry: KindRegistry | None = None,
    handle_heights: tuple[float, float] | None = None,
    obstacle: bool = True,
) -> PlanningScene:
    """A random scene of ``kind`` for ``robot`` (seeded by ``rng``).

    Board size and handle from :func:`imfurn.sim.synthetic.random_board`; the handle at a height
    the robot's arm can reach (``handle_heights``, default from the robot's shoulder height);
    the carcass around the board, its back against a wall; one obstacle near the furniture
    (a side wall 0.9-1.5 m beside the carcass or a box 1.2-1.8 m in front of it, off to a
    side); the taught opening 60-100 % of the mechanism's range for prismatic kinds and 90-110
    degrees for revolute ones; the robot 1.3-2.5 m in front, anywhere it fits, facing anywhere.
    """
    from imfurn.sim.synthetic import random_board

    reg = registry or default_registry()
    info = reg.kinds()[kind]
    board = random_board(kind, rng, reg)
    art_b = reg.articulation_for_board(kind, board)
    if handle_heights is None:
        handle_heights = default_handle_heights(robot)
    hz = float(rng.uniform(*handle_heights))
    zc = hz - board.handle[1]
    thick = 0.02
    h2 = board.height / 2
    zc = max(zc, h2 + 0.08)
    frame = float(rng.uniform(0.03, 0.08))
    sliding = info.joint_type == "prismatic" and board.variant != "default"
    moving_body = "drawer_box" if (info.joint_type == "prismatic" and not sliding) else "board"
    depth = board.depth + 0.06
    top = zc + h2 + frame + float(rng.uniform(0.0, 0.25))
    q_max = float(art_b.q_range[1])
    if info.joint_type == "revolute":
        q_taught = math.radians(float(rng.uniform(90.0, min(110.0, math.degrees(q_max)))))
    else:
        q_taught = q_max * float(rng.uniform(0.6, 1.0))
    yaw = float(rng.uniform(-math.pi, math.pi))
    X, Y = (float(v) for v in rng.uniform(-1.0, 1.0, 2))
    hr = 0.006
    spec = FurnitureSpec(
        pose=(X, Y, yaw),
        board_width=board.width,
        board_height=board.height,
        board_thickness=thick,
        board_height_above_floor=zc,
        board_protrusion=thick if sliding else 0.0,
        carcass_width=board.width + 2 * frame,
        carcass_height=top,
        carcass_depth=depth,
        handle_type="bar",
        handle_orientation="horizontal" if moving_body == "drawer_box" else "vertical",
        handle_position=(
            float(np.clip(board.handle[0], -board.width / 2 + 0.03, board.width / 2 - 0.03)),
            float(np.clip(board.handle[1], -h2 + 0.07, h2 - 0.07)),
        ),
        handle_length=0.1,
        handle_diameter=2 * hr,
        handle_standoff=float(rng.uniform(0.03, 0.045)),
        moving_body=moving_body,
        joint_range=(0.0, q_max),
    )
    board = board.model_copy(update={"handle": spec.handle_position, "thickness": thick})
    art_b = reg.articulation_for_board(kind, board)
    furniture = Furniture(spec, lambda s, a=art_b: reg.board_motion(a, s))
    model, T_bf = model_for_furniture(kind, furniture, board, q_taught, registry=reg, rng=rng)
    T_wF = furniture.T_world_furniture
    # map: carcass, wall behind, one obstacle
    carcass = furniture.footprint_world(0.0)[0]
    lo, hi = spec.carcass_bounds

    def f2w(pts: FloatArray) -> FloatArray:
        P = np.c_[pts, np.zeros(len(pts))]
        return (P @ T_wF[:3, :3].T + T_wF[:3, 3])[:, :2]

    xb = lo[0] - 0.03
    wall = f2w(np.array([[xb, -2.5], [xb, 2.5], [xb - 0.1, 2.5], [xb - 0.1, -2.5]]))
    polys, names, heights = [carcass, wall], ["carcass", "wall"], [top, None]
    if obstacle:
        side = float(rng.choice([-1.0, 1.0]))
        if rng.uniform() < 0.5:
            off = float(rng.uniform(0.9, 1.5))
            yw = (hi[1] + off) if side > 0 else (lo[1] - off)
            ob = np.array(
                [[xb, yw], [xb + 2.0, yw], [xb + 2.0, yw + 0.1 * side], [xb, yw + 0.1 * side]]
            )
            polys.append(f2w(ob))
            names.append("side_wall")
            heights.append(None)
        else:
            a = float(rng.uniform(0.3, 0.6))
            cx = float(rng.uniform(1.2, 1.8))
            cy = side * float(rng.uniform(0.7, 1.3)) + 0.5 * (lo[1] + hi[1])
            ob = np.array(
                [
                    [cx - a / 2, cy - a / 2],
                    [cx + a / 2, cy - a / 2],
                    [cx + a / 2, cy + a / 2],
                    [cx - a / 2, cy + a / 2],
                ]
            )
            polys.append(f2w(ob))
            names.append("box")
            heights.append(float(rng.uniform(0.4, 0.9)))
    world_map = Map2D(polys, names=names, heights=heights)
    # start state: 1.3-2.5 m in front, clear of everything
    q0 = None
    for _ in range(200):
        d = float(rng.uniform(1.3, 2.5))
        b = float(rng.uniform(-1.0, 1.0))
        p_f = np.array([d * math.cos(b), d * math.sin(b)])
        p = f2w(p_f[None])[0]
        if world_map.signed_distance(p) - robot.footprint_radius < 0.15:
            continue
        q0 = robot.configuration(float(p[0]), float(p[1]), float(rng.uniform(-math.pi, math.pi)))
        break
    if q0 is None:  # pragma: no cover - the ranges above always leave room
        raise InputError("no free start pose in the random scene", field="scene")
    return PlanningScene(
        kind=kind,
        board=board,
        furniture=furniture,
        model=model,
        T_world_furniture=T_wF @ T_bf,
        world_map=world_map,
        q0=q0,
        T_F_furniture=T_bf,
    )


def furniture_map(furniture: Furniture, *, wall: bool = True) -> Map2D:
    """The 2D map of a simulated furniture (world frame): its carcass footprint and, with
    ``wall``, the room's wall behind it (as :func:`imfurn.sim.furniture.room_meshes` puts it)."""
    from imfurn.sim.furniture import room_meshes

    polys = [furniture.footprint_world(0.0)[0]]
    names = ["carcass"]
    heights: list[float | None] = [float(furniture.spec.carcass_height)]
    if wall:
        w = room_meshes(furniture)["wall"]
        xy = np.asarray(w.vertices)[:, :2]
        polys.append(xy[ConvexHull(xy).vertices])
        names.append("wall")
        heights.append(None)
    return Map2D(polys, names=names, heights=heights)


def scene_from_session(
    truth: Any,
    model: IMModel,
    robot: MobileManipulator,
    *,
    q0: Any = None,
    world_map: Map2D | None = None,
) -> PlanningScene:
    """A planning scene from a simulated teaching session and the IM-model built from it.

    ``truth`` is the :class:`~imfurn.sim.SimTruth` of :func:`imfurn.sim.simulate_session`;
    the model's furniture frame is placed in the world through the session's true odometry
    origin, ``T_world_furniture = truth.teach.T_world_odom @ model.T_teach_furniture`` (the
    model's own estimate, so model errors show in the execution check).  The map is
    :func:`furniture_map` unless given; the start state defaults to the pose the teaching
    started from (arm at rest).
    """
    teach = truth.teach
    T_wo = np.asarray(teach.T_world_odom, dtype=np.float64)
    T_wf = T_wo @ np.asarray(model.T_teach_furniture, dtype=np.float64)
    furn = truth.furniture
    if world_map is None:
        world_map = furniture_map(furn)
    if q0 is None:
        Tb = np.asarray(teach.T_world_base[0], dtype=np.float64)
        q0 = robot.configuration(float(Tb[0, 3]), float(Tb[1, 3]), math.atan2(Tb[1, 0], Tb[0, 0]))
    return PlanningScene(
        kind=model.kind,
        board=truth.board,
        furniture=furn,
        model=model,
        T_world_furniture=T_wf,
        world_map=world_map,
        q0=np.asarray(q0, dtype=np.float64),
        T_F_furniture=invert(furn.T_world_furniture) @ T_wf,
    )
