"""Array type aliases that carry their shape in the name, one home for the whole package (after
spatialmath-python's ``base/_types``).  The shapes are documentation: NumPy's typing does not
check them."""

from __future__ import annotations

from typing import Literal, TypeAlias

import numpy as np
import numpy.typing as npt

FloatArray: TypeAlias = npt.NDArray[np.float64]
"""Any float64 array."""
Pose: TypeAlias = npt.NDArray[np.float64]
"""``(4, 4)`` homogeneous rigid transform ``T_a_b``: the pose of frame b in frame a."""
Poses: TypeAlias = npt.NDArray[np.float64]
"""``(N, 4, 4)`` stack of poses."""
Points3: TypeAlias = npt.NDArray[np.float64]
"""``(N, 3)`` points, metres."""
Points2: TypeAlias = npt.NDArray[np.float64]
"""``(N, 2)`` planar points, metres."""
Vec3: TypeAlias = npt.NDArray[np.float64]
"""``(3,)`` vector."""
Config: TypeAlias = npt.NDArray[np.float64]
"""``(3 + n,)`` whole-body configuration ``q = (x, y, phi, theta_1..theta_n)``."""
BoolArray: TypeAlias = npt.NDArray[np.bool_]
"""Any boolean array."""

Frame = Literal[
    "world",  # the planning world (maps, furniture poses, plans)
    "teach",  # the teaching session's odometry frame at its first sample
    "furniture",  # origin at the grasp with the furniture closed, x out of the board, z up
    "board",  # the front board: moves with the furniture's joint
    "base",  # the robot's base (x forward, z up)
    "hand",  # the hand: z along the approach, x the closing direction
    "camera",  # the camera's optical frame (z forward, x right, y down)
    "laser",  # the tilting laser's frame
    "track",  # a hand track's own frame (whatever the tracker used)
]
"""The frames the project names; a pose variable ``T_a_b`` uses two of them."""

__all__ = [
    "BoolArray",
    "Config",
    "FloatArray",
    "Frame",
    "Points2",
    "Points3",
    "Pose",
    "Poses",
    "Vec3",
]
