"""Synthetic hand tracks with ground truth, for benchmarks and the plugin conformance kit.

Works for any registered kind through the plugin hooks only: the kind's
``imfurn_articulation_for_board`` gives the mechanism of a random board, its
``imfurn_board_motion`` moves the grasp along the opening.  The track imitates a person's
direct teaching (Fig. 5 of the paper): a free approach from the robot's rest pose, the insertion
into the handle, a pause to grasp, the opening at uneven speed, a pause to let go, a retreat and
the return — sampled every 300 ms, with Gaussian noise and gross outliers.

In: a kind and a seeded ``np.random.Generator``.  Out: a :class:`SyntheticTrack`, the hand's
positions and orientations in the world frame (z up, the robot at the origin facing +x, the
furniture in front of it) with the true articulation and ``T_world_board``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from imfurn._types import FloatArray, Points3, Pose, Vec3
from imfurn.geometry import (
    make_pose,
    matrix_to_quat,
    quat_to_matrix,
    rotation_about,
    transform_points,
)
from imfurn.models import Articulation, BoardGeometry, Phases
from imfurn.plugin.registry import KindRegistry, default_registry

PERIOD = 0.3  # s, the paper's logging period


@dataclass(frozen=True)
class SyntheticTrack:
    """A synthetic teaching track and its ground truth (all in the world frame).

    ``truth`` is the kind's articulation moved into the world, with ``q_range`` the taught range;
    ``grasp`` the hand position at contact; ``radius`` the grasp's true distance from the hinge
    (revolute kinds) — the quantity a fit estimates; ``approach`` the true approach direction.
    """

    kind: str
    positions: Points3
    orientations: FloatArray  # (N, 4) quaternions x, y, z, w
    times: FloatArray
    gripper: FloatArray
    phases: Phases
    truth: Articulation
    grasp: Vec3
    approach: Vec3
    radius: float | None
    board: BoardGeometry
    T_world_board: Pose


def free_edge(registry: KindRegistry, kind: str, variant: str) -> tuple[int, float]:
    """The free edge of a closed board of ``kind`` (``variant``), from its articulation on a
    0.5 m square probe board: ``(1, ±1)`` for its right / left edge (board y), ``(2, ±1)`` for
    its top / bottom edge (board z).  A swinging board's free edge is the one farthest from the
    hinge axis; a sliding board's the trailing one (opposite its motion)."""
    art = registry.articulation_for_board(
        kind, BoardGeometry(width=0.5, height=0.5, handle=(0.0, 0.0), variant=variant)
    )
    a, o = np.asarray(art.axis, dtype=float), np.asarray(art.origin, dtype=float)
    if registry.kinds()[kind].moves == "swings":  # about a hinge of any direction
        # the board corner / edge mid-points farthest from the hinge axis
        cand = np.array([[0, 0.25, 0], [0, -0.25, 0], [0, 0, 0.25], [0, 0, -0.25]], dtype=float)
        rel = cand - o
        dist = np.linalg.norm(rel - np.outer(rel @ a, a), axis=1)
        k = int(np.argmax(dist))
    else:
        if abs(float(a[1])) >= abs(float(a[2])):
            return 1, (-1.0 if a[1] > 0 else 1.0)
        return 2, (-1.0 if a[2] > 0 else 1.0)
    return (1, 1.0) if k == 0 else (1, -1.0) if k == 1 else (2, 1.0) if k == 2 else (2, -1.0)


def random_board(kind: str, rng: np.random.Generator, registry: KindRegistry) -> BoardGeometry:
    """A plausible random closed board for ``kind`` (size, handle, variant)."""
    info = registry.kinds()[kind]
    variant = str(rng.choice(info.variants))
    if info.pulls_out_cavity:  # drawer-like: wide, low fronts
        w, h = rng.uniform(0.35, 0.8), rng.uniform(0.15, 0.35)
    else:
        w, h = rng.uniform(0.35, 0.8), rng.uniform(0.4, 0.9)
    if info.handle_place == "centred":
        handle = (rng.uniform(-0.05, 0.05) * w, rng.uniform(-0.1, 0.25) * h)
    else:  # near the free edge: away from the hinge, or the trailing edge of a slide
        axis, edge = free_edge(registry, kind, variant)
        if axis == 1:
            handle = (edge * rng.uniform(0.3, 0.42) * w, rng.uniform(-0.2, 0.2) * h)
        else:
            hy = rng.uniform(-0.2, 0.2) * w
            handle = (hy, edge * rng.uniform(0.3, 0.42) * h)
    return BoardGeometry(
        width=float(w),
        height=float(h),
        handle=(float(handle[0]), float(handle[1])),
        depth=float(rng.uniform(0.35, 0.55)),
        variant=variant,
    )


