"""Whether the robot's camera sees a set of points whole.

In: camera intrinsics, ``T_world_camera`` and (K, 3) ``world`` points.  Out: True when every
point projects inside the image with a margin to spare.
"""

from __future__ import annotations

import numpy as np

from imfurn._types import Points3, Pose
from imfurn.camera import CameraIntrinsics
from imfurn.geometry import invert, transform_points

__all__ = ["in_image"]


def in_image(
    k: CameraIntrinsics, T_world_camera: Pose, points_world: Points3, margin: float
) -> bool:
    """True when every WORLD point lies in front of the camera and projects inside its image
    with ``margin`` pixels to spare."""
    p = transform_points(invert(T_world_camera), points_world)
    if np.any(p[:, 2] <= 0.05):
        return False
    u = k.fx * p[:, 0] / p[:, 2] + k.cx
    v = k.fy * p[:, 1] / p[:, 2] + k.cy
    return bool(
        np.all((u >= margin) & (u <= k.width - 1 - margin))
        and np.all((v >= margin) & (v <= k.height - 1 - margin))
    )
