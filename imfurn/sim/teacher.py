"""Simulated direct teaching: a person leads the robot's hand and base to open a piece of furniture.

Like the person of Fig. 5 of the paper, the simulated teacher

1. grabs the arm at its rest pose (the spec's ``home``) and leads the hand to the pre-grasp pose
   :data:`PRE_GRASP` in front of the handle, pushing the base closer first when the arm alone
   cannot reach the handle from where the robot stands (phase 0, *approach*);
2. inserts the hand onto the handle and closes the gripper (phase 1, *insert*);
3. opens the furniture by the chosen amount while the gripper holds the handle, pushing or
   pulling the base along whenever the arm gets stretched or cramped (phase 2, *handle*);
4. opens the gripper and pulls the hand :data:`PRE_GRASP` back out (phase 3, *release*);
5. puts the arm back to its rest pose, backing the base off if the camera would not see the
   opened furniture from where it stands (phase 4, *return*).

The robot records every ``period`` seconds (300 ms in the paper) its joint angles by name,
its wheel odometry ``(x, y, phi)`` and its gripper opening.

Phase boundaries (ground truth, per sample; ``[start, stop)`` ranges):

* approach: from sample 0 up to, not including, the first sample at the pre-grasp pose;
* insert: from the sample at the pre-grasp pose until the gripper has closed (the closing
  samples, 1–2 with an intermediate opening, are part of it);
* handle: the samples with the gripper closed on the handle (first closed .. last closed);
* release: from the first sample with the gripper opening up to and including the sample at
  which the hand has retreated :data:`PRE_GRASP` out from the handle;
* return: the rest.

Realism: uneven speed with pauses; a few millimetres of hand compliance about the handle while
in contact; encoder noise on the joint angles; odometry from wheel increments with per-session
calibration errors, per-step slip noise and occasional slip events, accumulated along the true
base path (so the recorded odometry drifts away from it, ~1–2 % of the distance travelled); arm
joint limits are respected.  The base moves the way its type allows (a differential drive only
along its heading and about its centre).  All randomness comes from the ``np.random.Generator``
passed in: the same seed gives the same session.

Frames (4x4 float64 poses, ``T_a_b`` = pose of frame b in frame a; SI units):
``world`` (z up, the furniture's frame F placed in it), ``odom`` (the odometry frame: the
recorded ``(x, y, phi)`` are ``T_odom_base``), ``base``, ``hand`` (the spec's ``ee_frame``: z the
approach direction, x the finger closing direction), ``board`` (= F when closed).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation, Slerp

from imfurn.camera import CameraIntrinsics
from imfurn.errors import InputError, RobotError
from imfurn.models import Articulation, Phases, TeachLog, TeachSample
from imfurn.robot import MobileManipulator, RobotSpec
from imfurn.sim.furniture import Furniture, FurnitureSpec

__all__ = [
    "PERIOD",
    "PRE_GRASP",
    "OdometryModel",
    "TeacherStyle",
    "TeachTruth",
    "Unreachable",
    "phases_from_labels",
    "simulate_teaching",
]

PERIOD = 0.3
"""Logging period of the paper's robot (s)."""
PRE_GRASP = 0.04
"""Distance (m) of the pre-grasp / post-release pose from the grasp, along the approach axis."""
SUBSTEPS = 3
"""Base-motion integration steps per logging period (odometry accumulates per step)."""

_IK_OK = 2e-3  # accepted IK error (norm of the 6-vector log error: ~2 mm / 0.1 degree)
_IK_LOST = 8e-3  # beyond this the teacher gives up following the handle
_CLEAR = 0.08  # the teacher keeps the base this far (m) from the furniture when it can
_TOUCH = 0.01  # a board closer than this inside the footprint disc would hit the base
_STOP_MARGIN = 0.1  # rad (m): the teacher stops opening when a joint gets this close to a stop


class Unreachable(RobotError):
    """The simulated teacher cannot lead this robot's hand to the handle (or along it)."""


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


@dataclass(frozen=True)
class TeacherStyle:
    """How the simulated person teaches and how the robot's sensors read.

    Speeds are the hand's typical speeds (m/s) in free motion and while opening; the actual
    speed varies by ``speed_variation`` (relative, log-normal) and pauses occur with
    ``pause_prob`` per phase.  ``compliance`` is the std (m) of the hand's offset from the
    handle while in contact (clipped at 2.5x), ``compliance_rot`` its rotation std (rad).
    """

    approach_speed: tuple[float, float] = (0.12, 0.22)
    opening_speed: tuple[float, float] = (0.07, 0.14)
    base_speed: tuple[float, float] = (0.15, 0.25)
    speed_variation: float = 0.3
    pause_prob: float = 0.5
    compliance: float = 0.002
    compliance_rot: float = 0.01
    encoder_sigma: float = 0.001
    gripper_sigma: float = 0.0003
    gripper_open: tuple[float, float] = (0.06, 0.08)
    time_jitter: float = 0.002


@dataclass(frozen=True, eq=False)
class TeachTruth:
    """Ground truth of one simulated teaching (WORLD frame unless said otherwise).

    * ``q`` (N, 3 + n): true configurations ``(x, y, phi, theta)`` per sample;
    * ``T_world_base``, ``T_world_hand`` (N, 4, 4): true base and hand poses per sample (the hand
      by forward kinematics of ``q``); ``T_world_handle`` (N, 4, 4) the grasp frame on the handle
      (furniture ``H`` frame) at the furniture's joint coordinate of that sample;
    * ``furniture_q`` (N,): the furniture's joint coordinate; ``gripper`` (N,): true opening (m);
    * ``labels`` (N,) phase index 0..4 and ``phases`` the same as ranges;
    * ``T_world_odom``: pose of the odometry frame in the world (the recorded odometry is
      ``T_odom_base`` and drifts from ``inv(T_world_odom) @ T_world_base``);
    * ``articulation_board`` in the board frame (what the kind's plugin gave, full range) and
      ``articulation_world`` in the world with ``q_range = (0, opening)``, the taught range;
    * ``opening``: the joint coordinate reached (m or rad; less than ``requested_opening``
      when the robot could not follow further); ``base_path`` (M, 3): true base poses at
      every integration step; ``T_board_hand``: the nominal hand pose on the handle in the
      board frame.
    """

    q: np.ndarray
    T_world_base: np.ndarray
    T_world_hand: np.ndarray
    T_world_handle: np.ndarray
    furniture_q: np.ndarray
    gripper: np.ndarray
    labels: np.ndarray
    phases: Phases
    T_world_odom: np.ndarray
    furniture: FurnitureSpec
    articulation_board: Articulation
    articulation_world: Articulation
    opening: float
    base_path: np.ndarray
    T_board_hand: np.ndarray
    times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    requested_opening: float = 0.0

    @property
    def n_samples(self) -> int:
        return int(len(self.labels))