def synthetic_track(
    kind: str,
    rng: np.random.Generator,
    *,
    noise: float = 0.005,
    outliers: float = 0.1,
    free_motion: bool = True,
    period: float = PERIOD,
    registry: KindRegistry | None = None,
) -> SyntheticTrack:
    """One random synthetic teaching track of ``kind``.

    ``noise`` is the per-axis Gaussian position noise (m), ``outliers`` the fraction of samples
    displaced by 5–20 cm; ``free_motion`` adds the approach, insert, release and return phases
    around the handling phase (otherwise the track is the handling phase alone).
    """
    reg = registry or default_registry()
    board = random_board(kind, rng, reg)
    art_board = reg.articulation_for_board(kind, board)
    T_world_board = _board_in_front(board, rng)
    art_world = art_board.transformed(T_world_board, "world")
    # the hand holds the handle a few centimetres in front of the board
    grasp_board = np.array([rng.uniform(0.02, 0.04), board.handle[0], board.handle[1]])
    grasp = transform_points(T_world_board, grasp_board)
    approach = -T_world_board[:3, 0]
    # the fingers close across the handle the kind declares: up the board across a horizontal
    # bar, along its width across a vertical bar or round a knob (as model_for_furniture)
    horizontal_bar = reg.kinds()[kind].handle == "horizontal_bar"
    R_grasp = _hand_rotation(approach, T_world_board[:3, 2 if horizontal_bar else 1])
    q_max = art_board.q_range[1] * rng.uniform(0.45, 0.95)
    q = _opening_profile(q_max, art_board, rng, period)
    motions = [reg.board_motion(art_world, float(qi)) for qi in q]
    track = _Track(R_grasp)
    handling = track.Segment(
        np.array([transform_points(D, grasp) for D in motions]),
        np.array([D[:3, :3] @ R_grasp for D in motions]),
    )
    if free_motion:
        track.add_teaching(grasp, T_world_board[:3, 0], handling, motions[-1], rng, period)
    else:
        track.add(handling.points, 2, handling.rotations)
    P, Rs, lab = track.arrays()
    P, Rs = _corrupt(P, Rs, rng, noise, outliers)
    truth = art_world.model_copy(update={"q_range": (0.0, float(q_max)), "approach": approach})
    return SyntheticTrack(
        kind=kind,
        positions=P,
        orientations=matrix_to_quat(Rs),
        times=np.arange(len(P)) * period,
        gripper=np.where(lab == 2, 0.03, 0.08).astype(np.float64),  # closed while handling
        phases=_phases(_phase_bounds(lab), len(P)),
        truth=truth,
        grasp=grasp,
        approach=approach,
        radius=_grasp_radius(truth, grasp),
        board=board,
        T_world_board=T_world_board,
    )


def _board_in_front(board: BoardGeometry, rng: np.random.Generator) -> Pose:
    """``T_world_board``: the board in front of the robot, its outward normal roughly facing
    it, the handle 0.35-1 m above the floor."""
    yaw = np.pi + rng.uniform(-0.35, 0.35)
    hz = rng.uniform(0.35, 1.0)
    return make_pose(
        rotation_about(np.array([0.0, 0.0, 1.0]), yaw),
        np.array([rng.uniform(0.65, 0.9), rng.uniform(-0.25, 0.25), hz - board.handle[1]]),
    )


class _Track:
    """A track assembled phase by phase: points, hand rotations and phase labels."""

    @dataclass(frozen=True)
    class Segment:
        points: Points3
        rotations: FloatArray  # (n, 3, 3)

    def __init__(self, R_grasp: FloatArray) -> None:
        self.R_grasp = R_grasp
        self.parts: list[Points3] = []
        self.rots: list[FloatArray] = []
        self.labels: list[int] = []

    def add(self, points: Points3, phase: int, R: FloatArray | None = None) -> None:
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        self.parts.append(pts)
        self.rots.append(np.broadcast_to(self.R_grasp if R is None else R, (len(pts), 3, 3)).copy())
        self.labels.extend([phase] * len(pts))

    def add_teaching(
        self,
        grasp: Vec3,
        outward: Vec3,
        handling: _Track.Segment,
        D_end: Pose,
        rng: np.random.Generator,
        period: float,
    ) -> None:
        """The phases of a direct teaching round ``handling``: approach from the rest pose,
        insertion, grasp, handling, let go, retreat, return to rest."""
        rest = np.array([0.25, rng.uniform(-0.25, 0.25), rng.uniform(0.5, 0.8)])
        pre = grasp + outward * rng.uniform(0.06, 0.1)
        self.add(_free_curve(rest, pre, rng, period), 0)
        self.add(_line(pre, grasp, int(rng.integers(3, 5))), 1)
        self.add(np.repeat(grasp[None], int(rng.integers(2, 4)), axis=0), 1)  # close the gripper
        self.add(handling.points, 2, handling.rotations)
        last, R_last = handling.points[-1], handling.rotations[-1]
        self.add(np.repeat(last[None], int(rng.integers(2, 4)), axis=0), 3, R_last)
        post = last + (D_end[:3, :3] @ outward) * rng.uniform(0.06, 0.1)
        self.add(_line(last, post, int(rng.integers(3, 5)))[1:], 3, R_last)
        self.add(_free_curve(post, rest, rng, period)[1:], 4, R_last)

    def arrays(self) -> tuple[Points3, FloatArray, npt.NDArray[np.int_]]:
        return np.concatenate(self.parts), np.concatenate(self.rots), np.asarray(self.labels)


