"""Closed-loop opening: each control step, refit the articulation to the hand's sensed path and
take one whole-body step of eq. (1) towards the refit's next hand target.

In: the robot, the IM-model and where its furniture frame is (world), the plan's handling
poses (the nominal whole-body motion) and, every control step, what the robot senses: its
commanded configuration, the hand's measured pose (world, from the joint encoders and the
odometry) and the force through the grip (world; from a wrist sensor, or the impedance:
``K (x_commanded - x_measured)``).  Out: the next commanded configuration, or a stop with the
reason (opened, the grip's limit near, the mechanism not moving, the path not the model's).

The hand targets come from the kind's plugin (``D(s)`` of the refit articulation, through the
registry), so a kind needs no code of its own for this.  The command leads the sensed opening
along the path by at most what the grip can pull (``0.85 * grip_force / K``) and slows as the
sensed force nears the grip's limit: the mechanism's friction is felt, never exceeded blindly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from imfurn._types import Config, FloatArray, Pose, Vec3
from imfurn.control.estimator import OnlineArticulation, PriorSpread
from imfurn.errors import PlanningError
from imfurn.geometry import invert
from imfurn.models import IMModel
from imfurn.planning.config import HandlingConfig
from imfurn.planning.handling import limit_gradient, whole_body_step
from imfurn.plugin.registry import KindRegistry
from imfurn.robot import MobileManipulator
from imfurn.robot.kinematics import HandKinematics

__all__ = ["LoopSettings", "OpeningController", "Sensed", "StepResult", "arm_steps"]


@dataclass(frozen=True)
class LoopSettings:
    """The loop's parameters (SI units; ``dt`` in s).

    ``hand_speed``: the held point's speed along the path; ``lead_frac``: the share of the
    grip's force limit the command may lead the sensed hand by; ``slow_frac`` / ``stop_frac``:
    the sensed force (share of the limit) where the command starts to slow and where the
    loop stops; ``force_gain``: the low-pass gain (per control step) of the sensed force the
    slowing and the stops read (the impedance's estimate ``K (x_cmd - x_meas)`` carries the
    encoders' noise times ``K``: 1-2 N rms on a 7-joint arm at 2000 N/m, against a margin of
    2 N between the stop and the grip's limit); ``residual_tol``: the rms (m) of the sensed
    path from the refit above which the furniture does not move as the model's joint;
    ``stall_time``: how long (s) the opening may not progress while the command pulls at its
    lead limit; ``offset_gain``: the low-pass
    gain of the sensed hand's offset from the refit; ``substeps``: the most arm steps per
    control step; ``posture_gain``: the arm's null-space pull towards the plan's posture (per
    step); ``max_joint_step``: the largest joint step (rad) of one arm step.
    """

    dt: float = 0.01
    hand_speed: float = 0.08
    lead_frac: float = 0.85
    slow_frac: float = 0.6
    stop_frac: float = 0.9
    force_gain: float = 0.3
    residual_tol: float = 0.003
    stall_time: float = 1.0
    offset_gain: float = 0.3
    substeps: int = 8
    posture_gain: float = 0.3
    max_joint_step: float = 0.05
    max_time_factor: float = 4.0
    overshoot: float = 0.03
    spread: PriorSpread = field(default_factory=PriorSpread)


@dataclass(frozen=True)
class Sensed:
    """What the robot senses at one control step (world frame; N, N·m)."""

    T_world_hand: Pose
    force: Vec3
    torque: Vec3


@dataclass(frozen=True)
class StepResult:
    """One control step: the next commanded configuration, or ``stop`` with its reason
    (``"opened"`` when the opening reached the goal)."""

    q: Config
    opening: float
    s_cmd: float
    stop: str | None = None
    why: str | None = None


class OpeningController:
    """The closed loop of one opening (see the module's docstring).

    ``T_world_furniture`` is where the robot believes the model's furniture frame is;
    ``poses``/``openings`` the plan's handling poses and their openings (the nominal motion,
    followed in the null space); ``goal`` the opening to reach (joint units).
    """

    def __init__(
        self,
        robot: MobileManipulator,
        registry: KindRegistry,
        model: IMModel,
        T_world_furniture: Pose,
        poses: FloatArray,
        openings: FloatArray,
        goal: float,
        settings: LoopSettings | None = None,
        handling: HandlingConfig | None = None,
    ) -> None:
        self.robot, self.registry, self.model = robot, registry, model
        self.kin = HandKinematics(robot)
        self.cfg = settings or LoopSettings()
        self.hcfg = handling or HandlingConfig()
        self.T_wf = np.asarray(T_world_furniture, dtype=np.float64)
        self.T_fw = invert(self.T_wf)
        self.poses = np.asarray(poses, dtype=np.float64)
        self.openings = np.asarray(openings, dtype=np.float64)
        if len(self.poses) < 2 or len(self.poses) != len(self.openings):
            raise PlanningError("closed-loop opening needs the plan's handling poses")
        self.goal = float(goal)
        # the sensed opening is the refit's: go a little past the taught range so that the
        # true one reaches it (an end stop on the way is felt and stops the loop)
        self.go_to = self.goal * (1.0 + self.cfg.overshoot)
        self.compliance = robot.spec.compliance
        self.art0 = model.articulation
        self.revolute = self.art0.joint_type == "revolute"
        self.est: OnlineArticulation | None = None

    # -- the board motion of an estimate, through the kind's plugin ----------------------------

    def _motion(self, art: object, s: float) -> Pose:
        """``M(s)`` (world): the board's rigid motion from closed to ``s`` for ``art``."""
        D = self.registry.board_motion(art, float(s))  # type: ignore[arg-type]
        return self.T_wf @ D @ self.T_fw

    def start(self, q: Config, sensed: Sensed) -> None:
        """Start at the grasp: the hand closed on the handle at ``q`` with ``sensed``."""
        self.q = np.asarray(q, dtype=np.float64).copy()
        self.T_start = np.asarray(sensed.T_world_hand, dtype=np.float64).copy()
        p0 = self.T_start[:3, 3]
        R_wf = self.T_wf[:3, :3]
        axis_w = R_wf @ self.art0.axis
        origin_w = R_wf @ self.art0.origin + self.T_wf[:3, 3]
        lever = self._lever(p0, axis_w, origin_w) if self.revolute else 1.0
        self.ds0 = 0.01 / max(lever, 0.05)
        M = self._motion(self.art0, self.ds0)
        t = M[:3, :3] @ p0 + M[:3, 3] - p0  # the prior's opening direction at the grasp
        ahead = np.cross(axis_w, p0 - origin_w) if self.revolute else axis_w
        self.sign = 1.0 if float(ahead @ t) >= 0.0 else -1.0
        self.est = OnlineArticulation(
            self.art0.joint_type, self.sign * axis_w, origin_w, p0, self.cfg.spread
        )
        self._check_conventions(p0, M[:3, :3] @ p0 + M[:3, 3])
        self.s_cmd, self.offset, self.rot_offset = 0.0, np.zeros(3), np.eye(3)
        self.best_s, self.best_t, self.t = 0.0, 0.0, 0.0
        self.force = np.asarray(sensed.force, dtype=np.float64).copy()
        self.art = self.art0

    @staticmethod
    def _lever(p: Vec3, axis: Vec3, origin: Vec3) -> float:
        w = p - origin
        a = axis / np.linalg.norm(axis)
        return float(np.linalg.norm(w - (w @ a) * a))

    def _check_conventions(self, p0: Vec3, got: Vec3) -> None:
        """The plugin's ``D(s)`` and the estimate must mean the same ``s``: checked once, with
        ``got`` where the prior's ``D(ds0)`` takes the grasp point ``p0``."""
        assert self.est is not None
        if float(np.linalg.norm(got - self.est.point(self.ds0))) > 2e-3:
            raise PlanningError(
                f"the {self.model.kind} plugin's board motion does not move the board about "
                "its articulation's axis and origin as the joint coordinate grows; closed-loop "
                "opening needs it (open-loop execution still works)"
            )

    def _refit_articulation(self) -> None:
        """The estimate back in the model's furniture frame, as the plugin reads it."""
        assert self.est is not None
        R_fw = self.T_fw[:3, :3]
        update: dict[str, object] = {"axis": R_fw @ (self.sign * self.est.axis)}
        if self.revolute:
            update["origin"] = R_fw @ self.est.origin + self.T_fw[:3, 3]
            update["radius"] = self.est.radius()
        self.art = self.art0.model_copy(update=update)

    # -- one control step -----------------------------------------------------------------------

    def step(self, sensed: Sensed) -> StepResult:
        """One control step from what the robot senses now."""
        assert self.est is not None, "call start() first"
        c, cfg = self.compliance, self.cfg
        self.t += cfg.dt
        p = np.asarray(sensed.T_world_hand, dtype=np.float64)[:3, 3]
        self.force += cfg.force_gain * (np.asarray(sensed.force, dtype=np.float64) - self.force)
        if self.est.add(p):
            self.est.refit()
            self._refit_articulation()
        s_hat = self.est.opening(p)
        stop = self._stop(sensed, s_hat)
        if stop is not None:
            return StepResult(self.q.copy(), s_hat, self.s_cmd, *stop)
        lever = 1.0 if not self.revolute else max(self.est.radius(), 0.05)
        f = float(np.linalg.norm(self.force))
        slow = np.clip(
            (cfg.stop_frac * 0.95 * c.grip_force - f)
            / ((cfg.stop_frac * 0.95 - cfg.slow_frac) * c.grip_force),
            0.0,
            1.0,
        )
        ds = cfg.hand_speed * cfg.dt / lever * float(slow)
        lead = cfg.lead_frac * c.grip_force / c.stiffness / lever
        self.s_cmd = min(self.s_cmd + ds, s_hat + lead, self.go_to + 0.5 * lead)
        T_hat = self._motion(self.art, s_hat) @ self.T_start  # the hand as the refit has it
        self._follow_offsets(sensed, T_hat)
        T_target = self._motion(self.art, self.s_cmd) @ self.T_start
        T_target[:3, 3] += self.offset
        T_target[:3, :3] = self.rot_offset @ T_target[:3, :3]
        self.q = self._whole_body(self.q, T_target, self.s_cmd)
        return StepResult(self.q.copy(), s_hat, self.s_cmd)

    def _follow_offsets(self, sensed: Sensed, T_hat: Pose) -> None:
        """Follow the handle: low-pass the sensed hand's offset from the refit's hand, and
        turn the commanded orientation towards the one the torque about the grip says the
        handle holds (``tau / K_rot``; about a bar's own axis the fingers turn freely and feel
        nothing).  So only the refit's change over the lead is commanded blind."""
        g = self.cfg.offset_gain
        self.offset += g * ((sensed.T_world_hand[:3, 3] - T_hat[:3, 3]) - self.offset)
        w = np.asarray(sensed.torque, dtype=np.float64) / self.compliance.rot_stiffness
        self.rot_offset = pin.exp3(-g * w) @ self.rot_offset

    def _stop(self, sensed: Sensed, s_hat: float) -> tuple[str, str] | None:
        """Why the loop stops now, as ``(stop, why)``, or None."""
        c, cfg = self.compliance, self.cfg
        assert self.est is not None
        if s_hat >= self.go_to - 1e-4:
            return "opened", f"opened to {s_hat:.3f} of {self.goal:.3f}"
        f = float(np.linalg.norm(self.force))  # low-passed: see LoopSettings.force_gain
        tau = float(np.linalg.norm(sensed.torque))
        if s_hat >= self.goal - 1e-4 and f > cfg.slow_frac * c.grip_force:
            return "opened", f"opened to {s_hat:.3f} of {self.goal:.3f}, against its end stop"
        if f > cfg.stop_frac * c.grip_force:
            return "force", (
                f"stopped at opening {s_hat:.3f}: {f:.1f} N through the grip, near its limit of "
                f"{c.grip_force:.0f} N"
            )
        if tau > cfg.stop_frac * c.grip_torque:
            return "torque", (
                f"stopped at opening {s_hat:.3f}: {tau:.2f} N·m about the grip, near its limit "
                f"of {c.grip_torque:.1f} N·m (the hand is being turned: the board does not "
                "turn as the model says)"
            )
        travel = float(np.linalg.norm(sensed.T_world_hand[:3, 3] - self.T_start[:3, 3]))
        if travel > 0.03 and self.est.residual_rms > cfg.residual_tol:
            return "model", (
                f"stopped at opening {s_hat:.3f}: the hand's path is "
                f"{self.est.residual_rms * 1e3:.1f} mm rms off any {self.art0.joint_type} "
                f"motion (the furniture does not move as a {self.model.kind})"
            )
        if s_hat > self.best_s + 1e-3:
            self.best_s, self.best_t = s_hat, self.t
        elif self.t - self.best_t > cfg.stall_time:
            return "stalled", (
                f"stopped at opening {s_hat:.3f}: the mechanism has not moved for "
                f"{cfg.stall_time:.1f} s while pulled with {f:.1f} N (jammed or at its stop)"
            )
        if self.t > cfg.max_time_factor * self._nominal_time() + 2.0:
            return "time", f"stopped at opening {s_hat:.3f}: out of time"
        return None

    def _nominal_time(self) -> float:
        lever = 1.0 if not self.revolute else max(self.est.radius() if self.est else 0.3, 0.05)
        return abs(self.goal) * lever / self.cfg.hand_speed

    def _nominal(self, s: float) -> Config:
        """The plan's configuration at opening ``s`` (interpolated)."""
        o = self.openings
        j = int(np.clip(np.searchsorted(o, s), 1, len(o) - 1))
        w = float(np.clip((s - o[j - 1]) / max(o[j] - o[j - 1], 1e-12), 0.0, 1.0))
        return (1.0 - w) * self.poses[j - 1] + w * self.poses[j]

    def _whole_body(self, q: Config, T: Pose, s_cmd: float) -> Config:
        """The next command: the base where the plan has it at the commanded opening (a
        feasible path of the base, with the plan's clearance), and the arm moved by steps of
        eq. (1) restricted to the arm until the hand is on ``T`` (world) -- from the last
        command, or, when that does not get there (the plan passes a wrist singularity or
        turns a joint fast), from the plan's own arm posture at that opening."""
        ref = self._nominal(s_cmd)
        cfg = self.cfg
        kw = {"steps": cfg.substeps, "max_joint_step": cfg.max_joint_step, "handling": self.hcfg}
        kw["posture"] = (ref[3:], cfg.posture_gain)
        q1, p1, r1 = arm_steps(self.robot, self.kin, np.concatenate([ref[:3], q[3:]]), T, **kw)
        e1 = p1 + 0.1 * r1  # m, plus 0.1 m per rad
        if e1 < 1e-3:
            return q1
        q2, p2, r2 = arm_steps(self.robot, self.kin, ref.copy(), T, **kw)
        return q2 if p2 + 0.1 * r2 < e1 else q1


def arm_steps(
    robot: MobileManipulator,
    kin: HandKinematics,
    q: Config,
    T: Pose,
    *,
    steps: int,
    max_joint_step: float,
    posture: tuple[FloatArray, float] | None = None,
    tol: tuple[float, float] = (1e-4, 1e-3),
    handling: HandlingConfig | None = None,
) -> tuple[Config, float, float]:
    """Steps of eq. (1) restricted to the arm (the base fixed) from ``q`` towards the hand
    pose ``T`` (world), each joint step at most ``max_joint_step`` (rad), the arm's null space
    (where it has one) pulled towards ``posture = (theta, gain)`` and away from the limits.
    Stops within ``tol`` (m, rad).  Returns ``q`` and its position (m) and rotation (rad)
    errors."""
    r, h = robot, handling or _HANDLING
    k = r.drive.nu
    q = np.asarray(q, dtype=np.float64).copy()
    ep = er = math.inf
    for it in range(steps + 1):
        R_, p_, J = kin.pose_jacobian(q)
        e = np.empty(6)
        e[:3] = T[:3, 3] - p_
        e[3:] = pin.log3(T[:3, :3] @ R_.T)
        ep, er = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
        if (ep < tol[0] and er < tol[1]) or it == steps:
            break
        z = limit_gradient(q[3:], r.lower, r.upper, h.limit_buffer, h.limit_gain)
        if posture is not None:
            z = z + posture[1] * (posture[0] - q[3:])
        u = whole_body_step(J[:, k:], e, z, q[3:], r.lower, r.upper, 0, h.damping, h.singular_eps)
        step = float(np.max(np.abs(u))) if u.size else 0.0
        if step > max_joint_step:
            u = u * (max_joint_step / step)
        q[3:] += u
        np.clip(q[3:], r.lower, r.upper, out=q[3:])
    return q, ep, er


_HANDLING = HandlingConfig()
