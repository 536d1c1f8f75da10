"""Simulated direct teaching: a person leads the robot's hand and base to open a piece of furniture.

In: a robot, a :class:`~imfurn.sim.furniture.Furniture` placed in the ``world`` frame, the kind's
articulation (``board`` frame) and the opening to teach.  Out (:func:`simulate_teaching`): the
robot's :class:`~imfurn.models.TeachLog` — every :data:`PERIOD` s the joint angles by name, the
wheel odometry ``(x, y, phi)`` (``T_teach_base``) and the gripper opening — and the
:class:`TeachTruth` (``world`` frame).  The same seed gives the same session.

Modules: :mod:`~.teaching` (the entry point), :mod:`~.phases` (approach, insert, handle, release,
return), :mod:`~.grasp`, :mod:`~.reaching`, :mod:`~.driving`, :mod:`~.clearance`,
:mod:`~.recorder` and :mod:`~.odometry` (the robot being led), :mod:`~.style`, :mod:`~.view`,
:mod:`~.truth`.
"""

from __future__ import annotations

from imfurn.sim.teacher.grasp import PRE_GRASP
from imfurn.sim.teacher.odometry import OdometryModel
from imfurn.sim.teacher.recorder import PERIOD, Unreachable
from imfurn.sim.teacher.style import TeacherStyle
from imfurn.sim.teacher.teaching import simulate_teaching
from imfurn.sim.teacher.truth import TeachTruth, phases_from_labels

__all__ = [
    "PERIOD",
    "PRE_GRASP",
    "OdometryModel",
    "TeacherStyle",
    "TeachTruth",
    "Unreachable",
    "phases_from_labels",
    "simulate_teaching",
]