def _corrupt(
    P: Points3, Rs: FloatArray, rng: np.random.Generator, noise: float, outliers: float
) -> tuple[Points3, FloatArray]:
    """Gaussian position noise (``noise`` m per axis), about 2 degrees of orientation noise
    per axis, and a fraction ``outliers`` of the positions displaced by 5-20 cm."""
    n = len(P)
    P = P + rng.normal(0.0, noise, size=P.shape)
    Rs = (
        quat_to_matrix(
            rng.normal(0.0, np.radians(1.0), size=(n, 3)) @ np.eye(3, 4)
            + np.array([0.0, 0.0, 0.0, 1.0])
        )
        @ Rs
    )
    n_out = int(round(outliers * n))
    if n_out:
        idx = rng.choice(n, size=n_out, replace=False)
        d = rng.normal(size=(n_out, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        P[idx] += d * rng.uniform(0.05, 0.2, size=(n_out, 1))
    return P, Rs


def _phase_bounds(lab: npt.NDArray[np.int_]) -> list[tuple[int, int]]:
    """``[start, end)`` of each of the five phase labels, ``(0, 0)`` for an absent one."""
    return [
        (int(np.flatnonzero(lab == k).min()), int(np.flatnonzero(lab == k).max()) + 1)
        if (lab == k).any()
        else (0, 0)
        for k in range(5)
    ]


def _grasp_radius(truth: Articulation, grasp: Vec3) -> float | None:
    """The grasp's distance from the hinge axis (revolute kinds), else None."""
    if truth.joint_type != "revolute":
        return None
    rel = grasp - truth.origin
    return float(np.linalg.norm(rel - (rel @ truth.axis) * truth.axis))


def _hand_rotation(approach: Vec3, closing: Vec3 | None = None) -> FloatArray:
    """A hand rotation (world frame) whose z axis is ``approach`` and whose x axis (the
    fingers' closing direction) is ``closing`` made perpendicular to it (default: vertical,
    across a horizontal bar)."""
    z = approach / np.linalg.norm(approach)
    x = np.array([0.0, 0.0, 1.0]) if closing is None else np.asarray(closing, dtype=np.float64)
    x = x - (x @ z) * z
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _phases(bounds: list[tuple[int, int]], n: int) -> Phases:
    # make the ranges contiguous: each phase ends where the next begins
    starts = []
    prev = 0
    for a, b in bounds:
        starts.append((prev, b if b > a else prev))
        prev = starts[-1][1]
    starts[-1] = (starts[-1][0], n)
    names = ("approach", "insert", "handle", "release", "return")
    return Phases(**dict(zip(names, starts, strict=True)))


def _opening_profile(
    q_max: float, art: Articulation, rng: np.random.Generator, period: float
) -> FloatArray:
    """Joint coordinates at each sample: a minimum-jerk opening with uneven speed and maybe a
    hesitation."""
    hand_travel = q_max * (art.radius if art.joint_type == "revolute" else 1.0)
    speed = rng.uniform(0.03, 0.08)  # m/s: a person leading a robot's arm moves it slowly
    n = max(8, int(np.ceil(hand_travel / speed / period)))
    s = np.linspace(0.0, 1.0, n)
    # uneven speed: warp time with a random smooth monotone function
    warp = s + 0.08 * np.sin(2 * np.pi * s * rng.uniform(1, 3) + rng.uniform(0, 2 * np.pi))
    warp = np.maximum.accumulate(np.clip(warp, 0, None))
    warp = (warp - warp[0]) / (warp[-1] - warp[0])
    q = q_max * (10 * warp**3 - 15 * warp**4 + 6 * warp**5)
    if rng.random() < 0.3:  # a hesitation in the middle
        k = int(rng.integers(n // 3, 2 * n // 3))
        q = np.r_[q[:k], np.repeat(q[k], int(rng.integers(2, 4))), q[k:]]
    return q


def _line(a: Vec3, b: Vec3, n: int) -> Points3:
    s = np.linspace(0.0, 1.0, max(n, 2))[:, None]
    return a + s * (b - a)


def _free_curve(a: Vec3, b: Vec3, rng: np.random.Generator, period: float) -> Points3:
    """A free hand motion from ``a`` to ``b``: a quadratic Bézier bulging up and sideways."""
    dist = float(np.linalg.norm(b - a))
    n = max(4, int(np.ceil(dist / rng.uniform(0.12, 0.2) / period)))
    mid = 0.5 * (a + b) + np.array([0.0, rng.uniform(-0.15, 0.15), rng.uniform(0.05, 0.2)])
    s = np.linspace(0.0, 1.0, n)
    s = 10 * s**3 - 15 * s**4 + 6 * s**5
    s = s[:, None]
    return (1 - s) ** 2 * a + 2 * (1 - s) * s * mid + s**2 * b
