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
