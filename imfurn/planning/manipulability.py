"""Error-recovery manipulability ``C`` of the source paper (section IV-B, eq. 3, 4, Fig. 6, 7).

In: a robot's arm angles ``theta`` (the hand target is the hand's pose there, ``T_base_hand``)
and an :class:`ErrorModel`; out: ``C`` (rad, the expected joint motion to recover a hand pose
error; smaller is better), the costs after trial platform motions (:class:`TrialResult`) and
the platform term ``m`` of eq. 4 in the base's inputs.  Frames: ``base`` and ``hand`` as in
:mod:`imfurn.robot`; twists are (v of the hand point, omega) in base axes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt
import pinocchio as pin
from pydantic import BaseModel, ConfigDict, Field

from imfurn._types import FloatArray, Pose, Poses
from imfurn.errors import InputError, RobotError
from imfurn.geometry import damped_pinv, invert, planar_pose
from imfurn.robot import Base, MobileManipulator

__all__ = ["ErrorModel", "Manipulability", "TrialResult", "CMode"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
CMode = Literal["fast", "exact"]


class ErrorModel(BaseModel):
    """``P(x_h)`` of eq. 3: zero-mean Gaussian errors of the hand relative to its target.

    Base errors (wheel slip, odometry): ``base_xy`` (m, per axis) and ``base_yaw`` (rad) of the
    planar base pose; sensing errors of the target: ``sensing_xyz`` (m, per axis) and
    ``sensing_rot`` (rad, per axis).  ``n_samples`` sampled error poses (exact mode) are drawn
    once from ``seed``.  ``unreachable_cost`` (rad per m of remaining error) charges error
    poses the exact IK cannot reach.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    base_xy: float = Field(0.015, ge=0)
    base_yaw: float = Field(math.radians(1.5), ge=0)
    sensing_xyz: float = Field(0.01, ge=0)
    sensing_rot: float = Field(math.radians(1.0), ge=0)
    n_samples: int = Field(24, ge=2)
    seed: int = 0
    unreachable_cost: float = Field(20.0, ge=0)

    @property
    def sigmas(self) -> FloatArray:
        """Standard deviations of the 9 error coordinates
        ``(ex, ey, ephi, sx, sy, sz, rx, ry, rz)``."""
        return np.array(
            [self.base_xy, self.base_xy, self.base_yaw]
            + [self.sensing_xyz] * 3
            + [self.sensing_rot] * 3
        )

    def samples(self) -> FloatArray:
        """The fixed, seeded error samples ``(n_samples, 9)`` (antithetic pairs)."""
        rng = np.random.default_rng(self.seed)
        half = rng.standard_normal((int(math.ceil(self.n_samples / 2)), 9))
        return (np.concatenate([half, -half])[: self.n_samples]) * self.sigmas


def error_twists(p_hand: FloatArray, e: FloatArray) -> FloatArray:
    """First-order hand twist errors ``(N, 6)`` (base axes) for errors ``e`` ``(N, 9)``.

    A base error ``(ex, ey, ephi)`` moves the base, so the world-fixed hand target seen from
    the base moves by ``-(ex, ey, 0) - ephi z x p_hand`` and turns by ``-ephi z``; a sensing
    error ``(s, r)`` moves the target by ``s`` and turns it by ``r``.
    """
    e = np.atleast_2d(e)
    out = np.empty((e.shape[0], 6))
    out[:, 0] = -e[:, 0] + e[:, 2] * p_hand[1] + e[:, 3]
    out[:, 1] = -e[:, 1] - e[:, 2] * p_hand[0] + e[:, 4]
    out[:, 2] = e[:, 5]
    out[:, 3] = e[:, 6]
    out[:, 4] = e[:, 7]
    out[:, 5] = -e[:, 2] + e[:, 8]
    return out


def error_twists_batch(p_hands: FloatArray, e: FloatArray) -> FloatArray:
    """:func:`error_twists` for hand positions ``(K, 3)``: ``(K, N, 6)``."""
    K, N = p_hands.shape[0], e.shape[0]
    out = np.zeros((K, N, 6))
    out[:, :, 0] = -e[:, 0] + e[:, 2] * p_hands[:, 1:2] + e[:, 3]
    out[:, :, 1] = -e[:, 1] - e[:, 2] * p_hands[:, 0:1] + e[:, 4]
    out[:, :, 2] = e[:, 5]
    out[:, :, 3] = e[:, 6]
    out[:, :, 4] = e[:, 7]
    out[:, :, 5] = -e[:, 2] + e[:, 8]
    return out