def phases_from_labels(labels: np.ndarray) -> Phases:
    """:class:`Phases` from per-sample phase indices 0..4 (which must be non-decreasing)."""
    lab = np.asarray(labels, dtype=np.int64)
    if np.any(np.diff(lab) < 0):
        raise InputError("phase labels must be non-decreasing", field="labels")
    bounds = np.searchsorted(lab, np.arange(6), side="left")
    rng = [(int(bounds[k]), int(bounds[k + 1])) for k in range(5)]
    return Phases(
        approach=rng[0], insert=rng[1], handle=rng[2], release=rng[3], **{"return": rng[4]}
    )


# --------------------------------------------------------------------------------------------
# small helpers
# --------------------------------------------------------------------------------------------


def _planar(x: float, y: float, phi: float) -> np.ndarray:
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s, 0.0, x], [s, c, 0.0, y], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


def _inv(T: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def _trans(x: float, y: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def _rot_z(a: float) -> np.ndarray:
    T = np.eye(4)
    c, s = math.cos(a), math.sin(a)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _smooth_noise(rng: np.random.Generator, n: int, sigma: float, corr: float = 0.8) -> np.ndarray:
    """(n,) AR(1) noise with stationary std ``sigma`` and lag-one correlation ``corr``."""
    out = np.empty(n)
    x = rng.normal(0.0, sigma)
    innov = rng.normal(0.0, sigma * math.sqrt(1.0 - corr**2), n)
    for k in range(n):
        x = corr * x + innov[k]
        out[k] = x
    return out


def _profile(n: int, rng: np.random.Generator, style: TeacherStyle, pause: int = 0) -> np.ndarray:
    """(n + 1,) progress from 0 to 1 at n + 1 equal time steps: a bell-shaped speed with
    log-normal modulation and an optional pause of ``pause`` steps in the middle part."""
    if n <= 0:
        return np.ones(1)
    tau = (np.arange(n) + 0.5) / n
    speed = np.sin(np.pi * tau) ** 0.8 + 0.2
    speed = speed * np.exp(_smooth_noise(rng, n, style.speed_variation, 0.6))
    if pause > 0 and n >= pause + 4:
        k = int(rng.integers(2, n - pause - 1))
        speed[k : k + pause] = 0.0
    s = np.concatenate(([0.0], np.cumsum(speed)))
    return s / s[-1]


def _compliance(rng: np.random.Generator, n: int, style: TeacherStyle) -> np.ndarray:
    """(n, 4, 4) small hand offsets (hand frame) from the handle: AR(1) in translation and
    rotation, clipped at 2.5 sigma."""
    t = np.stack([_smooth_noise(rng, n, style.compliance, 0.7) for _ in range(3)], axis=1)
    t = np.clip(t, -2.5 * style.compliance, 2.5 * style.compliance)
    r = np.stack([_smooth_noise(rng, n, style.compliance_rot, 0.7) for _ in range(3)], axis=1)
    out = np.tile(np.eye(4), (n, 1, 1))
    out[:, :3, :3] = Rotation.from_rotvec(r).as_matrix()
    out[:, :3, 3] = t
    return out


def _pose_error(T: np.ndarray, T_target: np.ndarray) -> np.ndarray:
    """6-vector (position, rotation vector) from T to T_target, world axes."""
    e = np.empty(6)
    e[:3] = T_target[:3, 3] - T[:3, 3]
    e[3:] = pin.log3(T_target[:3, :3] @ T[:3, :3].T)
    return e


# --------------------------------------------------------------------------------------------
# the robot as it is being led: true state, odometry and the log
# --------------------------------------------------------------------------------------------


class _Recorder:
    """True base state, wheel odometry and the list of recorded samples."""

    def __init__(
        self,
        robot: MobileManipulator,
        start: np.ndarray,
        odom_start: np.ndarray,
        model: OdometryModel,
        rng: np.random.Generator,
    ) -> None:
        self.robot = robot
        self.rng = rng
        self.model = model
        self.base = np.asarray(start, dtype=np.float64).copy()
        self.odom = np.asarray(odom_start, dtype=np.float64).copy()
        self.theta = robot.neutral_arm()
        b = model.track_width or 1.4 * robot.footprint_radius
        self.track = b
        self.track_meas = b * (1.0 + rng.normal(0.0, model.track_sigma))
        self.scale = 1.0 + rng.normal(0.0, model.wheel_scale_sigma, 3)
        self.path: list[np.ndarray] = [self.base.copy()]
        self.journal: list[tuple[float, float, float]] = []
        # per sample
        self.q: list[np.ndarray] = []
        self.odom_rec: list[np.ndarray] = []
        self.gripper: list[float] = []
        self.labels: list[int] = []
        self.furniture_q: list[float] = []
        self.handle_T: list[np.ndarray] = []

    # -- base motion ---------------------------------------------------------------------

    def move(self, forward: float, left: float, dphi: float) -> None:
        """Move the true base by a body-frame increment (exact arc for a differential drive)
        and integrate the odometry's (erroneous) reading of it."""
        if self.robot.base == "none":
            if abs(forward) + abs(left) + abs(dphi) > 0.0:
                raise Unreachable(f"{self.robot.name}: the robot has no mobile base to move")
            return
        x, y, phi = self.base
        if self.robot.base == "diff_drive":
            left = 0.0
            if abs(dphi) > 1e-9:
                r = forward / dphi
                x += r * (math.sin(phi + dphi) - math.sin(phi))
                y -= r * (math.cos(phi + dphi) - math.cos(phi))
            else:
                x += forward * math.cos(phi + 0.5 * dphi)
                y += forward * math.sin(phi + 0.5 * dphi)
        else:
            m = phi + 0.5 * dphi
            x += forward * math.cos(m) - left * math.sin(m)
            y += forward * math.sin(m) + left * math.cos(m)
        self.base = np.array([x, y, phi + dphi])
        self.path.append(self.base.copy())
        self.journal.append((forward, left, dphi))
        self._odometry(forward, left, dphi)

    def undo(self, journal: list[tuple[float, float, float]]) -> None:
        """Drive back exactly along ``journal`` (increments applied since some state)."""
        for f, lft, d in reversed(list(journal)):
            self.move(-f, -lft, -d)

    def _odometry(self, forward: float, left: float, dphi: float) -> None:
        m, rng = self.model, self.rng
        if self.robot.base == "diff_drive":
            b = self.track
            wheels = np.array([forward - 0.5 * b * dphi, forward + 0.5 * b * dphi])
            meas = wheels * self.scale[:2] * (1.0 + rng.normal(0.0, m.slip_sigma, 2))
            if rng.random() < m.slip_event_prob:
                k = int(rng.integers(0, 2))
                meas[k] *= 1.0 + rng.choice([-1.0, 1.0]) * rng.uniform(*m.slip_event_range)
            ds = 0.5 * (meas[0] + meas[1])
            dl = 0.0
            da = (meas[1] - meas[0]) / self.track_meas
        else:
            inc = np.array([forward, left, dphi]) * self.scale
            inc *= 1.0 + rng.normal(0.0, m.slip_sigma, 3)
            if rng.random() < m.slip_event_prob:
                inc[:2] *= 1.0 - rng.uniform(*m.slip_event_range)
            ds, dl, da = inc
        x, y, phi = self.odom
        mid = phi + 0.5 * da
        self.odom = np.array(
            [
                x + ds * math.cos(mid) - dl * math.sin(mid),
                y + ds * math.sin(mid) + dl * math.cos(mid),
                phi + da,
            ]
        )

    # -- samples ---------------------------------------------------------------------------

    def record(
        self, theta: np.ndarray, gripper: float, label: int, fq: float, T_handle: np.ndarray
    ) -> None:
        self.theta = np.asarray(theta, dtype=np.float64).copy()
        self.q.append(np.concatenate((self.base, self.theta)))
        self.odom_rec.append(self.odom.copy())
        self.gripper.append(float(gripper))
        self.labels.append(int(label))
        self.furniture_q.append(float(fq))
        self.handle_T.append(np.asarray(T_handle, dtype=np.float64).copy())

    @property
    def q_now(self) -> np.ndarray:
        return np.concatenate((self.base, self.theta))


# --------------------------------------------------------------------------------------------
# kinematic helpers
# --------------------------------------------------------------------------------------------


def _arm_ik(
    robot: MobileManipulator, base: np.ndarray, seeds: list[np.ndarray], T: np.ndarray
) -> tuple[np.ndarray, float]:
    """Arm-only IK for ``T_world_hand = T`` with the base at ``base``: best of the seeds."""
    best_th, best_err = seeds[0], math.inf
    for th0 in seeds:
        q, _, err = robot.ik(T, np.concatenate((base, th0)), max_iter=80)
        if err < best_err:
            best_th, best_err = q[3:].copy(), err
        if err < _IK_OK:
            break
    return best_th, best_err


def _reach(
    robot: MobileManipulator,
    rec: _Recorder,
    seeds: list[np.ndarray],
    T: np.ndarray,
    clearance: _Clearance,
    iters: int,
    theta_ref: np.ndarray,
    base_weight: float,
) -> np.ndarray:
    """The arm posture that puts the hand at ``T``: the arm alone from ``seeds`` when it can,
    else the whole body (the base moves through ``rec``, as a person leading the robot would
    push it along).  The first seed is the current posture."""
    th, err = _arm_ik(robot, rec.base, seeds, T)
    if err <= _IK_OK:
        return th
    rec.theta = seeds[0]
    _whole_body(robot, rec, T, clearance, iters, theta_ref, base_weight, 0.3)
    return rec.theta


def _whole_body(
    robot: MobileManipulator,
    rec: _Recorder,
    T: np.ndarray,
    clearance: _Clearance,
    iters: int = 40,
    theta_ref: np.ndarray | None = None,
    base_weight: float = 1.0,
    posture_gain: float = 0.3,
    tol: float = 0.5 * _IK_OK,
) -> float:
    """Weighted damped least squares over base + arm towards ``T_world_hand = T``.

    The base moves only as its type allows (``J = J_full S(phi)``, paper eq. 2) and through
    ``rec``, so odometry sees every motion; ``base_weight`` scales how readily it moves for
    the hand task.  With ``theta_ref``, a secondary task in the null space of the hand task
    pulls the arm towards that posture and away from its joint limits, which moves the base
    whenever the arm gets stretched or cramped — what a person leading the robot does.  Joints
    at a limit are dropped from the step; a base step that would run the base into the
    furniture is not taken.  Returns the final error (norm of the 6-vector, m and rad).
    """
    k = {"diff_drive": 2, "omni": 3, "none": 0}[robot.base]
    q = rec.q_now
    err = math.inf
    w = np.ones(robot.nu)
    w[:k] = base_weight
    span = np.maximum(robot.upper - robot.lower, 1e-6)
    for it in range(iters):
        e = _pose_error(robot.hand_pose(q), T)
        err = float(np.linalg.norm(e))
        th = q[3:]
        z = np.zeros(robot.nu)
        if theta_ref is not None:
            # pull towards the reference posture, push away from joint limits
            m = np.minimum(0.15 * span, 0.3)
            g = (th - theta_ref) - 3.0 * np.maximum(0.0, m - (th - robot.lower))
            g += 3.0 * np.maximum(0.0, m - (robot.upper - th))
            z[k:] = -posture_gain * g
            zn = float(np.linalg.norm(z))
            if zn > 0.05:
                z *= 0.05 / zn
        if k and theta_ref is not None:
            # keep the base clear of the furniture (the moving board included): back off
            c0 = clearance(rec.base)
            if c0 < _CLEAR:
                push = min(0.02, 0.02 * (_CLEAR - c0) / _CLEAR + 0.005)
                dirs = [(1.0, 0.0)] if robot.base == "diff_drive" else [(1.0, 0.0), (0.0, 1.0)]
                for col, (f, lft) in enumerate(dirs):
                    gp = clearance(_advance(rec.base, 0.01 * f, 0.01 * lft, 0.0, robot.base))
                    gm = clearance(_advance(rec.base, -0.01 * f, -0.01 * lft, 0.0, robot.base))
                    grad = (gp - gm) / 0.02
                    if robot.base == "omni":  # z is in world axes for an omni base
                        c, sn = math.cos(q[2]), math.sin(q[2])
                        z[0] += push * grad * (c * f - sn * lft)
                        z[1] += push * grad * (sn * f + c * lft)
                    else:
                        z[col] += push * float(np.sign(grad)) * min(1.0, abs(grad))
        if err < tol and (theta_ref is None or float(np.linalg.norm(z)) < 1e-3 or it >= 3):
            break
        J = robot.whole_body_jacobian(q).copy()
        blocked = np.zeros(robot.nu, dtype=bool)
        blocked[k:] = ((th <= robot.lower + 1e-6) & (z[k:] <= 0)) | (
            (th >= robot.upper - 1e-6) & (z[k:] >= 0)
        )
        for _ in range(3):
            Wb = np.where(blocked, 0.0, w)
            JW = J * Wb
            A = JW @ J.T + 1e-4 * np.eye(6)
            Jp = JW.T @ np.linalg.inv(A)  # weighted damped pseudo-inverse (nu, 6)
            zb = np.where(blocked, 0.0, z)
            u = Jp @ e + (zb - Jp @ (J @ zb))
            u[blocked] = 0.0
            th_new = th + u[k:]
            over = ((th_new < robot.lower) & (u[k:] < 0)) | ((th_new > robot.upper) & (u[k:] > 0))
            if not over.any():
                break
            blocked[k:] |= over
        norm = float(np.linalg.norm(u))
        if norm > 0.1:
            u *= 0.1 / norm
        if k:
            if robot.base == "diff_drive":
                fwd, lft, dphi = float(u[0]), 0.0, float(u[1])
            else:  # omni: world-frame (x_dot, y_dot, phi_dot) -> body frame
                c, sn = math.cos(q[2]), math.sin(q[2])
                fwd, lft, dphi = c * u[0] + sn * u[1], -sn * u[0] + c * u[1], float(u[2])
            nxt = _advance(rec.base, fwd, lft, dphi, robot.base)
            if abs(fwd) + abs(lft) + abs(dphi) > 0.0 and clearance(nxt) >= min(
                0.0, clearance(rec.base)
            ):
                rec.move(fwd, lft, dphi)
        q = np.concatenate((rec.base, np.clip(th + u[k:], robot.lower, robot.upper)))
    rec.theta = q[3:].copy()
    return err


def _advance(base: np.ndarray, fwd: float, lft: float, dphi: float, kind: str) -> np.ndarray:
    """Base pose after a body-frame increment (midpoint rule; for clearance checks)."""
    x, y, phi = base
    m = phi + 0.5 * dphi
    if kind == "diff_drive":
        lft = 0.0
    return np.array(
        [
            x + fwd * math.cos(m) - lft * math.sin(m),
            y + fwd * math.sin(m) + lft * math.cos(m),
            phi + dphi,
        ]
    )


class _Clearance:
    """Signed clearance (m) of the base disc from the furniture's front at the furniture's
    joint coordinate ``q`` (settable): the distance of the base centre from the carcass front
    edge and from the board's outer face, minus the footprint radius (negative: overlap)."""

    def __init__(self, robot: MobileManipulator, furniture: Furniture) -> None:
        s = furniture.spec
        lo, hi = s.carcass_bounds
        T_wf = furniture.T_world_furniture
        front = np.array([[hi[0], lo[1], 0.0], [hi[0], hi[1], 0.0]])  # in F
        self._carcass = (front @ T_wf[:3, :3].T + T_wf[:3, 3])[:, :2]
        self._furniture = furniture
        self._r = robot.footprint_radius
        self._cache: dict[float, np.ndarray] = {}
        self.q = 0.0

    def set_q(self, q: float) -> None:
        self.q = float(q)

    def _board(self, q: float) -> np.ndarray:
        c = self._cache.get(q)
        if c is None:
            if len(self._cache) > 256:
                self._cache.clear()
            c = self._cache[q] = self._furniture.board_corners_world(q)[:, :2]
        return c

    @staticmethod
    def _seg(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        ab = b - a
        t = float(np.clip(np.dot(p - a, ab) / max(float(np.dot(ab, ab)), 1e-12), 0.0, 1.0))
        return float(np.linalg.norm(p - (a + t * ab)))

    def __call__(self, base: np.ndarray, q: float | None = None) -> float:
        p = np.asarray(base[:2], dtype=np.float64)
        c = self._board(self.q if q is None else float(q))
        d_board = min(self._seg(p, c[0], c[1]), self._seg(p, c[3], c[2]))
        d_carc = self._seg(p, self._carcass[0], self._carcass[1])
        return min(d_board, d_carc) - self._r


# --------------------------------------------------------------------------------------------
# planning the teacher's moves
# --------------------------------------------------------------------------------------------


@dataclass
class _GraspPlan:
    T_grasp: np.ndarray  # T_world_hand at the grasp, furniture closed (roll chosen)
    T_pre: np.ndarray
    base: np.ndarray  # base pose at grasping (x, y, phi)
    theta_pre: np.ndarray
    theta_grasp: np.ndarray
    moved: bool


def _reach_radius(robot: MobileManipulator) -> tuple[np.ndarray, float]:
    """(shoulder position in the base frame, largest hand distance from it) from random arm
    configurations: a cheap necessary condition for reaching a point."""
    rng = np.random.default_rng(12345)
    jid = robot.model.getJointId(robot.arm_joint_names[0])
    th = rng.uniform(robot.lower, robot.upper, (256, robot.n_arm))
    P = np.array([robot.hand_pose_base(t)[:3, 3] for t in th])
    pin.forwardKinematics(robot.model, robot.data, robot._model_q(robot.neutral_arm()))
    shoulder = np.asarray(robot.data.oMi[jid].translation, dtype=np.float64).copy()
    return shoulder, float(np.max(np.linalg.norm(P - shoulder, axis=1)))


def _plan_grasp(
    robot: MobileManipulator,
    furniture: Furniture,
    start: np.ndarray,
    rng: np.random.Generator,
    clearance: _Clearance,
    opening: float,
) -> _GraspPlan:
    """Choose the hand's roll about the approach axis and where the base stands to grasp.

    The fingers must close across the handle: the hand's x (closing direction) is the grasp
    frame's ±y.  The base stays where it is when the arm reaches comfortably; otherwise the
    teacher pushes it to the cheapest base pose (little sideways offset for a differential
    drive, little turning) facing the board from which the arm grasps the handle comfortably.
    """
    G = furniture.grasp_pose_world(0.0)
    home = robot.neutral_arm()
    rolls = [G @ _rot_z(a) for a in (math.pi / 2, -math.pi / 2)]
    shoulder, r_max = _reach_radius(robot)
    z = G[:3, 2]
    phi_f = math.atan2(z[1], z[0])
    p = G[:2, 3]
    T_ws = _planar(*start)
    T_sw = _inv(T_ws)

    def drive_cost(base: np.ndarray) -> float:
        g = T_sw @ np.array([base[0], base[1], 0.0, 1.0])
        lateral = 4.0 if robot.base == "diff_drive" else 1.0
        cost = lateral * abs(g[1]) + abs(g[0]) + 0.3 * abs(_wrap(base[2] - start[2]))
        # a person stands where the opening board will not hit the robot, if the arm allows
        for f in (0.5, 1.0):
            cost += 3.0 * max(0.0, _CLEAR - clearance(base, f * opening))
        return cost

    cands: list[tuple[float, np.ndarray]] = [(0.0, start.copy())]
    if robot.base != "none":
        for dphi in (0.0, 0.2, -0.2, 0.4, -0.4):
            phi = phi_f + dphi
            c, sn = math.cos(phi), math.sin(phi)
            for y in (0.0, 0.08, -0.08, 0.16, -0.16, 0.24, -0.24):
                for d in np.arange(0.25, 1.3, 0.06):
                    xy = p - np.array([c * d - sn * y, sn * d + c * y])
                    base = np.array([xy[0], xy[1], phi])
                    cands.append((drive_cost(base) + 0.05 * abs(dphi), base))
    cands.sort(key=lambda cb: cb[0])
    fallback: tuple[float, _GraspPlan] | None = None
    tried = 0
    # other starting postures for the IK: the natural one may end on a joint limit
    lo, hi = robot.lower, robot.upper
    seeds = [np.clip(home + rng.normal(0.0, 0.6, home.shape), lo, hi) for _ in range(2)]
    seeds += [np.clip(rng.uniform(lo, hi), lo, hi) for _ in range(2)]
    for _, base in cands:
        T_wb = _planar(*base)
        rel = (_inv(T_wb) @ G)[:3, 3]
        if np.linalg.norm(rel - shoulder) > r_max - 0.03 or clearance(base) < 0.04:
            continue
        tried += 1
        if tried > 60:
            break
        for Tg in rolls:
            Tp = Tg @ _trans(0.0, 0.0, -PRE_GRASP)
            best: tuple[float, np.ndarray] | None = None
            for n_seed, seed in enumerate([home, *seeds]):
                th_g, e_g = _arm_ik(robot, base, [seed], Tg)
                if e_g > _IK_OK:
                    if n_seed == 0:
                        break  # unreachable from the natural posture: next base pose
                    continue
                m = robot.limit_margin(np.concatenate((base, th_g)))
                if best is None or m > best[0]:
                    best = (m, th_g)
                if m > 0.4:
                    break
            if best is None:
                continue
            th_g = best[1]
            th_p, e_p = _arm_ik(robot, base, [th_g], Tp)
            if e_p > _IK_OK:
                continue
            margin = min(best[0], robot.limit_margin(np.concatenate((base, th_p))))
            plan = _GraspPlan(Tg, Tp, base.copy(), th_p, th_g, bool(np.any(base != start)))
            if margin > 0.3:
                return plan
            if fallback is None or margin > fallback[0]:
                fallback = (margin, plan)
        if fallback is not None and fallback[0] > 0.15 and tried >= 8:
            break
    if fallback is not None:
        return fallback[1]
    raise Unreachable(
        f"{robot.name}: no base pose in front of the furniture lets the arm grasp the handle"
    )


def _drive(start: np.ndarray, goal: np.ndarray, n: int, base_kind: str) -> np.ndarray:
    """(n, 3) body-frame increments (forward, left, dphi) driving from ``start`` to ``goal``.

    Differential drive: along a cubic Bézier curve whose tangent is the heading at both ends
    (backwards when the goal lies behind); omni: a straight line with a blended heading.
    """
    s = (1.0 - np.cos(np.pi * np.linspace(0.0, 1.0, n + 1))) / 2.0  # smooth start and stop
    p0, p3 = start[:2], goal[:2]
    dphi_total = _wrap(goal[2] - start[2])
    if base_kind == "omni" or np.linalg.norm(p3 - p0) < 0.03:
        xy = p0[None] + s[:, None] * (p3 - p0)[None]
        ph = start[2] + s * dphi_total
    else:
        h0 = np.array([math.cos(start[2]), math.sin(start[2])])
        h3 = np.array([math.cos(goal[2]), math.sin(goal[2])])
        L = float(np.linalg.norm(p3 - p0))
        sign = 1.0 if float(np.dot(p3 - p0, h0 + h3)) >= 0.0 else -1.0
        p1, p2 = p0 + sign * L / 3.0 * h0, p3 - sign * L / 3.0 * h3
        u = s[:, None]
        xy = (1 - u) ** 3 * p0 + 3 * (1 - u) ** 2 * u * p1 + 3 * (1 - u) * u**2 * p2 + u**3 * p3
        d = 3 * (1 - u) ** 2 * (p1 - p0) + 6 * (1 - u) * u * (p2 - p1) + 3 * u**2 * (p3 - p2)
        ph = np.arctan2(sign * d[:, 1], sign * d[:, 0])
        ph[0], ph[-1] = start[2], start[2] + dphi_total
        ph = start[2] + np.concatenate(([0.0], np.cumsum(_wrap_arr(np.diff(ph)))))
    out = np.zeros((n, 3))
    for k in range(n):
        dxy = xy[k + 1] - xy[k]
        dp = float(ph[k + 1] - ph[k])
        m = ph[k] + 0.5 * dp
        c, sn = math.cos(m), math.sin(m)
        out[k] = (c * dxy[0] + sn * dxy[1], -sn * dxy[0] + c * dxy[1], dp)
    return out


def _wrap_arr(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _camera_sees(
    robot: MobileManipulator,
    q: np.ndarray,
    points_world: np.ndarray,
    k: CameraIntrinsics,
    margin: float = 15.0,
) -> bool:
    """True when every WORLD point projects inside the image of the robot's camera at ``q``
    with ``margin`` pixels to spare (decides where the after-teaching image is taken)."""
    T = _inv(robot.camera_pose(q))
    p = points_world @ T[:3, :3].T + T[:3, 3]
    if np.any(p[:, 2] <= 0.05):
        return False
    u = k.fx * p[:, 0] / p[:, 2] + k.cx
    v = k.fy * p[:, 1] / p[:, 2] + k.cy
    return bool(
        np.all((u >= margin) & (u <= k.width - 1 - margin))
        and np.all((v >= margin) & (v <= k.height - 1 - margin))
    )


# --------------------------------------------------------------------------------------------
# the teacher
# --------------------------------------------------------------------------------------------


def simulate_teaching(
    robot: MobileManipulator | RobotSpec | None,
    furniture: Furniture,
    articulation: Articulation,
    *,
    opening: float,
    rng: np.random.Generator,
    period: float = PERIOD,
    start_pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
    odom_start: tuple[float, float, float] = (0.0, 0.0, 0.0),
    style: TeacherStyle | None = None,
    odometry: OdometryModel | None = None,
    robot_ref: str | None = None,
    visible_points: np.ndarray | None = None,
    intrinsics: CameraIntrinsics | None = None,
) -> tuple[TeachLog, TeachTruth]:
    """Simulate one direct-teaching demonstration (see the module docstring).

    ``furniture`` is placed in the WORLD frame; ``articulation`` is the kind's articulation of
    its board in the ``board`` frame (as the plugin's ``articulation_for_board`` gives it; the
    furniture's ``motion`` must be that articulation's board motion).  The robot starts at
    ``start_pose = (x, y, phi)`` (``T_world_base``) with the arm at rest; the odometry reads
    ``odom_start`` there.  ``opening`` is the joint coordinate to open to (m or rad, within the
    furniture's joint range).  ``visible_points`` (K, 3) WORLD points (e.g. the opened board's
    corners) that the camera must see once the arm is back at rest: the teacher backs the base
    off during the return until it does (default: the board's corners at the final opening),
    in an image of ``intrinsics`` (default :class:`~imfurn.sim.sensors.CameraIntrinsics`).
    ``robot_ref`` is written to :attr:`TeachLog.robot` (default: the spec's source).

    Returns the recorded :class:`TeachLog` and the :class:`TeachTruth`.  Raises
    :class:`Unreachable` when the robot cannot grasp the handle at all.
    """
    robot = _as_robot(robot)
    style = style or TeacherStyle()
    odo = odometry or OdometryModel()
    q1 = furniture.joint_range[1]
    if not (np.isfinite(opening) and 0.0 < opening <= q1 + 1e-9):
        raise InputError(
            f"opening {opening!r} must lie in (0, {q1}] (the furniture's joint range)",
            field="opening",
        )
    if period <= 0:
        raise InputError("period must be positive", field="period")
    start = np.asarray(start_pose, dtype=np.float64)
    rec = _Recorder(robot, start, np.asarray(odom_start, dtype=np.float64), odo, rng)
    clearance = _Clearance(robot, furniture)
    home = robot.neutral_arm()
    g_open = float(rng.uniform(*style.gripper_open))
    g_closed = float(max(0.8 * furniture.spec.handle_diameter, 0.003))
    T_board0 = furniture.board_pose_world(0.0)

    plan = _plan_grasp(robot, furniture, start, rng, clearance, opening)
    T_board_hand = _inv(T_board0) @ plan.T_grasp

    def handle_T(q: float) -> np.ndarray:
        return furniture.board_pose_world(q) @ T_board_hand

    # ---- 0: rest, then approach -------------------------------------------------------------
    for _ in range(int(rng.integers(2, 4))):
        rec.record(home, g_open, 0, 0.0, handle_T(0.0))
    base_incs = np.zeros((0, 3))
    if plan.moved:
        L = float(np.linalg.norm(plan.base[:2] - start[:2])) + 0.2 * abs(
            _wrap(plan.base[2] - start[2])
        )
        n_base = max(3, int(math.ceil(L / rng.uniform(*style.base_speed) / period)))
        base_incs = _drive(start, plan.base, n_base * SUBSTEPS, robot.base)
    n_base_samples = len(base_incs) // SUBSTEPS
    # the hand path relative to the base: home -> via point -> pre-grasp
    T_bh_home = robot.hand_pose_base(home)
    # predict the final base pose (exact integration of the increments, no noise)
    sim = _Recorder(robot, start, start, OdometryModel(), np.random.default_rng(0))
    for inc in base_incs:
        sim.move(*inc)
    T_wb_end = _planar(*sim.base)
    T_bh_pre = _inv(T_wb_end) @ plan.T_pre
    z_pre = T_bh_pre[:3, 2]
    via = T_bh_pre[:3, 3] - rng.uniform(0.08, 0.14) * z_pre + rng.normal(0.0, 0.025, 3)
    via[2] += rng.uniform(0.0, 0.05)
    p_home = T_bh_home[:3, 3]
    path_len = float(np.linalg.norm(via - p_home) + np.linalg.norm(T_bh_pre[:3, 3] - via))
    n_arm = max(5, int(math.ceil(path_len / rng.uniform(*style.approach_speed) / period)))
    pause = int(rng.integers(1, 3)) if rng.random() < style.pause_prob else 0
    s_arm = _profile(n_arm + pause, rng, style, pause)[1:]
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix([T_bh_home[:3, :3], T_bh_pre[:3, :3]]))
    arm_start = int(round(rng.uniform(0.4, 0.7) * n_base_samples)) if n_base_samples else 0
    n_app = max(n_base_samples, arm_start + len(s_arm))
    theta = home.copy()
    for k in range(n_app):
        for inc in base_incs[k * SUBSTEPS : (k + 1) * SUBSTEPS]:
            rec.move(*inc)
        j = k - arm_start
        if j < 0:
            rec.record(home, g_open, 0, 0.0, handle_T(0.0))
            continue
        s = float(s_arm[min(j, len(s_arm) - 1)])
        if s >= 1.0 - 1e-12 and k >= n_base_samples - 1:
            break  # this sample is at the pre-grasp pose: it opens the insert phase
        pos = (1 - s) ** 2 * p_home + 2 * (1 - s) * s * via + s**2 * T_bh_pre[:3, 3]
        T_bh = np.eye(4)
        T_bh[:3, :3] = slerp(min(1.0, s / 0.75)).as_matrix()
        T_bh[:3, 3] = pos
        T = _planar(*rec.base) @ T_bh
        th, err = _arm_ik(robot, rec.base, [theta, home + s * (plan.theta_pre - home)], T)
        if err > 5 * _IK_OK:  # a person would not force it: take the joint-space blend
            th = np.clip(theta + 0.5 * (plan.theta_pre - theta), robot.lower, robot.upper)
        theta = th
        rec.record(theta, g_open, 0, 0.0, handle_T(0.0))

    # ---- 1: insert ----------------------------------------------------------------------------
    n_in = int(rng.integers(2, 4))
    fr = np.cumsum(rng.uniform(0.6, 1.4, n_in))
    fr = np.concatenate(([0.0], fr / fr[-1]))
    n_settle = int(rng.integers(0, 2))
    n_close = int(rng.integers(1, 3))
    n_contact = n_settle + n_close
    comp = _compliance(rng, 400, style)
    ci = 0
    for k, f in enumerate(fr):
        T = plan.T_grasp @ _trans(0.0, 0.0, -PRE_GRASP * (1.0 - f))
        if k == len(fr) - 1:
            T = T @ comp[ci]
        theta = _reach(robot, rec, [theta, plan.theta_grasp], T, clearance, 40, plan.theta_grasp,
                       0.3)
        rec.record(theta, g_open, 1, 0.0, handle_T(0.0))
    for j in range(n_contact):
        ci += 1
        theta, _ = _arm_ik(robot, rec.base, [theta], plan.T_grasp @ comp[ci])
        if j < n_settle:
            g = g_open
        else:
            a = (j - n_settle + 1) / (n_close + 1)
            g = g_open + a * (g_closed - g_open) + rng.normal(0.0, 0.003)
        rec.record(theta, float(np.clip(g, g_closed + 0.002, g_open)), 1, 0.0, handle_T(0.0))

    # ---- 2: handle ----------------------------------------------------------------------------
    q_path = np.linspace(0.0, opening, 60)
    pts = np.array([handle_T(float(q))[:3, 3] for q in q_path])
    L = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
    n_open = max(4, int(math.ceil(L / rng.uniform(*style.opening_speed) / period)))
    pause = int(rng.integers(1, 3)) * SUBSTEPS if rng.random() < style.pause_prob else 0
    prof = _profile((n_open + pause // SUBSTEPS) * SUBSTEPS, rng, style, pause)
    n_hold0, n_hold1 = int(rng.integers(1, 3)), int(rng.integers(1, 3))
    q_sub = np.concatenate(
        (np.zeros(n_hold0 * SUBSTEPS), opening * prof[1:], np.full(n_hold1 * SUBSTEPS, opening))
    )
    theta_ref = theta.copy()  # the posture in which the teacher grasped: comfortable
    ci += 1
    rec.record(theta, g_closed, 2, 0.0, handle_T(0.0))  # the first closed sample
    q_reached = 0.0
    lost = False
    n_left = 0
    for k in range(len(q_sub) // SUBSTEPS):
        rec.journal = []
        theta_good = theta.copy()
        q_good = rec.q_now
        for j in range(SUBSTEPS - 1):
            qf = float(q_sub[k * SUBSTEPS + j]) if not lost else q_reached
            clearance.set_q(qf)
            _whole_body(robot, rec, handle_T(qf), clearance, 4, theta_ref, 0.3, 0.3)
        qf = float(q_sub[(k + 1) * SUBSTEPS - 1]) if not lost else q_reached
        clearance.set_q(qf)
        ci += 1
        T = handle_T(qf) @ comp[ci % len(comp)]
        err = _whole_body(robot, rec, T, clearance, 40, theta_ref, 0.3, 0.3)
        th = rec.theta.copy()
        # a person stops when the board would hit the robot or the arm is at its stops
        blocked = qf > q_reached and (
            clearance(rec.base) < -_TOUCH
            or robot.limit_margin(rec.q_now) < min(_STOP_MARGIN, robot.limit_margin(q_good))
        )
        if (err > _IK_LOST or blocked) and not lost:
            # the teacher cannot pull further (the arm cannot follow, or the board would hit
            # the robot): back to where the hand was last held
            lost = True
            qf = q_reached
            clearance.set_q(qf)
            rec.undo(rec.journal)
            T = handle_T(qf) @ comp[ci % len(comp)]
            th, err = _arm_ik(robot, rec.base, [theta_good], T)
            n_left = n_hold1
        elif not lost:
            q_reached = max(q_reached, qf)
        theta = th
        rec.record(theta, g_closed, 2, qf, handle_T(qf))
        if lost:
            n_left -= 1
            if n_left <= 0:
                break
    q_open = float(rec.furniture_q[-1])
    q_open_max = max(rec.furniture_q)
    if q_open_max <= 0.0:
        raise Unreachable(f"{robot.name}: the teacher could not open the furniture at all")

    # ---- 3: release ---------------------------------------------------------------------------
    clearance.set_q(q_open)
    T_rel = handle_T(q_open)
    n_gopen = int(rng.integers(1, 3))
    for j in range(n_gopen):
        ci += 1
        a = (j + 1) / (n_gopen + 1)
        T = T_rel @ comp[ci % len(comp)]
        theta = _reach(robot, rec, [theta], T, clearance, 40, theta_ref, 0.3)
        g = g_closed + a * (g_open - g_closed) + rng.normal(0.0, 0.003)
        rec.record(theta, float(np.clip(g, g_closed + 0.002, g_open - 0.002)), 3, q_open, T_rel)
    n_out = int(rng.integers(2, 4))
    fr = np.cumsum(rng.uniform(0.6, 1.4, n_out))
    fr = fr / fr[-1]
    for f in fr:
        T = T_rel @ _trans(0.0, 0.0, -PRE_GRASP * f)
        theta = _reach(robot, rec, [theta], T, clearance, 60, theta_ref, 0.5)
        rec.record(theta, g_open, 3, q_open, T_rel)

    # ---- 4: return ----------------------------------------------------------------------------
    extra = rng.uniform(0.02, 0.06)
    T = T_rel @ _trans(0.0, 0.0, -PRE_GRASP - extra)
    th, err = _arm_ik(robot, rec.base, [theta], T)
    if err < 5 * _IK_OK:
        theta = th
    rec.record(theta, g_open, 4, q_open, T_rel)
    # where must the base stand for the camera to see the opened furniture?
    pts_vis = (
        furniture.board_corners_world(q_open)
        if visible_points is None
        else np.asarray(visible_points, dtype=np.float64)
    )
    back = 0.0
    cam_k = intrinsics or CameraIntrinsics()
    if robot.base != "none" and robot.camera_frame is not None:
        for d in np.arange(0.0, 1.21, 0.1):
            b = _advance(rec.base, -d, 0.0, 0.0, robot.base)
            q_b = np.concatenate((b, home))
            if _camera_sees(robot, q_b, pts_vis, cam_k, 15.0 * cam_k.width / 640) and (
                clearance(b) > 0.0
            ):
                back = float(d)
                break
    n_ret = max(6, int(math.ceil(rng.uniform(2.4, 4.0) / period)))
    n_back = 0
    back_incs = np.zeros((0, 3))
    if back > 0.0:
        n_back = max(3, int(math.ceil(back / rng.uniform(*style.base_speed) / period)))
        goal = _advance(rec.base, -back, 0.0, 0.0, robot.base)
        back_incs = _drive(rec.base, goal, n_back * SUBSTEPS, robot.base)
    pause = int(rng.integers(1, 2)) if rng.random() < 0.5 * style.pause_prob else 0
    s_ret = _profile(n_ret + pause, rng, style, pause)[1:]
    th_start = theta.copy()
    n_total = max(len(s_ret), n_back)
    for k in range(n_total):
        for inc in back_incs[k * SUBSTEPS : (k + 1) * SUBSTEPS]:
            rec.move(*inc)
        s = float(s_ret[min(k, len(s_ret) - 1)])
        s = 3 * s**2 - 2 * s**3 if s < 1.0 else 1.0
        theta = th_start + s * (home - th_start)
        rec.record(theta, g_open, 4, q_open, T_rel)
    for _ in range(int(rng.integers(1, 3))):
        rec.record(home, g_open, 4, q_open, T_rel)

    log, truth = _finish(
        robot, rec, furniture, articulation, style, period, T_board_hand, robot_ref
    )
    return log, dataclasses.replace(truth, requested_opening=float(opening))


def _as_robot(robot: MobileManipulator | RobotSpec | None) -> MobileManipulator:
    if robot is None:
        return MobileManipulator.bundled()
    if isinstance(robot, RobotSpec):
        return MobileManipulator(robot)
    if isinstance(robot, MobileManipulator):
        return robot
    raise InputError(
        f"expected a MobileManipulator or RobotSpec, got {type(robot).__name__}", field="robot"
    )


def _finish(
    robot: MobileManipulator,
    rec: _Recorder,
    furniture: Furniture,
    articulation: Articulation,
    style: TeacherStyle,
    period: float,
    T_board_hand: np.ndarray,
    robot_ref: str | None,
) -> tuple[TeachLog, TeachTruth]:
    rng = rec.rng
    q = np.array(rec.q)
    n = len(q)
    labels = np.array(rec.labels, dtype=np.int64)
    theta_meas = q[:, 3:] + rng.normal(0.0, style.encoder_sigma, q[:, 3:].shape)
    theta_meas = np.clip(theta_meas, robot.lower, robot.upper)
    g_true = np.array(rec.gripper)
    g_meas = np.maximum(g_true + rng.normal(0.0, style.gripper_sigma, n), 0.0)
    jitter = np.clip(rng.normal(0.0, style.time_jitter, n), -0.2 * period, 0.2 * period)
    times = np.arange(n) * period + jitter
    times[0] = 0.0
    odom = np.array(rec.odom_rec)
    names = robot.arm_joint_names
    samples = [
        TeachSample(
            t=float(times[i]),
            x=float(odom[i, 0]),
            y=float(odom[i, 1]),
            phi=float(odom[i, 2]),
            joints=dict(zip(names, theta_meas[i].tolist(), strict=True)),
            gripper=float(g_meas[i]),
        )
        for i in range(n)
    ]
    log = TeachLog(robot=robot_ref or robot.spec.source, period=period, samples=samples)
    T_wb = np.array([_planar(*b) for b in q[:, :3]])
    T_wh = np.array([robot.hand_pose(qi) for qi in q])
    T_world_odom = _planar(*q[0, :3]) @ _inv(_planar(*odom[0]))
    fq = np.array(rec.furniture_q)
    opening = float(fq.max())
    art_w = articulation.transformed(furniture.T_world_furniture, "world").model_copy(
        update={"q_range": (0.0, opening)}
    )
    truth = TeachTruth(
        q=q,
        T_world_base=T_wb,
        T_world_hand=T_wh,
        T_world_handle=np.array(rec.handle_T),
        furniture_q=fq,
        gripper=g_true,
        labels=labels,
        phases=phases_from_labels(labels),
        T_world_odom=T_world_odom,
        furniture=furniture.spec,
        articulation_board=articulation,
        articulation_world=art_w,
        opening=opening,
        base_path=np.array(rec.path),
        T_board_hand=T_board_hand,
        times=times,
    )
    return log, truth
