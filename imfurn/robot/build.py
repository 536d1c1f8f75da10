"""The pinocchio model of a :class:`~imfurn.robot.spec.RobotSpec`, checked against its URDF.

In: a spec.  Out: an :class:`ArmModel`: the URDF's full model, the reduced model with every
joint but the arm's locked (its world frame is the robot's **base** frame), the spec's extra
frames added, the arm's limits and rest posture in the spec's ``arm_joints`` order and the
permutation between that order and pinocchio's tree order.  Every name and value of the spec
that the URDF contradicts is a :class:`~imfurn.errors.RobotError` naming the field.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from imfurn._types import FloatArray
from imfurn.errors import RobotError
from imfurn.robot.spec import RobotSpec

__all__ = ["ArmModel", "build_arm_model"]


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
    """Tree-order index of each arm joint (spec order), None when the orders agree."""
    inv: np.ndarray
    """Spec-order index of each tree-order arm joint (``argsort`` of the tree indices)."""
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
    q_ref = _locked_configuration(joints, spec)
    arm = set(spec.arm_joints)
    to_lock = [jid for jid in range(1, full.njoints) if full.names[jid] not in arm]
    model = pin.buildReducedModel(full, to_lock, q_ref) if to_lock else pin.Model(full)
    _add_extra_frames(model, spec)
    _check_named_frames(model, spec, path)
    idx = np.array([model.joints[model.getJointId(n)].idx_q for n in spec.arm_joints])
    perm = None if np.array_equal(idx, np.arange(idx.size)) else idx
    inv = np.argsort(idx)
    lower, upper = _arm_limits(model, spec, idx, inv)
    home = _home_posture(spec, lower, upper)
    return ArmModel(full, model, q_ref, perm, inv, lower, upper, home)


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
        """Every arm joint a 1-dof joint of the URDF, every gripper joint in the URDF."""
        for name in spec.arm_joints:
            j = self.joint(name, "arm_joints")
            if j.nq != 1 or j.nv != 1:
                raise RobotError(
                    f"{self.source}: field 'arm_joints': joint {name!r} ({j.shortname()}) is not "
                    "a 1-dof revolute or prismatic joint"
                )
        for name in spec.gripper_joints:
            self.joint(name, "gripper_joints")


def _locked_configuration(joints: _JointLookup, spec: RobotSpec) -> FloatArray:
    """Reference configuration of the locked joints: neutral, moved by ``locked_joints``."""
    full, src = joints.full, spec.source
    dv = np.zeros(full.nv)
    for name, value in spec.locked_joints.items():
        j = joints.joint(name, "locked_joints")
        if j.nv != 1:
            raise RobotError(
                f"{src}: field 'locked_joints': joint {name!r} ({j.shortname()}) has "
                f"{j.nv} degrees of freedom; only 1-dof joints can be given a value"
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
    model: pin.Model, spec: RobotSpec, idx: np.ndarray, inv: np.ndarray
) -> tuple[FloatArray, FloatArray]:
    """Arm limits in spec order after the ``joint_limits`` overrides (read-only), also written
    into ``model``."""
    lower = model.lowerPositionLimit[idx].astype(np.float64)
    upper = model.upperPositionLimit[idx].astype(np.float64)
    for name, (lo, hi) in spec.joint_limits.items():
        k = spec.arm_joints.index(name)
        lower[k], upper[k] = lo, hi
    model.lowerPositionLimit = lower[inv]
    model.upperPositionLimit = upper[inv]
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
