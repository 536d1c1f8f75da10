"""imfurn kind ``rotating_door``: the front board turns about a fixed vertical hinge.

Prior knowledge (Table I of the paper: "pulling rotational trajectory along fixed vertical
axis"): the hand moves on a horizontal circular arc about a vertical axis at one edge of the
board; the radius (the grasp's distance from the hinge) is that of a real door, 12 cm to 1.5 m;
the arc is level and starts out of the furniture (the door swings towards the person).
"""

from __future__ import annotations

import numpy as np

from imfurn.geometry import revolute_motion
from imfurn.models import Articulation, BoardGeometry
from imfurn.plugin import Kind, register_kind
from imfurn.plugin.primitives import uniform_angle_log_prior, vertical_hinge
from imfurn.plugin.scoring import KindFit, Track, direction_known, net_motion

KIND = "rotating_door"
PRIORS = {
    "min_radius": 0.12,  # m
    "max_radius": 1.5,  # m
    "min_swept_deg": 5.0,
    "max_swept_deg": 200.0,
    "typical_radius": 0.5,  # m: soft log-normal prior on the grasp's distance from the hinge
    "radius_sigma_log": 0.5,
    "straight_log_prior": -6.0,  # penalty when the fit needs the widest door allowed
    "typical_min_swept_deg": 25.0,  # soft: teaching swings a door at least this far
    "swept_sigma_deg": 5.0,
    "min_travel": 0.05,  # m: the hand's net displacement; a taught opening lets something in
    "max_elevation_deg": 10.0,  # the grasp's chord rises no more than this: the arc is level
    "max_hinge_off_plane_deg": 50.0,  # hinge direction from the grasp vs. the board's plane
    "hinge_plane_free_deg": 25.0,  # soft: within this, any angle off the plane is as likely
    "hinge_plane_sigma_deg": 10.0,  # and beyond it the prior falls off with this scale
}


