"""Checks of a session manifest that name the exact bad value: the log's samples and the camera
before pydantic sees them, the logged joints against the robot's URDF after.

In: the manifest as parsed JSON, or a validated session and its robot.  Out: nothing, or a
:class:`~imfurn.errors.FormatError` naming the file, the dotted field (``log.samples.x``,
``camera.fx``, ``log.samples.joints.<name>``) and the sample index.  Odometry ``(x, y, phi)``
is ``T_teach_base``; only its numbers are checked here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from imfurn.errors import FormatError
from imfurn.io.session_format import (
    CAMERA_FIELDS,
    JOINT_LIMIT_TOLERANCE_M,
    JOINT_LIMIT_TOLERANCE_RAD,
)
from imfurn.robot import MobileManipulator

if TYPE_CHECKING:
    from imfurn.io.session import TeachSession

__all__ = [
    "check_joint_limits",
    "check_joint_names",
    "limit_violation",
    "prevalidate_camera",
    "prevalidate_log",
]


def _not_a_number(v: Any) -> bool:
    return isinstance(v, bool) or not isinstance(v, (int, float))


def prevalidate_log(data: Any, source: str) -> None:
    """Precise errors for the log's samples: numbers, NaN odometry, time order, joint names."""
    if not isinstance(data, Mapping):
        raise FormatError("the manifest must be a JSON object", source=source)
    log = data.get("log")
    if not isinstance(log, Mapping):
        raise FormatError("missing or not an object", source=source, field="log")
    _check_period(log.get("period"), source)
    samples = log.get("samples")
    if not isinstance(samples, list) or len(samples) < 2:
        raise FormatError(
            "must be a list of at least 2 samples", source=source, field="log.samples"
        )
    names0: set[str] | None = None
    prev_t = -math.inf
    for i, s in enumerate(samples):
        if not isinstance(s, Mapping):
            raise FormatError(
                "a sample must be an object", source=source, field="log.samples", index=i
            )
        _check_odometry(s, i, source)
        t = float(s["t"])
        if t <= prev_t:
            raise FormatError(
                f"time {t} s does not increase (sample {i - 1} was at {prev_t} s)",
                source=source,
                field="log.samples.t",
                index=i,
            )
        prev_t = t
        names0 = _check_joints(s.get("joints"), names0, i, source)
        _check_gripper(s.get("gripper"), i, source)


def _check_period(period: Any, source: str) -> None:
    if _not_a_number(period):
        raise FormatError(
            f"{'missing' if period is None else repr(period) + ' is not a number'} (s)",
            source=source,
            field="log.period",
        )
    if not (math.isfinite(period) and period > 0):
        raise FormatError(
            f"sampling period {period} s must be finite and > 0", source=source, field="log.period"
        )


def _check_odometry(sample: Mapping[str, Any], i: int, source: str) -> None:
    """The sample's time and odometry ``(x, y, phi)``: finite numbers."""
    for key in ("t", "x", "y", "phi"):
        v = sample.get(key)
        if _not_a_number(v):
            raise FormatError(
                f"{'missing' if v is None else repr(v) + ' is not a number'}",
                source=source,
                field=f"log.samples.{key}",
                index=i,
            )
        if not math.isfinite(v):
            what = "odometry" if key != "t" else "time"
            raise FormatError(
                f"{what} value {v} is not finite",
                source=source,
                field=f"log.samples.{key}",
                index=i,
            )


def _check_joints(joints: Any, names0: set[str] | None, i: int, source: str) -> set[str]:
    """Finite joint values, the same names as sample 0; returns sample 0's names."""
    if not isinstance(joints, Mapping) or not joints:
        raise FormatError("missing or empty", source=source, field="log.samples.joints", index=i)
    for name, v in joints.items():
        if _not_a_number(v) or not math.isfinite(v):
            raise FormatError(
                f"joint value {v!r} is not a finite number",
                source=source,
                field=f"log.samples.joints.{name}",
                index=i,
            )
    if names0 is None:
        return set(joints)
    if set(joints) != names0:
        diff = sorted(set(joints) ^ names0)
        raise FormatError(
            f"joint names differ from sample 0 ({', '.join(diff)})",
            source=source,
            field=f"log.samples.joints.{diff[0]}",
            index=i,
        )
    return names0


