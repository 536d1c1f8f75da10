"""The robot's collision shapes (coal, from its URDF) and their distance to boxes.

:class:`RobotCollisionModel` places every collision shape of the robot's URDF in the world for
a configuration ``q`` (the planar base pose and the arm angles); :meth:`~RobotCollisionModel.
box_distance` is the smallest distance of those shapes to a set of oriented boxes (world) --
what the planner knows of the furniture it handles (the board at its opening, the pulled-out
drawer, the carcass's front round the opening).  The execution check in :mod:`imfurn.sim`
measures the same shapes against the simulated furniture's meshes.

Frames: ``world`` (z up, floor z = 0); boxes are given by their centre pose in the world and
their half extents.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import coal
import numpy as np
import pinocchio as pin

from imfurn._types import Config, FloatArray, Pose, Poses, Vec3
from imfurn.geometry import planar_pose
from imfurn.robot import MobileManipulator

__all__ = ["Box", "Obstacle", "RobotCollisionModel", "coal_transform"]

Box = tuple[str, Pose, Vec3]
"""``(name, T_world_box (4, 4) at the box's centre, half extents (3,))``."""


class Obstacle(NamedTuple):
    """A coal shape in the world: ``T_world`` its pose, ``lo`` / ``hi`` the corners of its
    bounding box in its own frame (the broad phase), ``skip_hand`` to leave the hand's shapes
    out against it (the part the hand grasps)."""

    name: str
    shape: Any
    T_world: Pose
    lo: Vec3
    hi: Vec3
    skip_hand: bool = False


def coal_transform(T_a_b: Pose) -> coal.Transform3s:
    """A 4x4 pose ``T_a_b`` as a coal transform."""
    return coal.Transform3s(np.ascontiguousarray(T_a_b[:3, :3]), np.ascontiguousarray(T_a_b[:3, 3]))


class RobotCollisionModel:
    """The robot's URDF collision shapes as coal objects, placed in the world for a ``q``.

    Built from the full URDF model (locked joints at the robot's locked configuration), so
    every link of the robot is included.  ``names`` are pinocchio geometry names
    (``<link>_<k>``); ``radii`` bounding-sphere radii used as a broad phase.
    """

    def __init__(self, robot: MobileManipulator, ignore: tuple[str, ...] = ("safety",)) -> None:
        self.robot = robot
        full = robot.full_model
        self.geom = robot.collision_geometry(ignore)
        self.gdata = self.geom.createData()
        self.data = full.createData()
        self.names = [o.name for o in self.geom.geometryObjects]
        self.links = [str(full.frames[o.parentFrame].name) for o in self.geom.geometryObjects]
        self.shapes = [o.geometry for o in self.geom.geometryObjects]
        radii = []
        centers = []
        for o in self.geom.geometryObjects:
            g = o.geometry
            g.computeLocalAABB()
            bb = g.aabb_local
            lo, hi = np.asarray(bb.min_), np.asarray(bb.max_)
            centers.append(0.5 * (lo + hi))
            radii.append(0.5 * float(np.linalg.norm(hi - lo)))
        self.radii = np.array(radii)
        self.local_centers = np.array(centers)
        # hand geometries: on the last arm joint or below it (palm, fingers); they may touch
        # the part that carries the grasped handle
        last = max(full.getJointId(n) for n in robot.arm_joint_names)

        def below(j: int) -> bool:
            while j > 0:
                if j == last:
                    return True
                j = full.parents[j]
            return False

        self.hand = np.array([below(o.parentJoint) for o in self.geom.geometryObjects])
        self._last_arm: FloatArray | None = None
        self._last_T_base_geoms: Poses = np.zeros((0, 4, 4))

    def placement_array(self, q: Config) -> Poses:
        """``T_world_geometry`` ``(K, 4, 4)`` of every collision shape at configuration ``q``."""
        arm = np.asarray(q[3:], dtype=np.float64)
        if self._last_arm is None or not np.array_equal(arm, self._last_arm):
            qf = self.robot.full_configuration(arm)
            full = self.robot.full_model
            pin.forwardKinematics(full, self.data, qf)
            pin.updateGeometryPlacements(full, self.data, self.geom, self.gdata)
            # in the base frame; a drive with the arm held reuses it
            self._last_T_base_geoms = np.array([M.homogeneous for M in self.gdata.oMg]).reshape(
                -1, 4, 4
            )
            self._last_arm = arm.copy()
        return planar_pose(q[0], q[1], q[2]) @ self._last_T_base_geoms

    def placements(self, q: Config) -> list[Pose]:
        """``T_world_geometry`` (4x4) of every collision shape at configuration ``q``."""
        return list(self.placement_array(q))

    def distance(
        self, q: Config, objects: Sequence[Obstacle], *, reach: float = 0.05
    ) -> tuple[float, str | None]:
        """Smallest distance (m, negative when penetrating) of the robot's shapes at ``q`` to
        ``objects`` (world) and which pair it is (``"<link> vs <object>"``).  Only pairs whose
        bounding sphere comes within ``reach`` of the object's box are measured (the broad
        phase); ``(inf, None)`` when none does."""
        if not objects:
            return math.inf, None
        T_world_geoms = self.placement_array(q)
        centers = (
            np.einsum("kij,kj->ki", T_world_geoms[:, :3, :3], self.local_centers)
            + T_world_geoms[:, :3, 3]
        )
        # broad phase, every object at once: bounding spheres against the objects' boxes, in
        # the objects' frames
        T_world_objects = np.array([o.T_world for o in objects])  # (O, 4, 4)
        R, t = T_world_objects[:, :3, :3], T_world_objects[:, :3, 3]
        lo = np.array([o.lo for o in objects], dtype=np.float64)  # (O, 3)
        hi = np.array([o.hi for o in objects], dtype=np.float64)
        local = np.einsum("kj,oji->oki", centers, R) - np.einsum("oj,oji->oi", t, R)[:, None, :]
        out = np.maximum(lo[:, None, :] - local, local - hi[:, None, :])
        gap = np.linalg.norm(np.maximum(0.0, out), axis=2)  # (O, K)
        near = gap - self.radii[None, :] < reach
        skip = np.array([o.skip_hand for o in objects])
        near[skip] &= ~self.hand[None, :]
        req, res = coal.DistanceRequest(), coal.DistanceResult()
        best, what = math.inf, None
        for k in np.flatnonzero(near.any(axis=1)):
            obj = objects[k]
            tf_obj = coal_transform(obj.T_world)
            for i in np.flatnonzero(near[k]):
                res.clear()
                d = coal.distance(
                    self.shapes[i], coal_transform(T_world_geoms[i]), obj.shape, tf_obj, req, res
                )
                if d < best:
                    best, what = d, f"{self.links[i]} vs {obj.name}"
        return best, what

    def box_distance(
        self,
        q: Config,
        boxes: Sequence[Box],
        *,
        skip_hand: bool = False,
        reach: float = 0.05,
    ) -> tuple[float, str | None]:
        """:meth:`distance` to oriented boxes (world), a distance of ``reach`` or more
        reported as ``(reach, None)``.  ``skip_hand`` leaves the hand's own shapes (palm,
        fingers) out."""
        objects = [
            Obstacle(
                name,
                coal.Box(*(2.0 * np.asarray(half, dtype=np.float64))),
                T_box,
                -np.asarray(half, dtype=np.float64),
                np.asarray(half, dtype=np.float64),
                skip_hand,
            )
            for name, T_box, half in boxes
        ]
        d, what = self.distance(q, objects, reach=reach)
        return (d, what) if d < reach else (reach, None)
