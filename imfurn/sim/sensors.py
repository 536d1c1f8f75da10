"""The simulated sensors, one import path: a tilting 2D laser scanner and a colour camera.

In: a :class:`Scene` of named world-frame meshes with a :class:`Material` each (nothing here
knows about furniture) and a sensor pose in the world.  Out: a :class:`LaserScan` (laser frame)
or a :class:`Rendering` (camera optical frame).  The code lives in :mod:`imfurn.sim.raycast`,
:mod:`imfurn.sim.laser`, :mod:`imfurn.sim.render` and :mod:`imfurn.sim.textures`.
"""

from __future__ import annotations

from imfurn.camera import CameraIntrinsics, look_at, project
from imfurn.sim.laser import LaserScan, TiltingLaser
from imfurn.sim.raycast import HAS_EMBREE, Material, Scene, SceneObject, TextureKind
from imfurn.sim.render import Camera, Lighting, Rendering, RenderSettings
from imfurn.sim.textures import stable_seed as _stable_seed  # noqa: F401  (old private name)

__all__ = [
    "HAS_EMBREE",
    "Camera",
    "CameraIntrinsics",
    "LaserScan",
    "Lighting",
    "Material",
    "RenderSettings",
    "Rendering",
    "Scene",
    "SceneObject",
    "TextureKind",
    "TiltingLaser",
    "look_at",
    "project",
]
