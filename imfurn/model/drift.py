"""The odometry's heading drift during teaching: its prior, and its correction from one fix.

In: the recorded odometry ``(x, y, phi)`` per sample (``T_teach_base``, teach frame), the
robot's base type, and optionally a measured heading error at one sample (from the second
scan, :mod:`imfurn.model.registration`).  Out: :class:`HeadingDrift` — the heading correction
per sample (rad, to add to the odometry), its variance, and the odometry re-integrated with the
corrected heading.

The prior is a wheel-odometry error model (:class:`OdometryNoise`): a heading error that grows
with the wheels' travel (per-step slip noise) plus two per-session calibration terms (the
difference of the wheel radii, proportional to the distance driven, and the track width,
proportional to the angle turned).  Its covariance between samples makes the correction a
Gaussian conditioning: a fix at the end of the teaching spreads over the samples by how much
drift each could have gathered by then, and leaves a variance at each sample that the model's
uncertainty carries.  Position drift is not corrected: the planar scans constrain it less
well than the odometry knows it (``docs/benchmarks.md``); the heading is what turns the taught
motion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from imfurn._types import FloatArray

__all__ = [
    "HeadingDrift",
    "OdometryNoise",
    "body_increments",
    "condition_heading",
    "correct_heading",
    "heading_allowance",
    "integrate",
    "slip_variance",
]


@dataclass(frozen=True)
class OdometryNoise:
    """Prior of a wheel odometry's heading error (1 sigma, relative values: 0.01 = 1 %).

    ``wheel_scale``: each wheel's effective radius; ``track``: the track width; ``slip``: each
    wheel's increment per sample; ``slip_events``: the chance per sample that one wheel slips
    outright, by ``slip_event_size`` (rms) of its increment; ``track_width`` (m) of a
    two-wheeled base, by default 1.4 x the footprint radius.  The defaults are those of a
    well-calibrated indoor base on a hard floor (odometry good to 1-2 % of the distance driven,
    a wheel slipping by 5-20 % now and then as a person pushes the robot); a robot whose
    odometry is worse should say so, or its model will claim more certainty than it has.
    """

    wheel_scale: float = 0.01
    track: float = 0.01
    slip: float = 0.02
    slip_events: float = 0.03
    slip_event_size: float = 0.13
    track_width: float | None = None


@dataclass(frozen=True)
class HeadingDrift:
    """Heading correction per sample and what it leaves uncertain.

    ``correction`` (N,) rad to add to the recorded heading; ``variance`` (N,) rad² of the
    heading after the correction (the prior's where nothing was measured); ``odometry``
    (N, 3) the odometry re-integrated with the corrected heading (equal to the recorded one
    when nothing was corrected).
    """

    correction: FloatArray
    variance: FloatArray
    odometry: FloatArray


def body_increments(odometry: FloatArray) -> FloatArray:
    """(N-1, 3) body-frame increments ``(forward, left, dphi)`` between consecutive odometry
    poses, taken in the frame of the mid-step heading (as a wheel odometry integrates)."""
    d = np.diff(odometry[:, :2], axis=0)
    dphi = np.diff(odometry[:, 2])
    mid = odometry[:-1, 2] + 0.5 * dphi
    c, s = np.cos(mid), np.sin(mid)
    return np.column_stack((c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], dphi))


def integrate(start: FloatArray, increments: FloatArray, heading: FloatArray) -> FloatArray:
    """(N, 3) poses from ``start`` through body-frame ``increments`` (N-1, 3), with the heading
    of each sample given (N,): the positions follow the given heading, mid-step."""
    mid = 0.5 * (heading[:-1] + heading[1:])
    c, s = np.cos(mid), np.sin(mid)
    f, lft = increments[:, 0], increments[:, 1]
    steps = np.column_stack((c * f - s * lft, s * f + c * lft))
    xy = start[:2] + np.vstack((np.zeros(2), np.cumsum(steps, axis=0)))
    return np.column_stack((xy, heading))


def _prior_terms(
    increments: FloatArray, holonomic: bool, footprint_radius: float, noise: OdometryNoise
) -> tuple[FloatArray, FloatArray, FloatArray, float, float]:
    """Cumulative regressors of the calibration terms (distance, turn), the cumulative slip
    variance per sample, and the two calibration variances."""
    f, dphi = increments[:, 0], increments[:, 2]
    events = noise.slip_events * noise.slip_event_size**2  # one wheel's share per sample
    if holonomic:  # per-axis scale errors: the heading's own scale error and its noise
        dist = np.zeros(len(f))
        step_var = (noise.slip**2 + events) * dphi**2
        var_dist, var_turn = 0.0, noise.wheel_scale**2
    else:
        b = noise.track_width or 1.4 * footprint_radius
        wheel = np.abs(f) + 0.5 * b * np.abs(dphi)
        dist = f
        step_var = (2.0 * noise.slip**2 + events) * (wheel / b) ** 2
        var_dist = 2.0 * (noise.wheel_scale / b) ** 2
        var_turn = noise.track**2
    cum = np.concatenate(([0.0], np.cumsum(dist)))
    turn = np.concatenate(([0.0], np.cumsum(dphi)))
    slip = np.concatenate(([0.0], np.cumsum(step_var)))
    return cum, turn, slip, var_dist, var_turn


def slip_variance(
    odometry: FloatArray,
    *,
    holonomic: bool,
    footprint_radius: float,
    noise: OdometryNoise | None = None,
) -> FloatArray:
    """(N,) the heading variance (rad²) the slip noise has gathered by each sample: where the
    heading's random walk goes fastest, fixes are needed most often."""
    inc = body_increments(np.asarray(odometry, dtype=np.float64))
    return _prior_terms(inc, holonomic, footprint_radius, noise or OdometryNoise())[2]


def correct_heading(
    odometry: FloatArray,
    *,
    holonomic: bool,
    footprint_radius: float,
    noise: OdometryNoise | None = None,
    fix: tuple[int, float, float] | None = None,
) -> HeadingDrift:
    """The heading drift of ``odometry`` (N, 3; the first sample exact) under the prior
    ``noise``, conditioned on ``fix = (sample, measured_error, variance)`` when given: the
    heading error ``true - recorded`` measured at ``sample`` with that variance (rad²)."""
    noise = noise or OdometryNoise()
    odo = np.asarray(odometry, dtype=np.float64)
    inc = body_increments(odo)
    cum, turn, slip, var_dist, var_turn = _prior_terms(inc, holonomic, footprint_radius, noise)

    def cov(i: np.ndarray | int, j: int) -> np.ndarray:
        # the slip noise is a random walk: its covariance is the variance gathered by the
        # earlier of the two samples
        return var_dist * cum[i] * cum[j] + var_turn * turn[i] * turn[j] + slip[np.minimum(i, j)]

    idx = np.arange(len(odo))
    prior_var = var_dist * cum**2 + var_turn * turn**2 + slip
    if fix is None:
        return HeadingDrift(np.zeros(len(odo)), prior_var, odo.copy())
    k, err, var_fix = fix
    c = cov(idx, k)
    s = float(cov(k, k)) + var_fix
    gain = c / s if s > 0 else np.zeros(len(odo))
    correction = gain * err
    variance = np.maximum(prior_var - gain * c, 0.0)
    heading = odo[:, 2] + correction
    return HeadingDrift(correction, variance, integrate(odo[0], inc, heading))


def condition_heading(
    odometry: FloatArray,
    fixes: FloatArray,
    *,
    holonomic: bool,
    footprint_radius: float,
    noise: OdometryNoise | None = None,
    reference: float = 0.0,
) -> HeadingDrift:
    """The heading drift of ``odometry`` (N, 3; the first sample exact) under the prior
    ``noise``, conditioned on many fixes: ``fixes`` (K, 3) rows ``(position, error,
    variance)``, each the heading error ``true - recorded`` at ``position`` (a fractional
    sample index: a fix between two samples) measured relative to the error at ``reference``
    (the position of the scan the others were matched to), with that variance (rad²).

    The prior's terms are interpolated between samples; the posterior mean and variance are
    those of the Gaussian conditioning of all the samples' errors on all the fixes."""
    noise = noise or OdometryNoise()
    odo = np.asarray(odometry, dtype=np.float64)
    F = np.asarray(fixes, dtype=np.float64).reshape(-1, 3)
    inc = body_increments(odo)
    cum, turn, slip, var_dist, var_turn = _prior_terms(inc, holonomic, footprint_radius, noise)
    idx = np.arange(len(odo), dtype=np.float64)
    prior_var = var_dist * cum**2 + var_turn * turn**2 + slip
    if not len(F):
        return HeadingDrift(np.zeros(len(odo)), prior_var, odo.copy())

    def terms(p: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        p = np.atleast_1d(p)
        return np.interp(p, idx, cum), np.interp(p, idx, turn), np.interp(p, idx, slip)

    def cov(p: FloatArray, q: FloatArray) -> FloatArray:
        # the slip noise is a random walk: its covariance is the variance gathered by the
        # earlier of the two positions
        cp, tp, sp = terms(p)
        cq, tq, sq = terms(q)
        return (
            var_dist * np.outer(cp, cq)
            + var_turn * np.outer(tp, tq)
            + np.minimum(sp[:, None], sq[None, :])
        )

    pos, err, var = F[:, 0], F[:, 1], F[:, 2]
    r = np.array([reference])
    # y_k = e(pos_k) - e(reference) + noise_k
    c_ey = cov(idx, pos) - cov(idx, r)
    c_yy = cov(pos, pos) - cov(pos, r) - cov(r, pos) + cov(r, r) + np.diag(var)
    gain = np.linalg.solve(c_yy, c_ey.T).T
    correction = gain @ err
    variance = np.maximum(prior_var - np.einsum("ik,ik->i", gain, c_ey), 0.0)
    heading = odo[:, 2] + correction
    return HeadingDrift(correction, variance, integrate(odo[0], inc, heading))


def heading_allowance(drift: HeadingDrift, sample: int, sigmas: float = 4.0) -> float:
    """The largest heading error (rad) the prior allows at ``sample``: ``sigmas`` standard
    deviations, and never under 0.25 degrees (a registration within that is always
    plausible)."""
    return max(sigmas * math.sqrt(float(drift.variance[sample])), math.radians(0.25))
