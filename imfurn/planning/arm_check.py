"""The plan's own check of the arm: the robot's collision shapes against the furniture it knows.

In: the robot's :class:`~imfurn.planning.collision.RobotCollisionModel`, the
:class:`~imfurn.planning.task.TaskGeometry` (the IM-model placed in the **world**), a stream of
configurations ``q`` and the opening at each.  Out: the first pose at which a collision shape
of the robot enters what the model knows of the furniture (:meth:`TaskGeometry.known_boxes`:
the board at that opening, a drawer's pulled-out body, the carcass's front round the opening),
in words, or None.

The hand's own shapes (palm, fingers) are left out while the hand point is within
``contact_zone`` of the grasp at that opening: it holds the handle there, as the execution
check in :mod:`imfurn.sim.execute` assumes too.  This is what turns a plan whose approach
ranks its back-offs by link origins against the 2D map, or whose opening swings an elbow
through the carcass, into a failed plan instead of an "ok".
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from imfurn._types import Config
from imfurn.planning.collision import RobotCollisionModel
from imfurn.planning.task import TaskGeometry

__all__ = ["arm_collision"]


def arm_collision(
    col: RobotCollisionModel,
    task: TaskGeometry,
    stream: Sequence[Config],
    openings: Sequence[float],
    *,
    label: str,
    contact_zone: float = 0.10,
    margin: float = 0.0,
) -> str | None:
    """The first pose of ``stream`` (world configurations, the board at ``openings``) whose
    collision shapes come within ``margin`` (m; 0: touching) of the known furniture, as a
    reason naming the stream ``label``, the pose, the link and the part; None when none does."""
    robot = col.robot
    boxes: dict[float, list] = {}
    for j, (q, s) in enumerate(zip(stream, openings, strict=True)):
        q = np.asarray(q, dtype=np.float64)
        s = float(s)
        if s not in boxes:
            boxes[s] = task.known_boxes(s)
        grasp = task.hand_targets([s])[0][:3, 3]
        near = float(np.linalg.norm(robot.hand_pose(q)[:3, 3] - grasp)) < contact_zone
        d, what = col.box_distance(q, boxes[s], skip_hand=near, reach=margin + 0.01)
        if d <= margin and what is not None:
            return (
                f"{label} pose {j}: {what} ({-d * 100:.1f} cm inside)"
                if d < 0
                else f"{label} pose {j}: {what} (within {margin * 100:.1f} cm)"
            )
    return None
