"""A simulated tilting 2D laser scanner.

In: a :class:`~imfurn.sim.raycast.Scene` (world frame) and the pose ``T_world_laser``.  Out: a
:class:`LaserScan`, ranges on a (scan line x beam) grid and the returns as points in the laser
frame (x forward, y left, z up).  At tilt 0 the scan plane is the laser's xy plane, beam angle
``theta`` turning counter-clockwise about +z from +x; the tilt ``phi`` is a right-hand rotation
about the laser's +y axis through its optical centre, so a positive tilt pitches the forward beam
down.  ``rng=None`` gives the ideal, noise-free sensor; the same seed gives the same scan.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field

from imfurn._types import BoolArray, FloatArray, Points3, Pose
from imfurn.geometry import transform_points
from imfurn.sim.raycast import Hits, Scene, SceneLike, cast_rays, checked_pose

__all__ = ["LaserScan", "TiltingLaser", "beam_directions"]


@dataclass(frozen=True, eq=False)
class LaserScan:
    """One 3D scan of a tilting 2D scanner, ordered (scan line x beam).

    - ``ranges`` (lines, beams): range in metres along each beam, NaN for no return.
    - ``tilt_angles`` (lines,), ``beam_angles`` (beams,): radians, see the module docstring.
    - ``points`` (M,3): returns in the LASER frame, row-major over (line, beam), valid ones only;
      ``point_index`` (M,2) gives their (line, beam).  ``points_grid`` keeps the grid shape.
    - ``T_world_laser``: the pose the scan was simulated from (ground truth; a real recorder
      would store the pose from odometry and kinematics).
    """

    ranges: FloatArray
    tilt_angles: FloatArray
    beam_angles: FloatArray
    points: Points3
    point_index: npt.NDArray[np.int64]
    T_world_laser: Pose
    min_range: float
    max_range: float

    @property
    def valid(self) -> BoolArray:
        """(lines, beams) bool: beam returned a range."""
        return np.isfinite(self.ranges)

    @property
    def directions(self) -> FloatArray:
        """(lines, beams, 3) unit beam directions in the LASER frame."""
        return beam_directions(self.tilt_angles, self.beam_angles)

    @property
    def points_grid(self) -> FloatArray:
        """(lines, beams, 3) points in the LASER frame, NaN where no return."""
        return self.ranges[..., None] * self.directions

    def points_world(self) -> Points3:
        """(M,3) the valid points in the WORLD frame (using ``T_world_laser``)."""
        return transform_points(self.T_world_laser, self.points)


def beam_directions(tilts: FloatArray, beams: FloatArray) -> FloatArray:
    """(L,B,3) d = R_y(phi) @ (cos theta, sin theta, 0) in the laser frame."""
    cp, sp = np.cos(tilts)[:, None], np.sin(tilts)[:, None]
    ct, st = np.cos(beams)[None, :], np.sin(beams)[None, :]
    return np.stack(np.broadcast_arrays(cp * ct, np.zeros_like(cp * ct) + st, -sp * ct), axis=-1)


class TiltingLaser(BaseModel):
    """A Hokuyo URG-04LX-like 2D scanner on a tilt unit (defaults give 61 x 667 = 40,687 beams).

    Noise model: Gaussian range noise ``range_sigma``; each beam drops out with probability
    ``dropout_prob``, and with a probability rising linearly from 0 at ``grazing_start_deg`` to
    1 at ``grazing_end_deg`` of incidence angle; returns outside ``[min_range, max_range]`` are
    dropped.  Dropped beams are NaN in :attr:`LaserScan.ranges`.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    fov_deg: float = Field(240.0, gt=0.0, le=360.0)
    step_deg: float = Field(0.36, gt=0.0)
    min_range: float = Field(0.02, ge=0.0)
    max_range: float = Field(4.0, gt=0.0)
    range_sigma: float = Field(0.01, ge=0.0)
    dropout_prob: float = Field(0.01, ge=0.0, le=1.0)
    grazing_start_deg: float = Field(70.0, ge=0.0, le=90.0)
    grazing_end_deg: float = Field(88.0, ge=0.0, le=90.0)
    tilt_min_deg: float = Field(-30.0, ge=-90.0, le=90.0)
    tilt_max_deg: float = Field(30.0, ge=-90.0, le=90.0)
    n_lines: int = Field(61, ge=1)

    @property
    def beam_angles(self) -> FloatArray:
        """(B,) beam angles (rad), symmetric about 0, ``step_deg`` apart."""
        n = int(np.floor(self.fov_deg / self.step_deg + 1e-9)) // 2
        return np.deg2rad(np.arange(-n, n + 1) * self.step_deg)

    @property
    def tilt_angles(self) -> FloatArray:
        """(L,) tilt angles (rad) of the scan lines, evenly from min to max."""
        return np.deg2rad(np.linspace(self.tilt_min_deg, self.tilt_max_deg, self.n_lines))

    def directions(self) -> FloatArray:
        """(L,B,3) unit beam directions in the LASER frame."""
        return beam_directions(self.tilt_angles, self.beam_angles)

    def scan(
        self, scene: SceneLike, T_world_laser: Pose, rng: np.random.Generator | None
    ) -> LaserScan:
        """Scan ``scene`` (WORLD-frame meshes) from the laser pose ``T_world_laser``.

        ``rng=None`` gives exact ranges without noise and dropouts.
        """
        T = checked_pose(T_world_laser, "T_world_laser")
        mesh = Scene.coerce(scene).mesh
        tilts, beams = self.tilt_angles, self.beam_angles
        d_l = beam_directions(tilts, beams).reshape(-1, 3)
        d_w = d_l @ T[:3, :3].T
        origins = np.broadcast_to(T[:3, 3], d_w.shape).copy()
        hits = cast_rays(mesh, origins, d_w)
        r = np.full(len(d_l), np.nan)
        r[hits.index] = self._measured(hits, d_w, rng)
        with np.errstate(invalid="ignore"):
            r[(r < self.min_range) | (r > self.max_range)] = np.nan
        ranges = r.reshape(len(tilts), len(beams))
        valid = np.isfinite(ranges)
        point_index = np.argwhere(valid)
        points = ranges[valid][:, None] * d_l.reshape(len(tilts), len(beams), 3)[valid]
        return LaserScan(
            ranges=ranges,
            tilt_angles=tilts,
            beam_angles=beams,
            points=points,
            point_index=point_index,
            T_world_laser=T.copy(),
            min_range=self.min_range,
            max_range=self.max_range,
        )

    def _measured(
        self, hits: Hits, d_world: FloatArray, rng: np.random.Generator | None
    ) -> FloatArray:
        """The ranges the sensor reports for the rays that hit: exact without ``rng``, else
        with range noise and dropouts (NaN), more of them at grazing incidence."""
        r_hit = hits.distance.copy()
        if rng is None:
            return r_hit
        cos_inc = np.abs(np.einsum("ij,ij->i", hits.normal, d_world[hits.index]))
        inc = np.degrees(np.arccos(np.clip(cos_inc, 0.0, 1.0)))
        span = max(self.grazing_end_deg - self.grazing_start_deg, 1e-9)
        p_graze = np.clip((inc - self.grazing_start_deg) / span, 0.0, 1.0)
        p_drop = self.dropout_prob + (1.0 - self.dropout_prob) * p_graze
        noise = rng.standard_normal(len(r_hit)) * self.range_sigma
        keep = rng.random(len(r_hit)) >= p_drop
        return np.where(keep, r_hit + noise, np.nan)
