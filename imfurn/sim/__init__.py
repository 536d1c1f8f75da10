"""Simulated world: generic furniture, a room, a tilting laser scanner and a camera."""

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