@register_kind
class RotatingDoor(Kind):
    name = KIND
    joint_type = "revolute"
    description = "a hinged door: the front board turns about a vertical axis at one edge"
    examples = ["refrigerator", "cabinet door", "microwave oven"]
    motion = "circular arc about a fixed vertical axis"
    priors = PRIORS
    variants = ["left", "right"]
    prior_weight = 1.0
    moves = "swings"  # about the vertical hinge; +q about the axis turns the board outward
    pulls_out_cavity = False
    handle = "vertical_bar"
    handle_place = "free_edge"  # the edge away from the hinge

    def fit(self, track: Track) -> KindFit:
        fit = vertical_hinge(
            track, min_radius=PRIORS["min_radius"], max_radius=PRIORS["max_radius"]
        )
        r = float(fit.radius or 0.0)
        swept = fit.params["swept_deg"]
        if r <= PRIORS["min_radius"] * 1.001:
            fit.reason = f"the arc's radius is {r * 100:.0f} cm or less; no door is that narrow"
        elif swept < PRIORS["min_swept_deg"]:
            fit.reason = f"it turns only {swept:.1f}°"
        elif swept > PRIORS["max_swept_deg"]:
            fit.reason = f"it turns {swept:.0f}°; a door stops before 200°"
        if fit.reason is None:
            fit.reason = _motion_reason(track, fit)
        off_plane = abs(fit.params.get("hinge_approach_deg", 90.0) - 90.0)
        if (
            fit.reason is None
            and track.approach is not None
            and track.approach_confidence >= 0.5
            and off_plane > PRIORS["max_hinge_off_plane_deg"]
        ):
            fit.reason = (
                f"the hinge would stand {off_plane:.0f}° out of the board's plane (in front of or "
                "behind the grasp); a door's hinge is at the board's edge"
            )
        z = np.log(max(r, 1e-6) / PRIORS["typical_radius"]) / PRIORS["radius_sigma_log"]
        # the chord of a swing may point anywhere relative to the approach, but the hinge stands
        # at the board's edge: seen from the grasp, near the board's plane (off it by the handle's
        # standoff and the approach's error); further off, ever less likely
        confidence = track.approach_confidence if track.approach is not None else 0.0
        beyond = (
            max(0.0, off_plane - PRIORS["hinge_plane_free_deg"]) / PRIORS["hinge_plane_sigma_deg"]
        )
        fit.log_prior = (
            -0.5 * z * z
            + uniform_angle_log_prior(confidence)
            - 0.5 * beyond**2 * min(confidence, 1.0)
        )
        if swept < PRIORS["typical_min_swept_deg"]:
            # a person teaching a door opens it wide; a barely curved swing is more likely a slide
            z = (PRIORS["typical_min_swept_deg"] - swept) / PRIORS["swept_sigma_deg"]
            fit.log_prior -= 0.5 * z * z
        if r >= PRIORS["max_radius"] * 0.999:
            # the refinement hit the widest door: the motion is straighter than any door's swing
            fit.log_prior += PRIORS["straight_log_prior"]
        return fit

    def board_motion(self, articulation: Articulation, q: float) -> np.ndarray:
        return revolute_motion(articulation.axis, articulation.origin, q)

    def articulation_for_board(self, board: BoardGeometry) -> Articulation:
        # hinge on the board's left (-y) or right (+y) edge as seen facing it, at the outer face
        side = 1.0 if board.variant == "right" else -1.0
        hinge = np.array([0.0, side * board.width / 2, board.handle[1]])
        # opening swings the free edge out (+x): about +z for a right hinge, -z for a left one
        axis = np.array([0.0, 0.0, side])
        radius = abs(hinge[1] - board.handle[0])
        return Articulation(
            kind=KIND,
            joint_type="revolute",
            frame="board",
            axis=axis,
            origin=hinge,
            radius=radius,
            q_range=(0.0, np.radians(110.0)),
            rms=0.0,
            n_samples=0,
            n_inliers=0,
            log_likelihood=0.0,
            n_params=4,
            bic=0.0,
            approach=np.array([-1.0, 0.0, 0.0]),
            params={"hinge_side": board.variant if board.variant in ("left", "right") else "left"},
        )


def _motion_reason(track: Track, fit: KindFit) -> str | None:
    """Why the direction of the motion is no door's (track frame), or None: the hand's net
    motion is shorter than ``min_travel``; its chord or its main direction rises or falls more
    than ``max_elevation_deg`` (a door's arc is level); or — the approach known — the arc
    starts into the furniture (a door swings out towards the person: at the grasp the hand
    moves tangentially away from the board) — when the approach is trusted that far
    (:func:`~imfurn.plugin.scoring.direction_known`)."""
    inl = fit.residuals < track.threshold
    d = net_motion(track.positions, inl)
    length = float(np.linalg.norm(d))
    up = np.asarray(track.up, dtype=float)
    if length < PRIORS["min_travel"]:
        return f"the hand moves only {length * 1000:.0f} mm"
    pts = track.positions[inl] if inl.sum() >= 3 else track.positions
    axis = np.linalg.svd(pts - pts.mean(axis=0), full_matrices=False)[2][0]
    sines = [abs(float(d @ up)) / length, abs(float(axis @ up))]  # the chord, the main axis
    elevation = float(np.degrees(np.arcsin(min(1.0, max(sines)))))
    if elevation > PRIORS["max_elevation_deg"]:
        return f"the hand rises or falls {elevation:.0f}° over the arc; a door swings level"
    if not direction_known(track):
        return None
    idx = np.flatnonzero(inl)
    grasp = track.positions[int(idx[0]) if len(idx) else 0]
    tangent = np.cross(fit.axis, grasp - fit.origin)
    if float(tangent @ track.approach) > 0:
        return "the arc starts into the furniture; a door swings out of it"
    return None
