"""Whole simulated teaching sessions (section III-B of the paper): the furniture (random ones from
:mod:`imfurn.sim.random_furniture`), laser scan, two images and the log.

In: a furniture kind (and optionally a robot, a furniture, an opening) and a seed.  Out
(:func:`simulate_session`): the :class:`~imfurn.io.session.TeachSession` the robot records
(scan in the ``laser`` frame and ``before`` image at sample 0, ``after`` image at the last
sample, odometry in the ``teach`` frame) and the :class:`SimTruth` (``world`` frame: z up, floor
at z = 0, the robot starting at the origin facing +x, where the odometry reads (0, 0, 0)).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from imfurn._types import Pose
from imfurn.errors import InputError
from imfurn.geometry import transform_points
from imfurn.io.session import TeachSession, robot_reference
from imfurn.limits import MAX_SEED
from imfurn.models import Articulation, BoardGeometry, KindInfo, TeachLog
from imfurn.plugin.registry import KindRegistry, default_registry
from imfurn.robot import MobileManipulator, RobotSpec, bundled_robot_spec
from imfurn.robot.gaze import HeadGaze, Posture
from imfurn.sim.base_scans import bundle_base_scans
from imfurn.sim.furniture import Furniture, FurnitureSpec
from imfurn.sim.random_furniture import board_from_spec, kind_info, random_furniture
from imfurn.sim.sensors import (
    Camera,
    CameraIntrinsics,
    LaserScan,
    Lighting,
    RenderSettings,
    TiltingLaser,
)
from imfurn.sim.teacher import TeacherStyle, TeachTruth, Unreachable, simulate_teaching

__all__ = ["SimTruth", "random_furniture", "simulate_session"]

_ATTEMPTS = 12
#: a random teaching that opened less than this fraction of the asked opening is redrawn;
#: pixels to spare around the closed board in the first image
_MIN_OPENED, _VIEW_MARGIN = 0.3, 10.0


@functools.lru_cache(maxsize=4)
def _camera(intrinsics: CameraIntrinsics, settings: RenderSettings | None) -> Camera:
    return Camera(intrinsics, settings)


@dataclass(frozen=True, eq=False)
class SimTruth:
    """Ground truth of a simulated session (WORLD frame).

    ``teach`` holds the per-sample truth (base, hand and handle poses, phases, the kind's
    articulation in the board and world frames); ``furniture`` the simulated furniture (meshes,
    board corners at any q); ``scan`` the laser scan with its true ``T_world_laser``;
    ``T_world_camera`` the true camera poses of the captures ``before`` and ``after``.
    """

    kind: str
    variant: str
    seed: int
    furniture: Furniture
    teach: TeachTruth
    scan: LaserScan
    T_world_camera: dict[str, np.ndarray]
    lighting: Lighting
    board: BoardGeometry

    @property
    def articulation_world(self) -> Articulation:
        """The kind's articulation in the world, ``q_range`` = the taught range."""
        return self.teach.articulation_world

    @property
    def articulation_board(self) -> Articulation:
        """The kind's articulation in the board frame (= furniture frame F)."""
        return self.teach.articulation_board

    @property
    def opening(self) -> float:
        return self.teach.opening


# --------------------------------------------------------------------------------------------
# sensors
# --------------------------------------------------------------------------------------------


def _laser_for(furniture: Furniture, T_world_laser: np.ndarray) -> TiltingLaser:
    """A tilting laser whose tilt range covers the furniture (1 degree between scan lines)."""
    lo, hi = furniture.spec.carcass_bounds
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    pw = transform_points(furniture.T_world_furniture, corners)
    pl = transform_points(np.linalg.inv(T_world_laser), pw)
    elev = np.degrees(np.arctan2(pl[:, 2], np.hypot(pl[:, 0], pl[:, 1])))
    tmin = float(np.clip(math.floor(-elev.max() - 4.0), -85.0, 0.0))
    tmax = float(np.clip(math.ceil(-elev.min() + 4.0), 5.0, 85.0))
    if tmax - tmin < 20.0:
        tmin = tmax - 20.0
    return TiltingLaser(tilt_min_deg=tmin, tilt_max_deg=tmax, n_lines=int(tmax - tmin) + 1)


# --------------------------------------------------------------------------------------------
# the session
# --------------------------------------------------------------------------------------------


def _robot_parts(
    robot: RobotSpec | MobileManipulator | str | Path | None,
) -> tuple[MobileManipulator, str, RobotSpec | None]:
    """(robot model, reference for the log, spec to embed or None)."""
    if robot is None:
        spec = bundled_robot_spec()
    elif isinstance(robot, MobileManipulator):
        spec = robot.spec
    elif isinstance(robot, RobotSpec):
        spec = robot
    elif isinstance(robot, (str, Path)):
        spec = RobotSpec.load(robot)
    else:
        raise InputError(
            f"expected a RobotSpec, a spec path or a MobileManipulator, got {type(robot).__name__}",
            field="robot",
        )
    model = robot if isinstance(robot, MobileManipulator) else MobileManipulator(spec)
    ref = robot_reference(spec)
    embed = None if ref.startswith("package://") else spec.resolved()
    return model, ref, embed


