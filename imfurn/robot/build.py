"""The pinocchio model of a :class:`~imfurn.robot.spec.RobotSpec`, checked against its URDF.

In: a spec.  Out: an :class:`ArmModel`: the URDF's full model, the reduced model with every
joint but the arm's locked (its world frame is the robot's **base** frame), the spec's extra
frames added, the arm's limits and rest posture in the spec's ``arm_joints`` order and the
indices between that order and pinocchio's tree order.  Every name and value of the spec
that the URDF contradicts is a :class:`~imfurn.errors.RobotError` naming the field; every arm
joint imfurn cannot move is named in one message, in the URDF's words.

The arm's configuration ``theta`` has one number per joint (an angle or a length) whatever the
joint: a URDF ``continuous`` joint, which pinocchio stores as ``(cos, sin)`` (``nq = 2``,
``nv = 1``), is one angle here and is turned into pinocchio's coordinates with
``pin.integrate`` from ``pin.neutral`` (:class:`ArmIndex`).  A continuous joint has no limits in
its URDF; imfurn gives it :data:`CONTINUOUS_RANGE` (two turns) unless ``joint_limits`` says
otherwise, and never wraps its angle, so a motion through +-pi stays continuous.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from imfurn._types import FloatArray
from imfurn.errors import RobotError
from imfurn.robot.spec import RobotSpec

__all__ = ["CONTINUOUS_RANGE", "ArmIndex", "ArmModel", "build_arm_model", "urdf_joint_type"]

CONTINUOUS_RANGE = 2.0 * math.pi
"""``theta`` range ``[-CONTINUOUS_RANGE, CONTINUOUS_RANGE]`` (rad) of a continuous joint without
``joint_limits``: from any angle in ``[-pi, pi]`` it turns the short way to any other."""

# pinocchio's joint model -> the URDF's word for it
_URDF_TYPES = {
    "JointModelFreeFlyer": "floating",
    "JointModelPlanar": "planar",
    "JointModelSpherical": "spherical",
    "JointModelSphericalZYX": "spherical",
    "JointModelTranslation": "translation",
}


def urdf_joint_type(joint: Any) -> str:
    """The URDF type of a pinocchio joint model: ``revolute``, ``continuous``, ``prismatic``,
    ``floating``, ``planar`` (pinocchio's own name for anything else)."""
    short = str(joint.shortname())
    if short in _URDF_TYPES:
        return _URDF_TYPES[short]
    if short.startswith(("JointModelRUB", "JointModelRevoluteUnbounded")):
        return "continuous"
    if short.startswith(("JointModelR", "JointModelRevolute")):
        return "revolute"
    if short.startswith(("JointModelP", "JointModelPrismatic")):
        return "prismatic"
    return short


@dataclass(frozen=True)
class ArmIndex:
    """Where the arm joints (spec order) sit in a pinocchio model, and ``theta`` -> ``q``.

    ``q_idx`` / ``v_idx`` are each joint's first configuration / velocity index; ``nq`` its
    number of configuration coordinates (1, or 2 for a continuous joint).
    """

    model: pin.Model
    q_idx: np.ndarray
    v_idx: np.ndarray
    nq: np.ndarray

    @property
    def one_coordinate(self) -> bool:
        """Whether every arm joint has a single configuration coordinate (``q[q_idx] = theta``)."""
        return bool(np.all(self.nq == 1))

    @property
    def continuous(self) -> np.ndarray:
        """Mask (spec order) of the joints whose configuration is ``(cos, sin)``."""
        return self.nq == 2

    def configuration(self, theta: FloatArray, q_ref: FloatArray) -> FloatArray:
        """The model's configuration with the arm at ``theta`` and every other joint as in
        ``q_ref`` (where the arm joints must be at their neutral value)."""
        if self.one_coordinate:
            q = q_ref.copy()
            q[self.q_idx] = theta
            return q
        v = np.zeros(self.model.nv)
        v[self.v_idx] = theta
        return pin.integrate(self.model, q_ref, v)

    def theta(self, q: FloatArray, q_ref: FloatArray) -> FloatArray:
        """The arm's ``theta`` in configuration ``q`` (continuous joints in ``(-pi, pi]``)."""
        if self.one_coordinate:
            return np.asarray(q, dtype=np.float64)[self.q_idx].copy()
        return pin.difference(self.model, q_ref, q)[self.v_idx]


def arm_index(model: pin.Model, names: list[str] | tuple[str, ...]) -> ArmIndex:
    """The :class:`ArmIndex` of joints ``names`` (spec order) in ``model``."""
    joints = [model.joints[model.getJointId(n)] for n in names]
    return ArmIndex(
        model,
        np.array([j.idx_q for j in joints], dtype=np.intp),
        np.array([j.idx_v for j in joints], dtype=np.intp),
        np.array([j.nq for j in joints], dtype=np.intp),
    )


@dataclass(frozen=True)
class ArmModel:
    """What :func:`build_arm_model` returns (see the module docstring)."""

    full: pin.Model
    """The URDF's model with every joint (nothing locked)."""
    model: pin.Model
    """Reduced model (arm joints only, limits overridden by ``joint_limits``)."""
    locked_configuration: FloatArray
    """Configuration of ``full`` used for the locked joints (arm joints at 0)."""
    perm: np.ndarray | None
    """Jacobian column (pinocchio velocity index) of each arm joint in spec order, None when
    the orders agree."""
    inv: np.ndarray
    """Spec-order index of each tree-order arm joint (``argsort`` of the velocity indices)."""
    index: ArmIndex
    """The arm joints in the reduced model (``theta`` -> its ``q``)."""
    full_index: ArmIndex
    """The arm joints in the full model."""
    lower: FloatArray
    """Arm joint lower limits, spec order, read-only."""
    upper: FloatArray
    """Arm joint upper limits, spec order, read-only."""
    home: FloatArray
    """The arm's rest posture, spec order."""


def body_names(model: pin.Model) -> list[str]:
    """Names of the links (pinocchio BODY frames) of ``model``."""
    return [f.name for f in model.frames if f.type == pin.FrameType.BODY]


def build_arm_model(spec: RobotSpec) -> ArmModel:
    """Load the spec's URDF and build the reduced arm model (see the module docstring)."""
    path = spec.urdf_path()
    try:
        full = pin.buildModelFromUrdf(str(path))
    except (RuntimeError, ValueError) as exc:
        raise RobotError(f"{spec.source}: field 'urdf': cannot load {path}: {exc}") from exc
    joints = _JointLookup(full, spec.source, path)
    joints.check_arm_and_gripper(spec)
    joints.check_head(spec)
    q_ref = _locked_configuration(joints, spec)
    arm = set(spec.arm_joints)
    to_lock = [jid for jid in range(1, full.njoints) if full.names[jid] not in arm]
    model = pin.buildReducedModel(full, to_lock, q_ref) if to_lock else pin.Model(full)
    _add_extra_frames(model, spec)
    _check_named_frames(model, spec, path)
    index = arm_index(model, spec.arm_joints)
    idx = index.v_idx
    perm = None if np.array_equal(idx, np.arange(idx.size)) else idx
    inv = np.argsort(idx)
    lower, upper = _arm_limits(model, spec, index)
    home = _home_posture(spec, lower, upper)
    full_index = arm_index(full, spec.arm_joints)
    return ArmModel(full, model, q_ref, perm, inv, index, full_index, lower, upper, home)


class _JointLookup:
    """Joints of the full URDF model by name, an unknown name a RobotError naming ``field``."""

    def __init__(self, full: pin.Model, source: str, path: Path) -> None:
        self.full, self.source, self.path = full, source, path

    def joint(self, name: str, field: str) -> Any:
        full = self.full
        if name == "universe" or not full.existJointName(name):
            movable = list(full.names)[1:]
            raise RobotError(
                f"{self.source}: field {field!r}: joint {name!r} is not in {self.path.name} "
                f"(movable joints: {', '.join(movable) or 'none'})"
            )
        return full.joints[full.getJointId(name)]

    def check_arm_and_gripper(self, spec: RobotSpec) -> None:
        """Every arm joint a 1-dof joint of the URDF (every one that is not named at once),
        every gripper joint in the URDF."""
        bad = []
        for name in spec.arm_joints:
            j = self.joint(name, "arm_joints")
            if j.nv != 1:
                bad.append(f"{name!r} is a {urdf_joint_type(j)} joint")
        if bad:
            raise RobotError(
                f"{self.source}: field 'arm_joints': {len(bad)} joint(s) of {self.path.name} "
                f"are not 1-dof: {'; '.join(bad)}.  imfurn moves revolute, continuous and "
                "prismatic arm joints; take these out of 'arm_joints' (a floating or planar "
                "joint is the base's motion, which imfurn models itself: set 'base')"
            )
        for name in spec.gripper_joints:
            self.joint(name, "gripper_joints")

    def check_head(self, spec: RobotSpec) -> None:
        """Every head joint a revolute or prismatic joint of the URDF, its range inside the
        URDF's limits."""
        full = self.full
        for name, (lo, hi) in spec.head_joints.items():
            j = self.joint(name, "head_joints")
            if j.nq != 1:
                raise RobotError(
                    f"{self.source}: field 'head_joints': joint {name!r} is a "
                    f"{urdf_joint_type(j)} joint; a head joint must be revolute or prismatic"
                )
            ulo, uhi = full.lowerPositionLimit[j.idx_q], full.upperPositionLimit[j.idx_q]
            if lo < ulo - 1e-9 or hi > uhi + 1e-9:
                raise RobotError(
                    f"{self.source}: field 'head_joints': {name!r} range [{lo:g}, {hi:g}] leaves "
                    f"the URDF's limits [{ulo:g}, {uhi:g}]"
                )


def _locked_configuration(joints: _JointLookup, spec: RobotSpec) -> FloatArray:
    """Reference configuration of the locked joints: neutral, moved by ``locked_joints``."""
    full, src = joints.full, spec.source
    dv = np.zeros(full.nv)
    for name, value in spec.locked_joints.items():
        j = joints.joint(name, "locked_joints")
        if j.nv != 1:
            raise RobotError(
                f"{src}: field 'locked_joints': joint {name!r} is a {urdf_joint_type(j)} joint "
                f"with {j.nv} degrees of freedom; only 1-dof joints (revolute, continuous, "
                "prismatic) can be given a value: take it out of 'locked_joints' (it stays at "
                "its neutral)"
            )
        if j.nq == 1:
            lo, hi = full.lowerPositionLimit[j.idx_q], full.upperPositionLimit[j.idx_q]
            if not lo - 1e-9 <= value <= hi + 1e-9:
                raise RobotError(
                    f"{src}: field 'locked_joints': {name!r} = {value} is outside its "
                    f"URDF limits [{lo:g}, {hi:g}]"
                )
        dv[j.idx_v] = value
    return pin.integrate(full, pin.neutral(full), dv)


def _add_extra_frames(model: pin.Model, spec: RobotSpec) -> None:
    """Add the spec's ``extra_frames`` to ``model``, in order."""
    src = spec.source
    for fname, mount in spec.extra_frames.items():
        if model.existFrame(fname):
            raise RobotError(f"{src}: field 'extra_frames.{fname}': frame {fname!r} already exists")
        if not model.existFrame(mount.parent):
            raise RobotError(
                f"{src}: field 'extra_frames.{fname}.parent': unknown frame {mount.parent!r}"
            )
        pid = model.getFrameId(mount.parent)
        parent = model.frames[pid]
        placement = parent.placement * pin.SE3(mount.placement())
        model.addFrame(pin.Frame(fname, parent.parentJoint, pid, placement, pin.FrameType.OP_FRAME))


def _check_named_frames(model: pin.Model, spec: RobotSpec, path: Path) -> None:
    """The hand, camera and laser frames the spec names exist in ``model``."""
    for field in ("ee_frame", "camera_frame", "laser_frame"):
        fname = getattr(spec, field)
        if fname is not None and not model.existFrame(fname):
            raise RobotError(
                f"{spec.source}: field {field!r}: frame {fname!r} is not in {path.name} "
                f"(links: {', '.join(body_names(model))})"
            )


def _arm_limits(
    model: pin.Model, spec: RobotSpec, index: ArmIndex
) -> tuple[FloatArray, FloatArray]:
    """Arm limits in spec order after the ``joint_limits`` overrides (read-only), also written
    into ``model`` for the one-coordinate joints; a continuous joint takes
    :data:`CONTINUOUS_RANGE` unless overridden."""
    cont = index.continuous
    lower = np.where(cont, -CONTINUOUS_RANGE, model.lowerPositionLimit[index.q_idx])
    upper = np.where(cont, CONTINUOUS_RANGE, model.upperPositionLimit[index.q_idx])
    for name, (lo, hi) in spec.joint_limits.items():
        k = spec.arm_joints.index(name)
        lower[k], upper[k] = lo, hi
    one = ~cont
    lo_m, hi_m = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
    lo_m[index.q_idx[one]], hi_m[index.q_idx[one]] = lower[one], upper[one]
    model.lowerPositionLimit, model.upperPositionLimit = lo_m, hi_m
    lower.setflags(write=False)
    upper.setflags(write=False)
    return lower, upper


def _home_posture(spec: RobotSpec, lower: FloatArray, upper: FloatArray) -> FloatArray:
    """The spec's ``home``; missing joints at 0 clamped into the limits."""
    home = np.clip(np.zeros(len(spec.arm_joints)), lower, upper)
    for name, value in spec.home.items():
        k = spec.arm_joints.index(name)
        if not lower[k] <= value <= upper[k]:
            raise RobotError(
                f"{spec.source}: field 'home': {name!r} = {value} is outside its limits "
                f"[{lower[k]:g}, {upper[k]:g}]"
            )
        home[k] = value
    return home
