"""The simulated world: generic furniture in a room, a tilting laser, a camera, a person who
teaches the robot, and the execution check.

In: furniture specs with a board motion, sensor poses and seeded generators (world frame, z up,
floor z = 0).  Out: meshes, scans, images, teaching sessions with their ground truth, planning
scenes (:mod:`imfurn.sim.scenes`) and execution reports (:mod:`imfurn.sim.execute`).
"""

from imfurn.sim.furniture import Furniture, FurnitureSpec, Motion, room_meshes
from imfurn.sim.sensors import (
    HAS_EMBREE,
    Camera,
    CameraIntrinsics,
    LaserScan,
    Lighting,
    Material,
    Rendering,
    RenderSettings,
    Scene,
    SceneObject,
    TiltingLaser,
    look_at,
    project,
)

__all__ = [
    "HAS_EMBREE",
    "Camera",
    "CameraIntrinsics",
    "Furniture",
    "FurnitureSpec",
    "LaserScan",
    "Lighting",
    "Material",
    "Motion",
    "RenderSettings",
    "Rendering",
    "Scene",
    "SceneObject",
    "TiltingLaser",
    "look_at",
    "project",
    "room_meshes",
]

from imfurn.sim.session import SimTruth, random_furniture, simulate_session  # noqa: E402
from imfurn.sim.teacher import (  # noqa: E402
    OdometryModel,
    TeacherStyle,
    TeachTruth,
    Unreachable,
    simulate_teaching,
)

__all__ += [
    "OdometryModel",
    "SimTruth",
    "TeachTruth",
    "TeacherStyle",
    "Unreachable",
    "random_furniture",
    "simulate_session",
    "simulate_teaching",
]
