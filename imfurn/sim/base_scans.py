"""Simulated base-laser scans during teaching: the robot's 2D laser, held level, at the samples.

In: the robot model, the simulated furniture, the teaching's truth (true configurations and the
furniture's joint coordinate per sample, WORLD frame) and a generator.  Out:
:class:`BaseScanCapture` — one horizontal scan per chosen sample, ranges on a fixed beam grid
in the robot's ``laser_frame`` at tilt 0 (x forward, y left, scan plane = xy), with the sample
times as the recorder's clock gives them.  The scene is the whole room at that sample's
joint coordinate: the static carcass, wall and floor, and the moving board where it then was.
Noise is the laser's own (:class:`~imfurn.sim.laser.TiltingLaser`: range noise, dropouts,
grazing losses); the same generator state gives the same scans.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from imfurn._types import FloatArray
from imfurn.errors import InputError
from imfurn.io.session_base_scans import BaseScansRef
from imfurn.models import TeachLog
from imfurn.robot import MobileManipulator
from imfurn.sim.furniture import Furniture
from imfurn.sim.laser import TiltingLaser
from imfurn.sim.teacher import TeachTruth

__all__ = ["BaseScanCapture", "base_laser", "bundle_base_scans", "simulate_base_scans"]


@dataclass(frozen=True, eq=False)
class BaseScanCapture:
    """Horizontal scans at some samples: ``samples`` (K,) log indices, ``times`` (K,) s,
    ``ranges`` (K, B) m with NaN for no return, ``beam_angles`` (B,) rad (counter-clockwise
    about the laser's z from its x axis)."""

    samples: np.ndarray
    times: FloatArray
    ranges: FloatArray
    beam_angles: FloatArray

    @property
    def angle_min(self) -> float:
        return float(self.beam_angles[0])

    @property
    def angle_increment(self) -> float:
        return float(self.beam_angles[1] - self.beam_angles[0])

    def bundle_parts(self, file: str = "base_scans.npy") -> dict[str, Any]:
        """``base_scans`` and ``base_scan_ranges`` for :meth:`TeachSession.create`."""
        ref = BaseScansRef(
            file=file,
            angle_min=self.angle_min,
            angle_increment=self.angle_increment,
            times=[float(t) for t in self.times],
        )
        return {"base_scans": ref, "base_scan_ranges": self.ranges}


def base_laser() -> TiltingLaser:
    """The scanner held level: one scan line at tilt 0 (240°, 0.36° steps, 4 m, 1 cm noise)."""
    return TiltingLaser(tilt_min_deg=0.0, tilt_max_deg=0.0, n_lines=1)


def simulate_base_scans(
    robot: MobileManipulator,
    furniture: Furniture,
    teach: TeachTruth,
    times: FloatArray,
    rng: np.random.Generator,
    *,
    every: int = 1,
    laser: TiltingLaser | None = None,
) -> BaseScanCapture:
    """One level scan every ``every`` samples (and at the last one) from the true laser pose of
    that sample (``teach.q``, world frame), of the scene with the furniture at that sample's
    joint coordinate.  ``times`` (N,) are the logged sample times the scans are stamped with."""
    if every < 1:
        raise InputError(f"every must be >= 1, got {every}", field="every")
    if robot.laser_frame is None:
        raise InputError(f"{robot.name}: the robot spec names no laser_frame", field="robot")
    n = len(teach.q)
    if len(times) != n:
        raise InputError(f"{len(times)} times for {n} samples", field="times")
    laser = laser or base_laser()
    samples = np.unique(np.append(np.arange(0, n, every), n - 1))
    rows = []
    for i in samples:
        scene = furniture.scene(float(teach.furniture_q[i]))
        scan = laser.scan(scene, robot.laser_pose(teach.q[i]), rng)
        rows.append(scan.ranges[0])
    return BaseScanCapture(
        samples=samples.astype(np.int64),
        times=np.asarray(times, dtype=np.float64)[samples],
        ranges=np.array(rows),
        beam_angles=laser.beam_angles,
    )


def bundle_base_scans(
    robot: MobileManipulator, furniture: Furniture, teach: TeachTruth, log: TeachLog, seed: int
) -> dict[str, Any]:
    """The base laser's level scans at every sample of a simulated session, stamped with the
    logged times, as the ``base_scans`` / ``base_scan_ranges`` of
    :meth:`~imfurn.io.session.TeachSession.create`; their generator is their own (from
    ``seed``), so that the rest of the session does not depend on them."""
    times = np.array([s.t for s in log.samples])
    own = np.random.default_rng((int(seed), 0xBA5E))
    return simulate_base_scans(robot, furniture, teach, times, own).bundle_parts()