def error_poses(T_base_hand: Pose, e: FloatArray) -> Poses:
    """Finite error poses ``(N, 4, 4)``: the target ``T_base_hand`` as seen from a base that
    is off by ``(ex, ey, ephi)``, moved by the sensing error ``(s, r)`` (world = base axes)."""
    e = np.atleast_2d(e)
    out = np.empty((e.shape[0], 4, 4))
    for k, (ex, ey, ephi, sx, sy, sz, rx, ry, rz) in enumerate(e):
        T_base_target = T_base_hand.copy()
        R_sensing = pin.exp3(np.array([rx, ry, rz]))
        T_base_target[:3, :3] = R_sensing @ T_base_target[:3, :3]
        T_base_target[:3, 3] += (sx, sy, sz)
        T_offbase_base = invert(planar_pose(ex, ey, ephi))
        out[k] = T_offbase_base @ T_base_target
    return out


def trial_motions(drive: Base, step: tuple[float, float]) -> FloatArray:
    """The trial platform inputs of Fig. 7, ``(1 + 2 nu, nu)``: none, then ``+`` and ``-`` one
    step along each of the base's inputs -- ``step[1]`` (rad) for an input that turns the base,
    ``step[0]`` (m) for one that moves it; ``(1, 0)`` for a fixed base."""
    d, a = step
    turns = drive.S(0.0)[2] != 0.0
    motions = np.zeros((1 + 2 * drive.nu, drive.nu))
    for i in range(drive.nu):
        size = a if turns[i] else d
        motions[1 + 2 * i, i] = size
        motions[2 + 2 * i, i] = -size
    return motions


@dataclass(frozen=True)
class TrialResult:
    """C at the trial platform motions of Fig. 7.

    ``motions`` ``(K, k)``: platform inputs of each trial (diff drive ``(d, dphi)``, omni
    ``(dx, dy, dphi)``, base axes), row 0 = no motion; ``costs`` ``(K,)``; ``thetas``
    ``(K, n)`` the arm angles that keep the hand in place after each trial; ``best`` the index
    of the cheapest trial.
    """

    motions: FloatArray
    costs: FloatArray
    thetas: FloatArray
    best: int