def _check_gripper(g: Any, i: int, source: str) -> None:
    if g is not None and (_not_a_number(g) or not math.isfinite(g) or g < 0):
        raise FormatError(
            f"gripper opening {g!r} must be a finite number >= 0 (m) or null",
            source=source,
            field="log.samples.gripper",
            index=i,
        )


def prevalidate_camera(data: Mapping[str, Any], source: str) -> None:
    """Every intrinsic stated, as a finite number: a real robot's bundle has no default camera."""
    cam = data.get("camera")
    if not isinstance(cam, Mapping):
        raise FormatError(
            f"missing or not an object (state {', '.join(CAMERA_FIELDS)})",
            source=source,
            field="camera",
        )
    for key in CAMERA_FIELDS:
        if key not in cam:
            raise FormatError(
                "missing: the camera intrinsics have no default (pixels; width and height of "
                "the images)",
                source=source,
                field=f"camera.{key}",
            )
        v = cam[key]
        if _not_a_number(v):
            raise FormatError(f"{v!r} is not a number", source=source, field=f"camera.{key}")
        if not math.isfinite(v):
            raise FormatError(f"{v} is not finite", source=source, field=f"camera.{key}")


def limit_violation(
    robot: MobileManipulator, name: str, values: np.ndarray
) -> tuple[int, str] | None:
    """``(index, reason)`` of the first of ``values`` of joint ``name`` outside its URDF limits
    by more than the tolerance; None when all are within (or the joint has no 1-dof limits)."""
    full = robot.full_model
    if name == "universe" or not full.existJointName(name):
        return None
    j = full.joints[full.getJointId(name)]
    if j.nq != 1:
        return None
    lo, hi = float(full.lowerPositionLimit[j.idx_q]), float(full.upperPositionLimit[j.idx_q])
    prismatic = j.shortname().startswith("JointModelP")
    tol, unit = (JOINT_LIMIT_TOLERANCE_M, "m") if prismatic else (JOINT_LIMIT_TOLERANCE_RAD, "rad")
    v = np.asarray(values, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        bad = ~((v >= lo - tol) & (v <= hi + tol))
    if not bad.any():
        return None
    i = int(np.flatnonzero(bad)[0])
    return i, (
        f"joint {name!r} = {v[i]:g} {unit} is outside its URDF limits [{lo:g}, {hi:g}] by more "
        f"than the {tol:g} {unit} allowed (robot {robot.name!r})"
    )


def check_joint_limits(session: TeachSession, robot: MobileManipulator, source: str) -> None:
    """Every logged value within the URDF's limits, up to the documented tolerance."""
    samples = session.log.samples
    for name in samples[0].joints:
        hit = limit_violation(robot, name, np.array([s.joints[name] for s in samples]))
        if hit is not None:
            raise FormatError(
                hit[1], source=source, field=f"log.samples.joints.{name}", index=hit[0]
            )


def check_joint_names(session: TeachSession, robot: MobileManipulator, source: str) -> None:
    """Every logged joint must exist in the URDF; every arm joint must be logged."""
    urdf = set(list(robot.full_model.names)[1:])
    s0 = session.log.samples[0].joints
    for name in s0:
        if name not in urdf:
            raise FormatError(
                f"joint {name!r} is not in the robot's URDF ({robot.spec.urdf_path().name}; "
                f"robot {robot.name!r})",
                source=source,
                field=f"log.samples.joints.{name}",
                index=0,
            )
    for name in robot.arm_joint_names:
        if name not in s0:
            raise FormatError(
                f"arm joint {name!r} of robot {robot.name!r} is not logged",
                source=source,
                field=f"log.samples.joints.{name}",
                index=0,
            )
