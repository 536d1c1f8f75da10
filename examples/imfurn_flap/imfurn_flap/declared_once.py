"""The flap kind declared once, as a class (the style of the built-in kinds): the same kind as
:mod:`imfurn_flap`, whose fit and ground truth it reuses.  Not an entry point of its own: a
package exposes one style of the kind (register this module instead of ``imfurn_flap`` to use
it)."""

from __future__ import annotations

import numpy as np

import imfurn_flap
from imfurn.geometry import revolute_motion
from imfurn.models import Articulation, BoardGeometry
from imfurn.plugin import Kind, register_kind
from imfurn.plugin.scoring import KindFit, Track


@register_kind
class Flap(Kind):
    name = "flap"
    joint_type = "revolute"
    description = "a flap: the front board turns about a horizontal hinge at one edge"
    examples = ["oven door", "bureau flap", "lift-up cabinet door"]
    motion = "circular arc in a vertical plane about a horizontal axis"
    priors = imfurn_flap.PRIORS
    variants = ["bottom", "top"]
    prior_weight = 0.3
    moves = "swings"
    pulls_out_cavity = False
    handle = "horizontal_bar"
    handle_place = "free_edge"

    def fit(self, track: Track) -> KindFit:
        return imfurn_flap.fit(track)  # the body of imfurn_fit, without the guard

    def board_motion(self, articulation: Articulation, q: float) -> np.ndarray:
        return revolute_motion(articulation.axis, articulation.origin, q)

    def articulation_for_board(self, board: BoardGeometry) -> Articulation:
        return imfurn_flap.articulation_for_board(board)
