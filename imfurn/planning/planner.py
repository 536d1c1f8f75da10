"""Whole-body motion planning for handling furniture from its IM-model (paper section IV).

The planner moves the hand along the IM-model's grasp carried by the board motion of the
model's kind (the plugin's ``D(q)``), so the hand stays on the knob at every joint coordinate
``s`` of the furniture::

    T_world_hand(s) = T_world_furniture @ D(s) @ T_furniture_hand

and steps the robot's inputs by equation (1) of the paper with the primary task made explicit::

    u = J^+ dx + lambda (I - J^+ J) {m(x_G, x_h) + K r(x_G, map) + g + l(theta)}

``J = J_full(q) S(phi)`` is the whole-body Jacobian under the base constraint (eq. 2, world
axes; for a differential drive ``u = (v, omega, theta_dot)``), ``J^+`` its damped
least-squares inverse (damping grows only near singularities), ``dx`` the hand pose error
(position and rotation vector, world axes), ``m`` the platform term of the error-recovery
manipulability (eq. 3, 4 -- :mod:`imfurn.planning.manipulability`), ``r`` the repulsion of the
platform from obstacles in the map and from the front board at its current opening (eq. 5,
Fig. 8), ``g`` a pull of the platform towards its *carried* pose -- the initial handling
pose kept fixed relative to the hand as the hand follows the board, which holds the arm's
posture (and so ``C``) and keeps the base's clearance to the moving board -- and ``l`` a
joint-limit avoidance gradient.  Inputs are integrated with the exact
differential-drive arc (:meth:`~imfurn.robot.MobileManipulator.integrate`); joints are clamped
and joints pressed against a limit drop out of the step.  Each opening step runs sub-iterations
(the null-space terms in the first only) until the hand is within ``tol_pos`` of its target.
Steps go in order along the opening, so the moving board is a moving obstacle.

The null-space motion matches the platform part of ``m + K r`` as closely as the null space
allows (the arm compensates) rather than projecting it orthogonally, which would all but cancel
a platform-only vector (:meth:`Planner._solve`).  Before anything else the board's path is
checked against the map: an opening the board cannot make is a failed plan.

Around the opening: the **initial handling pose** is chosen by ``C`` over candidate base poses
on a ring around the grasp that reach it (IK) with clearance, with the whole opening in mind:
each candidate's carried motion is predicted (:meth:`Planner.carry_prediction`) and a base
the board or an obstacle would meet on the way, or a differential drive that would have to
slip sideways to keep up, is penalised; the eq. (1) loop is rolled out
from the best candidates in turn (``max_rollouts``) and, when all of them lose the clearance or
the handle, once more from the best few with the moving board repelling from farther and
further ahead (``fallback_*``).  The **approach** drives the base from the start state along a
collision-free path (straight, else Dijkstra on the map's grid) to a point behind the handling
pose, unfolds the arm there, drives straight in with the hand moving in along its approach
axis to a pre-grasp and moves the hand in to the grasp; **store** releases the handle, folds
the arm, drives to a base pose that reaches a place point inside the opening
(:meth:`TaskGeometry.place_targets`; the base pose from a whole-body solution or a ring around
the point), unfolds to a pre-place pose and goes in.  Headings stay continuous across the
streams (no 2 pi jumps).

Frames: ``world`` (planar, z up, floor z = 0), ``furniture`` (the IM-model's frame: origin at
the grasp with the furniture closed, x the board's outward normal, z up), ``base`` and
``hand`` as in :mod:`imfurn.robot`.
"""

from __future__ import annotations

import math
import time
import weakref
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
import pinocchio as pin
from pydantic import BaseModel, ConfigDict, Field

from imfurn.errors import ImfurnError, InputError, PlanningError
from imfurn.geometry import convex_signed_distance
from imfurn.models import IMModel
from imfurn.planning.collision import Box, RobotCollisionModel
from imfurn.planning.manipulability import CMode, ErrorModel, Manipulability
from imfurn.planning.maps import Map2D
from imfurn.planning.plan import Plan, Stage
from imfurn.plugin.registry import KindRegistry, default_registry
from imfurn.robot import MobileManipulator

__all__ = [
    "MAX_OPENING",
    "MAX_START_DISTANCE",
    "MAX_STEPS",
    "MAX_WORLD_COORD",
    "Planner",
    "PlannerConfig",
    "TaskGeometry",
    "check_start",
    "check_target_opening",
    "convex_signed_distance",
    "furniture_pose",
]

FloatArray = npt.NDArray[np.float64]
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_NU_BASE = {"diff_drive": 2, "omni": 3, "none": 0}

#: farthest the robot may start from the furniture frame's origin (m, horizontally): the
#: approach drives and checks the whole way, so its cost grows with the distance
MAX_START_DISTANCE = 100.0
#: largest absolute world coordinate (m) of the furniture and the start pose
MAX_WORLD_COORD = 1e6
#: largest opening the planner is asked for, by joint type (rad for revolute, m for prismatic)
MAX_OPENING = {"revolute": math.pi, "prismatic": 3.0}
#: most opening steps
MAX_STEPS = 10_000


# --------------------------------------------------------------------------------------------
# configuration
# --------------------------------------------------------------------------------------------


class PlannerConfig(BaseModel):
    """Parameters of :class:`Planner` (SI units; "per step" = per opening step).

    Baselines are configurations: ``null_space=False`` is the plain pseudo-inverse (hand
    tracking only); ``follow="taught"`` with ``initial="front"`` replays the instructed hand
    trajectory from a base pose straight in front of the grasp.
    """

    model_config = ConfigDict(extra="forbid")

    n_steps: int = Field(50, ge=1, le=MAX_STEPS, description="opening steps")
    c_mode: CMode = "fast"
    error: ErrorModel = Field(default_factory=ErrorModel)
    lam: float = Field(1.0, ge=0, description="lambda of eq. 1")
    K: float = Field(1.0, ge=0, description="balance of r against m (eq. 5)")
    w_m: tuple[float, float] = Field(
        (0.5, 0.5), description="w11, w12 of eq. 4, in trial-motion sizes per step"
    )
    w_r: tuple[float, float] = Field(
        (0.06, 0.2), description="w21 (m), w22 (rad) of eq. 5 at the required clearance"
    )
    m_rule: Literal["gradient", "best"] = "gradient"
    null_space: bool = True
    use_m: bool = True
    use_r: bool = True
    use_limits: bool = True
    follow: Literal["model", "taught"] = "model"
    initial: Literal["manipulability", "front"] = "manipulability"
    clearance_min: float = Field(0.03, ge=0, description="required platform clearance")
    influence: float = Field(0.15, gt=0, description="clearance where r starts to act")
    influence_board: float = Field(
        0.15, gt=0, description="... for the moving board (at least ``influence``)"
    )
    lookahead: int = Field(8, ge=0, description="board openings ahead seen by r (steps)")
    r_margin: float = Field(0.03, ge=0, description="r reaches w_r this far above clearance_min")
    r_max: float = Field(9.0, gt=0, description="cap on r's growth factor (Fig. 8)")
    tol_pos: float = Field(1e-3, gt=0, description="sub-iterations stop below this (m)")
    tol_rot: float = Field(2e-3, gt=0, description="... and this rotation error (rad)")
    track_tol: float = Field(2e-3, gt=0, description="a step fails above this error (m)")
    track_tol_rot: float = Field(math.radians(1.0), gt=0)
    max_subiter: int = Field(12, ge=1)
    damping: float = Field(0.02, ge=0, description="largest DLS damping (near singularity)")
    singular_eps: float = Field(0.04, gt=0, description="sigma_min below which damping acts")
    limit_buffer: float = Field(0.25, ge=0, description="joint-limit avoidance zone (rad)")
    limit_gain: float = Field(0.05, ge=0, description="avoidance step at a limit (rad/step)")
    carry_gain: float = Field(
        0.6,
        ge=0,
        description="pull of the base towards its pose carried along with the hand, per step",
    )
    carry_lateral_gain: float = Field(
        2.0, ge=0, description="turn (rad per m) towards a sideways lag from the carried pose"
    )
    posture_gain: float = Field(
        0.1, ge=0, description="pull of the arm back to the initial handling posture, per step"
    )
    max_step: tuple[float, float, float] = Field(
        (0.08, 0.15, 0.25), description="largest v (m), omega (rad), joint step per sub-iter"
    )
    board_thickness: float = Field(0.02, gt=0, description="assumed board thickness (m)")
    body_depth: float | None = Field(
        0.3, description="assumed furniture body behind the closed board (m); None: map only"
    )
    fallback_influence_board: float = Field(
        0.5, gt=0, description="influence_board of the cautious retry when all rollouts fail"
    )
    fallback_lookahead: int = Field(50, ge=0, description="lookahead of the cautious retry")
    fallback_rollouts: int = Field(8, ge=0, description="rollouts of the cautious retry")
    sweep_penalty: float = Field(
        0.0, ge=0, description="score added per metre a candidate stands inside the sweep"
    )
    carry_slip_weight: float = Field(
        0.15,
        ge=0,
        description="score added per metre the carried base would slip sideways (diff drive)",
    )
    carry_clear_weight: float = Field(
        5.0, ge=0, description="score added per metre the carried base lacks clearance"
    )
    carry_margin: float = Field(
        0.03, ge=0, description="clearance above clearance_min the carried base should keep"
    )
    candidate_radii: tuple[float, ...] = (0.45, 0.55, 0.65, 0.75, 0.85)
    candidate_bearings_deg: tuple[float, ...] = (-60, -45, -30, -15, 0, 15, 30, 45, 60)
    candidate_headings_deg: tuple[float, ...] = (-90, -60, -30, 0, 30, 60, 90)
    max_ik_candidates: int = Field(40, ge=1)
    max_rollouts: int = Field(20, ge=1, description="initial poses tried by full rollouts")
    pregrasp: float = Field(0.08, ge=0, description="pre-grasp standoff along the approach")
    arm_clearance_min: float = Field(
        0.08, ge=0, description="link origins keep this far from obstacles while unfolding"
    )
    link_z_min: float = Field(0.5, description="links below this height (m) are the base's")
    approach_backoff: float = Field(
        0.3, ge=0, description="the arm unfolds this far back along the heading (m)"
    )
    approach: bool = True
    store: bool = True
    place_depth: float = Field(0.06, ge=0, description="place point behind the board face")
    place_standoff: float = Field(0.12, ge=0, description="pre-place standoff along the hand")
    place_bearings_deg: tuple[float, ...] = (-30, -15, 0, 15, 30)
    store_max_candidates: int = Field(
        12, ge=1, description="place poses whose store streams are checked at most"
    )
    store_link_clearance: float = Field(
        0.01,
        ge=0,
        description="the store stream's links keep this far from the furniture the model knows",
    )
    path_resolution: float = Field(0.05, gt=0)
    ik_iters: int = Field(80, ge=1)


