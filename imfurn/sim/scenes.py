"""Planning scenes: a simulated furniture, its IM-model, a map and a robot start state.

In: a kind and a seeded ``np.random.Generator`` (:func:`random_scene`), or a simulated teaching
session and the IM-model built from it (:func:`scene_from_session`).  Out: a
:class:`PlanningScene` in the world frame (z up, floor z = 0); the simulated furniture frame F
sits at the closed board's outer-face centre, the IM-model's ``furniture`` frame at the grasp.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.spatial import ConvexHull

from imfurn._types import Config, Points2, Pose
from imfurn.errors import InputError
from imfurn.geometry import invert, make_pose, transform_points
from imfurn.models import (
    BoardGeometry,
    FrontBoardModel,
    Grasp,
    HandTrajectory,
    IMModel,
)
from imfurn.planning.maps import Map2D
from imfurn.plugin.registry import KindRegistry, default_registry
from imfurn.robot import MobileManipulator
from imfurn.sim.furniture import Furniture, FurnitureSpec, room_meshes

__all__ = [
    "PlanningScene",
    "default_handle_heights",
    "furniture_map",
    "model_for_furniture",
    "random_scene",
    "scene_from_session",
]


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
    T_world_furniture: Pose
    world_map: Map2D
    q0: Config
    T_F_furniture: Pose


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
) -> tuple[IMModel, Pose]:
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
    art_F = reg.articulation_for_board(kind, board)
    g_F = np.array([spec.handle_standoff, spec.handle_position[0], spec.handle_position[1]])
    T_F_furniture = make_pose(t=g_F)
    art_furniture = art_F.transformed(invert(T_F_furniture), "furniture").model_copy(
        update={"q_range": (0.0, float(q_taught))}
    )
    z_h = np.array([-1.0, 0.0, 0.0])
    horizontal_bar = spec.handle_type == "bar" and spec.handle_orientation == "horizontal"
    x_h = np.array([0.0, 0.0, 1.0]) if horizontal_bar else np.array([0.0, 1.0, 0.0])
    T_furniture_hand = make_pose(np.column_stack([x_h, np.cross(z_h, x_h), z_h]))
    rng = rng if rng is not None else np.random.default_rng(0)
    s = np.sort(np.concatenate(([0.0, q_taught], rng.uniform(0.0, q_taught, n_samples - 2))))
    poses = np.array([reg.board_motion(art_furniture, float(v)) @ T_furniture_hand for v in s])
    poses[:, :3, 3] += rng.normal(0.0, noise, (len(s), 3))
    corners = furniture.board_corners_board - g_F
    model = IMModel(
        kind=kind,
        articulation=art_furniture,
        grasp=Grasp(T_furniture_hand=T_furniture_hand, approach=z_h),
        trajectory=HandTrajectory(frame="furniture", times=np.arange(len(s)) * 0.3, poses=poses),
        board=FrontBoardModel(corners=corners, width=spec.board_width, height=spec.board_height)
        if with_board
        else FrontBoardModel(),
        T_teach_furniture=furniture.T_world_furniture @ T_F_furniture,
        provenance={"source": "imfurn.sim.execute.model_for_furniture"},
    )
    return model, T_F_furniture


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
    side); the taught opening 60-100 % of the mechanism's range for a board that slides and
    90-110 degrees for one that swings (``KindInfo.moves``; about a hinge of any direction),
    80-100 % of the range of one that stops short of 90 degrees;
    the robot 1.3-2.5 m in front, anywhere it fits, facing anywhere.
    """
    from imfurn.sim.synthetic import random_board

    reg = registry or default_registry()
    board = random_board(kind, rng, reg)
    if handle_heights is None:
        handle_heights = default_handle_heights(robot)
    spec, q_taught = _random_spec(kind, board, rng, reg, handle_heights)
    board = board.model_copy(
        update={"handle": spec.handle_position, "thickness": spec.board_thickness}
    )
    art_F = reg.articulation_for_board(kind, board)
    furniture = Furniture(spec, lambda s, a=art_F: reg.board_motion(a, s))
    model, T_F_furniture = model_for_furniture(
        kind, furniture, board, q_taught, registry=reg, rng=rng
    )
    world_map = _random_map(furniture, rng, obstacle)
    T_world_F = furniture.T_world_furniture
    return PlanningScene(
        kind=kind,
        board=board,
        furniture=furniture,
        model=model,
        T_world_furniture=T_world_F @ T_F_furniture,
        world_map=world_map,
        q0=_free_start(robot, world_map, T_world_F, rng),
        T_F_furniture=T_F_furniture,
    )


