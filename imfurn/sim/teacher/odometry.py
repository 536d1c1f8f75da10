"""Wheel odometry of the base being led: what the robot believes it moved.

In: true body-frame base increments ``(forward, left, dphi)`` (m, m, rad).  Out: the odometry
pose ``(x, y, phi)`` in the ``teach`` frame (``T_teach_base``), drifting from the truth by this
session's calibration errors, per-step slip noise and occasional slip events.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from imfurn._types import FloatArray
from imfurn.robot import MobileManipulator

__all__ = ["OdometryModel", "WheelOdometry"]


@dataclass(frozen=True)
class OdometryModel:
    """Wheel odometry errors (relative values; 0.01 = 1 %).

    Per session: each wheel's effective radius is off by ``N(0, wheel_scale_sigma)`` and the
    track width by ``N(0, track_sigma)``; per integration step each wheel's increment gets
    ``N(0, slip_sigma)`` relative noise, and with probability ``slip_event_prob`` one wheel slips
    (its reading off by 5–20 % for that step).  ``track_width`` defaults to 1.4 x the spec's
    footprint radius.  An omnidirectional base gets the same per-axis scale errors and noise.
    """

    wheel_scale_sigma: float = 0.01
    track_sigma: float = 0.01
    slip_sigma: float = 0.02
    slip_event_prob: float = 0.03
    slip_event_range: tuple[float, float] = (0.05, 0.20)
    track_width: float | None = None


class WheelOdometry:
    """The odometry pose ``T_teach_base`` as ``(x, y, phi)``, integrated from erroneous readings
    of the true increments (the calibration errors are drawn once, here)."""

    def __init__(
        self,
        robot: MobileManipulator,
        start: FloatArray,
        model: OdometryModel,
        rng: np.random.Generator,
    ) -> None:
        self.model = model
        self.rng = rng
        # two wheels on an axle, or one scale per axis of a base that moves in any direction
        self.two_wheels = not robot.drive.holonomic
        b = model.track_width or 1.4 * robot.footprint_radius
        self.track = b
        self.track_meas = b * (1.0 + rng.normal(0.0, model.track_sigma))
        self.scale = 1.0 + rng.normal(0.0, model.wheel_scale_sigma, 3)
        self.pose = np.asarray(start, dtype=np.float64).copy()

    def read(self, forward: float, left: float, dphi: float) -> None:
        """Integrate the reading of one true body-frame increment into :attr:`pose`."""
        if self.two_wheels:
            ds, dl, da = self._wheels(forward, dphi)
        else:
            ds, dl, da = self._axes(forward, left, dphi)
        x, y, phi = self.pose
        mid = phi + 0.5 * da
        self.pose = np.array(
            [
                x + ds * math.cos(mid) - dl * math.sin(mid),
                y + ds * math.sin(mid) + dl * math.cos(mid),
                phi + da,
            ]
        )

    def _wheels(self, forward: float, dphi: float) -> tuple[float, float, float]:
        """(forward, left, turn) as read from two wheels' noisy, slipping increments."""
        m, rng = self.model, self.rng
        b = self.track
        wheels = np.array([forward - 0.5 * b * dphi, forward + 0.5 * b * dphi])
        meas = wheels * self.scale[:2] * (1.0 + rng.normal(0.0, m.slip_sigma, 2))
        if rng.random() < m.slip_event_prob:
            k = int(rng.integers(0, 2))
            meas[k] *= 1.0 + rng.choice([-1.0, 1.0]) * rng.uniform(*m.slip_event_range)
        return 0.5 * (meas[0] + meas[1]), 0.0, (meas[1] - meas[0]) / self.track_meas

    def _axes(self, forward: float, left: float, dphi: float) -> tuple[float, float, float]:
        """(forward, left, turn) read per axis with scale errors, noise and slip."""
        m, rng = self.model, self.rng
        inc = np.array([forward, left, dphi]) * self.scale
        inc *= 1.0 + rng.normal(0.0, m.slip_sigma, 3)
        if rng.random() < m.slip_event_prob:
            inc[:2] *= 1.0 - rng.uniform(*m.slip_event_range)
        ds, dl, da = inc
        return ds, dl, da
