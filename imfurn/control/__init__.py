"""Closed-loop control of the opening: what runs on the robot while the hand holds the handle.

In: the IM-model (the prior), the plan's nominal whole-body motion and, each control step, the
robot's sensed hand pose and grip force (world frame).  Out: the next commanded configuration.
:mod:`~imfurn.control.estimator` refits the articulation online;
:mod:`~imfurn.control.opening` runs the loop.  The simulated world it is tested in is
:mod:`imfurn.sim.closed_loop`.
"""

from imfurn.control.estimator import OnlineArticulation, PriorSpread
from imfurn.control.opening import LoopSettings, OpeningController, Sensed, StepResult

__all__ = [
    "LoopSettings",
    "OnlineArticulation",
    "OpeningController",
    "PriorSpread",
    "Sensed",
    "StepResult",
]