def _random_spec(
    kind: str,
    board: BoardGeometry,
    rng: np.random.Generator,
    reg: KindRegistry,
    handle_heights: tuple[float, float],
) -> tuple[FurnitureSpec, float]:
    """The furniture round a random board (handle at a height in ``handle_heights``, a carcass
    frame, a random pose in the world) and the taught opening."""
    info = reg.kinds()[kind]
    q_max = float(reg.articulation_for_board(kind, board).q_range[1])
    thick = 0.02
    h2 = board.height / 2
    zc = max(float(rng.uniform(*handle_heights)) - board.handle[1], h2 + 0.08)
    frame = float(rng.uniform(0.03, 0.08))
    sliding = info.moves == "slides_across"
    moving_body = "drawer_box" if info.pulls_out_cavity else "board"
    top = zc + h2 + frame + float(rng.uniform(0.0, 0.25))
    if info.moves == "swings":
        # about a hinge of any direction, 90-110 degrees (square to the opening and a little
        # past it); a mechanism that stops short of 90 degrees: 80-100 % of its range
        hi = min(110.0, math.degrees(q_max))
        lo = 90.0 if hi >= 90.0 else 0.8 * hi
        q_taught = math.radians(float(rng.uniform(lo, hi)))
    else:
        q_taught = q_max * float(rng.uniform(0.6, 1.0))
    yaw = float(rng.uniform(-math.pi, math.pi))
    X, Y = (float(v) for v in rng.uniform(-1.0, 1.0, 2))
    spec = FurnitureSpec(
        pose=(X, Y, yaw),
        board_width=board.width,
        board_height=board.height,
        board_thickness=thick,
        board_height_above_floor=zc,
        board_protrusion=thick if sliding else 0.0,
        carcass_width=board.width + 2 * frame,
        carcass_height=top,
        carcass_depth=board.depth + 0.06,
        handle_type="knob" if info.handle == "knob" else "bar",
        handle_orientation="horizontal" if info.handle == "horizontal_bar" else "vertical",
        handle_position=(
            float(np.clip(board.handle[0], -board.width / 2 + 0.03, board.width / 2 - 0.03)),
            float(np.clip(board.handle[1], -h2 + 0.07, h2 - 0.07)),
        ),
        handle_length=0.1,
        handle_diameter=2 * 0.006,
        handle_standoff=float(rng.uniform(0.03, 0.045)),
        moving_body=moving_body,
        joint_range=(0.0, q_max),
    )
    return spec, q_taught


def _F_to_world_xy(T_world_F: Pose, pts: Points2) -> Points2:
    """Points of F's floor-parallel plane (k, 2) as world xy."""
    return transform_points(T_world_F, np.c_[pts, np.zeros(len(pts))])[:, :2]


