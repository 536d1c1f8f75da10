"""Opening in the simulated world, with the hand under impedance against the true mechanism.

In: a :class:`~imfurn.planning.Plan`, the IM-model it was planned from, the simulated
furniture (its **true** motion) and map, the robot and a seed.  Out: an :class:`OpeningRun` --
an :class:`OpeningReport` (the execution check's fields plus the forces, the stop and the
estimate's error) and the trace behind the execution figure.

Three modes, on the same contact model (:mod:`imfurn.sim.contact`) except the last:

- ``"closed"``: the :class:`~imfurn.control.OpeningController` refits the articulation to the
  sensed hand path each control step and follows the refit;
- ``"impedance"``: the plan's poses played open-loop, the hand under impedance;
- ``"position"``: the plan's poses played stiffly, the handle torn at 5 mm of play
  (:func:`imfurn.sim.execute.execute`, the check before closed-loop control).

The robot senses its hand from the joints (encoder noise as the teacher's) and the odometry;
the base truly goes where the commanded increments take it after wheel slip
(:class:`~imfurn.sim.teacher.OdometryModel`), so what the robot senses drifts as it drives.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pinocchio as pin
from pydantic import Field

from imfurn._types import Config, FloatArray, Vec3
from imfurn.control import LoopSettings, OpeningController, Sensed
from imfurn.errors import InputError
from imfurn.geometry import invert, planar_pose
from imfurn.models import IMModel
from imfurn.planning.maps import Map2D
from imfurn.planning.plan import Plan
from imfurn.plugin.registry import KindRegistry, default_registry
from imfurn.robot import MobileManipulator
from imfurn.robot.kinematics import HandKinematics
from imfurn.sim.contact import (
    ContactState,
    GripContact,
    Resistance,
    bar_axis_board,
    draw_resistance,
)
from imfurn.sim.execute import (
    ExecutionReport,
    RobotCollisionModel,
    _close_on_handle,
    _CollisionCheck,
    _Grasp,
    _streams,
    _tally_into,
    execute,
    opening_required,
)
from imfurn.sim.furniture import Furniture
from imfurn.sim.obstacles import ExecutionWorld
from imfurn.sim.resense import resense_grasp
from imfurn.sim.teacher.odometry import OdometryModel, WheelOdometry

__all__ = ["Mode", "OpeningReport", "OpeningRun", "OpeningTrace", "run_opening", "true_joint"]

Mode = Literal["closed", "impedance", "position"]

#: the joint encoders' noise (rad), as the teacher's
ENCODER_SIGMA = 0.001


class OpeningReport(ExecutionReport):
    """The execution check of one opening (metres, radians, newtons, N·m).

    Beside :class:`~imfurn.sim.execute.ExecutionReport`'s fields: the ``mode``; why the loop
    stopped (``stop``: ``opened``, ``force``, ``torque``, ``model``, ``stalled``, ``time``,
    ``torn``, ``grasp``, or None for the position mode) with ``stop_reason`` in words; the
    largest force and torque through the grip; the model's and the final online estimate's
    error against the true joint (``error_unit``: ``mm`` of a hinge line at the grasp's
    height, ``deg`` of a straight axis) and the mechanism's friction.
    """

    mode: str = "closed"
    stop: str | None = None
    stop_reason: str | None = None
    max_force: float = 0.0
    max_torque: float = 0.0
    grip_force: float = 0.0
    grip_torque: float = 0.0
    friction: float = 0.0
    steps: int = 0
    model_error: float | None = None
    estimate_error: float | None = None
    error_unit: str = ""
    step_time_ms: float | None = Field(None, description="controller time per control step")
    grasp_point: list[float] | None = Field(None, description="the hand at the grasp (world)")
    grasp_offset_planned: float = Field(
        0.0, description="the plan's grasp's distance from the handle (m), before re-sensing"
    )
    resensed: bool = Field(False, description="the board was relocated before the grasp")
    resense_reason: str | None = Field(None, description="why it was not, when it was tried")
    resense_shift: float = Field(0.0, description="how far the relocation moved the grasp (m)")
    joints: dict[str, list[list[float]]] = Field(
        default_factory=dict,
        description="'truth', 'model', 'estimate': [axis, origin] in the world frame",
    )


@dataclass
class OpeningTrace:
    """Per control step (true world): the true opening, the sensed one, the force through the
    grip (N) and the commanded hand's distance from the held point's true path (m)."""

    s_true: list[float] = field(default_factory=list)
    s_hat: list[float] = field(default_factory=list)
    force: list[float] = field(default_factory=list)
    torque: list[float] = field(default_factory=list)
    deviation: list[float] = field(default_factory=list)


@dataclass
class OpeningRun:
    """A report and its trace; ``q`` the configurations the robot truly took (world)."""

    report: OpeningReport
    trace: OpeningTrace
    q: FloatArray


def true_joint(furniture: Furniture) -> tuple[str, Vec3, Vec3]:
    """``(joint_type, axis, origin)`` of the furniture's true motion in the world, read off
    ``D(s)`` itself (no kind named): a rotation's axis and a point of it, or a translation's
    direction (origin: the board's centre)."""
    lo, hi = furniture.joint_range
    s = lo + 0.25 * (hi - lo)
    T0, T1 = furniture.board_pose_world(lo), furniture.board_pose_world(s)
    M = T1 @ invert(T0)
    w = pin.log3(M[:3, :3])
    ang = float(np.linalg.norm(w))
    if ang < 1e-6:
        t = M[:3, 3]
        return "prismatic", t / np.linalg.norm(t), T0[:3, 3]
    u = w / ang
    o, *_ = np.linalg.lstsq(np.eye(3) - M[:3, :3], M[:3, 3], rcond=None)
    return "revolute", u * math.copysign(1.0, s - lo), o


def joint_error(
    joint_type: str, axis: Vec3, origin: Vec3, truth: tuple[str, Vec3, Vec3], at: Vec3
) -> tuple[float, str]:
    """An articulation's error against the truth (world): a straight axis's angle (deg), or
    the distance (mm) of the hinge line from the true one at the height of ``at``."""
    t_type, t_axis, t_origin = truth
    a = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    if joint_type != t_type:
        return math.nan, "mm" if t_type == "revolute" else "deg"
    if joint_type == "prismatic":
        return math.degrees(math.acos(min(1.0, abs(float(a @ t_axis))))), "deg"

    def foot(o: Vec3, u: Vec3) -> Vec3:
        return o + ((at - o) @ u) * u

    return 1e3 * float(np.linalg.norm(foot(origin, a) - foot(t_origin, t_axis))), "mm"


class _World:
    """The true world of one opening: contact, the base's true pose, the robot's senses."""

    def __init__(
        self,
        robot: MobileManipulator,
        contact: GripContact,
        q_grasp: Config,
        rng: np.random.Generator,
    ) -> None:
        self.robot, self.contact, self.rng = robot, contact, rng
        self.kin = HandKinematics(robot)
        self.mobile = robot.drive.mobile
        self.odo = WheelOdometry(robot, q_grasp[:3], OdometryModel(), rng) if self.mobile else None
        self.q_prev = np.asarray(q_grasp, dtype=np.float64).copy()
        self.q_true = self.q_prev.copy()
        self.s = 0.0

    def move(self, q_cmd: Config) -> ContactState:
        """Drive the commanded ``q_cmd`` (believed frame); the contact where it settles."""
        if self.odo is not None:
            a, b = self.q_prev, q_cmd
            dphi = float(b[2] - a[2])
            mid = a[2] + 0.5 * dphi  # an arc's chord runs along its middle heading
            c, sn = math.cos(mid), math.sin(mid)
            dx, dy = b[0] - a[0], b[1] - a[1]
            self.odo.read(c * dx + sn * dy, -sn * dx + c * dy, dphi)
            self.q_true = np.concatenate([self.odo.pose, q_cmd[3:]])
        else:
            self.q_true = np.asarray(q_cmd, dtype=np.float64).copy()
        self.q_prev = np.asarray(q_cmd, dtype=np.float64).copy()
        state = self.contact.settle(self.robot.hand_pose(self.q_true), self.s)
        self.s = state.s
        return state

    def sense(self, q_cmd: Config, state: ContactState) -> Sensed:
        """What the robot senses (its believed frame): the hand from the encoders and the
        odometry, and the force (a wrist sensor's, or the impedance's estimate)."""
        r, comp = self.robot, self.robot.spec.compliance
        T_bt = planar_pose(*q_cmd[:3]) @ invert(planar_pose(*self.q_true[:3]))
        T_meas = T_bt @ state.T_world_hand
        _, _, J = self.kin.pose_jacobian(self.q_true)
        k = r.drive.nu
        d = J[:, k:] @ self.rng.normal(0.0, ENCODER_SIGMA, r.nu - k)
        T_meas[:3, 3] += d[:3]
        T_meas[:3, :3] = pin.exp3(d[3:]) @ T_meas[:3, :3]
        if comp.wrist_ft:
            f = T_bt[:3, :3] @ state.force + self.rng.normal(0.0, comp.ft_noise, 3)
            tau = T_bt[:3, :3] @ state.torque
        else:
            T_cmd = r.hand_pose(q_cmd)
            f = comp.stiffness * (T_cmd[:3, 3] - T_meas[:3, 3])
            tau = state.torque + comp.rot_stiffness * d[3:]
        return Sensed(T_meas, f, tau)


def run_opening(
    plan: Plan,
    model: IMModel,
    furniture: Furniture,
    robot: MobileManipulator,
    world_map: Map2D | None = None,
    *,
    mode: Mode = "closed",
    seed: int = 0,
    resistance: Resistance | None = None,
    settings: LoopSettings | None = None,
    registry: KindRegistry | None = None,
    collision_model: RobotCollisionModel | None = None,
    resense: bool | None = None,
) -> OpeningRun:
    """Open the furniture as ``plan`` says, in ``mode`` (see the module docstring).

    ``resense`` (default: in the closed loop only): before the grasp, the camera at the
    pre-grasp pose relocates the board (:mod:`imfurn.sim.resense`) and the grasp moves with it.

    ``resistance`` defaults to a friction drawn for the true joint's type from ``seed``.
    Success: the grasp closed on the handle, the grip never slipped, the opening reached
    :func:`~imfurn.sim.execute.opening_required` of the plan's target, no collision, the
    joints within their limits.
    """
    if mode not in ("closed", "impedance", "position"):
        raise InputError(f"unknown execution mode {mode!r}", field="mode")
    if robot.name != plan.robot:
        raise InputError(f"plan is for robot {plan.robot!r}, not {robot.name!r}", field="robot")
    rng = np.random.default_rng([seed, 15])
    truth = true_joint(furniture)
    if resistance is None:
        resistance = draw_resistance(truth[0], rng)
    if mode == "position" or not plan.poses:
        base = execute(plan, furniture, robot, world_map, collision_model=collision_model)
        rep = OpeningReport(
            **base.model_dump(),
            mode=mode,
            friction=resistance.friction,
            grasp_offset_planned=base.grasp_offset,
        )
        rep.stop = None if plan.poses else "plan"
        if plan.poses:
            q0 = plan.q_init if plan.q_init is not None else plan.poses[0]
            _model_error(rep, model, plan, truth, robot.hand_pose(q0)[:3, 3])
        return OpeningRun(rep, OpeningTrace(), np.asarray(plan.poses, dtype=np.float64))
    return _Opening(
        plan,
        model,
        furniture,
        robot,
        world_map,
        mode,
        rng,
        resistance,
        truth,
        settings or LoopSettings(),
        registry or default_registry(),
        collision_model,
        mode == "closed" if resense is None else resense,
    ).run()


def _model_error(
    rep: OpeningReport, model: IMModel, plan: Plan, truth: tuple[str, Vec3, Vec3], at: Vec3
) -> None:
    """The IM-model's joint against the truth, as the plan places it (world)."""
    art = model.articulation
    T_wf = np.asarray(plan.T_world_furniture, dtype=np.float64)
    axis_m = T_wf[:3, :3] @ art.axis
    origin_m = T_wf[:3, :3] @ art.origin + T_wf[:3, 3]
    rep.model_error, rep.error_unit = joint_error(art.joint_type, axis_m, origin_m, truth, at)
    rep.grasp_point = [float(v) for v in at]
    rep.joints["truth"] = [list(map(float, truth[1])), list(map(float, truth[2]))]
    rep.joints["model"] = [list(map(float, axis_m)), list(map(float, origin_m))]


class _Opening:
    """One opening in the simulated world (closed loop or open-loop under impedance)."""

    def __init__(
        self,
        plan: Plan,
        model: IMModel,
        furniture: Furniture,
        robot: MobileManipulator,
        world_map: Map2D | None,
        mode: Mode,
        rng: np.random.Generator,
        resistance: Resistance,
        truth: tuple[str, Vec3, Vec3],
        settings: LoopSettings,
        registry: KindRegistry,
        collision_model: RobotCollisionModel | None,
        resense: bool,
    ) -> None:
        self.plan, self.model, self.furniture, self.robot = plan, model, furniture, robot
        self.resense = resense
        self.T_wf = np.asarray(plan.T_world_furniture, dtype=np.float64)
        self.world_map, self.mode, self.rng = world_map, mode, rng
        self.resistance, self.truth, self.settings = resistance, truth, settings
        self.registry, self.collision_model = registry, collision_model
        self.trace = OpeningTrace()

    def run(self) -> OpeningRun:
        plan, robot, comp = self.plan, self.robot, self.robot.spec.compliance
        Q = np.asarray(plan.poses, dtype=np.float64)
        q_grasp = np.asarray(plan.q_init if plan.q_init is not None else Q[0], dtype=np.float64)
        rep = OpeningReport(
            success=False,
            target_opening=plan.target_opening,
            mode=self.mode,
            friction=self.resistance.friction,
            grip_force=comp.grip_force,
            grip_torque=comp.grip_torque,
        )
        _model_error(rep, self.model, plan, self.truth, robot.hand_pose(q_grasp)[:3, 3])
        rep.grasp_offset_planned = _close_on_handle(
            self.furniture, robot.hand_pose(q_grasp), None
        ).offset
        if self.resense:
            camera_rng = self.rng.spawn(1)[0]  # its own stream: the loop draws the same
            again = resense_grasp(plan, self.model, self.furniture, robot, q_grasp, camera_rng)
            rep.resensed, rep.resense_reason = again.ok, again.reason
            rep.resense_shift = again.shift
            self.T_wf, q_grasp = again.T_world_furniture, again.q_grasp
        grasp = _close_on_handle(self.furniture, robot.hand_pose(q_grasp), None)
        rep.grasp_offset = grasp.offset
        qs: list[Config] = [q_grasp]
        s_final = 0.0
        if grasp.failures():  # the fingers closed beside the handle: nothing to pull
            rep.stop, rep.stop_reason = "grasp", grasp.failures()[0] + "; not pulling"
        else:
            T_board_hand = invert(self.furniture.board_pose_world(0.0)) @ robot.hand_pose(q_grasp)
            contact = GripContact(
                self.furniture, T_board_hand, bar_axis_board(self.furniture), self.resistance, comp
            )
            world = _World(robot, contact, q_grasp, self.rng)
            if self.mode == "closed":
                self._closed(world, q_grasp, qs, rep)
            else:
                self._open(world, Q, qs, rep)
            s_final = world.s
        self._finish(rep, np.asarray(qs), s_final, grasp)
        return OpeningRun(rep, self.trace, np.asarray(qs))

    def _record(self, state: ContactState, s_hat: float) -> None:
        tr, k = self.trace, self.robot.spec.compliance.stiffness
        tr.s_true.append(state.s)
        tr.s_hat.append(s_hat)
        tr.force.append(float(np.linalg.norm(state.force)))
        tr.torque.append(state.grip_torque)
        tr.deviation.append(float(np.linalg.norm(state.force)) / k)

    def _torn(self, rep: OpeningReport, state: ContactState) -> bool:
        if state.held:
            return False
        rep.stop = "torn"
        rep.stop_reason = f"the handle slipped from the grip at opening {state.s:.3f}: {state.why}"
        rep.torn_at = len(self.trace.s_true) - 1
        return True

    def _closed(self, world: _World, q_grasp: Config, qs: list[Config], rep: OpeningReport) -> None:
        """The closed loop: sense, refit, step, until the controller stops."""
        plan, robot = self.plan, self.robot
        ctrl = OpeningController(
            robot,
            self.registry,
            self.model,
            self.T_wf,
            np.asarray(plan.poses, dtype=np.float64),
            np.asarray(plan.openings, dtype=np.float64),
            plan.target_opening,
            self.settings,
        )
        sensed = world.sense(q_grasp, world.contact.state(robot.hand_pose(q_grasp), 0.0))
        ctrl.start(q_grasp, sensed)
        spent, n = 0.0, 0
        while True:
            t0 = time.perf_counter()
            res = ctrl.step(sensed)
            spent, n = spent + time.perf_counter() - t0, n + 1
            if res.stop is not None:
                rep.stop, rep.stop_reason = res.stop, res.why
                break
            state = world.move(res.q)
            self._record(state, res.opening)
            qs.append(world.q_true.copy())
            if self._torn(rep, state):
                break
            sensed = world.sense(res.q, state)
        rep.step_time_ms = 1e3 * spent / max(n, 1)
        assert ctrl.est is not None
        # the estimate is in the frame the robot believes in at the end: back to the world
        T_tb = planar_pose(*world.q_true[:3]) @ invert(planar_pose(*ctrl.q[:3]))
        axis = T_tb[:3, :3] @ ctrl.est.axis
        origin = T_tb[:3, :3] @ ctrl.est.origin + T_tb[:3, 3]
        err, _ = joint_error(
            self.model.articulation.joint_type, axis, origin, self.truth, ctrl.T_start[:3, 3]
        )
        rep.estimate_error = err
        rep.joints["estimate"] = [
            list(map(float, axis)),
            list(map(float, origin)),
        ]

    def _open(self, world: _World, Q: FloatArray, qs: list[Config], rep: OpeningReport) -> None:
        """The plan's poses played open-loop under impedance, ~1 mm of hand motion a step."""
        robot = self.robot
        P = np.array([robot.hand_pose(q)[:3, 3] for q in Q])
        for j in range(1, len(Q)):
            n = max(1, math.ceil(float(np.linalg.norm(P[j] - P[j - 1])) / 0.001))
            for w in np.arange(1, n + 1) / n:
                q = (1.0 - w) * Q[j - 1] + w * Q[j]
                state = world.move(q)
                self._record(state, float("nan"))
                qs.append(world.q_true.copy())
                if self._torn(rep, state):
                    return
        rep.stop, rep.stop_reason = "played", "the plan's poses played to their end"

    def _finish(self, rep: OpeningReport, qs: FloatArray, s_final: float, grasp: _Grasp) -> None:
        """Opening, limits and collisions over what the robot truly did; success."""
        plan, tr = self.plan, self.trace
        reasons: list[str] = []
        if rep.stop in ("grasp", "torn") and rep.stop_reason:
            reasons.append(rep.stop_reason)
        rep.reached_opening = float(s_final)
        need = opening_required(plan.joint_type, plan.target_opening)
        rep.opening_ok = rep.reached_opening >= need - 1e-6 and plan.joint_type == self.truth[0]
        if plan.joint_type != self.truth[0]:  # the openings are not even in the same units
            reasons.append(
                f"the model's joint is {plan.joint_type}, the furniture's {self.truth[0]}"
            )
        elif not rep.opening_ok:
            why = f"the furniture reached {rep.reached_opening:.3f} of the required {need:.3f}"
            if rep.stop not in ("grasp", "torn", "opened", "played") and rep.stop_reason:
                why += f" ({rep.stop_reason})"
            reasons.append(why)
        rep.max_force = max(tr.force, default=0.0)
        rep.max_torque = max(tr.torque, default=0.0)
        rep.max_handle_deviation = max(tr.deviation, default=0.0)
        rep.steps = len(tr.s_true)
        every = max(1, math.ceil(len(qs) / 150))
        idx = np.unique(np.r_[np.arange(0, len(qs), every), len(qs) - 1])
        s_at = np.r_[0.0, tr.s_true][: len(qs)]
        rep.openings = [float(v) for v in s_at[idx]]
        rep.limits_held = all(self.robot.within_limits(q, 1e-6) for q in qs[idx]) and all(
            self.robot.within_limits(np.asarray(q), 1e-9) for q in plan.approach
        )
        if not rep.limits_held:
            reasons.append("an arm joint leaves its limits")
        col = self.collision_model or RobotCollisionModel(self.robot)
        world = ExecutionWorld(self.furniture, self.world_map)
        check = _CollisionCheck(world, self.robot, col, grasp.knob, 0.10, 0.0)
        reasons += _tally_into(rep, check.run(_streams(plan, qs[idx], rep.openings, True, True)))
        rep.reasons = reasons
        rep.n_poses = len(qs)
        rep.success = not reasons
