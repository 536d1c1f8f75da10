"""Where the robot may look: the camera's pose over the head's postures, and the posture that
keeps given points in view.

In: a :class:`~imfurn.robot.MobileManipulator` whose spec names ``head_joints`` (joint name ->
allowed range) and a ``camera_frame``; a configuration ``q = (x, y, phi, theta)`` (world) and
points in the **world** frame.  Out: head postures (joint name -> value, rad or m), the camera
pose ``T_world_camera`` each gives, the posture nearest the default gaze that sees the points,
and the robot model with that posture locked (:meth:`HeadGaze.robot`).

The head joints stay locked in the kinematic model (the arm's model never moves them); a
posture is chosen once per look -- before a teaching starts, at the pre-grasp pose -- and a
session records it as the locked value of the spec it embeds
(:meth:`~imfurn.robot.RobotSpec.with_head`), so the camera poses of its images follow from the
spec and the odometry as for a robot without a head.  A robot without ``head_joints`` has one
posture, its spec's, and nothing changes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import numpy as np
import pinocchio as pin

from imfurn._types import FloatArray, Points3, Pose
from imfurn.camera import CameraIntrinsics
from imfurn.errors import RobotError
from imfurn.geometry import invert, planar_pose
from imfurn.robot.manipulator import MobileManipulator

__all__ = ["HeadGaze", "Posture", "image_margin"]

Posture = dict[str, float]
"""A head posture: head joint name -> value (rad or m)."""

#: the spacing (rad or m) of the head postures searched
GRID_STEP = 0.05


def image_margin(k: CameraIntrinsics, T_world_camera: Pose, points_world: Points3) -> float:
    """The smallest distance (pixels) of the projected WORLD points from the image's border:
    negative when one falls outside, ``-inf`` when one is behind the camera (< 5 cm ahead)."""
    T_cw = invert(T_world_camera)
    P = np.asarray(points_world, dtype=np.float64) @ T_cw[:3, :3].T + T_cw[:3, 3]
    if np.any(P[:, 2] <= 0.05):
        return -math.inf
    u = k.fx * P[:, 0] / P[:, 2] + k.cx
    v = k.fy * P[:, 1] / P[:, 2] + k.cy
    m = np.minimum.reduce([u, k.width - 1 - u, v, k.height - 1 - v])
    return float(m.min())


class HeadGaze:
    """The camera's poses over the head postures of one robot (see the module docstring).

    :attr:`postures` is the default gaze first, then every posture of a grid of
    :data:`GRID_STEP` over the head joints' ranges, nearest the default first (with
    ``turn=False``: the default alone, the head as the spec locks it).
    """

    def __init__(
        self, robot: MobileManipulator, step: float = GRID_STEP, *, turn: bool = True
    ) -> None:
        if robot.camera_frame is None:
            raise RobotError(f"{robot.name}: the robot spec names no camera_frame")
        self.robot_model = robot
        spec = robot.spec
        self.default: Posture = spec.head_posture()
        full = robot.full_model
        self._full, self._data = full, full.createData()
        self._idx = [full.joints[full.getJointId(n)].idx_q for n in self.default]
        self._frame, self._mount = _full_frame(robot, robot.camera_frame)
        self.postures: list[Posture] = [dict(self.default)]
        if self.default and turn:
            axes = [  # steps from the default gaze, within the range
                np.round(
                    self.default[n]
                    + step
                    * np.arange(
                        math.ceil((lo - self.default[n]) / step - 1e-9),
                        math.floor((hi - self.default[n]) / step + 1e-9) + 1,
                    ),
                    9,
                )
                for n, (lo, hi) in spec.head_joints.items()
            ]
            grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(axes))
            d0 = np.array(list(self.default.values()))
            order = np.argsort(np.linalg.norm(grid - d0, axis=1), kind="stable")
            names = list(self.default)
            self.postures += [
                dict(zip(names, map(float, grid[i]), strict=True))
                for i in order
                if np.linalg.norm(grid[i] - d0) > 1e-9
            ]
        self._robots: dict[tuple[float, ...], MobileManipulator] = {}

    @property
    def movable(self) -> bool:
        """True when the spec names head joints (more than one posture)."""
        return len(self.postures) > 1

    def camera_pose(self, q: FloatArray, posture: Mapping[str, float] | None = None) -> Pose:
        """``T_world_camera`` at configuration ``q`` with the head at ``posture`` (default:
        the spec's locked values)."""
        robot = self.robot_model
        q = np.asarray(q, dtype=np.float64)
        if posture is None or not self.default:
            return robot.camera_pose(q)
        qf = robot.full_configuration(q[3:])
        for i, name in zip(self._idx, self.default, strict=True):
            qf[i] = posture.get(name, self.default[name])
        pin.forwardKinematics(self._full, self._data, qf)
        T_base_camera = pin.updateFramePlacement(self._full, self._data, self._frame).homogeneous
        return planar_pose(q[0], q[1], q[2]) @ T_base_camera @ self._mount

    def aim(
        self,
        q: FloatArray,
        sees: Callable[[Pose], bool],
    ) -> Posture | None:
        """The posture nearest the default gaze (the default itself when it does) whose camera
        pose at ``q`` satisfies ``sees(T_world_camera)``; None when none does."""
        for posture in self.postures:
            if sees(self.camera_pose(q, posture)):
                return posture
        return None

    def aim_at(
        self, q: FloatArray, points_world: Points3, k: CameraIntrinsics, margin: float
    ) -> Posture | None:
        """The posture nearest the default whose camera sees every WORLD point inside the
        image with ``margin`` pixels to spare, or None."""
        return self.aim(q, lambda T: image_margin(k, T, points_world) >= margin)

    def robot(self, posture: Mapping[str, float]) -> MobileManipulator:
        """The robot model with the head locked at ``posture`` (built once per posture; the
        default posture is the robot given)."""
        key = tuple(round(float(posture.get(n, v)), 9) for n, v in self.default.items())
        if key == tuple(round(v, 9) for v in self.default.values()):
            return self.robot_model
        if key not in self._robots:
            self._robots[key] = MobileManipulator(self.robot_model.spec.with_head(posture))
        return self._robots[key]


def _full_frame(robot: MobileManipulator, name: str) -> tuple[int, Pose]:
    """``(frame id in the full model, T_that_frame_name)``: the frame itself, or for one of
    the spec's ``extra_frames`` the nearest URDF frame up its chain and the mount from it."""
    full, extra = robot.full_model, robot.spec.extra_frames
    mount = np.eye(4)
    seen: set[str] = set()
    while not full.existFrame(name):
        if name not in extra or name in seen:
            raise RobotError(f"{robot.name}: frame {name!r} is not in the URDF")
        seen.add(name)
        mount = extra[name].placement() @ mount
        name = extra[name].parent
    return full.getFrameId(name), mount