def _random_map(furniture: Furniture, rng: np.random.Generator, obstacle: bool) -> Map2D:
    """The carcass, the wall behind it and, with ``obstacle``, a side wall or a box."""
    T_world_F = furniture.T_world_furniture
    spec = furniture.spec
    carcass = furniture.footprint_world(0.0)[0]
    lo, hi = spec.carcass_bounds
    xb = lo[0] - 0.03
    wall = np.array([[xb, -2.5], [xb, 2.5], [xb - 0.1, 2.5], [xb - 0.1, -2.5]])
    polys = [carcass, _F_to_world_xy(T_world_F, wall)]
    names: list[str] = ["carcass", "wall"]
    heights: list[float | None] = [spec.carcass_height, None]
    if obstacle:
        poly_F, name, height = _random_obstacle(rng, lo, hi, xb)
        polys.append(_F_to_world_xy(T_world_F, poly_F))
        names.append(name)
        heights.append(height)
    return Map2D(polys, names=names, heights=heights)


def _random_obstacle(
    rng: np.random.Generator, lo: Any, hi: Any, xb: float
) -> tuple[Points2, str, float | None]:
    """A side wall 0.9-1.5 m beside the carcass (bounds ``lo``, ``hi`` in F) or a box 1.2-1.8 m
    in front of it, off to a side: its polygon in F, name and height (None: full height)."""
    side = float(rng.choice([-1.0, 1.0]))
    if rng.uniform() < 0.5:
        off = float(rng.uniform(0.9, 1.5))
        yw = (hi[1] + off) if side > 0 else (lo[1] - off)
        wall = np.array(
            [[xb, yw], [xb + 2.0, yw], [xb + 2.0, yw + 0.1 * side], [xb, yw + 0.1 * side]]
        )
        return wall, "side_wall", None
    a = float(rng.uniform(0.3, 0.6))
    cx = float(rng.uniform(1.2, 1.8))
    cy = side * float(rng.uniform(0.7, 1.3)) + 0.5 * (lo[1] + hi[1])
    box = np.array(
        [
            [cx - a / 2, cy - a / 2],
            [cx + a / 2, cy - a / 2],
            [cx + a / 2, cy + a / 2],
            [cx - a / 2, cy + a / 2],
        ]
    )
    return box, "box", float(rng.uniform(0.4, 0.9))


def _free_start(
    robot: MobileManipulator, world_map: Map2D, T_world_F: Pose, rng: np.random.Generator
) -> Config:
    """A start state 1.3-2.5 m in front of the furniture, clear of everything, any heading."""
    for _ in range(200):
        d = float(rng.uniform(1.3, 2.5))
        b = float(rng.uniform(-1.0, 1.0))
        p = _F_to_world_xy(T_world_F, np.array([[d * math.cos(b), d * math.sin(b)]]))[0]
        if world_map.signed_distance(p) - robot.footprint_radius < 0.15:
            continue
        return robot.configuration(float(p[0]), float(p[1]), float(rng.uniform(-math.pi, math.pi)))
    raise InputError(  # pragma: no cover - the ranges above always leave room
        "no free start pose in the random scene", field="scene"
    )


def furniture_map(furniture: Furniture, *, wall: bool = True) -> Map2D:
    """The 2D map of a simulated furniture (world frame): its carcass footprint and, with
    ``wall``, the room's wall behind it (as :func:`imfurn.sim.furniture.room_meshes` puts it)."""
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
    T_world_teach = np.asarray(teach.T_world_odom, dtype=np.float64)
    T_world_furniture = T_world_teach @ np.asarray(model.T_teach_furniture, dtype=np.float64)
    furn = truth.furniture
    if world_map is None:
        world_map = furniture_map(furn)
    if q0 is None:
        T_world_base = np.asarray(teach.T_world_base[0], dtype=np.float64)
        x, y = float(T_world_base[0, 3]), float(T_world_base[1, 3])
        q0 = robot.configuration(x, y, math.atan2(T_world_base[1, 0], T_world_base[0, 0]))
    return PlanningScene(
        kind=model.kind,
        board=truth.board,
        furniture=furn,
        model=model,
        T_world_furniture=T_world_furniture,
        world_map=world_map,
        q0=np.asarray(q0, dtype=np.float64),
        T_F_furniture=invert(furn.T_world_furniture) @ T_world_furniture,
    )
