"""Pinhole camera model shared by the simulator, the session format and perception.

In: intrinsics (pixels), points in the **camera** optical frame (x right, y down, z forward),
or an eye and a target in the **world**.  Out: pixels ``(u, v)`` (column, row; centres at
integer coordinates, ``u = fx * x / z + cx``, ``v = fy * y / z + cy``; no lens distortion:
rectify images first) or ``T_world_camera``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from imfurn.errors import InputError

__all__ = ["CameraIntrinsics", "look_at", "project"]


class CameraIntrinsics(BaseModel):
    """Pinhole intrinsics (pixels) of a distortion-free camera; defaults: a 640x480 webcam."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    fx: float = Field(525.0, gt=0.0)
    fy: float = Field(525.0, gt=0.0)
    cx: float = 319.5
    cy: float = 239.5
    width: int = Field(640, gt=0, le=100_000)
    height: int = Field(480, gt=0, le=100_000)

    @property
    def K(self) -> np.ndarray:
        """(3,3) camera matrix."""
        return np.array(
            [[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]], dtype=np.float64
        )


def project(points_camera: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Pixels ``(u, v)`` of points in the CAMERA optical frame: (N,3) -> (N,2), (3,) -> (2,).

    Points with z <= 0 (behind the camera) give NaN.
    """
    p = np.asarray(points_camera, dtype=np.float64)
    single = p.ndim == 1
    p = np.atleast_2d(p)
    if p.shape[-1] != 3:
        raise InputError(f"expected (N,3) points, got shape {p.shape}", field="points_camera")
    K = np.asarray(K, dtype=np.float64)
    z = p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.stack([K[0, 0] * p[:, 0] / z + K[0, 2], K[1, 1] * p[:, 1] / z + K[1, 2]], axis=1)
    uv[z <= 0] = np.nan
    return uv[0] if single else uv


def look_at(
    eye: Sequence[float], target: Sequence[float], up: Sequence[float] = (0.0, 0.0, 1.0)
) -> np.ndarray:
    """``T_world_camera`` of an OPTICAL frame at ``eye`` looking at ``target`` (WORLD frame)."""
    eye_a, tgt = np.asarray(eye, dtype=np.float64), np.asarray(target, dtype=np.float64)
    z = tgt - eye_a
    if np.linalg.norm(z) < 1e-12:
        raise InputError("eye and target coincide", field="target")
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=np.float64))
    if np.linalg.norm(x) < 1e-9:
        raise InputError("viewing direction is parallel to up", field="up")
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = eye_a
    return T
