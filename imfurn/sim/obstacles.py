"""The simulated world as the execution check sees it: what the robot may hit.

In: a :class:`~imfurn.sim.furniture.Furniture` and an optional :class:`~imfurn.planning.maps.Map2D`
(world frame).  Out: an :class:`ExecutionWorld` that gives, for a robot configuration and the
furniture's joint coordinate ``s``, the base footprint's clearance and the smallest distance of
the robot's collision shapes (coal) to the furniture's parts (frame F, moved to ``s``) and to the
map's obstacles (extruded prisms, world frame).
"""

from __future__ import annotations

import math

import coal
import numpy as np
import trimesh
from scipy.spatial import ConvexHull

from imfurn._types import Config, FloatArray, Points2
from imfurn.geometry import convex_signed_distance, transform_points
from imfurn.planning.collision import Obstacle, RobotCollisionModel
from imfurn.planning.maps import Map2D
from imfurn.robot import MobileManipulator
from imfurn.sim.furniture import Furniture

__all__ = ["ExecutionWorld"]

#: height (m) of a map obstacle whose height the map does not give
_DEFAULT_OBSTACLE_HEIGHT = 2.5


def _bvh(mesh: trimesh.Trimesh) -> coal.BVHModelOBBRSS:
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(mesh.faces), len(mesh.vertices))
    bvh.addVertices(np.asarray(mesh.vertices, dtype=np.float64))
    bvh.addTriangles(np.asarray(mesh.faces, dtype=np.int32))
    bvh.endModel()
    return bvh


def _inside(poly: Points2, convex: Points2, tol: float) -> bool:
    """Whether every vertex of ``poly`` (k, 2) lies within ``tol`` (m) of the convex polygon
    ``convex`` (m, 2) or inside it."""
    P = np.asarray(poly, dtype=np.float64)
    sd, _ = convex_signed_distance(P, np.broadcast_to(convex, (len(P), *np.shape(convex))))
    return bool(np.all(sd <= tol))


def _prism(poly: Points2, height: float) -> trimesh.Trimesh:
    """A convex prism over a convex polygon (k, 2), floor to ``height``."""
    k = len(poly)
    v = np.vstack([np.c_[poly, np.zeros(k)], np.c_[poly, np.full(k, height)]])
    return trimesh.Trimesh(v, ConvexHull(v).simplices, process=True).convex_hull


class ExecutionWorld:
    """The furniture's parts (the handle left out: the hand holds it) as coal shapes and convex
    hulls in frame F, and the map's obstacles as coal prisms in the world.

    The furniture's own footprint in the map stands for the meshes above it: a solid prism
    there would put the cavity the arm reaches into (store) inside an obstacle.
    """

    def __init__(self, furniture: Furniture, world_map: Map2D | None) -> None:
        self.furniture = furniture
        self.world_map = world_map
        self.parts: dict[str, tuple[coal.BVHModelOBBRSS, bool]] = {}  # name -> (shape, moving)
        self.hull_pts: dict[str, FloatArray] = {}  # name -> (k, 3) convex-hull vertices in F
        self.box_lo: dict[str, FloatArray] = {}
        self.box_hi: dict[str, FloatArray] = {}
        moving = set(furniture.moving_parts)
        for name, mesh in furniture.meshes_furniture(0.0).items():
            if name == "handle":
                continue
            self.parts[name] = (_bvh(mesh), name in moving)
            self.hull_pts[name] = np.asarray(mesh.convex_hull.vertices, dtype=np.float64)
            self.box_lo[name], self.box_hi[name] = mesh.bounds[0].copy(), mesh.bounds[1].copy()
        self.map_shapes: list[tuple[str, coal.BVHModelOBBRSS, FloatArray, FloatArray]] = []
        if world_map is not None:
            self._add_map(world_map)

    def _add_map(self, world_map: Map2D) -> None:
        own = self.furniture.footprint_world(0.0)[0]
        for k, (poly, h) in enumerate(zip(world_map.polygons, world_map.heights, strict=True)):
            if _inside(poly, own, tol=0.01):
                continue
            height = _DEFAULT_OBSTACLE_HEIGHT if h is None else float(h)
            try:
                hull = poly[ConvexHull(poly).vertices]
            except Exception:  # degenerate polygon
                continue
            mesh = _prism(hull, height)
            name = world_map.names[k] or f"obstacle_{k}"
            self.map_shapes.append((name, _bvh(mesh), mesh.bounds[0].copy(), mesh.bounds[1].copy()))

    def base_clearance(self, robot: MobileManipulator, q: Config, s: float) -> float:
        """Base footprint disc clearance (m) to the furniture parts' footprints at ``s`` and to
        the map."""
        F = self.furniture
        T_world_F = F.T_world_furniture
        D = F.displacement(s)
        best = math.inf
        p = q[:2]
        for name, pts in self.hull_pts.items():
            M = T_world_F @ D if self.parts[name][1] else T_world_F
            xy = transform_points(M, pts)[:, :2]
            hull = xy[ConvexHull(xy).vertices]
            sd, _ = convex_signed_distance(p[None], hull[None])
            best = min(best, float(sd[0]))
        if self.world_map is not None and not self.world_map.empty:
            best = min(best, float(self.world_map.signed_distance(p)))
        return best - robot.footprint_radius

    def link_distance(
        self,
        col: RobotCollisionModel,
        q: Config,
        s: float,
        margin: float,
        grasped: bool = False,
    ) -> tuple[float, str | None]:
        """Smallest distance between a robot collision shape and the furniture / map shapes;
        ``grasped``: the hand's shapes are not checked against the furniture (it grasps it)."""
        F = self.furniture
        T_world_F = F.T_world_furniture
        M_moving = T_world_F @ F.displacement(s)
        objects = [
            Obstacle(
                name,
                shape,
                M_moving if moving else T_world_F,
                self.box_lo[name],
                self.box_hi[name],
                grasped,
            )
            for name, (shape, moving) in self.parts.items()
        ]
        objects += [
            Obstacle(name, shape, np.eye(4), lo, hi) for name, shape, lo, hi in self.map_shapes
        ]
        return col.distance(q, objects, reach=0.05 + margin)
