"""imfurn kind ``sliding_door``: the front board slides sideways, in its own plane.

Prior knowledge (Table I of the paper: "pulling horizontal right or left side trajectory"): the
hand moves on a horizontal straight line across the direction from which it approached the
board, by a few centimetres up to two metres.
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
from imfurn.plugin.scoring import KindFit, Track

KIND = "sliding_door"
PRIORS = {
    "min_travel": 0.05,  # m: a taught opening lets something in
    "max_travel": 2.0,  # m
    "max_elevation_deg": 10.0,
    "max_cross_angle_deg": 25.0,  # deviation from perpendicular to the approach
    "approach_sigma_deg": 8.0,
    "square_sigma_deg": 0.5,  # how square the motion is to the board (estimation prior)
}


@register_kind
class SlidingDoor(Kind):
    name = KIND
    joint_type = "prismatic"
    description = "a sliding door: the front board slides sideways in its own plane"
    examples = ["cupboard", "wardrobe", "sliding cabinet"]
    motion = "horizontal straight line parallel to the board (left / right)"
    priors = PRIORS
    variants = ["left", "right"]
    prior_weight = 0.5
    moves = "slides_across"  # in the board's own plane
    pulls_out_cavity = False
    handle = "vertical_bar"
    handle_place = "free_edge"  # the trailing edge

    def fit(self, track: Track) -> KindFit:
        fit = horizontal_line(track)
        angle = fit.params.get("approach_angle_deg")
        cross = None if angle is None else 90.0 - angle
        reason = level_line_reason(fit, PRIORS, "sliding door", "sliding doors", track.threshold)
        if reason is not None:
            fit.reason = reason
        elif (
            cross is not None
            and track.approach_confidence >= 0.5
            and cross > PRIORS["max_cross_angle_deg"]
        ):
            fit.reason = (
                f"the line is {angle:.0f}° from the approach direction; "
                "a sliding door moves across it"
            )
        if cross is not None:
            fit.log_prior = half_normal_log_prior(
                cross, PRIORS["approach_sigma_deg"], track.approach_confidence
            )
        return square_to_board(track, fit, across=True, kind_sigma_deg=PRIORS["square_sigma_deg"])

    def board_motion(self, articulation: Articulation, q: float) -> np.ndarray:
        return prismatic_motion(articulation.axis, q)

    def articulation_for_board(self, board: BoardGeometry) -> Articulation:
        # variant "left": the board slides to the left as seen facing it (-y), "right": +y
        sign = 1.0 if board.variant == "right" else -1.0
        return Articulation(
            kind=KIND,
            joint_type="prismatic",
            frame="board",
            axis=np.array([0.0, sign, 0.0]),
            origin=np.array([0.0, board.handle[0], board.handle[1]]),
            q_range=(0.0, 0.9 * board.width),
            rms=0.0,
            n_samples=0,
            n_inliers=0,
            log_likelihood=0.0,
            n_params=3,
            bic=0.0,
            approach=np.array([-1.0, 0.0, 0.0]),
            params={"direction": board.variant},
        )