class Manipulability:
    """Error-recovery manipulability ``C`` (eq. 3) of a robot's arm postures.

    ``mode`` is ``"fast"`` (linearised, sigma points) or ``"exact"`` (IK of sampled error
    poses).  Fast mode: ``damping`` (m) regularises the arm's pseudo-inverse near
    singularities, joints within ``limit_zone`` (rad) of a limit are weighted as harder to
    move (the exact IK cannot move them past it) and the error left unrecovered is charged
    ``error.unreachable_cost`` -- as the exact mode charges an error pose its IK cannot
    reach.  ``ik_iters`` bounds each exact-mode IK solve.
    ``trial_step`` = (metres, radians) of the trial platform motions.
    """

    def __init__(
        self,
        robot: MobileManipulator,
        error: ErrorModel | None = None,
        *,
        mode: CMode = "fast",
        damping: float = 0.005,
        ik_iters: int = 25,
        limit_zone: float = 0.2,
        trial_step: tuple[float, float] = (0.03, math.radians(3.0)),
    ) -> None:
        if mode not in ("fast", "exact"):
            raise InputError(f"mode must be 'fast' or 'exact', got {mode!r}", field="mode")
        self.robot = robot
        self.error = error if error is not None else ErrorModel()
        self.mode: CMode = mode
        self.damping = float(damping)
        self.limit_zone = float(limit_zone)
        self.ik_iters = int(ik_iters)
        self.trial_step = (float(trial_step[0]), float(trial_step[1]))
        self.set_error(self.error)
        self._perm = robot.arm_columns
        self._to_model = robot.model_q  # theta -> pinocchio's q (a continuous joint: cos, sin)
        self._hid = robot.frame_id(robot.ee_frame)
        self.motions = trial_motions(robot.drive, self.trial_step)
        # the moved base frames of the trials (row k-1 for trial k): cos, sin, xy, turn
        T_base_newbases = np.array([self._motion_pose(mo) for mo in self.motions[1:]]).reshape(
            -1, 4, 4
        )
        self._trial_frames = (
            T_base_newbases[:, 0, 0].copy(),
            T_base_newbases[:, 1, 0].copy(),
            T_base_newbases[:, :2, 3].copy(),
            np.arctan2(T_base_newbases[:, 1, 0], T_base_newbases[:, 0, 0]),
        )

    def set_error(self, error: ErrorModel) -> None:
        """Use ``error`` as ``P(x_h)`` from now on (e.g. widened by a model's uncertainty)."""
        self.error = error
        sig = error.sigmas
        # symmetric sigma points +-sqrt(n) sigma_i e_i: |A G s| is even, so one side suffices
        self._sigma_pts = math.sqrt(sig.size) * np.diag(sig)  # (9, 9), row i = point i
        self._G0 = error_twists(np.zeros(3), self._sigma_pts)  # (9, 6), hand at the origin
        self._samples = error.samples()

    # -- C of arm postures -------------------------------------------------------------------

    def cost(self, theta: npt.ArrayLike) -> float:
        """``C`` (rad) at arm angles ``theta`` (the hand target is the hand's pose there)."""
        th = np.asarray(theta, dtype=np.float64)
        return float(self.costs(th[None])[0])

    def costs(self, thetas: npt.ArrayLike) -> FloatArray:
        """``C`` for a batch of arm postures ``(K, n)``, in the configured mode."""
        th = np.atleast_2d(np.asarray(thetas, dtype=np.float64))
        if th.shape[1] != self.robot.n_arm:
            raise InputError(
                f"expected arm angles of shape (K, {self.robot.n_arm}), got {th.shape}",
                field="theta",
            )
        if self.mode == "fast":
            return self._fast(th)
        return np.array([self._exact(t) for t in th])

    def fast_costs(self, thetas: npt.ArrayLike) -> FloatArray:
        """``C`` in fast mode, whatever the configured mode."""
        return self._fast(np.atleast_2d(np.asarray(thetas, dtype=np.float64)))

    def exact_costs(self, thetas: npt.ArrayLike) -> FloatArray:
        """``C`` in exact mode, whatever the configured mode."""
        th = np.atleast_2d(np.asarray(thetas, dtype=np.float64))
        return np.array([self._exact(t) for t in th])

    def _jac_pos(self, th: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Arm Jacobian ``(6, n)`` and hand position ``(3,)`` in base axes, one pinocchio
        call (the same as :meth:`MobileManipulator.arm_jacobian` and ``hand_pose_base``)."""
        r = self.robot
        thm = self._to_model(th)
        J = pin.computeFrameJacobian(r.model, r.data, thm, self._hid, _LWA)
        if self._perm is not None:
            J = J[:, self._perm]
        return J, r.data.oMf[self._hid].translation.copy()

    def _fast(self, th: FloatArray) -> FloatArray:
        r = self.robot
        K = th.shape[0]
        J = np.empty((K, 6, r.n_arm))
        P = np.empty((K, 3))
        for k in range(K):
            J[k], P[k] = self._jac_pos(th[k])
        # joints near a limit are expensive to move (weighted least squares, like the exact
        # IK that cannot move them past it); what the arm cannot recover is charged
        w = self._limit_weights(th)  # (K, n)
        Jw = J / w[:, None, :]  # J W^-1/2
        A = damped_pinv(Jw, self.damping) / w[:, :, None]  # W^-1/2 (J W^-1/2)^+ : (K, n, 6)
        # error twists of the sigma points (error_twists_batch): only the heading error's
        # point depends on the hand position
        G = np.broadcast_to(self._G0, (K, *self._G0.shape)).copy()  # (K, 9, 6)
        G[:, 2, 0] += self._sigma_pts[2, 2] * P[:, 1]
        G[:, 2, 1] -= self._sigma_pts[2, 2] * P[:, 0]
        dth = A @ np.swapaxes(G, 1, 2)  # (K, n, 9)
        res = np.swapaxes(G, 1, 2) - J @ dth  # (K, 6, 9)
        motion = np.sqrt(np.einsum("kij,kij->kj", dth, dth))
        resid = np.sqrt(np.einsum("kij,kij->kj", res, res))
        return np.mean(motion + self.error.unreachable_cost * resid, axis=1)

    def _limit_weights(self, th: FloatArray) -> FloatArray:
        """Per-joint weights ``(K, n)``: 1 farther than ``limit_zone`` from a limit, growing
        as ``zone / distance`` closer in."""
        r = self.robot
        d = np.minimum(th - r.lower, r.upper - th)
        z = self.limit_zone
        if z <= 0:
            return np.ones_like(th)
        return np.maximum(1.0, z / np.maximum(d, 1e-3 * z))

    def _exact(self, theta: FloatArray) -> float:
        r = self.robot
        T_base_hand = r.hand_pose_base(theta)
        poses = error_poses(T_base_hand, self._samples)
        q0 = np.concatenate(([0.0, 0.0, 0.0], theta))
        total = 0.0
        for T_base_target in poses:
            qk, ok, err = r.ik(T_base_target, q0, max_iter=self.ik_iters, tol=1e-5)
            total += float(np.linalg.norm(qk[3:] - theta))
            if not ok:
                total += self.error.unreachable_cost * err
        return total / len(poses)

    # -- trial platform motions (Fig. 7) -----------------------------------------------------

    def trials(self, theta: npt.ArrayLike) -> TrialResult:
        """Evaluate ``C`` after each trial platform motion, the hand held where it is.

        The arm angles after a trial solve the hand's pose in the moved base frame: one
        linearised step in fast mode, an IK solve in exact mode.
        """
        r = self.robot
        if not r.drive.mobile:
            raise RobotError(f"{r.name}: a fixed-base robot has no platform motions to try")
        th = np.asarray(theta, dtype=np.float64)
        thetas = np.empty((self.motions.shape[0], r.n_arm))
        thetas[0] = th
        if self.mode == "fast":
            thetas[1:] = self._trial_thetas_fast(th)
            costs = self._fast(thetas)
        else:
            thetas[1:] = self._trial_thetas_exact(th)
            costs = self.costs(thetas)
        return TrialResult(self.motions.copy(), costs, thetas, int(np.argmin(costs)))

    def _trial_thetas_fast(self, th: FloatArray) -> FloatArray:
        """Arm angles ``(K - 1, n)`` keeping the hand in place after each trial motion: one
        damped least-squares step from ``th``, clamped to the joint limits."""
        r = self.robot
        J0, p = self._jac_pos(th)
        A = damped_pinv(J0, self.damping)
        # hand position seen from each moved base (T_base_newbase precomputed)
        c, s, t, dphi = self._trial_frames
        dx, dy = p[0] - t[:, 0], p[1] - t[:, 1]
        tws = np.zeros((len(c), 6))
        tws[:, 0] = c * dx + s * dy - p[0]
        tws[:, 1] = -s * dx + c * dy - p[1]
        tws[:, 5] = -dphi
        return np.minimum(np.maximum(th + tws @ A.T, r.lower), r.upper)

    def _trial_thetas_exact(self, th: FloatArray) -> FloatArray:
        """Arm angles ``(K - 1, n)`` keeping the hand in place after each trial motion: the
        IK of the hand's pose seen from the moved base."""
        r = self.robot
        T_base_hand = r.hand_pose_base(th)
        q0 = np.concatenate(([0.0, 0.0, 0.0], th))
        out = np.empty((self.motions.shape[0] - 1, r.n_arm))
        for k, motion in enumerate(self.motions[1:]):
            T_newbase_base = np.linalg.inv(self._motion_pose(motion))
            qk, _, _ = r.ik(T_newbase_base @ T_base_hand, q0, max_iter=self.ik_iters, tol=1e-6)
            out[k] = qk[3:]
        return out

    def _motion_pose(self, m: FloatArray) -> Pose:
        """``T_base_newbase`` after the platform input ``m`` applied for one unit of time."""
        return planar_pose(*self.robot.drive.integrate(0.0, 0.0, 0.0, m, 1.0))

    def platform_term(
        self,
        theta: npt.ArrayLike,
        weights: tuple[float, float] = (1.0, 1.0),
        rule: Literal["gradient", "best"] = "gradient",
    ) -> tuple[FloatArray, TrialResult]:
        """The platform part of ``m`` (eq. 4) from the trial motions, in platform inputs.

        diff drive: ``(w11 m_d, w12 m_phi)`` (m, rad per planning step); omni:
        ``(m_x, m_y, m_phi)`` (x, y weighted by ``w11``).  ``rule="gradient"``: a step of
        one trial size along each trial axis scaled by the relative decrease of ``C`` it
        promises (central differences, -1..1); ``rule="best"``: the paper's literal rule,
        the best trial motion scaled by its relative improvement.  Zero when no trial helps.
        """
        res = self.trials(theta)
        C0 = max(float(res.costs[0]), 1e-9)
        w = np.array([weights[0]] * (res.motions.shape[1] - 1) + [weights[1]], dtype=np.float64)
        m = np.zeros(res.motions.shape[1])
        if rule == "best":
            if res.best != 0:
                gain = (C0 - res.costs[res.best]) / C0
                m = w * res.motions[res.best] * min(1.0, gain / 0.05)
        else:
            for axis in range(res.motions.shape[1]):
                plus, minus = 1 + 2 * axis, 2 + 2 * axis
                slope = (res.costs[minus] - res.costs[plus]) / (2.0 * C0)
                m[axis] = w[axis] * self.motions[plus, axis] * float(np.clip(slope / 0.05, -1, 1))
        return m, res
