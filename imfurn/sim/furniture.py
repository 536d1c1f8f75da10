"""A simulated piece of furniture: a carcass with an opening, a front board with a handle, and
the parts that move with the board, driven by a board motion given from outside.

In: a :class:`FurnitureSpec` and ``motion(q) -> D(q)``, the board's rigid displacement in the
furniture frame F at joint coordinate ``q`` (``D(0) = I``; the kind lives in this callable,
nothing here names one).  Out: meshes, renderable scenes, footprints and ground-truth poses at
``q``, in F or in the world (``T_world_board(q) = T_world_furniture @ D(q)``).  The frames
(F, board B, grasp H) are described in docs/architecture.md.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import trimesh
from scipy.spatial import ConvexHull

from imfurn._types import Points2, Points3, Pose, Vec3
from imfurn.errors import InputError
from imfurn.geometry import make_pose, planar_pose, rigid_problem, transform_points
from imfurn.sim.furniture_meshes import moving_meshes, room_meshes_furniture, static_meshes
from imfurn.sim.furniture_spec import FurnitureSpec
from imfurn.sim.raycast import Material, Scene, SceneObject
from imfurn.sim.textures import stable_seed

__all__ = ["Furniture", "FurnitureSpec", "Motion", "room_meshes"]

#: Board motion: joint coordinate q -> (4,4) displacement D(q) of the board in frame F.
Motion = Callable[[float], Pose]


class Furniture:
    """A simulated piece of furniture: :class:`FurnitureSpec` geometry + a board motion.

    ``motion(q)`` returns D(q), the board's rigid displacement in frame F (``D(0) = I``); every
    part listed in :attr:`moving_parts` moves with it.  All ``*_world`` results are in WORLD
    coordinates; ``q`` must lie in ``spec.joint_range`` (else :class:`InputError`).
    """

    def __init__(self, spec: FurnitureSpec, motion: Motion) -> None:
        if not isinstance(spec, FurnitureSpec):
            raise InputError(f"expected FurnitureSpec, got {type(spec).__name__}", field="spec")
        if not callable(motion):
            raise InputError("the board motion must be callable q -> 4x4", field="motion")
        self.spec = spec
        self.motion = motion
        D0 = self.displacement(0.0)
        if not np.allclose(D0, np.eye(4), atol=1e-9):
            raise InputError("motion(0) must be the identity (board closed)", field="motion")
        x, y, yaw = spec.pose
        T = planar_pose(x, y, yaw)
        T[2, 3] = spec.board_height_above_floor
        self._T_world_furniture = T
        self._static_f, self._moving_f = static_meshes(spec), moving_meshes(spec)

    # ---- frames ------------------------------------------------------------------------------

    @property
    def T_world_furniture(self) -> Pose:
        """(4,4) pose of frame F in the world."""
        return self._T_world_furniture.copy()

    @property
    def joint_range(self) -> tuple[float, float]:
        return self.spec.joint_range

    @property
    def moving_parts(self) -> tuple[str, ...]:
        """Names of the meshes that move with D(q)."""
        return tuple(self._moving_f)

    @property
    def static_parts(self) -> tuple[str, ...]:
        return tuple(self._static_f)

    def displacement(self, q: float) -> Pose:
        """D(q): (4,4) board displacement in F, checked to be a finite rigid transform."""
        q0, q1 = self.spec.joint_range
        if not np.isfinite(q) or q < q0 - 1e-9 or q > q1 + 1e-9:
            raise InputError(f"q={q!r} outside the joint range [{q0}, {q1}]", field="q")
        D = np.asarray(self.motion(float(q)), dtype=np.float64)
        problem = rigid_problem(D)
        if problem is not None:
            raise InputError(f"motion({q}) is not a rigid transform: {problem}", field="motion")
        return D

    def T_furniture_board(self, q: float) -> Pose:
        """(4,4) pose of the board frame B in F at q (= D(q))."""
        return self.displacement(q)

    def board_pose_world(self, q: float) -> Pose:
        """T_world_board(q): origin at the board's outer-face centre, axes as F when closed."""
        return self._T_world_furniture @ self.displacement(q)

    # ---- ground truth in the board frame -------------------------------------------------------

    @property
    def board_size(self) -> tuple[float, float, float]:
        """(width, height, thickness) of the front board."""
        s = self.spec
        return (s.board_width, s.board_height, s.board_thickness)

    @property
    def board_corners_board(self) -> Points3:
        """(4,3) outer-face corners in B: top-left, top-right, bottom-right, bottom-left as
        seen from the front (left = -y)."""
        w2, h2 = self.spec.board_width / 2, self.spec.board_height / 2
        return np.array([[0, -w2, h2], [0, w2, h2], [0, w2, -h2], [0, -w2, -h2]], dtype=float)

    @property
    def handle_point_board(self) -> Vec3:
        """(3,) the grasp point on the handle in B."""
        hy, hz = self.spec.handle_position
        return np.array([self.spec.handle_standoff, hy, hz])

    @property
    def T_board_grasp(self) -> Pose:
        """(4,4) grasp frame H in B (see the module docstring for the axes)."""
        s = self.spec
        z_h = np.array([-1.0, 0.0, 0.0])
        if s.handle_type == "bar" and s.handle_orientation == "horizontal":
            x_h = np.array([0.0, 1.0, 0.0])
        else:
            x_h = np.array([0.0, 0.0, 1.0])
        return make_pose(np.column_stack([x_h, np.cross(z_h, x_h), z_h]), self.handle_point_board)

    def board_corners_world(self, q: float) -> Points3:
        """(4,3) board outer-face corners in the world (order of :attr:`board_corners_board`)."""
        return transform_points(self.board_pose_world(q), self.board_corners_board)

    def board_center_world(self, q: float) -> Vec3:
        """(3,) the board's outer-face centre in the world."""
        return self.board_pose_world(q)[:3, 3].copy()

    def handle_point_world(self, q: float) -> Vec3:
        """(3,) the grasp point on the handle in the world."""
        return transform_points(self.board_pose_world(q), self.handle_point_board[None])[0]

    def grasp_pose_world(self, q: float) -> Pose:
        """T_world_hand(q): the grasp frame H at the handle (z into the board)."""
        return self.board_pose_world(q) @ self.T_board_grasp

    # ---- meshes ----------------------------------------------------------------------------------

    def meshes_furniture(self, q: float) -> dict[str, trimesh.Trimesh]:
        """Meshes at q in frame F (fresh copies)."""
        D = self.displacement(q)
        out = {k: m.copy() for k, m in self._static_f.items()}
        out.update({k: m.copy().apply_transform(D) for k, m in self._moving_f.items()})
        return out

    def meshes(self, q: float) -> dict[str, trimesh.Trimesh]:
        """Meshes at q in the WORLD frame: "carcass", ["shelf"], "board", "handle",
        ["drawer_box"] (fresh copies)."""
        return {
            k: m.apply_transform(self._T_world_furniture)
            for k, m in self.meshes_furniture(q).items()
        }

    def scene_mesh(self, q: float) -> trimesh.Trimesh:
        """All furniture meshes at q concatenated (WORLD frame)."""
        return trimesh.util.concatenate(list(self.meshes(q).values()))

    def materials(self) -> dict[str, Material]:
        """Materials of the parts (wood for carcass, shelf, board, drawer box; metal handle)."""
        s = self.spec

        def off(name: str) -> tuple[float, float]:
            r = np.random.default_rng(stable_seed("offset", s.texture_seed, name))
            return (float(r.uniform(0, 2)), float(r.uniform(0, 2)))

        def wood(color: tuple[int, int, int], name: str, k: float = 1.0) -> Material:
            bgr = (k * color[0], k * color[1], k * color[2])
            return Material(bgr, "wood", s.texture_seed, texture_offset=off(name))

        return {
            "carcass": wood(s.carcass_color, "carcass"),
            "shelf": wood(s.carcass_color, "shelf"),
            "board": wood(s.board_color, "board"),
            "drawer_box": wood(s.board_color, "drawer_box", 0.9),
            "handle": Material(
                tuple(map(float, s.handle_color)), "metal", s.texture_seed, 0.6, 40.0
            ),
            "floor": Material(tuple(map(float, s.floor_color)), "tiles", s.texture_seed + 1),
            "wall": Material(tuple(map(float, s.wall_color)), "plain", s.texture_seed + 2),
        }

    def scene(self, q: float, room: bool = True) -> Scene:
        """A renderable :class:`Scene` at q (WORLD frame), with the room when ``room``.

        Moving parts carry the board frame as texture frame, so their grain moves with them.
        """
        mats = self.materials()
        T_world_board = self.board_pose_world(q)
        T_world_furniture = self._T_world_furniture
        objs = [
            SceneObject(
                name,
                mesh,
                mats[name],
                T_world_board if name in self._moving_f else T_world_furniture,
            )
            for name, mesh in self.meshes(q).items()
        ]
        if room:
            objs += [
                SceneObject(name, mesh, mats[name], T_world_furniture)
                for name, mesh in room_meshes(self).items()
            ]
        return Scene(objs)

    # ---- footprints --------------------------------------------------------------------------

    def footprint_parts_world(self, q: float) -> dict[str, Points2]:
        """{name: (k,2) counter-clockwise convex hull in world xy} of every mesh at q."""
        out = {}
        for name, m in self.meshes(q).items():
            xy = np.asarray(m.vertices)[:, :2]
            out[name] = xy[ConvexHull(xy).vertices]
        return out

    def footprint_world(self, q: float) -> list[Points2]:
        """[carcass, moving part] (k,2) counter-clockwise polygons in world xy at q.

        The carcass is its outer rectangle (shelves are inside it); the moving part is the
        convex hull of everything in :attr:`moving_parts`.
        """
        meshes = self.meshes(q)
        carcass = np.asarray(meshes["carcass"].vertices)[:, :2]
        moving = np.vstack([np.asarray(meshes[k].vertices)[:, :2] for k in self._moving_f])
        return [carcass[ConvexHull(carcass).vertices], moving[ConvexHull(moving).vertices]]


def room_meshes(
    furniture: Furniture,
    floor_size: float = 8.0,
    wall_width: float = 5.0,
    wall_height: float = 2.6,
    wall_gap: float = 0.03,
) -> dict[str, trimesh.Trimesh]:
    """Background for images and scans, in the WORLD frame: {"floor", "wall"}.

    The floor is a ``floor_size`` square slab (top face at z = 0) centred below the furniture;
    the wall is a slab parallel to the board, ``wall_gap`` behind the carcass's back.
    """
    if min(floor_size, wall_width, wall_height) <= 0 or wall_gap < 0:
        raise InputError("room sizes must be positive", field="room")
    meshes = room_meshes_furniture(furniture.spec, floor_size, wall_width, wall_height, wall_gap)
    T = furniture.T_world_furniture
    return {name: mesh.apply_transform(T) for name, mesh in meshes.items()}
