"""The planner's input checks: where the furniture stands, how far to open it, where the robot
starts.

In: what a caller hands :meth:`~imfurn.planning.planner.Planner.plan` (a furniture pose as a
4x4 matrix or ``(X, Y, YAW)``, a target opening, configurations).  Out: ``T_world_furniture``
(world frame), the opening in the joint's unit, a checked ``q``; an
:class:`~imfurn.errors.InputError` naming the field otherwise.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from imfurn._types import Config, Pose
from imfurn.errors import InputError
from imfurn.geometry import planar_pose, rigid_problem
from imfurn.limits import MAX_WORLD_COORD
from imfurn.models import IMModel

__all__ = [
    "MAX_OPENING",
    "MAX_START_DISTANCE",
    "MAX_STEPS",
    "MAX_WORLD_COORD",
    "as_q",
    "check_start",
    "check_target_opening",
    "furniture_pose",
]

#: farthest the robot may start from the furniture frame's origin (m, horizontally): the
#: approach drives and checks the whole way, so its cost grows with the distance
MAX_START_DISTANCE = 100.0
#: largest opening the planner is asked for, by joint type (rad for revolute, m for prismatic)
MAX_OPENING = {"revolute": math.pi, "prismatic": 3.0}
#: most opening steps
MAX_STEPS = 10_000


def furniture_pose(model: IMModel, pose: Any, *, field: str = "furniture_pose") -> Pose:
    """``T_world_furniture`` from a 4x4 matrix or ``(X, Y, YAW)``.

    With ``(X, Y, YAW)`` the frame stands at ``(X, Y)`` turned by ``YAW`` about z, at the
    model's grasp height ``T_teach_furniture[2, 3]`` (heights are absolute).  A matrix must be
    rigid with a vertical z axis.  Either must stand within :data:`MAX_WORLD_COORD` of the
    origin.  Raises :class:`~imfurn.errors.InputError` naming ``field``.
    """
    arr = np.asarray(pose, dtype=np.float64)
    if arr.shape == (3,):
        if not np.all(np.isfinite(arr)):
            raise InputError("furniture pose (X, Y, YAW) must be finite", field=field)
        x, y, yaw = (float(v) for v in arr)
        T_world_furniture = planar_pose(x, y, yaw)
        T_world_furniture[2, 3] = float(model.T_teach_furniture[2, 3])
    elif arr.shape == (4, 4) and np.all(np.isfinite(arr)):
        why = rigid_problem(arr)
        if why is not None:
            raise InputError(f"furniture pose is not a rigid transform: {why}", field=field)
        if arr[2, 2] < 1.0 - 1e-6:
            raise InputError("the furniture frame's z axis must point up", field=field)
        T_world_furniture = arr.copy()
    else:
        raise InputError(
            f"furniture pose must be (X, Y, YAW) or a finite 4x4 matrix, got shape {arr.shape}",
            field=field,
        )
    if float(np.max(np.abs(T_world_furniture[:2, 3]))) > MAX_WORLD_COORD:
        raise InputError(
            f"furniture position must lie within {MAX_WORLD_COORD:g} m of the world origin, "
            f"got ({T_world_furniture[0, 3]:g}, {T_world_furniture[1, 3]:g})",
            field=field,
        )
    return T_world_furniture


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


def check_start(T_world_furniture: Pose, xy: Any, *, field: str = "q0") -> None:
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


def as_q(q: Any, nq: int, field: str) -> Config:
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