@dataclass(frozen=True)
class _Taught:
    """A furniture and its teaching: spec, board, the simulated furniture, log and truth, and
    the robot as it was taught (its head at ``posture``, the spec's head joints only)."""

    spec: FurnitureSpec
    board: BoardGeometry
    furniture: Furniture
    log: TeachLog
    teach: TeachTruth
    robot: MobileManipulator
    posture: Posture


@dataclass(frozen=True)
class _Job:
    """What the caller asked of the teaching (None: random) and what it is taught with."""

    kind: str
    furniture: FurnitureSpec | None
    variant: str | None
    opening: float | None
    style: TeacherStyle | None
    reg: KindRegistry
    info: KindInfo
    rng: np.random.Generator
    model: MobileManipulator
    ref: str
    k: CameraIntrinsics

    def attempt(self, gaze: HeadGaze | None) -> _Taught:
        """One furniture (the given one or a random one) and its teaching; Unreachable when
        the camera does not see the random board at any head posture (``gaze``: the one nearest
        the default gaze that sees it) or the teacher cannot (or hardly) open it."""
        reg, rng = self.reg, self.rng
        if self.furniture is None:
            spec, board, art = random_furniture(self.kind, rng, registry=reg, variant=self.variant)
        else:
            var = self.variant if self.variant is not None else self.info.variants[0]
            spec = self.furniture
            board = board_from_spec(spec, var)
            art = reg.articulation_for_board(self.kind, board)
        furn = Furniture(spec, lambda q, a=art: reg.board_motion(a, q))
        q_hi = float(spec.joint_range[1])
        if self.opening is not None:
            target = float(self.opening)
        else:
            target = q_hi * float(rng.uniform(0.45, 0.85))
        model, posture = self.model, self.model.spec.head_posture()
        if gaze is not None:
            q_start = model.configuration(0.0, 0.0, 0.0)
            seen = gaze.aim_at(q_start, furn.board_corners_world(0.0), self.k, _VIEW_MARGIN)
            if seen is None and self.furniture is None:
                raise Unreachable("the camera does not see the whole board")
            if seen is not None:  # a given furniture out of view is taught as it is
                posture, model = seen, gaze.robot(seen)
        log, teach = simulate_teaching(
            model,
            furn,
            art,
            opening=min(target, q_hi),
            rng=rng,
            robot_ref=self.ref,
            style=self.style,
            intrinsics=self.k,
        )
        if self.furniture is None and teach.opening < _MIN_OPENED * teach.requested_opening:
            # the person could hardly move it from where the robot stands: they would not
            # call that a teaching, and neither do we (a given furniture keeps what it got)
            raise Unreachable(
                f"the teacher opened only {teach.opening / teach.requested_opening:.0%} of "
                "the asked opening"
            )
        return _Taught(spec, board, furn, log, teach, model, posture)

    def teach(self) -> _Taught:
        """The teaching of the given furniture, or of the first of up to ``_ATTEMPTS`` random
        ones the robot can be taught to open."""
        model = self.model
        gaze = HeadGaze(model) if model.camera_frame else None
        last_exc: Exception | None = None
        for _ in range(_ATTEMPTS if self.furniture is None else 1):
            try:
                return self.attempt(gaze)
            except Unreachable as exc:
                if self.furniture is not None:
                    raise
                last_exc = exc
        raise Unreachable(
            f"{model.name}: no random {self.kind} in {_ATTEMPTS} attempts could be taught"
            + (f" (last: {last_exc})" if last_exc else "")
        )


@dataclass(frozen=True)
class _Captures:
    """The laser scan (at sample 0) and the two images (first and last sample)."""

    laser: TiltingLaser
    scan: LaserScan
    lighting: Lighting
    before: np.ndarray
    after: np.ndarray
    T_world_camera: dict[str, Pose]
    scan_after: LaserScan | None


def _capture(
    model: MobileManipulator,
    taught: _Taught,
    k: CameraIntrinsics,
    render: RenderSettings | None,
    rng: np.random.Generator,
    second_scan: bool = True,
) -> _Captures:
    """Scan and first image at sample 0, second image (furniture open) and, with
    ``second_scan``, the second scan at the last sample."""
    furn, teach = taught.furniture, taught.teach
    q0, qn = teach.q[0], teach.q[-1]
    lighting = Lighting().varied(rng, 0.2)
    if model.laser_frame is None or model.camera_frame is None:
        raise InputError(
            f"{model.name}: the robot spec needs a camera_frame and a laser_frame to simulate "
            "a session",
            field="robot",
        )
    T_wl = model.laser_pose(q0)
    laser = _laser_for(furn, T_wl)
    scan = laser.scan(furn.scene(0.0), T_wl, rng)
    camera = _camera(k, render)
    T_c0, T_c1 = model.camera_pose(q0), model.camera_pose(qn)
    before = camera.render(furn.scene(0.0), T_c0, rng, lighting)
    light_after = lighting.model_copy(
        update={"exposure": lighting.exposure * float(rng.uniform(0.97, 1.03))}
    )
    q_end = float(teach.furniture_q[-1])
    after = camera.render(furn.scene(q_end), T_c1, rng, light_after)
    # the second scan from where teaching ended (the laser tilted again over the same range);
    # its own generator, so that the rest of the session does not depend on it
    own = np.random.default_rng(rng.integers(2**63))  # drawn either way: the same sessions
    scan_after = laser.scan(furn.scene(q_end), model.laser_pose(qn), own) if second_scan else None
    return _Captures(
        laser, scan, lighting, before, after, {"before": T_c0, "after": T_c1}, scan_after
    )


