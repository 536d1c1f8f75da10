"""Whole-body kinematics of a mobile manipulator: a thin, fast wrapper around the pinocchio
model of a :class:`~imfurn.robot.spec.RobotSpec`.

In: a configuration ``q = (x, y, phi, theta_1 .. theta_n)`` (``T_world_base = planar(x, y,
phi)``, ``theta`` in the spec's ``arm_joints`` order).  Out: ``T_world_hand``,
``T_world_camera``, ``T_world_laser``, ``T_world_<link>`` (``T_base_*`` from arm angles alone),
Jacobians of the hand twist ``(v, omega)`` in **world** axes (``arm_jacobian``: base axes) and
damped least-squares IK.  Not thread-safe: one pinocchio ``Data`` per instance.

``theta`` has one number per arm joint; a continuous joint's angle becomes pinocchio's
``(cos, sin)`` only here, at the pinocchio boundary (:meth:`MobileManipulator.model_configuration`),
so callers never see ``nq != nv``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from imfurn._types import FloatArray, Pose
from imfurn.errors import InputError, RobotError
from imfurn.geometry import planar_pose
from imfurn.robot.base import BASES, Base
from imfurn.robot.build import body_names, build_arm_model
from imfurn.robot.spec import RobotSpec, bundled_robot_spec

__all__ = ["MobileManipulator"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_IK_STALL = 30  # iterations without a 0.1 % error improvement before IK gives up
_IK_DAMP_SCALE = 0.01  # error norm below which the IK damping shrinks linearly


class MobileManipulator:
    """Kinematics of a planar mobile base carrying an arm, built with pinocchio from a spec.

    Configuration ``q = (x, y, phi, theta_1 .. theta_n)``: ``T_world_base = planar(x, y, phi)``
    and ``theta`` ordered as ``spec.arm_joints``; frames as in :data:`imfurn._types.Frame`.
    """

    def __init__(self, spec: RobotSpec | None = None) -> None:
        spec = bundled_robot_spec() if spec is None else spec
        self.spec: RobotSpec = spec
        arm = build_arm_model(spec)
        self.full_model: pin.Model = arm.full
        """The URDF's model with every joint (nothing locked)."""
        self.locked_configuration: FloatArray = arm.locked_configuration
        """Configuration of ``full_model`` used for the locked joints (arm joints at 0)."""
        # theta (spec order) <-> model q (tree order); Jacobian columns by velocity index
        self._perm: np.ndarray | None = arm.perm
        self._inv: np.ndarray = arm.inv
        self._index = arm.index
        self._full_index = arm.full_index
        self._q_neutral: FloatArray = pin.neutral(arm.model)
        self._one_coordinate: bool = arm.index.one_coordinate
        self.continuous: FloatArray = arm.index.continuous.copy()
        """Mask (spec order) of the arm joints that are continuous (no limits in the URDF)."""
        self.lower: FloatArray = arm.lower
        """Arm joint lower limits (rad or m), spec order, after ``joint_limits`` overrides."""
        self.upper: FloatArray = arm.upper
        """Arm joint upper limits, as :attr:`lower`."""
        self._home = arm.home
        model = arm.model
        self.model: pin.Model = model
        """Reduced pinocchio model (arm joints only); its world frame is ``base``."""
        self.data: pin.Data = model.createData()
        self.name: str = spec.name
        self.base: str = spec.base
        """The spec's base type; ask :attr:`drive` rather than comparing this string."""
        self.drive: Base = BASES[spec.base]()
        """How the base moves (:class:`Fixed`, :class:`DiffDrive`, :class:`Omni`)."""
        self.n_arm: int = len(spec.arm_joints)
        self.nq: int = 3 + self.n_arm
        """Length of ``q``."""
        self.nu: int = self.drive.nu + self.n_arm
        """Number of whole-body inputs: columns of :meth:`whole_body_jacobian`."""
        self.arm_joint_names: tuple[str, ...] = tuple(spec.arm_joints)
        self.gripper_joint_names: tuple[str, ...] = tuple(spec.gripper_joints)
        self.ee_frame: str = spec.ee_frame
        self.camera_frame: str | None = spec.camera_frame
        self.laser_frame: str | None = spec.laser_frame
        self.footprint_radius: float = spec.footprint_radius
        self._hand_id: int = model.getFrameId(spec.ee_frame)
        self._frame_ids: dict[str, int] = {}
        self._bodies: tuple[tuple[str, int], ...] = tuple(
            (f.name, i) for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY
        )

    @staticmethod
    def _body_names(model: pin.Model) -> list[str]:
        return body_names(model)

    @classmethod
    def from_file(cls, path: str | Path) -> MobileManipulator:
        """Build from a spec file (``.json`` / ``.toml``)."""
        return cls(RobotSpec.load(path))

    @classmethod
    def bundled(cls) -> MobileManipulator:
        """The robot shipped with imfurn (see :func:`bundled_robot_spec`)."""
        return cls(bundled_robot_spec())

    def __repr__(self) -> str:
        return f"MobileManipulator({self.name!r}, base={self.base!r}, n_arm={self.n_arm})"

    # -- configuration helpers ---------------------------------------------------------------

    def _q(self, q: Any) -> FloatArray:
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (self.nq,):
            raise InputError(
                f"expected q = (x, y, phi, theta_1..theta_{self.n_arm}) of shape ({self.nq},), "
                f"got shape {q.shape}",
                field="q",
            )
        return q

    def _theta(self, theta: Any) -> FloatArray:
        theta = np.asarray(theta, dtype=np.float64)
        if theta.shape != (self.n_arm,):
            raise InputError(
                f"expected theta of shape ({self.n_arm},), got shape {theta.shape}",
                field="theta",
            )
        return theta

    def model_q(self, theta: FloatArray) -> FloatArray:
        """theta in spec order -> pinocchio configuration of :attr:`model` (tree order; a
        continuous joint as ``(cos, sin)``), unchecked: for the inner loops of kinematics and
        C, which pass float arrays of the right length (:meth:`model_configuration` checks)."""
        if self._one_coordinate:
            return theta if self._perm is None else theta[self._inv]
        return self._index.configuration(theta, self._q_neutral)

    def model_configuration(self, theta: Any) -> FloatArray:
        """pinocchio's configuration of :attr:`model` (``nq`` coordinates, tree order, a
        continuous joint as ``(cos, sin)``) for arm angles ``theta`` (spec order)."""
        return np.array(self.model_q(self._theta(theta)), dtype=np.float64)

    def theta_from_model(self, q_model: Any) -> FloatArray:
        """Arm angles (spec order) of a configuration of :attr:`model`; a continuous joint's
        angle comes back in ``(-pi, pi]``."""
        qm = np.asarray(q_model, dtype=np.float64)
        if qm.shape != (self.model.nq,):
            raise InputError(
                f"expected a configuration of shape ({self.model.nq},), got {qm.shape}",
                field="q_model",
            )
        return self._index.theta(qm, self._q_neutral)

    def full_configuration(self, theta: Any) -> FloatArray:
        """pinocchio's configuration of :attr:`full_model`: the arm at ``theta`` (spec order),
        every other joint at :attr:`locked_configuration`."""
        return self._full_index.configuration(self._theta(theta), self.locked_configuration)

    def collision_geometry(self, ignore: tuple[str, ...] = ("safety",)) -> pin.GeometryModel:
        """The URDF's collision shapes on :attr:`full_model` (meshes found beside the URDF or
        in example-robot-data), without those whose names contain one of ``ignore``
        (conservative safety volumes such as TIAGo's ``hand_safety_box`` are not the robot's
        shape)."""
        import coal  # noqa: F401  (pinocchio's collision geometry needs coal loaded)

        from imfurn.robot.spec import example_robot_data_dir

        path = self.spec.urdf_path()
        dirs = [str(path.parent), str(path.parent.parent)]
        erd = example_robot_data_dir()
        if erd is not None:
            dirs += [str(erd.parent.parent), str(erd.parent), str(erd)]
        geom = pin.buildGeomFromUrdf(
            self.full_model, str(path), pin.GeometryType.COLLISION, package_dirs=dirs
        )
        for name in [str(o.name) for o in geom.geometryObjects if any(p in o.name for p in ignore)]:
            geom.removeGeometryObject(name)
        return geom

    @property
    def arm_columns(self) -> np.ndarray | None:
        """Column of each arm joint (spec order) in a pinocchio Jacobian of :attr:`model`,
        None when the orders agree."""
        return self._perm

    def neutral_arm(self) -> FloatArray:
        """The arm's rest posture ``theta`` (spec ``home``, else zeros clamped to the limits)."""
        return self._home.copy()

    def configuration(
        self, x: float = 0.0, y: float = 0.0, phi: float = 0.0, theta: Any = None
    ) -> FloatArray:
        """``q = (x, y, phi, theta)``; ``theta`` defaults to :meth:`neutral_arm`."""
        th = self._home if theta is None else self._theta(theta)
        return np.concatenate(([x, y, phi], th)).astype(np.float64)

    def theta_from_names(self, positions: Mapping[str, float]) -> FloatArray:
        """Arm angles from a joint-name -> value mapping (extra names are ignored).

        Raises :class:`~imfurn.errors.InputError` naming the first missing arm joint.
        """
        try:
            return np.array([positions[n] for n in self.arm_joint_names], dtype=np.float64)
        except KeyError as exc:
            raise InputError(f"arm joint {exc.args[0]!r} missing", field="joints") from exc

    def theta_to_names(self, theta: Any) -> dict[str, float]:
        """Arm angles as a joint-name -> value dict."""
        return dict(zip(self.arm_joint_names, self._theta(theta).tolist(), strict=True))

    def clamp(self, q: Any) -> FloatArray:
        """A copy of ``q`` with the arm joints clipped into ``[lower, upper]``."""
        q = self._q(q).copy()
        np.clip(q[3:], self.lower, self.upper, out=q[3:])
        return q

    def within_limits(self, q: Any, tol: float = 0.0) -> bool:
        """True when every arm joint lies in ``[lower - tol, upper + tol]``."""
        th = self._q(q)[3:]
        return bool(np.all(th >= self.lower - tol) and np.all(th <= self.upper + tol))

    def limit_margin(self, q: Any) -> float:
        """Smallest distance (rad or m) of an arm joint to its nearest limit; negative when a
        joint is outside its limits."""
        th = self._q(q)[3:]
        return float(np.min(np.minimum(th - self.lower, self.upper - th)))

    def S(self, phi: float) -> FloatArray:
        """Input matrix ``S(phi)`` with ``q_dot = S(phi) u`` (paper eq. 2), shape
        ``(3 + n, nu)``.

        diff_drive: ``u = (v, omega, theta_dot)``, ``S = [[cos phi, 0], [sin phi, 0], [0, 1]]``
        (+) ``I_n``; omni: ``S = I``; none: the base rows are zero.
        """
        n, k = self.n_arm, self.drive.nu
        S = np.zeros((3 + n, k + n))
        S[3:, k:] = np.eye(n)
        S[:3, :k] = self.drive.S(phi)
        return S

    def integrate(self, q: Any, u: Any, dt: float = 1.0) -> FloatArray:
        """Configuration after applying the whole-body input ``u`` (see :meth:`S`) for ``dt``.

        The differential-drive base follows the exact arc of constant ``(v, omega)``; joint
        limits are not applied (see :meth:`clamp`).
        """
        q = self._q(q).copy()
        u = np.asarray(u, dtype=np.float64)
        if u.shape != (self.nu,):
            raise InputError(f"expected u of shape ({self.nu},), got {u.shape}", field="u")
        k = self.drive.nu
        q[3:] += dt * u[k:]
        q[:3] = self.drive.integrate(q[0], q[1], q[2], u[:k], dt)
        return q

    # -- forward kinematics ------------------------------------------------------------------

    def frame_id(self, frame_name: str) -> int:
        """pinocchio frame index of ``frame_name`` in :attr:`model`; RobotError if unknown."""
        fid = self._frame_ids.get(frame_name)
        if fid is None:
            if not self.model.existFrame(frame_name):
                raise RobotError(
                    f"{self.name}: unknown frame {frame_name!r} "
                    f"(links: {', '.join(self.link_names)})"
                )
            fid = self._frame_ids[frame_name] = self.model.getFrameId(frame_name)
        return fid

    @property
    def link_names(self) -> list[str]:
        """Names of the links (pinocchio BODY frames) of the reduced model."""
        return [name for name, _ in self._bodies]

    @staticmethod
    def _compose(x: float, y: float, phi: float, T_base_frame: pin.SE3) -> Pose:
        """``T_world_frame = planar(x, y, phi) @ T_base_frame`` as a 4x4 matrix."""
        return planar_pose(x, y, phi) @ T_base_frame.homogeneous

    def hand_pose(self, q: Any) -> FloatArray:
        """``T_world_hand`` (4x4) at configuration ``q``."""
        q = self._q(q)
        pin.forwardKinematics(self.model, self.data, self.model_q(q[3:]))
        T_base_hand = pin.updateFramePlacement(self.model, self.data, self._hand_id)
        return self._compose(q[0], q[1], q[2], T_base_hand)

    def hand_pose_base(self, theta: Any) -> FloatArray:
        """``T_base_hand`` (4x4) for arm angles ``theta``."""
        pin.forwardKinematics(self.model, self.data, self.model_q(self._theta(theta)))
        return pin.updateFramePlacement(self.model, self.data, self._hand_id).homogeneous

    def frame_pose(self, q: Any, frame_name: str) -> FloatArray:
        """``T_world_<frame_name>`` (4x4): any link or frame, e.g. the camera or laser."""
        q = self._q(q)
        fid = self.frame_id(frame_name)
        pin.forwardKinematics(self.model, self.data, self.model_q(q[3:]))
        T_base_frame = pin.updateFramePlacement(self.model, self.data, fid)
        return self._compose(q[0], q[1], q[2], T_base_frame)

    def frame_pose_base(self, theta: Any, frame_name: str) -> FloatArray:
        """``T_base_<frame_name>`` (4x4) for arm angles ``theta``."""
        fid = self.frame_id(frame_name)
        pin.forwardKinematics(self.model, self.data, self.model_q(self._theta(theta)))
        return pin.updateFramePlacement(self.model, self.data, fid).homogeneous

    def camera_pose(self, q: Any) -> FloatArray:
        """``T_world_camera``: the camera optical frame (x right, y down, z forward)."""
        if self.camera_frame is None:
            raise RobotError(f"{self.name}: the robot spec names no camera_frame")
        return self.frame_pose(q, self.camera_frame)

    def laser_pose(self, q: Any) -> FloatArray:
        """``T_world_laser``: the laser scan frame (x forward, scan plane xy)."""
        if self.laser_frame is None:
            raise RobotError(f"{self.name}: the robot spec names no laser_frame")
        return self.frame_pose(q, self.laser_frame)

    def link_poses(self, q: Any) -> dict[str, FloatArray]:
        """``{link name: T_world_link}`` for every link of the reduced model (locked links
        included), for collision checking and display."""
        q = self._q(q)
        pin.framesForwardKinematics(self.model, self.data, self.model_q(q[3:]))
        T_world_base = planar_pose(q[0], q[1], q[2])
        oMf = self.data.oMf
        T_base_links = np.array([oMf[i].homogeneous for _, i in self._bodies])
        T_world_links = T_world_base @ T_base_links
        return {name: T_world_links[k] for k, (name, _) in enumerate(self._bodies)}

    # -- Jacobians ---------------------------------------------------------------------------

    def arm_jacobian(self, theta: Any) -> FloatArray:
        """``J_m(theta)`` (6, n): hand twist ``(v, omega)`` per joint rate, in base axes, ``v``
        the velocity of the hand point (pinocchio LOCAL_WORLD_ALIGNED of the arm model)."""
        J = pin.computeFrameJacobian(
            self.model, self.data, self.model_q(self._theta(theta)), self._hand_id, _LWA
        )
        return J if self._perm is None else J[:, self._perm]

    def _world_parts(self, q: FloatArray) -> tuple[FloatArray, float, float]:
        """Arm Jacobian in world axes (6, n) and the hand position relative to the base
        origin, in world axes (rx, ry)."""
        J = pin.computeFrameJacobian(
            self.model, self.data, self.model_q(q[3:]), self._hand_id, _LWA
        )
        if self._perm is not None:
            J = J[:, self._perm]
        p = self.data.oMf[self._hand_id].translation
        c, s = math.cos(q[2]), math.sin(q[2])
        Jw = np.empty_like(J)
        Jw[0::3] = c * J[0::3] - s * J[1::3]
        Jw[1::3] = s * J[0::3] + c * J[1::3]
        Jw[2::3] = J[2::3]
        return Jw, c * p[0] - s * p[1], s * p[0] + c * p[1]

    def base_jacobian(self, q: Any) -> FloatArray:
        """(6, 3) Jacobian of the hand twist (world axes) w.r.t. the planar base velocity
        ``(x_dot, y_dot, phi_dot)`` expressed in the world frame."""
        _, rx, ry = self._world_parts(self._q(q))
        Jb = np.zeros((6, 3))
        Jb[0, 0] = Jb[1, 1] = Jb[5, 2] = 1.0
        Jb[0, 2], Jb[1, 2] = -ry, rx
        return Jb

    def whole_body_jacobian_full(self, q: Any) -> FloatArray:
        """(6, 3 + n) Jacobian of the hand twist (world axes) w.r.t.
        ``q_dot = (x_dot, y_dot, phi_dot, theta_dot)``, ignoring any nonholonomic constraint."""
        q = self._q(q)
        Jw, rx, ry = self._world_parts(q)
        J = np.zeros((6, self.nq))
        J[:, 3:] = Jw
        J[0, 0] = J[1, 1] = J[5, 2] = 1.0
        J[0, 2], J[1, 2] = -ry, rx
        return J

    def whole_body_jacobian(self, q: Any) -> FloatArray:
        """Whole-body Jacobian ``J_full(q) S(phi)`` (6, nu) of paper eq. 2, world axes.

        Columns: diff_drive ``(v, omega, theta_dot)`` with ``v`` the forward speed; omni
        ``(x_dot, y_dot, phi_dot, theta_dot)``; none ``theta_dot``.
        """
        q = self._q(q)
        Jw, rx, ry = self._world_parts(q)
        k = self.drive.nu
        J = np.zeros((6, k + self.n_arm))
        J[:, k:] = Jw
        if k:  # the hand moves with the base: planar velocity, then the lever arm of phi_dot
            B = self.drive.S(q[2])
            J[0, :k] = B[0] - ry * B[2]
            J[1, :k] = B[1] + rx * B[2]
            J[5, :k] = B[2]
        return J

    # -- inverse kinematics ------------------------------------------------------------------

    def ik(
        self,
        T_world_hand_target: Any,
        q0: Any,
        *,
        move_base: bool = False,
        position_only: bool = False,
        tol: float = 1e-4,
        max_iter: int = 200,
        damping: float = 1e-3,
        max_step: float = 0.5,
    ) -> tuple[FloatArray, bool, float]:
        """Damped least-squares IK towards ``T_world_hand_target`` (4x4) starting at ``q0``.

        The pose error is ``log6(T_world_hand^-1 T_world_hand_target)`` (hand frame), or the
        position difference in world axes when ``position_only``.  Only the arm moves unless
        ``move_base`` (then ``x, y, phi`` move too, holonomically: a pose, not a motion -- a
        differential drive can reach any planar pose).  Joint limits are enforced at every
        step; joints pressed against a limit are dropped from the step.  ``max_step`` bounds
        the norm of each step of ``q``.

        Returns ``(q, converged, error)``; ``error`` is the norm of the final error (the 6-vector
        mixing metres and radians, or metres when ``position_only``); ``converged`` is
        ``error < tol``.
        """
        T_world_target = np.asarray(T_world_hand_target, dtype=np.float64)
        if T_world_target.shape != (4, 4) or not np.all(np.isfinite(T_world_target)):
            raise InputError("target must be a finite 4x4 matrix", field="T_world_hand_target")
        q = self._q(q0)
        if not np.all(np.isfinite(q)):
            raise InputError("q0 must be finite", field="q0")
        if move_base and self.base == "none":
            raise RobotError(f"{self.name}: move_base=True but the robot has no mobile base")
        q = self.clamp(q)
        target = pin.SE3(T_world_target[:3, :3], T_world_target[:3, 3])
        lo = np.concatenate(([-np.inf] * 3, self.lower))
        hi = np.concatenate(([np.inf] * 3, self.upper))
        cols = slice(0, self.nq) if move_base else slice(3, self.nq)
        eye = np.eye(3 if position_only else 6)
        lo, hi = lo[cols], hi[cols]
        best_q, best_err, best_it = q.copy(), math.inf, 0
        for it in range(max_iter + 1):
            Jfull = self.whole_body_jacobian_full(q)  # also updates oMf[hand]
            T_world_hand = pin.SE3(planar_pose(q[0], q[1], q[2])) * self.data.oMf[self._hand_id]
            if position_only:
                err = target.translation - T_world_hand.translation
                J = Jfull[:3, cols]
            else:
                iMd = T_world_hand.actInv(target)
                err = pin.log6(iMd).vector  # in hand axes
                Rt = T_world_hand.rotation.T
                J_hand = np.vstack((Rt @ Jfull[:3, cols], Rt @ Jfull[3:, cols]))  # hand axes
                J = pin.Jlog6(iMd.inverse()) @ J_hand
            err_norm = float(np.linalg.norm(err))
            if err_norm < best_err * (1.0 - 1e-3):
                best_it = it
            if err_norm < best_err:
                best_q, best_err = q.copy(), err_norm
            if err_norm < tol:
                return q, True, err_norm
            if it == max_iter or it - best_it > _IK_STALL:
                break
            # damping fades out near the solution: Gauss-Newton convergence at the end
            A = (damping * min(1.0, err_norm / _IK_DAMP_SCALE)) * eye
            dq = J.T @ np.linalg.solve(J @ J.T + A, err)
            qc = q[cols]
            blocked = ((qc <= lo) & (dq < 0)) | ((qc >= hi) & (dq > 0))
            if blocked.any():  # drop joints pushed against a limit, solve again
                J = J.copy()
                J[:, blocked] = 0.0
                dq = J.T @ np.linalg.solve(J @ J.T + A, err)
            norm = float(np.linalg.norm(dq))
            if norm > max_step:
                dq *= max_step / norm
            q[cols] = np.clip(qc + dq, lo, hi)
        return best_q, False, best_err
