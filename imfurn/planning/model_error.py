"""``P(x_h)`` of eq. (3) from the IM-model's own uncertainty.

In: the planner's :class:`~imfurn.planning.manipulability.ErrorModel` (the robot's base slip
and its sensing of the handle) and an :class:`~imfurn.models.IMModel` with its
:class:`~imfurn.models.ModelUncertainty` (furniture frame).  Out: the error model widened by
what the model does not know, so that a less certain model asks for a posture with more room
to recover.  The hand's position error from the model is the grasp's, plus, averaged over the
opening, what the articulation's error does to the held point: a prismatic axis off by
``a`` moves it ``a s`` after ``s`` metres, a hinge off by ``h`` moves it by up to ``h``.  The
error model stays isotropic per part (C integrates over the same sigma points), so the
model's share is its mean variance per axis.
"""

from __future__ import annotations

import math

import numpy as np

from imfurn.models import IMModel
from imfurn.planning.manipulability import ErrorModel

__all__ = ["model_error"]


def model_error(base: ErrorModel, model: IMModel) -> ErrorModel:
    """``base`` widened by ``model.uncertainty`` (``base`` itself for a model without one)."""
    unc = model.uncertainty
    if unc is None:
        return base
    pos_var = float(np.trace(unc.grasp)) / 3.0
    rot_var = 0.0
    art = model.articulation
    travel = abs(art.q_range[1] - art.q_range[0])
    if unc.axis is not None:
        # the held point's error grows linearly with the travel: its mean square is a² s² / 3
        mean_axis = float(np.trace(unc.axis)) / 2.0
        pos_var += mean_axis * travel**2 / 3.0
        rot_var += mean_axis
    if unc.hinge is not None:
        pos_var += float(np.trace(unc.hinge)) / 2.0 + float(unc.radius or 0.0) / 3.0
        rot_var += unc.heading_sd**2
    return base.model_copy(
        update={
            "sensing_xyz": math.sqrt(base.sensing_xyz**2 + pos_var),
            "sensing_rot": math.sqrt(base.sensing_rot**2 + rot_var),
        }
    )