def furniture_pose(model: IMModel, pose: Any) -> FloatArray:
    """``T_world_furniture`` from a 4x4 matrix or ``(X, Y, YAW)``.

    With ``(X, Y, YAW)`` the frame stands at ``(X, Y)`` turned by ``YAW`` about z, at the
    model's grasp height ``T_teach_furniture[2, 3]`` (heights are absolute).  A matrix must be
    rigid with a vertical z axis.  Raises :class:`~imfurn.errors.InputError`.
    """
    arr = np.asarray(pose, dtype=np.float64)
    if arr.shape == (3,):
        if not np.all(np.isfinite(arr)):
            raise InputError("furniture pose (X, Y, YAW) must be finite", field="furniture_pose")
        x, y, yaw = arr
        if max(abs(x), abs(y)) > MAX_WORLD_COORD:
            raise InputError(
                f"furniture position must lie within {MAX_WORLD_COORD:g} m of the world origin, "
                f"got ({x:g}, {y:g})",
                field="furniture_pose",
            )
        c, s = math.cos(yaw), math.sin(yaw)
        T = np.eye(4)
        T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
        T[:3, 3] = (x, y, float(model.T_teach_furniture[2, 3]))
        return T
    if arr.shape != (4, 4) or not np.all(np.isfinite(arr)):
        raise InputError(
            f"furniture pose must be (X, Y, YAW) or a finite 4x4 matrix, got shape {arr.shape}",
            field="furniture_pose",
        )
    R = arr[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise InputError("furniture pose is not a rigid transform", field="furniture_pose")
    if R[2, 2] < 1.0 - 1e-6:
        raise InputError("the furniture frame's z axis must point up", field="furniture_pose")
    if float(np.max(np.abs(arr[:3, 3]))) > MAX_WORLD_COORD:
        raise InputError(
            f"furniture position must lie within {MAX_WORLD_COORD:g} m of the world origin",
            field="furniture_pose",
        )
    return arr.copy()


def check_target_opening(model: IMModel, target: float | None, *, field: str = "target") -> float:
    """The opening to plan for: ``target``, or the model's taught upper end when None.

    It must be finite, positive and at most :data:`MAX_OPENING` for the model's joint type
    (rad or m); :class:`~imfurn.errors.InputError` naming ``field`` otherwise."""
    art = model.articulation
    limit = MAX_OPENING.get(art.joint_type, MAX_OPENING["prismatic"])
    unit = "rad" if art.joint_type == "revolute" else "m"
    if target is None:
        value, what = art.q_range[1], "the model's taught opening (articulation.q_range)"
    else:
        value, what = target, "target opening"
    try:
        s = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be a number, got {value!r}", field=field) from None
    if not (math.isfinite(s) and 0.0 < s <= limit):
        raise InputError(
            f"{what} must be in (0, {limit:g}] {unit} for a {art.joint_type} joint, got {s:g}",
            field=field,
        )
    return s


def check_start(T_world_furniture: FloatArray, xy: Any, *, field: str = "q0") -> None:
    """Refuse a start position ``xy`` (world, m) farther than :data:`MAX_START_DISTANCE`
    from the furniture frame's origin or beyond :data:`MAX_WORLD_COORD`
    (:class:`~imfurn.errors.InputError` naming ``field``)."""
    p = np.asarray(xy, dtype=np.float64)[:2]
    if not np.all(np.isfinite(p)) or float(np.max(np.abs(p))) > MAX_WORLD_COORD:
        raise InputError(
            f"start position must be finite and within {MAX_WORLD_COORD:g} m of the world "
            f"origin, got {p.tolist()}",
            field=field,
        )
    d = float(np.hypot(*(p - np.asarray(T_world_furniture, dtype=np.float64)[:2, 3])))
    if d > MAX_START_DISTANCE:
        raise InputError(
            f"the start is {d:.4g} m from the furniture; at most {MAX_START_DISTANCE:g} m "
            "is planned (drive closer first)",
            field=field,
        )


# --------------------------------------------------------------------------------------------
# small geometry
# --------------------------------------------------------------------------------------------


def _planar(x: float, y: float, phi: float) -> FloatArray:
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s, 0.0, x], [s, c, 0.0, y], [0.0, 0.0, 1.0, 0.0], [0, 0, 0, 1.0]])


def _wrap(a: FloatArray | float) -> Any:
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


# --------------------------------------------------------------------------------------------
# fast kinematics for the inner loop
# --------------------------------------------------------------------------------------------