def _check_seed(seed: object) -> None:
    if (
        isinstance(seed, bool)
        or not isinstance(seed, int | np.integer)
        or not 0 <= seed <= MAX_SEED
    ):
        raise InputError(
            f"the seed must be an integer from 0 to {MAX_SEED}, got {seed!r}", field="seed"
        )


def _metadata(seed: int, variant: str, taught: _Taught, cap: _Captures) -> dict[str, Any]:
    """What a simulated session records about itself: seed, variant, the head's posture when it
    turned, the tilting laser's settings."""
    return {
        "simulated": True,
        "seed": int(seed),
        "variant": variant,
        **({"head": taught.posture} if taught.posture else {}),
        "scanner": {
            "tilt_deg": [cap.laser.tilt_min_deg, cap.laser.tilt_max_deg],
            "lines": cap.laser.n_lines,
            "beams": int(len(cap.laser.beam_angles)),
        },
    }


def simulate_session(
    kind: str,
    *,
    seed: int = 0,
    robot: RobotSpec | MobileManipulator | str | Path | None = None,
    furniture: FurnitureSpec | None = None,
    opening: float | None = None,
    variant: str | None = None,
    registry: KindRegistry | None = None,
    intrinsics: CameraIntrinsics | None = None,
    render: RenderSettings | None = None,
    style: TeacherStyle | None = None,
    second_scan: bool = True,
    base_scans: bool = False,
) -> tuple[TeachSession, SimTruth]:
    """Simulate one whole teaching session of a piece of furniture of ``kind``.

    ``robot`` is a :class:`~imfurn.robot.RobotSpec`, a spec file path or a built
    :class:`~imfurn.robot.MobileManipulator` (default: the bundled robot).  ``furniture``
    fixes the furniture (its pose in the WORLD; default: random, see
    :func:`random_furniture`), ``variant`` the kind's variant (default: random, or the first
    one for a given furniture), ``opening`` the joint coordinate to open to (m or rad; default
    45–85 % of the joint range), ``second_scan`` whether the laser scans again where teaching
    ended (``scan_after``; without it the model keeps the odometry as recorded),
    ``base_scans`` whether the base laser scans level at every sample while the person leads
    the robot (:mod:`imfurn.sim.base_scans`; its own generator from ``seed``).  The same
    ``seed`` gives the same session.  A robot with ``head_joints`` turns its head to see the
    board; the embedded spec locks it there (``metadata["head"]``), see docs/robots.md.

    Returns the :class:`~imfurn.io.session.TeachSession` (what the robot recorded: log,
    ``scan.npy`` points in the LASER frame at sample 0, ``before`` image at sample 0, ``after``
    image at the last sample) and the :class:`SimTruth`.  Raises
    :class:`~imfurn.sim.teacher.Unreachable` when the robot cannot do it (for a given
    furniture; random furniture is redrawn).
    """
    reg = registry or default_registry()
    info = kind_info(reg, kind)
    model, ref, embed = _robot_parts(robot)
    _check_seed(seed)
    rng = np.random.default_rng(seed)
    k = intrinsics or CameraIntrinsics()
    taught = _Job(kind, furniture, variant, opening, style, reg, info, rng, model, ref, k).teach()
    cap = _capture(taught.robot, taught, k, render, rng, second_scan)
    if taught.robot is not model:  # the head turned: the spec records where it looked
        embed = taught.robot.spec.resolved()
    log, variant_used = taught.log, taught.board.variant
    base = (
        bundle_base_scans(taught.robot, taught.furniture, taught.teach, log, seed)
        if base_scans
        else {}
    )
    session = TeachSession.create(
        log=log,
        camera=k,
        before=cap.before,
        after=cap.after,
        scan_points=cap.scan.points_grid,
        before_sample=0,
        after_sample=len(log.samples) - 1,
        scan_sample=0,
        scan_after_points=None if cap.scan_after is None else cap.scan_after.points_grid,
        robot_spec=embed,
        kind=kind,
        **base,
        metadata=_metadata(seed, variant_used, taught, cap),
    )
    truth = SimTruth(
        kind=kind,
        variant=variant_used,
        seed=int(seed),
        furniture=taught.furniture,
        teach=taught.teach,
        scan=cap.scan,
        T_world_camera=cap.T_world_camera,
        lighting=cap.lighting,
        board=taught.board,
    )
    return session, truth
