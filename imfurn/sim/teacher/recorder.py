"""The robot as the person leads it: its true base and arm, its odometry and the samples it logs.

In: body-frame base pushes ``(forward, left, dphi)`` and arm postures.  Out: per sample the true
configuration (``world`` frame), the odometry reading (``teach`` frame), the gripper opening,
the phase label, the furniture's joint coordinate and ``T_world_handle``; the true base path.
"""

from __future__ import annotations

import math

import numpy as np

from imfurn._types import Config, FloatArray, Pose
from imfurn.errors import RobotError
from imfurn.robot import Base, MobileManipulator
from imfurn.sim.teacher.odometry import OdometryModel, WheelOdometry

__all__ = ["PERIOD", "SUBSTEPS", "Recorder", "Unreachable", "advance", "body_push", "push_base"]

PERIOD = 0.3
"""Logging period of the paper's robot (s)."""
SUBSTEPS = 3
"""Base-motion integration steps per logging period (odometry accumulates per step)."""


class Unreachable(RobotError):
    """The simulated teacher cannot lead this robot's hand to the handle (or along it)."""


def _inputs(drive: Base, phi: float, forward: float, left: float, dphi: float) -> FloatArray:
    """The base inputs (for ``dt = 1``) of a body-frame push: ``(v, omega)`` for a base that
    cannot move sideways, the world-frame increment at the mid heading for one that can."""
    if not drive.holonomic:
        return np.array([forward, dphi])
    m = phi + 0.5 * dphi
    return np.array(
        [
            forward * math.cos(m) - left * math.sin(m),
            forward * math.sin(m) + left * math.cos(m),
            dphi,
        ]
    )


def body_push(drive: Base, phi: float, u: FloatArray) -> tuple[float, float, float]:
    """The body-frame push ``(forward, left, dphi)`` of the base inputs ``u`` at heading
    ``phi`` (the inverse of the push's inputs; a holonomic base's ``u`` is in world axes)."""
    if not drive.holonomic:
        return float(u[0]), 0.0, float(u[1])
    c, sn = math.cos(phi), math.sin(phi)
    return c * u[0] + sn * u[1], -sn * u[0] + c * u[1], float(u[2])


def push_base(
    drive: Base, base: FloatArray, forward: float, left: float, dphi: float
) -> FloatArray:
    """The true base pose ``(x, y, phi)`` after a body-frame push, integrated exactly by the
    base's strategy (an arc for a differential drive, whose ``left`` is dropped)."""
    x, y, phi = base
    return drive.integrate(x, y, phi, _inputs(drive, phi, forward, left, dphi), 1.0)


def advance(base: FloatArray, fwd: float, lft: float, dphi: float, drive: Base) -> FloatArray:
    """Base pose after a body-frame increment (midpoint rule; for clearance checks)."""
    x, y, phi = base
    m = phi + 0.5 * dphi
    if not drive.holonomic:
        lft = 0.0
    return np.array(
        [
            x + fwd * math.cos(m) - lft * math.sin(m),
            y + fwd * math.sin(m) + lft * math.cos(m),
            phi + dphi,
        ]
    )


class Recorder:
    """True base state, wheel odometry and the list of recorded samples."""

    def __init__(
        self,
        robot: MobileManipulator,
        start: FloatArray,
        odom_start: FloatArray,
        model: OdometryModel,
        rng: np.random.Generator,
    ) -> None:
        self.robot = robot
        self.drive = robot.drive
        self.rng = rng
        self.base = np.asarray(start, dtype=np.float64).copy()
        self.odometry = WheelOdometry(robot, odom_start, model, rng)
        self.theta = robot.neutral_arm()
        self.path: list[FloatArray] = [self.base.copy()]
        self.journal: list[tuple[float, float, float]] = []
        # per sample
        self.q: list[Config] = []
        self.odom_rec: list[FloatArray] = []
        self.gripper: list[float] = []
        self.labels: list[int] = []
        self.furniture_q: list[float] = []
        self.handle_T: list[Pose] = []

    # -- base motion ---------------------------------------------------------------------

    def move(self, forward: float, left: float, dphi: float) -> None:
        """Move the true base by a body-frame increment (exact arc for a differential drive)
        and integrate the odometry's (erroneous) reading of it."""
        if not self.drive.mobile:
            if abs(forward) + abs(left) + abs(dphi) > 0.0:
                raise Unreachable(f"{self.robot.name}: the robot has no mobile base to move")
            return
        if not self.drive.holonomic:
            left = 0.0
        self.base = push_base(self.drive, self.base, forward, left, dphi)
        self.path.append(self.base.copy())
        self.journal.append((forward, left, dphi))
        self.odometry.read(forward, left, dphi)

    def undo(self, journal: list[tuple[float, float, float]]) -> None:
        """Drive back exactly along ``journal`` (increments applied since some state)."""
        for f, lft, d in reversed(list(journal)):
            self.move(-f, -lft, -d)

    # -- samples ---------------------------------------------------------------------------

    def record(
        self, theta: FloatArray, gripper: float, label: int, fq: float, T_world_handle: Pose
    ) -> None:
        """Log one sample: the arm at ``theta``, the base where it is now."""
        self.theta = np.asarray(theta, dtype=np.float64).copy()
        self.q.append(np.concatenate((self.base, self.theta)))
        self.odom_rec.append(self.odometry.pose.copy())
        self.gripper.append(float(gripper))
        self.labels.append(int(label))
        self.furniture_q.append(float(fq))
        self.handle_T.append(np.asarray(T_world_handle, dtype=np.float64).copy())

    @property
    def q_now(self) -> Config:
        """The true configuration now (base and arm)."""
        return np.concatenate((self.base, self.theta))
