"""imfurn kind ``drawer``: the front board slides out horizontally, along its own normal.

Prior knowledge (Table I of the paper: "pulling horizontal back or front trajectory"): the hand
moves on a horizontal straight line, along the direction from which it approached the board,
by a few centimetres up to about a metre, out of the furniture (against the approach).
"""

from __future__ import annotations

import numpy as np

from imfurn.geometry import prismatic_motion
from imfurn.models import Articulation, BoardGeometry
from imfurn.plugin import Kind, register_kind
from imfurn.plugin.primitives import (
    half_normal_log_prior,
    horizontal_line,
    level_line_reason,
    square_to_board,
)
from imfurn.plugin.scoring import KindFit, Track, direction_known

KIND = "drawer"
PRIORS = {
    "min_travel": 0.05,  # m: a taught opening lets something in
    "max_travel": 1.0,  # m: no drawer runs further
    "max_elevation_deg": 10.0,  # the runners are horizontal
    "max_approach_angle_deg": 15.0,  # the pull is along the board normal
    "approach_sigma_deg": 6.0,
    "square_sigma_deg": 0.5,  # how square the motion is to the board (estimation prior)
}


@register_kind
class Drawer(Kind):
    name = KIND
    joint_type = "prismatic"
    description = "a drawer or pull-out: the front board slides perpendicular to itself"
    examples = ["cabinet drawer", "closet", "pull-out shelf"]
    motion = "horizontal straight line along the board normal (pull out / push in)"
    priors = PRIORS
    prior_weight = 1.0
    moves = "slides_out"  # along the board's normal
    pulls_out_cavity = True  # the drawer box comes out with the front
    handle = "horizontal_bar"
    handle_place = "centred"

    def fit(self, track: Track) -> KindFit:
        fit = horizontal_line(track)
        angle = fit.params.get("approach_angle_deg")
        reason = level_line_reason(fit, PRIORS, "drawer", "drawers", track.threshold)
        into = float(fit.axis @ track.approach) if direction_known(track) else None
        if reason is not None:
            fit.reason = reason
        elif into is not None and into > 0:
            # the line's axis points the way the hand moved: a drawer comes out towards the
            # person, against the approach, never further in
            fit.reason = "the hand moves into the furniture; a drawer is pulled out of it"
        elif (
            angle is not None
            and track.approach_confidence >= 0.5
            and angle > PRIORS["max_approach_angle_deg"]
        ):
            fit.reason = (
                f"the line is {angle:.0f}° off the approach direction; a drawer moves along it"
            )
        if angle is not None:
            fit.log_prior = half_normal_log_prior(
                angle, PRIORS["approach_sigma_deg"], track.approach_confidence
            )
        return square_to_board(track, fit, across=False, kind_sigma_deg=PRIORS["square_sigma_deg"])

    def board_motion(self, articulation: Articulation, q: float) -> np.ndarray:
        return prismatic_motion(articulation.axis, q)

    def articulation_for_board(self, board: BoardGeometry) -> Articulation:
        return Articulation(
            kind=KIND,
            joint_type="prismatic",
            frame="board",
            axis=np.array([1.0, 0.0, 0.0]),  # out of the carcass, along the board normal
            origin=np.array([0.0, board.handle[0], board.handle[1]]),
            q_range=(0.0, 0.9 * board.depth),
            rms=0.0,
            n_samples=0,
            n_inliers=0,
            log_likelihood=0.0,
            n_params=3,
            bic=0.0,
            approach=np.array([-1.0, 0.0, 0.0]),
        )
