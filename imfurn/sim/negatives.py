"""Synthetic teaching tracks of motions that no built-in kind explains, for benchmarks and tests.

Each track has the structure of a person's direct teaching (:mod:`imfurn.sim.synthetic`): a free
approach from the robot's rest pose, the insertion into a handle, a pause, then a "handling"
motion that no drawer, sliding door or rotating door makes, a pause, a retreat and the return —
sampled every 300 ms, with Gaussian noise and gross outliers.  A fitter must refuse them: a
piece of the approach or the return that happens to look like a drawer's line is no handling
phase.

In: a motion name (:data:`NEGATIVE_MOTIONS`) and a seeded ``np.random.Generator``.  Out: a
:class:`NegativeTrack` in the world frame (z up, the robot at the origin facing +x).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imfurn._types import FloatArray, Points3, Vec3
from imfurn.geometry import rotation_about, transform_points
from imfurn.models import BoardGeometry, Phases
from imfurn.sim.synthetic import PERIOD, _board_in_front, _corrupt, _phase_bounds, _phases, _Track

#: The motions no built-in kind explains.
NEGATIVE_MOTIONS = ("random_walk", "tiny_circle", "long_pull", "vertical_lift", "flap")


@dataclass(frozen=True)
class NegativeTrack:
    """A teaching track whose handling phase no built-in kind explains (world frame)."""

    motion: str
    positions: Points3
    times: FloatArray
    gripper: FloatArray
    phases: Phases
    approach: Vec3


def negative_track(
    motion: str,
    rng: np.random.Generator,
    *,
    noise: float = 0.005,
    outliers: float = 0.1,
    period: float = PERIOD,
) -> NegativeTrack:
    """One random teaching track whose handling phase is ``motion``:

    ``random_walk``  the hand wanders (2 cm steps, any direction) for 10-20 s;
    ``tiny_circle``  a horizontal circle of 2 cm radius, once or twice round;
    ``long_pull``    a straight, level pull of 3 m out of the furniture;
    ``vertical_lift`` straight up by 20-40 cm;
    ``flap``         an arc about a horizontal hinge along the board (an oven door opening down
    about its lower edge, or a flap lifted about its upper edge), 40-90°.
    """
    if motion not in NEGATIVE_MOTIONS:
        raise ValueError(f"unknown negative motion {motion!r}; one of {NEGATIVE_MOTIONS}")
    board = BoardGeometry(
        width=float(rng.uniform(0.4, 0.8)),
        height=float(rng.uniform(0.3, 0.6)),
        handle=(0.0, 0.0),
        depth=0.5,
        variant="default",
    )
    T = _board_in_front(board, rng)
    outward = T[:3, 0]
    grasp = transform_points(T, np.array([rng.uniform(0.02, 0.04), 0.0, 0.0]))
    handling = _handling(motion, grasp, outward, rng, period)
    R = np.eye(3)
    track = _Track(R)
    rots = np.broadcast_to(R, (len(handling), 3, 3))
    track.add_teaching(grasp, outward, _Track.Segment(handling, rots), np.eye(4), rng, period)
    P, Rs, lab = track.arrays()
    P, _ = _corrupt(P, Rs, rng, noise, outliers)
    return NegativeTrack(
        motion=motion,
        positions=P,
        times=np.arange(len(P)) * period,
        gripper=np.where(lab == 2, 0.03, 0.08).astype(np.float64),
        phases=_phases(_phase_bounds(lab), len(P)),
        approach=-outward,
    )


def _handling(
    motion: str, grasp: Vec3, outward: Vec3, rng: np.random.Generator, period: float
) -> Points3:
    up = np.array([0.0, 0.0, 1.0])
    side = np.cross(up, outward)
    speed = rng.uniform(0.03, 0.08)  # m/s, as a person leads the arm
    if motion == "random_walk":
        n = int(rng.integers(35, 65))
        steps = rng.normal(0.0, 0.02 / np.sqrt(3), (n, 3))
        return grasp + np.cumsum(steps, axis=0)
    if motion == "tiny_circle":
        turns = rng.uniform(1.0, 2.0)
        n = max(12, int(np.ceil(turns * 2 * np.pi * 0.02 / (0.5 * speed) / period)))
        a = np.linspace(0.0, turns * 2 * np.pi, n) + rng.uniform(0, 2 * np.pi)
        ring = 0.02 * (np.outer(np.cos(a), outward) + np.outer(np.sin(a), side))
        return grasp + ring - ring[0]
    if motion == "long_pull":
        n = int(np.ceil(3.0 / speed / period))
        s = _min_jerk(n) * 3.0
        return grasp + np.outer(s, outward)
    if motion == "vertical_lift":
        h = rng.uniform(0.2, 0.4)
        n = max(8, int(np.ceil(h / speed / period)))
        return grasp + np.outer(_min_jerk(n) * h, up)
    # flap: the hinge along the board's edge below (oven door) or above (lift-up flap) the grasp
    below = bool(rng.random() < 0.5)
    radius = rng.uniform(0.2, 0.5)
    hinge = grasp - (1.0 if below else -1.0) * radius * up
    swept = np.radians(rng.uniform(40.0, 90.0))
    n = max(8, int(np.ceil(radius * swept / speed / period)))
    # opening swings the grasp out of the furniture: about +side below the grasp, -side above
    axis = side if below else -side
    lever = grasp - hinge
    return np.array(
        [hinge + rotation_about(axis, a) @ lever for a in _min_jerk(n) * swept], dtype=float
    )


def _min_jerk(n: int) -> FloatArray:
    s = np.linspace(0.0, 1.0, n)
    return 10 * s**3 - 15 * s**4 + 6 * s**5
