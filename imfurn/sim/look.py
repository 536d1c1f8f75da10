"""What the robot's camera sees at a configuration: the image the closed loop re-senses from.

In: a :class:`~imfurn.robot.MobileManipulator` whose spec names a ``camera_frame``, a
configuration ``q = (x, y, phi, theta...)`` (world frame), the simulated (true)
:class:`~imfurn.sim.furniture.Furniture` and its opening (default 0: closed, as at the
pre-grasp pose).  Out: a :class:`~imfurn.sim.render.Rendering` (BGR image, depth as z in the
camera's optical frame, labels) and the camera pose ``T_world_camera`` it was taken from.

The robot itself is not rendered (its arm cannot hide the board here); the room (floor, wall)
is.  ``rng=None`` renders without sensor noise; the same seed gives the same image.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from imfurn._types import Pose
from imfurn.camera import CameraIntrinsics
from imfurn.errors import InputError
from imfurn.robot import MobileManipulator
from imfurn.sim.furniture import Furniture
from imfurn.sim.render import Camera, Lighting, Rendering, RenderSettings

__all__ = ["View", "camera_view"]


@dataclass(frozen=True, eq=False)
class View:
    """One look of the robot's camera: the :class:`Rendering`, the camera's optical-frame
    pose in the world ``T_world_camera`` (4x4) and its intrinsics."""

    rendering: Rendering
    T_world_camera: Pose
    intrinsics: CameraIntrinsics

    @property
    def image(self) -> np.ndarray:
        """(H, W, 3) uint8 BGR image."""
        return self.rendering.image

    @property
    def depth(self) -> np.ndarray:
        """(H, W) depth: z in the camera's optical frame (m), NaN where nothing is hit."""
        return self.rendering.depth


@functools.lru_cache(maxsize=4)
def _camera(intrinsics: CameraIntrinsics, settings: RenderSettings | None) -> Camera:
    return Camera(intrinsics, settings)


def camera_view(
    robot: MobileManipulator,
    q: Any,
    furniture: Furniture,
    *,
    opening: float = 0.0,
    intrinsics: CameraIntrinsics | None = None,
    settings: RenderSettings | None = None,
    lighting: Lighting | None = None,
    rng: np.random.Generator | None = None,
) -> View:
    """The image the robot's camera takes at configuration ``q`` of the TRUE ``furniture`` at
    joint coordinate ``opening`` (m or rad; 0: closed), with its depth and the camera pose.

    ``intrinsics`` default to the session camera's (a 640x480 webcam); raises
    :class:`~imfurn.errors.InputError` for a robot without a camera frame or a bad ``q``.
    """
    if robot.camera_frame is None:
        raise InputError(f"{robot.name}: the robot spec names no camera_frame", field="robot")
    qa = np.asarray(q, dtype=np.float64)
    if qa.shape != (robot.nq,) or not np.all(np.isfinite(qa)):
        raise InputError(
            f"expected a finite configuration of {robot.nq} values, got shape {qa.shape}",
            field="q",
        )
    T_world_camera = robot.camera_pose(qa)
    k = intrinsics or CameraIntrinsics()
    rendering = _camera(k, settings).render_full(
        furniture.scene(float(opening)), T_world_camera, rng, lighting
    )
    return View(rendering=rendering, T_world_camera=T_world_camera, intrinsics=k)