class _Kin:
    """Hand pose and whole-body Jacobian (world axes) from one pinocchio call.

    Same quantities as :meth:`MobileManipulator.hand_pose` and
    :meth:`MobileManipulator.whole_body_jacobian`, computed together for the planner's loop.
    """

    def __init__(self, robot: MobileManipulator) -> None:
        self.robot = robot
        self.model, self.data = robot.model, robot.data
        self.hid = robot.frame_id(robot.ee_frame)
        m = robot.model
        idx = np.array([m.joints[m.getJointId(n)].idx_q for n in robot.arm_joint_names])
        self.perm = None if np.array_equal(idx, np.arange(idx.size)) else idx
        self.inv = np.argsort(idx)
        self.k = _NU_BASE[robot.base]
        self.nu = robot.nu

    def pose_jac(self, q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(R_world_hand, p_world_hand, J)``, ``J`` (6, nu) as ``whole_body_jacobian``."""
        th = q[3:] if self.perm is None else q[3:][self.inv]
        J = pin.computeFrameJacobian(self.model, self.data, th, self.hid, _LWA)
        if self.perm is not None:
            J = J[:, self.perm]
        M = self.data.oMf[self.hid]
        c, s = math.cos(q[2]), math.sin(q[2])
        Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        pb = M.translation
        rxy = Rz @ pb
        R = Rz @ M.rotation
        p = rxy + (q[0], q[1], 0.0)
        k = self.k
        Jw = np.empty((6, self.nu))
        Jw[:3, k:] = Rz @ J[:3]
        Jw[3:, k:] = Rz @ J[3:]
        if k == 2:
            Jw[:, :2] = 0.0
            Jw[0, 0], Jw[1, 0] = c, s
            Jw[0, 1], Jw[1, 1], Jw[5, 1] = -rxy[1], rxy[0], 1.0
        elif k == 3:
            Jw[:, :3] = 0.0
            Jw[0, 0] = Jw[1, 1] = Jw[5, 2] = 1.0
            Jw[0, 2], Jw[1, 2] = -rxy[1], rxy[0]
        return R, p, Jw


# --------------------------------------------------------------------------------------------
# the task: what the model says about the furniture, in the world
# --------------------------------------------------------------------------------------------


@dataclass
class TaskGeometry:
    """The furniture in the world: hand targets, board footprints, obstacles, place point.

    ``T_world_furniture`` is the model's furniture frame in the world; ``corners_f`` the
    board's outer-face corners ``(4, 3)`` in the furniture frame (from the
    :class:`~imfurn.models.FrontBoardModel`, or assumed, see :meth:`board_corners`);
    ``D(s)`` comes from the kind's plugin through the registry.
    """

    model: IMModel
    T_world_furniture: FloatArray
    registry: KindRegistry
    thickness: float = 0.02
    corners_f: FloatArray = field(init=False)
    board_assumed: bool = field(init=False)

    def __post_init__(self) -> None:
        self.registry.owner(self.model.kind)  # UnknownKind when no plugin provides it
        self.corners_f, self.board_assumed = self.board_corners(self.model)
        self._D: dict[float, FloatArray] = {}

    @staticmethod
    def board_corners(model: IMModel) -> tuple[FloatArray, bool]:
        """Board corners ``(4, 3)`` in the furniture frame and whether they were assumed.

        Without a perceived board (``model.board.corners`` is None) the board is assumed:
        height 0.4 m centred on the grasp, its face 3 cm behind the grasp; width
        ``radius + 0.05`` from the hinge past the grasp (revolute) or 0.5 m centred on the
        grasp (prismatic).
        """
        if model.board.corners is not None:
            try:
                C = np.array(model.board.corners, dtype=np.float64)
            except (TypeError, ValueError):
                raise InputError(
                    "the board's corners must be 4 points (x, y, z)", field="board.corners"
                ) from None
            if C.shape != (4, 3) or not np.all(np.isfinite(C)):
                raise InputError(
                    f"the board's corners must be 4 finite points (x, y, z), got shape {C.shape}",
                    field="board.corners",
                )
            if float(np.hypot(*(C[1, :2] - C[0, :2]))) < 1e-3:
                raise InputError(
                    "the board's top edge (corners 0 to 1) must be at least 1 mm wide "
                    "horizontally",
                    field="board.corners",
                )
            return C, False
        art = model.articulation
        x, h2 = -0.03, 0.2
        if art.joint_type == "revolute" and art.radius is not None:
            o = np.asarray(art.origin, dtype=np.float64)
            u = -o[:2] / max(float(np.linalg.norm(o[:2])), 1e-9)  # hinge -> grasp (y-ish)
            ya = float(o[1])
            yb = ya + u[1] * (art.radius + 0.05)
            left, right = min(ya, yb), max(ya, yb)
        else:
            left, right = -0.25, 0.25
        C = np.array([[x, left, h2], [x, right, h2], [x, right, -h2], [x, left, -h2]])
        return C, True

    # -- motion --------------------------------------------------------------------------------

    def D(self, s: float) -> FloatArray:
        """Board displacement ``D(s)`` in the furniture frame (cached)."""
        key = float(s)
        D = self._D.get(key)
        if D is None:
            D = self._D[key] = self.registry.board_motion(self.model.articulation, key)
        return D

    def hand_targets(self, openings: Sequence[float]) -> FloatArray:
        """``T_world_hand(s)`` ``(N, 4, 4)``: the grasp carried along the board motion."""
        G = np.asarray(self.model.grasp.T_furniture_hand, dtype=np.float64)
        T = self.T_world_furniture
        return np.array([T @ self.D(s) @ G for s in openings])

    def board_quads(self, openings: Sequence[float]) -> FloatArray:
        """Footprints ``(N, 4, 2)`` of the board (world xy) at the given openings: the top
        edge of the outer face and its copy ``thickness`` behind it.

        A board that moves out along its own normal without turning (a drawer front) pulls
        the furniture's interior with it: its footprint then reaches back to the closed
        board's face, so the pulled-out body is an obstacle too.
        """
        out = np.empty((len(openings), 4, 2))
        a0, b0 = self.corners_f[0], self.corners_f[1]
        W = self.T_world_furniture
        a00 = (W[:3, :3] @ a0 + W[:3, 3])[:2]
        b00 = (W[:3, :3] @ b0 + W[:3, 3])[:2]
        for i, s in enumerate(openings):
            D = self.D(s)
            M = W @ D
            a = M[:3, :3] @ a0 + M[:3, 3]
            b = M[:3, :3] @ b0 + M[:3, 3]
            n = M[:2, 0] / max(float(np.linalg.norm(M[:2, 0])), 1e-12)
            t = self.thickness * n
            d = D[:3, 3]
            pulled = (
                abs(D[0, 1]) < 1e-6
                and abs(D[1, 0]) < 1e-6
                and d[0] > 1e-3
                and abs(d[1]) < 0.2 * d[0]
            )
            if pulled:
                out[i] = [a[:2], b[:2], b00 - t, a00 - t]
            else:
                out[i] = [a[:2], b[:2], b[:2] - t, a[:2] - t]
        return out

    def body_polygon(self, depth: float) -> FloatArray:
        """The furniture body assumed behind the closed board: the board's footprint at
        ``s = 0`` extended ``depth`` backwards (world xy)."""
        M = self.T_world_furniture
        a = (M[:3, :3] @ self.corners_f[0] + M[:3, 3])[:2]
        b = (M[:3, :3] @ self.corners_f[1] + M[:3, 3])[:2]
        n = M[:2, 0] / max(float(np.linalg.norm(M[:2, 0])), 1e-12)
        return np.array([a, b, b - depth * n, a - depth * n])

    def known_boxes(self, s: float, frame: float = 0.08, gap: float = 0.01) -> list[Box]:
        """What the model knows of the furniture, as boxes (world) with the board at opening
        ``s``: the board (``thickness`` behind its outer face); for a board pulled out along
        its own normal (a drawer) the body it pulled out of the carcass, from the closed
        face to the board: its side walls and floor (2 cm thick, inside the board's outline;
        the interior is where the object goes); and the carcass's front round the closed
        board's outline (a band ``frame`` wide beyond a ``gap``, 2 cm deep behind the
        board's thickness)."""
        C = self.corners_f
        u, v = C[1] - C[0], C[3] - C[0]
        w, h = float(np.linalg.norm(u)), float(np.linalg.norm(v))
        ex = np.array([1.0, 0.0, 0.0])
        ey = u - (u @ ex) * ex
        ey /= max(float(np.linalg.norm(ey)), 1e-12)
        ez = np.cross(ex, ey)
        R = np.column_stack((ex, ey, ez))
        c = C.mean(axis=0)
        t = self.thickness
        W = self.T_world_furniture
        D = self.D(s)

        def box(name: str, M: FloatArray, centre: FloatArray, half: tuple) -> Box:
            T = np.eye(4)
            T[:3, :3] = R
            T[:3, 3] = centre
            return (name, M @ T, np.asarray(half, dtype=np.float64))

        out = [box("board", W @ D, c - 0.5 * t * ex, (0.5 * t, 0.5 * w, 0.5 * h))]
        d = D[:3, 3]
        if abs(D[0, 1]) < 1e-6 and abs(D[1, 0]) < 1e-6 and d[0] > 1e-3 and abs(d[1]) < 0.2 * d[0]:
            depth = float(d[0]) - t
            if depth > 0:
                mid = c + 0.5 * depth * ex
                wall = 0.01  # half thickness of the drawer's walls
                for name, off, half in (
                    ("drawer_left", -(0.5 * w - wall) * ey, (0.5 * depth, wall, 0.5 * h)),
                    ("drawer_right", (0.5 * w - wall) * ey, (0.5 * depth, wall, 0.5 * h)),
                    ("drawer_floor", -(0.5 * h - wall) * ez, (0.5 * depth, 0.5 * w, wall)),
                ):
                    out.append(box(name, W, mid + off, half))
        back = c - (t + 0.01) * ex
        hw, hh = 0.5 * w + gap, 0.5 * h + gap
        for name, dy, dz, half in (
            ("carcass_top", 0.0, hh + 0.5 * frame, (0.01, hw + frame, 0.5 * frame)),
            ("carcass_bottom", 0.0, -hh - 0.5 * frame, (0.01, hw + frame, 0.5 * frame)),
            ("carcass_left", -hw - 0.5 * frame, 0.0, (0.01, 0.5 * frame, hh)),
            ("carcass_right", hw + 0.5 * frame, 0.0, (0.01, 0.5 * frame, hh)),
        ):
            out.append(box(name, W, back + dy * ey + dz * ez, half))
        return out

    def taught_targets(self, n: int) -> tuple[FloatArray, FloatArray]:
        """The instructed hand trajectory in the world, resampled by arc length to ``n``
        poses, and the opening nearest to each (for the board obstacle)."""
        P = np.asarray(self.model.trajectory.poses, dtype=np.float64)
        if P.shape[0] < 2:
            raise PlanningError("the model's instructed trajectory has fewer than 2 poses")
        W = self.T_world_furniture @ P
        pos = W[:, :3, 3]
        arc = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(pos, axis=0), axis=1))))
        want = np.linspace(0.0, arc[-1], n)
        k = np.clip(np.searchsorted(arc, want, side="right") - 1, 0, len(arc) - 2)
        f = np.clip((want - arc[k]) / np.maximum(arc[k + 1] - arc[k], 1e-12), 0.0, 1.0)
        out = np.empty((n, 4, 4))
        for i in range(n):
            R0, R1 = W[k[i], :3, :3], W[k[i] + 1, :3, :3]
            out[i] = np.eye(4)
            out[i][:3, :3] = R0 @ pin.exp3(f[i] * pin.log3(R0.T @ R1))
            out[i][:3, 3] = (1 - f[i]) * pos[k[i]] + f[i] * pos[k[i] + 1]
        # nearest opening on the model's path for each pose
        lo, hi = self.model.articulation.q_range
        grid = np.linspace(min(lo, 0.0), hi, 200)
        path = self.hand_targets(grid)[:, :3, 3]
        d = np.linalg.norm(out[:, None, :3, 3] - path[None], axis=2)
        return out, grid[np.argmin(d, axis=1)]

    def place_target(self, s_end: float, depth: float) -> tuple[FloatArray, FloatArray] | None:
        """The preferred place point inside the opening and the hand pose to put an object
        there (world), or None when the opening leaves no room; see :meth:`place_targets`."""
        out = self.place_targets(s_end, depth)
        return out[0] if out else None

    def place_targets(self, s_end: float, depth: float) -> list[tuple[FloatArray, FloatArray]]:
        """Place points inside the opening and hand poses to put an object there (world),
        best first; empty when the opening leaves no room.

        The board's motion decides, without naming a kind: a board that slid out along its
        own normal (a drawer) carries the interior with it -- the point lies between the closed
        face and the pulled board (40 or 60 % of the way), at the board's top edge or up to
        8 cm above, the hand pointing down or tilted up to 60 degrees towards the furniture, or
        level into it over the board (a low drawer: an arm from above would cross the board);
        otherwise (doors) the point is ``depth`` behind the part of the closed board's
        outline the open board no longer covers, centred across it, 12 cm above its lower
        edge (the cavity's floor) or above its middle (a shelf), the hand pointing in (level,
        or tilted 20 degrees down / up).
        """
        C = self.corners_f
        c = C.mean(axis=0)
        D = self.D(s_end)
        R, t = D[:3, :3], D[:3, 3]
        c_new = R @ c + t
        delta = c_new - c
        angle = float(np.linalg.norm(pin.log3(R)))
        T = self.T_world_furniture
        poses: list[tuple[FloatArray, FloatArray]] = []
        y_f = np.array([0.0, 1.0, 0.0])
        if angle < math.radians(10) and delta[0] > 0.7 * np.linalg.norm(delta) and delta[0] > 0.08:
            top = float(C[:, 2].max())
            for lift in (0.04, 0.08, 0.0):
                for frac in (0.6, 0.4):
                    for tilt in (45.0, 30.0, 60.0, 0.0, 90.0):
                        a = math.radians(tilt)
                        p_f = np.array(
                            [c[0] + frac * (delta[0] - self.thickness), c[1], top + lift]
                        )
                        z_h = np.array([-math.sin(a), 0.0, -math.cos(a)])
                        poses.append(self._hand_frame(T, p_f, z_h, y_f))
        else:
            ys = np.linspace(C[:, 1].min(), C[:, 1].max(), 11)
            zs = np.linspace(C[:, 2].min(), C[:, 2].max(), 11)
            Y, Z = np.meshgrid(ys, zs)
            pts = np.stack([np.full(Y.size, c[0]), Y.ravel(), Z.ravel()], axis=1)
            moved = C @ R.T + t  # open board corners (furniture frame)
            quad = moved[:, 1:]
            covered = np.zeros(len(pts), dtype=bool)
            area = 0.5 * abs(
                float(
                    np.dot(quad[:, 0], np.roll(quad[:, 1], -1))
                    - np.dot(quad[:, 1], np.roll(quad[:, 0], -1))
                )
            )
            if area > 1e-6:
                sd, _ = convex_signed_distance(pts[:, 1:], np.broadcast_to(quad, (len(pts), 4, 2)))
                covered = sd < 0.03
            free = pts[~covered]
            if len(free) < 6:
                return []
            centre = free.mean(axis=0)
            z_lo = float(free[:, 2].min())
            # the object rests on the cavity's floor (just above the opening's lower edge) or
            # on a shelf at mid-height; the interior is not modelled, so these are guesses
            for z in (z_lo + 0.12, float(centre[2]) + 0.12, z_lo + 0.2):
                p_f = np.array([c[0] - depth, centre[1], z])
                for tilt in (0.0, 20.0, -20.0):
                    a = math.radians(tilt)
                    z_h = np.array([-math.cos(a), 0.0, -math.sin(a)])
                    poses.append(self._hand_frame(T, p_f, z_h, y_f))  # fingers side by side
        return poses

    @staticmethod
    def _hand_frame(
        T_world_furniture: FloatArray, p_f: FloatArray, z_h: FloatArray, ref: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """World place point and ``T_world_hand`` for a hand at ``p_f`` (furniture frame)
        approaching along ``z_h``, fingers closing along ``ref`` made orthogonal to it."""
        x_h = ref - (ref @ z_h) * z_h
        x_h /= np.linalg.norm(x_h)
        Hf = np.eye(4)
        Hf[:3, :3] = np.column_stack([x_h, np.cross(z_h, x_h), z_h])
        Hf[:3, 3] = p_f
        Tw = T_world_furniture @ Hf
        return Tw[:3, 3].copy(), Tw


# --------------------------------------------------------------------------------------------
# one run of the eq. (1) loop
# --------------------------------------------------------------------------------------------


@dataclass
class _Run:
    ok: bool
    reason: str | None
    poses: FloatArray
    openings: FloatArray
    err_p: FloatArray
    err_r: FloatArray
    clearance: FloatArray
    C: FloatArray
    margin: FloatArray
    iters: FloatArray
    best: FloatArray
    time: float
    steps_done: int


class _Footprints:
    """Convex footprints ``(L, 4, 2)`` (world xy) with their edges precomputed for the
    loop's point queries (:meth:`nearest`; the same distance as
    :func:`convex_signed_distance`)."""

    def __init__(self, quads: FloatArray) -> None:
        self.A = np.asarray(quads, dtype=np.float64)
        self.AB = np.roll(self.A, -1, axis=1) - self.A
        self.iab2 = 1.0 / np.maximum(np.einsum("lki,lki->lk", self.AB, self.AB), 1e-18)

    def slice(self, lo: int, hi: int) -> _Footprints:
        """The footprints ``lo:hi`` (views, no copy)."""
        out = _Footprints.__new__(_Footprints)
        out.A, out.AB, out.iab2 = self.A[lo:hi], self.AB[lo:hi], self.iab2[lo:hi]
        return out

    def nearest(self, p: FloatArray) -> tuple[float, FloatArray]:
        """Signed distance (negative inside) of the point ``p`` (2,) to the nearest
        footprint and its gradient (2,)."""
        A, AB = self.A, self.AB
        AP = p - A
        t = (AP[..., 0] * AB[..., 0] + AP[..., 1] * AB[..., 1]) * self.iab2
        t = np.minimum(np.maximum(t, 0.0), 1.0)  # np.clip costs more on small arrays
        E = AP - t[..., None] * AB
        d2 = E[..., 0] ** 2 + E[..., 1] ** 2
        cross = AB[..., 0] * AP[..., 1] - AB[..., 1] * AP[..., 0]
        inside = np.all(cross > 0, axis=1) | np.all(cross < 0, axis=1)
        k = np.argmin(d2, axis=1)
        rows = np.arange(len(k))
        d = np.sqrt(d2[rows, k])
        sd = np.where(inside, -d, d)
        i = int(np.argmin(sd))
        e = E[i, k[i]]
        g = e / max(float(d[i]), 1e-12)
        return float(sd[i]), (-g if inside[i] else g)


@dataclass
class _Candidate:
    q: FloatArray
    C: float
    clearance: float
    score: float
    tag: tuple[float, float, float] = (0.0, 0.0, 0.0)


# --------------------------------------------------------------------------------------------
# the planner
# --------------------------------------------------------------------------------------------


class Planner:
    """Plans the whole-body motion that opens a piece of furniture from its IM-model.

    ``robot`` is a :class:`~imfurn.robot.MobileManipulator` (diff drive, omni, or ``"none"``:
    then the base stays where it starts and only the arm moves); ``world_map`` the obstacles
    (world frame; the moving board is added from the model); ``registry`` the kind registry
    (default: the process-wide one).  The planner owns the robot's pinocchio data while it
    runs: not thread-safe.
    """

    def __init__(
        self,
        robot: MobileManipulator,
        world_map: Map2D | None = None,
        config: PlannerConfig | None = None,
        registry: KindRegistry | None = None,
    ) -> None:
        if not isinstance(robot, MobileManipulator):
            raise InputError(
                f"robot must be a MobileManipulator, got {type(robot).__name__}", field="robot"
            )
        self.robot = robot
        self.map = world_map if world_map is not None else Map2D()
        self.config = config if config is not None else PlannerConfig()
        self.registry = registry if registry is not None else default_registry()
        self.kin = _Kin(robot)
        self.manip = Manipulability(robot, self.config.error, mode=self.config.c_mode)
        self._fast_manip = (
            self.manip
            if self.config.c_mode == "fast"
            else Manipulability(robot, self.config.error, mode="fast")
        )
        self._shoulder, self._reach = _arm_reach(robot)

    # -- public ------------------------------------------------------------------------------

    def task(self, model: IMModel, pose: Any) -> TaskGeometry:
        """The :class:`TaskGeometry` of ``model`` at ``pose`` (4x4 or ``(X, Y, YAW)``).

        Raises :class:`~imfurn.errors.UnknownKind` when no plugin provides the model's kind.
        """
        if not isinstance(model, IMModel):
            raise InputError(f"expected an IMModel, got {type(model).__name__}", field="model")
        return TaskGeometry(
            model, furniture_pose(model, pose), self.registry, self.config.board_thickness
        )

    def plan(
        self,
        model: IMModel,
        furniture: Any,
        q0: Any,
        target: float | None = None,
        *,
        q_init: Any = None,
    ) -> Plan:
        """Plan approach, opening and store for ``model`` placed at ``furniture``.

        ``furniture`` is ``T_world_furniture`` (4x4) or ``(X, Y, YAW)`` (see
        :func:`furniture_pose`); ``q0`` the robot's start state, at most
        :data:`MAX_START_DISTANCE` from the furniture (:func:`check_start`); ``target`` the
        opening to reach (default: the taught range's upper end), clipped to neither end and
        within :data:`MAX_OPENING` (:func:`check_target_opening`).  ``q_init`` forces the
        initial handling pose (its hand must be at the grasp).

        Returns a :class:`Plan`; a plan that cannot be made is a failed Plan with a reason.
        Bad inputs raise :class:`~imfurn.errors.InputError`, an unknown kind
        :class:`~imfurn.errors.UnknownKind`.
        """
        try:
            return self._plan(model, furniture, q0, target, q_init)
        except ImfurnError:
            raise
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            # a numerical failure deep in the loop must not escape as a crash: report it
            r = self.robot
            return Plan(
                success=False,
                stage="opening",
                reason=f"internal planner error ({type(exc).__name__}: {exc})",
                robot=r.name,
                base=r.base,
                kind=model.kind,
                T_world_furniture=np.eye(4).tolist(),
                target_opening=float(target or model.articulation.q_range[1]),
                q_start=np.asarray(q0, dtype=np.float64).ravel().tolist(),
            )

    def _plan(
        self,
        model: IMModel,
        furniture: Any,
        q0: Any,
        target: float | None,
        q_init: Any,
    ) -> Plan:
        t_start = time.perf_counter()
        cfg = self.config
        task = self.task(model, furniture)
        r = self.robot
        q0 = _as_q(q0, r.nq, "q0")
        check_start(task.T_world_furniture, q0[:2], field="q0")
        if q_init is not None:
            q_init = _as_q(q_init, r.nq, "q_init")
            check_start(task.T_world_furniture, q_init[:2], field="q_init")
        art = model.articulation
        s_target = check_target_opening(model, target, field="target")
        obstacles = self._obstacles(task)
        plan = Plan(
            success=False,
            robot=r.name,
            base=r.base,
            kind=model.kind,
            joint_type=art.joint_type,
            c_mode=cfg.c_mode,
            T_world_furniture=task.T_world_furniture.tolist(),
            target_opening=s_target,
            q_start=q0.tolist(),
            config=cfg.model_dump(mode="json"),
        )
        timings: dict[str, float] = {}

        def finish(stage: Stage, reason: str | None) -> Plan:
            plan.stage = stage
            plan.reason = reason
            plan.success = reason is None
            timings["total"] = time.perf_counter() - t_start
            plan.timings = timings
            return plan

        # start state
        c0 = float(obstacles.signed_distance(q0[:2])) - r.footprint_radius
        if r.base != "none" and c0 < 0.0:
            return finish(
                "input",
                f"the start pose is in collision (platform overlaps an "
                f"obstacle by {-c0 * 100:.1f} cm)",
            )

        # hand targets along the opening
        if cfg.follow == "taught":
            targets, openings = task.taught_targets(cfg.n_steps + 1)
        else:
            openings = np.linspace(0.0, s_target, cfg.n_steps + 1)
            targets = task.hand_targets(openings)
        quads = task.board_quads(openings)
        blocked = self._board_blocked(task, openings)
        if blocked is not None:
            return finish("opening", blocked)

        # initial handling pose
        t = time.perf_counter()
        if q_init is not None:
            cands = [_Candidate(np.asarray(q_init, dtype=np.float64), math.nan, math.nan, 0.0)]
        else:
            cands = self.initial_candidates(
                task, q0, targets[0], obstacles, quads[0], quads, targets
            )
        timings["initial_pose"] = time.perf_counter() - t
        if not cands:
            if r.base == "none":
                why = (
                    "the robot has no mobile base and its arm cannot reach the grasp from "
                    "where it stands"
                )
            else:
                why = (
                    "no collision-free base pose reaches the grasp: the furniture pose is "
                    "unreachable for this robot (grasp height "
                    f"{targets[0][2, 3]:.2f} m)"
                )
            return finish("initial_pose", why)

        # opening: roll out from the best candidates
        best_run: _Run | None = None
        chosen: _Candidate | None = None
        tried = 0
        for cand in cands[: cfg.max_rollouts]:
            tried += 1
            run = self.track(cand.q, targets, openings, obstacles, quads)
            if (
                best_run is None
                or run.steps_done > best_run.steps_done
                or (run.ok and not best_run.ok)
            ):
                best_run, chosen = run, cand
            if run.ok:
                best_run, chosen = run, cand
                break
        if best_run is not None and not best_run.ok and cfg.null_space and cfg.use_r:
            # every rollout lost the clearance or the handle: once more from the best few
            # candidates with the moving board repelling from farther and further ahead
            # (costs C, so only when the default balance fails)
            cautious = cfg.model_copy(
                update={
                    "influence_board": max(cfg.influence_board, cfg.fallback_influence_board),
                    "lookahead": max(cfg.lookahead, cfg.fallback_lookahead),
                }
            )
            saved, self.config = self.config, cautious
            try:
                for cand in cands[: cfg.fallback_rollouts]:
                    tried += 1
                    run = self.track(cand.q, targets, openings, obstacles, quads)
                    if run.ok:
                        best_run, chosen = run, cand
                        break
            finally:
                self.config = saved
        assert best_run is not None and chosen is not None
        plan.candidates_tried = tried
        timings["opening"] = best_run.time
        timings["opening_per_step"] = best_run.time / max(1, cfg.n_steps)
        self._record(plan, best_run, chosen)
        if not best_run.ok:
            return finish("opening", best_run.reason)

        # approach from the start state
        if cfg.approach:
            t = time.perf_counter()
            stream, clear, why = self.approach(q0, chosen.q, targets[0], obstacles, quads[0])
            timings["approach"] = time.perf_counter() - t
            plan.approach = [list(map(float, q)) for q in stream]
            plan.approach_clearance = clear
            turns = float(stream[-1][2] - chosen.q[2]) if why is None else 0.0
            if abs(turns) > 1e-9:  # the same heading up to whole turns: keep phi continuous
                best_run.poses[:, 2] += turns
                chosen.q = chosen.q.copy()
                chosen.q[2] += turns
                self._record(plan, best_run, chosen)
            if why is not None:
                return finish("approach", why)

        # store an object inside the opening
        if cfg.store:
            t = time.perf_counter()
            why = self._store(plan, task, best_run.poses[-1], openings[-1], obstacles, quads[-1])
            timings["store"] = time.perf_counter() - t
            if why is not None:
                return finish("store", why)
        return finish("done", None)

    # -- obstacles ---------------------------------------------------------------------------

    def _obstacles(self, task: TaskGeometry) -> Map2D:
        """The map plus the assumed furniture body (static obstacles)."""
        if self.config.body_depth is None:
            return self.map
        return self.map.with_polygons(
            [task.body_polygon(self.config.body_depth)], names=["furniture_body"]
        )

    def arm_clearance(self, Q: FloatArray, obstacles: Map2D, quad: FloatArray) -> float:
        """Smallest horizontal distance (m) of the robot's link origins above the floor
        (``link_z_min``) to the obstacles and the board footprint ``quad`` over the poses
        ``Q`` (N, nq) -- a coarse check of the arm sweeping into furniture (the base is
        checked by its footprint disc; the execution check uses the links' real shapes)."""
        r = self.robot
        best = math.inf
        for q in Q:
            P = np.array([T[:3, 3] for T in r.link_poses(q).values()])
            P = P[P[:, 2] > self.config.link_z_min][:, :2]
            if not len(P):
                continue
            d = np.minimum(
                obstacles.signed_distance(P),
                convex_signed_distance(P, np.broadcast_to(quad, (len(P), 4, 2)))[0],
            )
            best = min(best, float(d.min()))
        return best

    def _board_blocked(self, task: TaskGeometry, openings: FloatArray) -> str | None:
        """Why the board cannot move through the map's obstacles (None when it can): its
        outer edge (corners and midpoint, world xy) must not enter an obstacle it was not in
        when closed (the carcass around a closed board is fine)."""
        if self.map.empty:
            return None
        W = task.T_world_furniture
        a, b = task.corners_f[0], task.corners_f[1]
        edge = np.array([a, 0.5 * (a + b), b])
        sd0 = None
        for s in openings:
            M = W @ task.D(float(s))
            pts = (edge @ M[:3, :3].T + M[:3, 3])[:, :2]
            sd = self.map.signed_distance(pts)
            if sd0 is None:
                sd0 = sd
                continue
            bad = (sd < -0.01) & (sd0 >= -0.01)
            if bad.any():
                return (
                    f"the board would run into an obstacle of the map at opening {s:.3f} "
                    f"(by {-float(sd[bad].min()) * 100:.1f} cm): the target opening is blocked"
                )
        return None

    def clearance(self, obstacles: Map2D, q: FloatArray, quads: FloatArray) -> FloatArray:
        """Platform clearance (m) of poses ``q`` ``(N, nq)`` to ``obstacles`` and, per pose,
        the board footprint ``quads`` ``(N, 4, 2)`` (world)."""
        P = np.atleast_2d(q)[:, :2]
        sd = obstacles.signed_distance(P)
        sb, _ = convex_signed_distance(P, quads)
        return np.minimum(sd, sb) - self.robot.footprint_radius

    # -- initial handling pose ---------------------------------------------------------------

    def initial_candidates(
        self,
        task: TaskGeometry,
        q0: FloatArray,
        T_grasp: FloatArray,
        obstacles: Map2D,
        quad0: FloatArray,
        sweep: FloatArray | None = None,
        path: FloatArray | None = None,
    ) -> list[_Candidate]:
        """Base poses that reach ``T_grasp`` (world) collision-free, best ``C`` first.

        ``sweep`` (L, 4, 2): the board's footprints over the whole opening; candidates that
        stand clear of all of them come first (the moving board will not push them).
        ``path`` (L, 4, 4): the hand targets over the opening (world, ``path[0]`` at the
        grasp); with it each candidate is scored by where the base would go if it kept its
        pose relative to the hand (:meth:`carry_prediction`): a base the carried motion drives
        into an obstacle or the moving board, or that would have to slip sideways (diff
        drive), is penalised (``carry_*``).

        Candidates stand on a ring around the grasp (``candidate_radii`` x
        ``candidate_bearings_deg`` from the board normal) facing the grasp give or take
        ``candidate_headings_deg``; those with clearance (board closed) and in reach get an
        arm IK from a whole-body seed; the converged are sorted by ``C`` (configured mode),
        with a penalty for small clearance.  ``initial="front"`` keeps the one straight in
        front.  A fixed-base robot has one candidate: where it stands.
        """
        cfg, r = self.config, self.robot
        n_b = task.T_world_furniture[:2, 0]
        n_b = n_b / np.linalg.norm(n_b)
        g = T_grasp[:2, 3]
        if r.base == "none":
            qs = [q0.copy()]
            tags = [(0.0, 0.0, 0.0)]
            penalties = [0.0]
        else:
            rad = np.asarray(cfg.candidate_radii)
            bea = np.radians(cfg.candidate_bearings_deg)
            hed = np.radians(cfg.candidate_headings_deg)
            R_, B_, H_ = np.meshgrid(rad, bea, hed, indexing="ij")
            R_, B_, H_ = R_.ravel(), B_.ravel(), H_.ravel()
            ang = math.atan2(n_b[1], n_b[0]) + B_
            P = g + R_[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
            face = ang + np.pi + H_
            clear = (
                np.minimum(
                    obstacles.signed_distance(P),
                    convex_signed_distance(P, np.broadcast_to(quad0, (len(P), 4, 2)))[0],
                )
                - r.footprint_radius
            )
            # in reach: shoulder (on the candidate base) to grasp
            sh = self._shoulder
            cs, sn = np.cos(face), np.sin(face)
            shx = P[:, 0] + cs * sh[0] - sn * sh[1]
            shy = P[:, 1] + sn * sh[0] + cs * sh[1]
            dist = np.sqrt(
                (shx - T_grasp[0, 3]) ** 2
                + (shy - T_grasp[1, 3]) ** 2
                + (sh[2] - T_grasp[2, 3]) ** 2
            )
            keep = (clear >= cfg.clearance_min + 0.01) & (dist <= 0.97 * self._reach)
            if cfg.initial == "front":
                keep &= np.abs(B_) < 1e-9  # straight in front of the grasp, as a person stands
            idx = np.flatnonzero(keep)
            carry = np.zeros(len(P))
            if path is not None and sweep is not None and cfg.initial != "front" and idx.size:
                c_clear, c_slip = self.carry_prediction(
                    np.column_stack((P[idx], face[idx])), path, obstacles, sweep
                )
                carry[idx] = self._carry_penalty(c_clear, c_slip)
            # prefer a comfortable reach, small bearings / heading offsets and a base the
            # carried motion keeps clear for the IK budget
            pref = (
                np.abs(dist[idx] / self._reach - 0.6)
                + 0.1 * np.abs(B_[idx])
                + 0.1 * np.abs(H_[idx])
                + 4.0 * carry[idx]
            )
            idx = idx[np.argsort(pref)][: cfg.max_ik_candidates]
            qs = [r.configuration(P[i, 0], P[i, 1], face[i], r.neutral_arm()) for i in idx]
            tags = [(float(R_[i]), float(B_[i]), float(H_[i])) for i in idx]
            penalties = [float(carry[i]) for i in idx]
        if not qs:
            return []
        seeds = self._arm_seeds(T_grasp, qs[0])
        out: list[_Candidate] = []
        for q, tag, pen in zip(qs, tags, penalties, strict=True):
            sol = self._arm_ik(T_grasp, q, seeds)
            if sol is None:
                continue
            seeds = [sol[3:], *seeds[:2]]
            c = float(self.clearance(obstacles, sol[None], quad0[None])[0])
            if r.base != "none" and c < cfg.clearance_min:
                continue
            if not self._pregrasp_reachable(T_grasp, sol):
                pen += 1.0  # the approach could not come in along the hand's axis: last
            out.append(_Candidate(sol, math.nan, c, pen, tag))
        if not out:
            return []
        Cs = self.manip.costs(np.array([c.q[3:] for c in out]))
        swept_clear = np.full(len(out), np.inf)
        if sweep is not None and r.base != "none":
            for n_c, cand in enumerate(out):
                d, _ = convex_signed_distance(np.broadcast_to(cand.q[:2], (len(sweep), 2)), sweep)
                swept_clear[n_c] = float(d.min()) - r.footprint_radius
        for cand, Cv, sc in zip(out, Cs, swept_clear, strict=True):
            cand.C = float(Cv)
            cand.score += float(Cv) + 2.0 * max(0.0, 0.15 - cand.clearance)
            if sc < cfg.clearance_min:
                cand.score += cfg.sweep_penalty * (cfg.clearance_min - sc)
        if cfg.initial == "front":
            out.sort(key=lambda c: (abs(c.tag[2]), abs(c.tag[0] - 0.6)))
        else:
            out.sort(key=lambda c: c.score)
        return out

    def carry_prediction(
        self,
        bases: FloatArray,
        path: FloatArray,
        obstacles: Map2D,
        sweep: FloatArray,
    ) -> tuple[FloatArray, FloatArray]:
        """Where base poses ``bases`` ``(M, 3)`` (world x, y, heading) would go if each kept
        its pose relative to the hand while the hand follows ``path`` ``(L, 4, 4)`` (world,
        ``path[0]`` the grasp) -- the motion that holds the arm's posture, and so ``C``,
        unchanged.  Returns per base the smallest platform clearance ``(M,)`` (m) to
        ``obstacles`` and the board at each opening (footprints ``sweep`` ``(L, 4, 2)``) and,
        for a differential drive, the sideways slip ``(M,)`` (m) it cannot drive (summed
        lateral displacement in the base frame; zero for omni and fixed bases)."""
        B = np.asarray(bases, dtype=np.float64)
        M, L = len(B), len(path)
        T0 = path[0]
        Ri = T0[:3, :3].T
        # base in the grasp frame: T0^-1 B (planar B)
        c, s = np.cos(B[:, 2]), np.sin(B[:, 2])
        rel_p = (np.column_stack((B[:, :2], np.zeros(M))) - T0[:3, 3]) @ Ri.T  # (M, 3)
        rel_x = np.column_stack((c, s, np.zeros(M))) @ Ri.T  # base x axis, grasp frame
        P = np.einsum("lij,mj->mli", path[:, :3, :3], rel_p) + path[None, :, :3, 3]
        X = np.einsum("lij,mj->mli", path[:, :3, :3], rel_x)
        phi = np.arctan2(X[..., 1], X[..., 0])  # (M, L)
        pts = P[..., :2].reshape(-1, 2)
        sd_map = obstacles.signed_distance(pts).reshape(M, L)
        sd_b, _ = convex_signed_distance(
            pts, np.broadcast_to(sweep[None], (M, L, 4, 2)).reshape(-1, 4, 2)
        )
        clear = np.minimum(sd_map, sd_b.reshape(M, L)).min(axis=1) - self.robot.footprint_radius
        slip = np.zeros(M)
        if self.robot.base == "diff_drive" and L > 1:
            d = np.diff(P[..., :2], axis=1)  # (M, L-1, 2)
            h = phi[:, :-1]
            slip = np.abs(-np.sin(h) * d[..., 0] + np.cos(h) * d[..., 1]).sum(axis=1)
        return clear, slip

    def _carry_penalty(self, clear: FloatArray, slip: FloatArray) -> FloatArray:
        """Score added for the carried motion's clearance shortfall and sideways slip."""
        cfg = self.config
        short = np.maximum(0.0, cfg.clearance_min + cfg.carry_margin - clear)
        return cfg.carry_clear_weight * short + cfg.carry_slip_weight * slip

    def _pregrasp_reachable(self, T_grasp: FloatArray, q: FloatArray) -> bool:
        """Whether the arm alone, at ``q``'s base, reaches the pre-grasp ``pregrasp`` back
        along the hand's approach axis from ``T_grasp`` (world)."""
        if self.config.pregrasp <= 0.0:
            return True
        T_pre = T_grasp.copy()
        T_pre[:3, 3] -= self.config.pregrasp * T_grasp[:3, 2]
        return self._arm_ik(T_pre, q, [q[3:]]) is not None

    def _arm_seeds(self, T: FloatArray, q: FloatArray) -> list[FloatArray]:
        """Arm seeds for IK near ``T``: a whole-body solution from ``q``, ``q``'s own arm and
        the rest pose.

        ``q``'s arm comes before the rest pose: a robot that already holds the grasp (a fixed
        base started where a mobile plan would stand) must not depend on whether damped least
        squares from the rest pose happens to land inside the joint limits, which varies with
        the BLAS kernel and the library versions.
        """
        r = self.robot
        seeds = [np.asarray(q[3:], dtype=np.float64).copy()]
        if not np.allclose(seeds[0], r.neutral_arm()):
            seeds.append(r.neutral_arm())
        if r.base != "none":
            qs, ok, _ = r.ik(T, q, move_base=True, max_iter=150)
            if ok:
                seeds.insert(0, qs[3:])
        return seeds

    def _arm_ik(
        self, T: FloatArray, q: FloatArray, seeds: Sequence[FloatArray], margin: float = 0.0
    ) -> FloatArray | None:
        """Arm-only IK of ``T`` (world) at ``q``'s base from each seed; the first converged
        solution within the joint limits (``margin`` inside), else None."""
        r = self.robot
        for th in seeds:
            qs = np.concatenate((q[:3], th))
            sol, ok, _ = r.ik(T, qs, max_iter=self.config.ik_iters, tol=1e-5)
            if ok and r.limit_margin(sol) >= margin:
                return sol
        return None

    # -- eq. (1) -----------------------------------------------------------------------------

    def track(
        self,
        q_init: FloatArray,
        targets: FloatArray,
        openings: FloatArray,
        obstacles: Map2D,
        quads: FloatArray,
    ) -> _Run:
        """Run eq. (1) from ``q_init`` (hand at ``targets[0]``) through ``targets``
        ``(N, 4, 4)`` (world), the board at ``openings`` with footprints ``quads``."""
        cfg, r, kin = self.config, self.robot, self.kin
        t0 = time.perf_counter()
        n = len(targets)
        nq, nu = r.nq, r.nu
        k = kin.k
        poses = np.empty((n, nq))
        err_p = np.zeros(n)
        err_r = np.zeros(n)
        C = np.full(n, np.nan)
        iters = np.zeros(n)
        best = np.zeros(n)
        lo, hi = r.lower, r.upper
        use_null = cfg.null_space and cfg.lam > 0
        platform = r.base != "none"
        max_v, max_w, max_j = cfg.max_step
        q = np.asarray(q_init, dtype=np.float64).copy()
        theta_ref = q[3:].copy()
        reason: str | None = None
        done = 0
        R_, p_, J_ = kin.pose_jac(q)
        # bounding circles of the board footprints and a reference distance to the map
        q_cent = quads.mean(axis=1)
        q_rad = np.max(np.linalg.norm(quads - q_cent[:, None], axis=2), axis=1)
        feet = _Footprints(quads)
        p_ref = q[:2].copy()
        d_map_ref = float(obstacles.signed_distance(q[:2])) if platform else math.inf
        carried = (
            _carried_bases(q, targets) if platform and use_null and cfg.carry_gain > 0 else None
        )
        for j in range(n):
            T = targets[j]
            z = None
            if j > 0 and use_null:
                z = np.zeros(nu)
                if platform and cfg.use_m:
                    m, res = self.manip.platform_term(q[3:], cfg.w_m, cfg.m_rule)
                    z[:k] += cfg.lam * m
                    C[j - 1] = res.costs[0]
                    best[j - 1] = res.best
                if platform and cfg.use_r:
                    hi_j = min(n, j + 1 + cfg.lookahead)
                    # cheap lower bound of the clearance: the exact queries only run when
                    # an obstacle may lie within the influence distance of r
                    moved = math.hypot(q[0] - p_ref[0], q[1] - p_ref[1])
                    lb_map = d_map_ref - moved
                    lb_board = float(
                        np.min(
                            np.hypot(q_cent[j:hi_j, 0] - q[0], q_cent[j:hi_j, 1] - q[1])
                            - q_rad[j:hi_j]
                        )
                    )
                    near_map = lb_map - r.footprint_radius < cfg.influence
                    if near_map or lb_board - r.footprint_radius < cfg.influence_board:
                        ahead = feet.slice(j, hi_j)
                        rep, d_map = self._repulsion(q, obstacles if near_map else None, ahead)
                        z[:k] += cfg.lam * cfg.K * rep
                        if near_map:
                            d_map_ref, p_ref = d_map, q[:2].copy()
                if cfg.use_limits:
                    z[k:] += _limit_gradient(q[3:], lo, hi, cfg.limit_buffer, cfg.limit_gain)
                if carried is not None:
                    z[:k] += self._carry_pull(q, carried[j], carried[j] - carried[j - 1])
                if platform and cfg.posture_gain > 0:
                    z[k:] += cfg.posture_gain * (theta_ref - q[3:])
            it = 0
            while True:
                R_, p_, J_ = kin.pose_jac(q)
                e = np.empty(6)
                e[:3] = T[:3, 3] - p_
                e[3:] = pin.log3(T[:3, :3] @ R_.T)
                ep, er = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
                if (ep < cfg.tol_pos and er < cfg.tol_rot and (it > 0 or z is None)) or (
                    it >= cfg.max_subiter
                ):
                    break
                u = self._solve(J_, e, z if it == 0 else None, q, lo, hi)
                # bound the step (keeps the linearisation valid)
                scale = 1.0
                if k == 2:
                    scale = min(scale, max_v / max(abs(u[0]), 1e-12), max_w / max(abs(u[1]), 1e-12))
                elif k == 3:
                    scale = min(
                        scale,
                        max_v / max(math.hypot(u[0], u[1]), 1e-12),
                        max_w / max(abs(u[2]), 1e-12),
                    )
                amax = float(np.max(np.abs(u[k:]))) if nu > k else 0.0
                scale = min(scale, max_j / max(amax, 1e-12))
                if scale < 1.0:
                    u = u * scale
                q = r.integrate(q, u)
                th = q[3:]
                np.minimum(np.maximum(th, lo, out=th), hi, out=th)  # clamp (np.clip: slower)
                it += 1
            poses[j] = q
            err_p[j], err_r[j], iters[j] = ep, er, it
            done = j + 1
            if ep > cfg.track_tol or er > cfg.track_tol_rot:
                reason = (
                    f"the hand cannot follow the handle at step {j} (opening "
                    f"{openings[j]:.3f}): error {ep * 1e3:.1f} mm / {math.degrees(er):.2f} deg "
                    f"after {it} sub-iterations (out of reach or blocked by joint limits)"
                )
                break
        poses = poses[:done]
        op = np.asarray(openings[:done], dtype=np.float64)
        # manipulability of the last pose (and of every pose when the loop did not compute it)
        miss = np.flatnonzero(np.isnan(C[:done]))
        if miss.size:
            C[miss] = self.manip.costs(poses[miss, 3:])
        clear = self.clearance(obstacles, poses, quads[:done])
        margin = np.minimum(poses[:, 3:] - lo, hi - poses[:, 3:]).min(axis=1)
        if reason is None and platform:
            bad = np.flatnonzero(clear < cfg.clearance_min - 1e-9)
            if bad.size:
                jb = int(bad[0])
                reason = (
                    f"platform clearance {clear[jb] * 100:.1f} cm below the required "
                    f"{cfg.clearance_min * 100:.1f} cm at step {jb} (opening {op[jb]:.3f})"
                )
        elapsed = time.perf_counter() - t0
        return _Run(
            ok=reason is None,
            reason=reason,
            poses=poses,
            openings=op,
            err_p=err_p[:done],
            err_r=err_r[:done],
            clearance=clear,
            C=C[:done],
            margin=margin,
            iters=iters[:done],
            best=best[:done],
            time=elapsed,
            steps_done=done,
        )

    def _solve(
        self,
        J: FloatArray,
        e: FloatArray,
        z: FloatArray | None,
        q: FloatArray,
        lo: FloatArray,
        hi: FloatArray,
    ) -> FloatArray:
        """One whole-body step: ``u = J^+ e + (null-space motion for z)``.

        ``J^+`` is the singularity-damped least-squares inverse.  The null-space motion
        realises ``z`` without disturbing the hand: its platform part (the ``m + K r`` of
        eq. 4, 5) is matched as closely as the null space allows -- the arm compensates, as
        in the paper's "the whole pose of the robot is changed because of the redundant term"
        -- rather than orthogonally projected, which would all but cancel a platform-only
        vector; its arm part (limit avoidance) is projected.  Joints at a limit that the step
        would push further drop out and the step is solved again.
        """
        cfg = self.config
        k = self.kin.k
        nu = J.shape[1]
        th = q[3:]
        act = np.ones(nu, dtype=bool)
        u = np.zeros(nu)
        for _ in range(3):
            Ja = J[:, act]
            U, S, Vt = np.linalg.svd(Ja, full_matrices=True)
            r = S.size
            smin = S[-1]
            mu2 = 0.0
            if smin < cfg.singular_eps:
                mu2 = (1.0 - (smin / cfg.singular_eps) ** 2) * cfg.damping**2
            f = S / (S * S + mu2)
            ua = Vt[:r].T @ (f * (U[:, :r].T @ e))
            if z is not None and Vt.shape[0] > r:
                za = z[act]
                N = Vt[r:].T  # orthonormal basis of the null space (active columns)
                un = N @ (N.T @ np.concatenate((np.zeros(k), za[k:])))
                if k:
                    Np = N[:k]  # platform rows
                    un = un + N @ (Np.T @ _solve_small(Np @ Np.T, za[:k], 1e-6))
                ua = ua + un
            u[:] = 0.0
            u[act] = ua
            ut = u[k:]
            blocked = act[k:] & (((th <= lo + 1e-9) & (ut < 0)) | ((th >= hi - 1e-9) & (ut > 0)))
            if not blocked.any():
                return u
            act[k:] &= ~blocked
        return u

    def _carry_pull(self, q: FloatArray, ref: FloatArray, ref_step: FloatArray) -> FloatArray:
        """Platform inputs pulling the base at ``q`` towards its carried pose ``ref``
        ``(x, y, phi)`` (world; ``ref_step`` its motion over this opening step): the pose
        error in base axes times ``carry_gain``; a differential drive turns towards a
        sideways error (in the direction it is driving, ``carry_lateral_gain``)."""
        cfg = self.config
        c, s = math.cos(q[2]), math.sin(q[2])
        dx, dy = ref[0] - q[0], ref[1] - q[1]
        ex, ey = c * dx + s * dy, -s * dx + c * dy
        ephi = float(_wrap(ref[2] - q[2]))
        g = cfg.carry_gain
        if self.robot.base == "diff_drive":
            ahead = c * ref_step[0] + s * ref_step[1]
            sign = 1.0 if ahead >= 0.0 else -1.0
            return g * np.array([ex, ephi + cfg.carry_lateral_gain * sign * ey])
        return g * np.array([ex, ey, ephi])

    def _repulsion(
        self, q: FloatArray, obstacles: Map2D | None, quads: _Footprints | FloatArray
    ) -> tuple[FloatArray, float]:
        """Platform part of ``r`` (eq. 5, Fig. 8): push away from the nearest map obstacle
        and from the board at its coming openings (footprints ``quads`` (L, 4, 2), or their
        :class:`_Footprints`), each
        growing as its clearance shrinks (the moving board acts from farther away,
        ``influence_board``); the two pushes add.  Returns ``(r, distance of the base centre
        to the map)``; ``obstacles=None`` skips the map (known to be out of r's reach).

        diff drive: ``(w21 r_d, w22 r_phi)`` -- drive along the escape direction and turn
        the nearer of forward/backward towards it; omni: ``(x, y, 0)`` in base axes.
        """
        cfg, r = self.config, self.robot
        p = q[:2]
        if obstacles is None:  # known to be out of reach of r: the board only
            d1, g1 = math.inf, np.zeros(2)
        else:
            d1, g1 = obstacles.distance_and_gradient(p)
        feet = quads if isinstance(quads, _Footprints) else _Footprints(quads)
        d2, g2 = feet.nearest(p)
        k = _NU_BASE[r.base]
        out = np.zeros(k)
        for d, g, infl in (
            (float(d1), g1, cfg.influence),
            (d2, g2, max(cfg.influence_board, cfg.influence)),
        ):
            c = d - r.footprint_radius
            if c >= infl:
                continue
            # Fig. 8: zero at the influence distance, 1 at the required clearance plus a
            # safety margin, growing steeply beyond
            x = (infl - c) / max(infl - cfg.clearance_min - cfg.r_margin, 1e-9)
            f = min(x * x, cfg.r_max)
            ph = q[2]
            h = np.array([math.cos(ph), math.sin(ph)])
            along = float(g @ h)
            lateral = float(h[0] * g[1] - h[1] * g[0])
            if r.base == "diff_drive":
                turn = lateral if along >= 0 else -lateral
                out += f * np.array([cfg.w_r[0] * along, cfg.w_r[1] * turn])
            else:
                gb = np.array([h[0] * g[0] + h[1] * g[1], -h[1] * g[0] + h[0] * g[1]])
                out += f * np.array([cfg.w_r[0] * gb[0], cfg.w_r[0] * gb[1], 0.0])
        return out, float(d1)

    def _record(self, plan: Plan, run: _Run, cand: _Candidate) -> None:
        plan.q_init = list(map(float, cand.q))
        plan.poses = run.poses.tolist()
        plan.openings = run.openings.tolist()
        plan.hand_error = run.err_p.tolist()
        plan.hand_error_rot = run.err_r.tolist()
        plan.clearance = run.clearance.tolist()
        plan.manipulability = run.C.tolist()
        plan.limit_margin = run.margin.tolist()
        plan.subiterations = [int(v) for v in run.iters]
        plan.best_trial = [int(v) for v in run.best]
        plan.reached_opening = float(run.openings[-1]) if len(run.openings) else 0.0

    # -- approach ----------------------------------------------------------------------------

    def approach(
        self,
        q0: FloatArray,
        q_init: FloatArray,
        T_grasp: FloatArray,
        obstacles: Map2D,
        quad0: FloatArray,
    ) -> tuple[list[FloatArray], float | None, str | None]:
        """The stream from the start state ``q0`` to ``q_init`` (hand at ``T_grasp``): drive
        (arm as at the start), move the arm to a pre-grasp ``pregrasp`` back along the
        approach, go in.  Returns ``(stream, min platform clearance, failure reason)``."""
        cfg, r = self.config, self.robot
        stream: list[FloatArray] = [q0.copy()]
        clear_min: float | None = None
        pre, pregrasp = None, 0.0
        for pregrasp in (cfg.pregrasp, 0.5 * cfg.pregrasp, 0.02):
            T_pre = T_grasp.copy()
            T_pre[:3, 3] -= pregrasp * T_grasp[:3, 2]
            pre = self._arm_ik(T_pre, q_init, [q_init[3:], r.neutral_arm()])
            if pre is not None:
                break
        if pre is None:
            return stream, None, "the arm cannot reach the pre-grasp pose in front of the handle"
        if r.base != "none":
            c0 = float(self.clearance(obstacles, q0[None], quad0[None])[0])
            need = min(cfg.clearance_min, max(0.0, c0 - 1e-3))
            # stand back along the heading, unfold the arm there (away from the furniture),
            # then drive straight in to the handling pose; the back-off whose unfolding and
            # drive-in keep the arm's links clear of the obstacles wins
            h = np.array([math.cos(q_init[2]), math.sin(q_init[2])])
            best: tuple[tuple, FloatArray, list[FloatArray], str] | None = None
            done = False
            for back in (cfg.approach_backoff, 0.5 * cfg.approach_backoff, 0.0):
                cand = q_init.copy()
                cand[:2] = q_init[:2] - back * h
                if self._segment_clearance(cand, q_init, obstacles, quad0) < cfg.clearance_min:
                    continue
                drive_in, held = self._drive_in(cand, q_init, pre, T_pre)
                arm0 = np.concatenate((cand[:3], q0[3:]))
                # links clear first; then a drive-in that keeps the hand on its approach axis
                # (unfolding away from the furniture); then the larger back-off; the joints
                # move together unless that sweeps a link into the furniture
                moved_in = held and back > 0.0
                for order in _UNFOLD_ORDERS:
                    sub = _unfold(arm0, drive_in[0], 0.1, order) + drive_in[1:]
                    arm_c = self.arm_clearance(np.array(sub), obstacles, quad0)
                    rank = (arm_c >= cfg.arm_clearance_min, moved_in, back, arm_c)
                    if best is None or rank > best[0]:
                        best = (rank, cand, drive_in, order)
                    if arm_c >= cfg.arm_clearance_min:
                        done = moved_in
                        break
                if done:
                    break
            goal = best[1] if best is not None else q_init.copy()
            drive_in = best[2] if best is not None else [pre]
            order = best[3] if best is not None else "together"
            try:
                path = obstacles.shortest_path(
                    q0[:2],
                    goal[:2],
                    r.footprint_radius,
                    clearance=need,
                    resolution=cfg.path_resolution,
                    extra=[quad0],
                )
            except InputError as exc:  # the grid between start and goal would be too large
                return stream, c0, f"no base path searched: {exc}"
            if path is None:
                return (
                    stream,
                    c0,
                    (
                        "no collision-free base path from the start pose to the handling pose "
                        "(the robot is boxed in or the way is blocked)"
                    ),
                )
            stream += _drive(r.base, q0, path, q_init[2])[1:]
            # the drive ends at q_init's heading up to whole turns: keep phi continuous
            turns = 2 * math.pi * round((stream[-1][2] - q_init[2]) / (2 * math.pi))
            q_init = q_init.copy()
            q_init[2] += turns
            pre = pre.copy()
            pre[2] += turns
            drive_in = [d + np.r_[0.0, 0.0, turns, np.zeros(len(d) - 3)] for d in drive_in]
            # unfold the arm to the drive-in's first posture, then drive in
            qa = np.concatenate((stream[-1][:3], drive_in[0][3:]))
            stream += _unfold(stream[-1], qa, 0.05, order)[1:]
            stream += _chain(stream[-1], drive_in[1:], 0.02)
        else:
            stream += _interp(stream[-1], pre, 0.05)[1:]
        # straight in: Cartesian steps
        q = pre
        for f in np.linspace(0.0, 1.0, 6)[1:]:
            Tk = T_grasp.copy()
            Tk[:3, 3] -= (1.0 - f) * pregrasp * T_grasp[:3, 2]
            sol, ok, _ = r.ik(Tk, q, max_iter=self.config.ik_iters, tol=1e-5)
            q = sol
            stream.append(sol)
        stream[-1] = q_init.copy()
        S = np.array(stream)
        if r.base != "none":
            clear_min = float(
                np.min(self.clearance(obstacles, S, np.broadcast_to(quad0, (len(S), 4, 2))))
            )
        return stream, clear_min, None

    def _segment_clearance(
        self, qa: FloatArray, qb: FloatArray, obstacles: Map2D, quad: FloatArray
    ) -> float:
        """Smallest platform clearance (m) on the straight drive from ``qa``'s base to
        ``qb``'s (samples 2 cm apart) to ``obstacles`` and the board footprint ``quad``."""
        d = float(np.linalg.norm(qb[:2] - qa[:2]))
        seg = np.linspace(qa[:2], qb[:2], max(2, int(d / 0.02) + 2))
        sd = np.minimum(
            obstacles.signed_distance(seg),
            convex_signed_distance(seg, np.broadcast_to(quad, (len(seg), 4, 2)))[0],
        )
        return float(np.min(sd)) - self.robot.footprint_radius

    def _drive_in(
        self, q_back: FloatArray, q_init: FloatArray, pre: FloatArray, T_pre: FloatArray
    ) -> tuple[list[FloatArray], bool]:
        """Poses of the straight drive from the backed-off base ``q_back`` to ``q_init``'s
        base, the arm moving the hand in along its approach axis to the pre-grasp ``T_pre``
        (world) as the base closes in -- a base turned away from the handle would otherwise
        sweep the hand sideways past the board -- or, when the arm cannot, keeping the
        pre-grasp posture ``pre``.  Steps of at most 2 cm; the last pose is ``pre``.
        Returns the poses and whether the hand was kept on its approach axis."""
        r = self.robot
        d = float(np.linalg.norm(q_init[:2] - q_back[:2]))
        n = max(1, int(math.ceil(d / 0.02)))
        held = [pre]
        for i in range(n - 1, -1, -1):  # from the handling pose backwards
            qb = pre.copy()
            qb[:3] = q_back[:3] + (q_init[:3] - q_back[:3]) * (i / n)
            qb[3:] = held[-1][3:]
            T = T_pre.copy()
            T[:3, 3] -= d * (1.0 - i / n) * T_pre[:3, 2]
            sol, ok, _ = r.ik(T, qb, max_iter=self.config.ik_iters, tol=1e-4)
            if not ok:
                return [np.concatenate((q_back[:3], pre[3:])), pre], False
            held.append(sol)
        return held[::-1], True

    # -- store -------------------------------------------------------------------------------

    def _store(
        self,
        plan: Plan,
        task: TaskGeometry,
        q_end: FloatArray,
        s_end: float,
        obstacles: Map2D,
        quad: FloatArray,
    ) -> str | None:
        """Release the handle, drive to a base pose that reaches a place point inside the
        opening and put the hand there; fills ``plan.store``.  Returns a failure reason or
        None.  ``quad`` is the board's footprint at the final opening ``s_end`` (world)."""
        cfg, r = self.config, self.robot
        places = task.place_targets(s_end, cfg.place_depth)
        if not places:
            return "the opening leaves no room to place an object"
        # release: back off along the hand's approach axis, in Cartesian steps of <= 2 cm
        T_hand = r.hand_pose(q_end)
        stream = [q_end.copy()]
        n_rel = max(1, int(math.ceil(cfg.pregrasp / 0.02)))
        for k in range(1, n_rel + 1):
            T_rel = T_hand.copy()
            T_rel[:3, 3] -= cfg.pregrasp * (k / n_rel) * T_hand[:3, 2]
            sol, ok, _ = r.ik(T_rel, stream[-1], max_iter=cfg.ik_iters, tol=1e-4)
            if not ok:
                break
            stream.append(sol)
        release = len(stream)  # the hand's shapes are at the handle until it has backed off
        q = stream[-1]
        boxes = task.known_boxes(s_end)
        best: tuple[float, list[FloatArray], FloatArray, FloatArray] | None = None

        def cleared() -> bool:
            return best is not None and best[0] >= cfg.store_link_clearance

        rest = np.concatenate((q[:3], r.neutral_arm()))
        folded: list[FloatArray] = []
        d_fold = -math.inf
        if r.base != "none":
            # fold the arm to rest where it let go: the joints together unless that sweeps a
            # link into the open board, then one after the other
            for order in _UNFOLD_ORDERS:
                fold = [*stream, *_unfold(q, rest, 0.05, order)[1:]]
                d = self._store_clearance(fold, boxes, release=release)
                if d > d_fold:
                    folded, d_fold = fold, d
                if d >= cfg.store_link_clearance:
                    break
        c_now = float(self.clearance(obstacles, q[None], quad[None])[0])
        need = min(cfg.clearance_min, max(0.0, c_now - 1e-3))
        why = "no collision-free base pose reaches the place point inside the opening"
        tried = 0  # place poses whose streams were checked: the search is bounded
        for p_w, T_place in places:
            if best is not None and tried >= cfg.store_max_candidates:
                break  # the best so far: it does not keep the clearance (store_clearance)
            if r.base == "none":
                q_place = self._arm_ik(T_place, q, [q[3:], r.neutral_arm()])
                if q_place is not None:
                    out = stream + _interp(stream[-1], q_place, 0.05)[1:]
                    d = self._store_clearance(out, boxes, release=release)
                    if best is None or d > best[0]:
                        best = (d, out, p_w, T_place)
                    if d >= cfg.store_link_clearance:
                        break
                    continue
                why = "the arm cannot reach the place point inside the opening"
                continue
            cands = self._place_candidates(T_place, q, obstacles, quad, task.T_world_furniture)
            for cand in cands:
                # pre-place: backed off along the hand's approach, reached by the arm alone
                pre, standoff = None, 0.0
                for standoff in (cfg.place_standoff, 0.5 * cfg.place_standoff, 0.0):
                    T_pre = T_place.copy()
                    T_pre[:3, 3] -= standoff * T_place[:3, 2]
                    pre = self._arm_ik(T_pre, cand, [cand[3:], r.neutral_arm()])
                    if pre is not None:
                        break
                if pre is None:
                    why = "the arm cannot reach the pre-place pose in front of the opening"
                    continue
                going_in, qk = [], pre
                for f in np.linspace(0.0, 1.0, 6)[1:]:
                    Tk = T_place.copy()
                    Tk[:3, 3] -= (1.0 - f) * standoff * T_place[:3, 2]
                    qk, _, _ = r.ik(Tk, qk, max_iter=cfg.ik_iters, tol=1e-5)
                    going_in.append(qk)
                going_in[-1] = cand.copy()
                going_in = _chain(pre, going_in, 0.02)
                d_in = self._store_clearance(going_in, boxes)
                tried += 1
                if best is not None and d_in <= best[0]:
                    continue
                # fold the arm to rest, drive to a pose backed off along the place pose's
                # heading, unfold there (away from the furniture), drive in, go straight in;
                # the joints unfold together unless that sweeps a link into the furniture
                h = np.array([math.cos(cand[2]), math.sin(cand[2])])
                found_path = False
                for back in (cfg.approach_backoff, 0.0):
                    q_back = cand.copy()
                    q_back[:2] -= back * h
                    path = obstacles.shortest_path(
                        q[:2],
                        q_back[:2],
                        r.footprint_radius,
                        clearance=need,
                        resolution=cfg.path_resolution,
                        extra=[quad],
                    )
                    if path is None or (
                        back and self._segment_clearance(q_back, cand, obstacles, quad) < need
                    ):
                        continue
                    found_path = True
                    drive_in = self._drive_in(q_back, cand, pre, T_pre)[0] if back else [pre]
                    head = folded + _drive(r.base, rest, path, cand[2])[1:]
                    turns = 2 * math.pi * round((head[-1][2] - cand[2]) / (2 * math.pi))
                    shift = np.r_[0.0, 0.0, turns, np.zeros(len(cand) - 3)]
                    drive_in = [v + shift for v in drive_in]  # keep phi continuous
                    driving_in = _chain(drive_in[0], drive_in[1:], 0.02)
                    d_head = min(
                        d_in,
                        d_fold,
                        self._store_clearance(head[len(folded) :] + driving_in, boxes),
                    )
                    tail_end = driving_in + [v + shift for v in going_in]
                    unfold_to = np.concatenate((head[-1][:3], drive_in[0][3:]))
                    for order in _UNFOLD_ORDERS:
                        unfolding = _unfold(head[-1], unfold_to, 0.05, order)[1:]
                        d = min(d_head, self._store_clearance(unfolding, boxes))
                        if best is None or d > best[0]:
                            best = (d, head + unfolding + tail_end, p_w, T_place)
                        if d >= min(cfg.store_link_clearance, d_head):
                            break  # clear, or as clear as the rest of the stream lets it be
                    if cleared():
                        break
                if not found_path:
                    why = "no collision-free base path to a pose that reaches the place point"
                if cleared():
                    break
            if cleared():
                break
        if best is None:
            return why
        plan.store_clearance, out, p_w, T_place = best
        plan.store = [list(map(float, v)) for v in out]
        plan.place_point = p_w.tolist()
        plan.T_world_place = T_place.tolist()
        return None

    def _store_clearance(
        self, stream: list[FloatArray], boxes: list[Box], release: int = 0
    ) -> float:
        """Smallest distance (m) of the robot's collision shapes over a store ``stream`` to
        the furniture the model knows (``boxes``, :meth:`TaskGeometry.known_boxes` at the
        final opening); the hand's own shapes are left out of the first ``release`` poses
        (letting go of the handle).  It stops at the first pose that collides by more than
        3 cm (the distance is then not the deepest)."""
        col = self.collision_model
        d = math.inf
        # from the end (the place pose, deepest in the furniture), stopping at a collision
        for k in range(len(stream) - 1, -1, -1):
            d = min(d, col.box_distance(stream[k], boxes, skip_hand=k < release)[0])
            if d < -0.03:
                break
        return d

    @property
    def collision_model(self) -> RobotCollisionModel:
        """The robot's URDF collision shapes (built on first use, shared by the planners of
        one robot)."""
        col = _COLLISION_MODELS.get(self.robot)
        if col is None:
            col = _COLLISION_MODELS[self.robot] = RobotCollisionModel(self.robot)
        return col

    def _place_candidates(
        self,
        T_place: FloatArray,
        q: FloatArray,
        obstacles: Map2D,
        quad: FloatArray,
        T_wf: FloatArray,
    ) -> list[FloatArray]:
        cfg, r = self.config, self.robot
        n_b = T_wf[:2, 0] / np.linalg.norm(T_wf[:2, 0])
        g = T_place[:2, 3]
        rad = np.asarray(cfg.candidate_radii)
        bea = np.radians(cfg.place_bearings_deg)
        R_, B_ = np.meshgrid(rad, bea, indexing="ij")
        R_, B_ = R_.ravel(), B_.ravel()
        ang = math.atan2(n_b[1], n_b[0]) + B_
        P = g + R_[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        face = ang + np.pi
        clear = (
            np.minimum(
                obstacles.signed_distance(P),
                convex_signed_distance(P, np.broadcast_to(quad, (len(P), 4, 2)))[0],
            )
            - r.footprint_radius
        )
        idx = np.flatnonzero(clear >= cfg.clearance_min + 0.01)
        idx = idx[np.argsort(np.abs(B_[idx]) + 0.3 * np.abs(R_[idx] - 0.6))][:10]
        out: list[FloatArray] = []
        # whole-body solutions from the current pose (its arm is stretched out to the
        # furniture) and from the best ring pose: where one puts the base is a candidate of
        # its own when it keeps clear (the ring's bases face the place point; an arm mounted
        # off-centre may want the base turned); their arm postures seed the ring's IK
        seeds: list[FloatArray] = []
        starts = [q] + ([r.configuration(*P[idx[0]], face[idx[0]])] if len(idx) else [])
        for q_start in starts:
            q_wb, ok, _ = r.ik(T_place, q_start, move_base=True, max_iter=150)
            if not ok:
                continue
            seeds.append(q_wb[3:])
            c_wb = float(self.clearance(obstacles, q_wb[None], quad[None])[0])
            if c_wb >= cfg.clearance_min + 0.01 and r.limit_margin(q_wb) >= 0.0:
                out.append(q_wb)
                break
        seeds.append(r.neutral_arm())
        for i in idx:
            qc = r.configuration(P[i, 0], P[i, 1], face[i], r.neutral_arm())
            sol = self._arm_ik(T_place, qc, [*seeds, q[3:]])
            if sol is not None:
                out.append(sol)
                seeds = [sol[3:], *seeds]
            if len(out) >= 2:
                break
        if out:
            Cs = self._fast_manip.costs(np.array([o[3:] for o in out]))
            out = [out[i] for i in np.argsort(Cs)]
        return out


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


_COLLISION_MODELS: weakref.WeakKeyDictionary[MobileManipulator, RobotCollisionModel] = (
    weakref.WeakKeyDictionary()
)


def _as_q(q: Any, nq: int, field: str) -> FloatArray:
    """A finite configuration of shape ``(nq,)``; InputError naming ``field`` otherwise."""
    try:
        arr = np.asarray(q, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{field} must be a finite q of shape ({nq},)", field=field) from None
    if arr.shape != (nq,) or not np.all(np.isfinite(arr)):
        raise InputError(
            f"{'start state' if field == 'q0' else field} must be a finite q of shape ({nq},), "
            f"got {arr.shape}",
            field=field,
        )
    return arr


def _carried_bases(q: FloatArray, targets: FloatArray) -> FloatArray:
    """Base poses ``(N, 3)`` (world x, y, heading) that keep the base at ``q`` in its pose
    relative to the hand as the hand goes through ``targets`` ``(N, 4, 4)`` (world,
    ``targets[0]`` the hand's pose at ``q``); headings continuous."""
    T0i = np.linalg.inv(targets[0])
    rel = T0i @ _planar(float(q[0]), float(q[1]), float(q[2]))
    B = targets @ rel
    phi = np.unwrap(np.arctan2(B[:, 1, 0], B[:, 0, 0]))
    phi += q[2] - phi[0]
    return np.column_stack((B[:, 0, 3], B[:, 1, 3], phi))


def _solve_small(A: FloatArray, b: FloatArray, reg: float) -> FloatArray:
    """``(A + reg I)^-1 b`` for a small symmetric ``A`` (2x2 in closed form)."""
    if A.shape == (2, 2):
        a, c, d = A[0, 0] + reg, A[0, 1], A[1, 1] + reg
        det = a * d - c * c
        return np.array([d * b[0] - c * b[1], a * b[1] - c * b[0]]) / det
    return np.linalg.solve(A + reg * np.eye(len(A)), b)


def _limit_gradient(
    th: FloatArray, lo: FloatArray, hi: FloatArray, buffer: float, gain: float
) -> FloatArray:
    """Joint-limit avoidance step (rad per step): zero outside a ``buffer`` from the limits,
    growing linearly to ``gain`` at a limit, pointing away from it."""
    if buffer <= 0 or gain <= 0:
        return np.zeros_like(th)
    a = np.minimum(np.maximum((buffer - (th - lo)) / buffer, 0.0), 1.0)
    b = np.minimum(np.maximum((buffer - (hi - th)) / buffer, 0.0), 1.0)
    return gain * (a - b)


def _arm_reach(robot: MobileManipulator) -> tuple[FloatArray, float]:
    """Shoulder position (first arm joint, base frame) and the arm's reach from it (m): the
    sum of the distances between successive arm joint axes' origins and to the hand."""
    m = robot.model
    ids = [m.getJointId(n) for n in robot.arm_joint_names]
    data = m.createData()
    pin.forwardKinematics(m, data, pin.neutral(m))
    pin.updateFramePlacements(m, data)
    first = min(ids)
    shoulder = data.oMi[first].translation.copy()
    reach = 0.0
    for jid in sorted(ids)[1:]:
        reach += float(np.linalg.norm(m.jointPlacements[jid].translation))
    hid = robot.frame_id(robot.ee_frame)
    reach += float(np.linalg.norm(m.frames[hid].placement.translation))
    # chained from the last arm joint: the hand frame's parent placement already counted
    return shoulder, max(reach, 0.1)


def _interp(qa: FloatArray, qb: FloatArray, step: float) -> list[FloatArray]:
    """Joint-space interpolation from ``qa`` to ``qb`` with steps of at most ``step``."""
    d = float(np.max(np.abs(qb - qa))) if len(qa) else 0.0
    n = max(1, int(math.ceil(d / step)))
    return [qa + (qb - qa) * (i / n) for i in range(n + 1)]


_UNFOLD_ORDERS = ("together", "proximal", "distal")


def _chain(start: FloatArray, waypoints: Sequence[FloatArray], step: float) -> list[FloatArray]:
    """Joint-space interpolation from ``start`` through each of ``waypoints`` in turn, steps of
    at most ``step``; ``start`` itself is not included."""
    out = [start]
    for qw in waypoints:
        out += _interp(out[-1], qw, step)[1:]
    return out[1:]


def _unfold(qa: FloatArray, qb: FloatArray, step: float, order: str) -> list[FloatArray]:
    """Arm motion from ``qa`` to ``qb`` (same base) in steps of at most ``step``: all joints
    together (``"together"``, :func:`_interp`), or one arm joint after the other from the
    shoulder out (``"proximal"``) or from the hand in (``"distal"``) -- other sweeps of the
    links past the furniture when the straight one in joint space meets it."""
    if order == "together":
        return _interp(qa, qb, step)
    joints = range(3, len(qa)) if order == "proximal" else range(len(qa) - 1, 2, -1)
    out = [qa.copy()]
    for j in joints:
        if abs(qb[j] - out[-1][j]) < 1e-12:
            continue
        q_next = out[-1].copy()
        q_next[j] = qb[j]
        out += _interp(out[-1], q_next, step)[1:]
    return out


def _drive(base: str, q0: FloatArray, path: FloatArray, heading: float) -> list[FloatArray]:
    """Base poses along ``path`` (world xy): diff drive turns on the spot towards each
    segment and drives straight, then turns to ``heading``; omni moves and turns together.
    The arm keeps ``q0``'s angles.  Steps of at most 5 cm / 0.1 rad."""
    out = [q0.copy()]
    q = q0.copy()

    def add_turn(target: float) -> None:
        nonlocal q
        dphi = float(_wrap(target - q[2]))
        n = max(1, int(math.ceil(abs(dphi) / 0.1)))
        for i in range(1, n + 1):
            qn = q.copy()
            qn[2] = q[2] + dphi * i / n
            out.append(qn)
        q = out[-1].copy()

    for a, b in zip(path[:-1], path[1:], strict=True):
        seg = b - a
        L = float(np.linalg.norm(seg))
        if L < 1e-6:
            continue
        if base == "diff_drive":
            add_turn(math.atan2(seg[1], seg[0]))
        n = max(1, int(math.ceil(L / 0.05)))
        start = q.copy()
        for i in range(1, n + 1):
            qn = start.copy()
            qn[:2] = a + seg * (i / n)
            if base == "omni":
                qn[2] = start[2] + float(_wrap(heading - start[2])) * (i / n) / max(
                    1, len(path) - 1
                )
            out.append(qn)
        q = out[-1].copy()
    add_turn(heading)
    return out
