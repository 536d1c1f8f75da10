"""imfurn kind ``flap``: a board that turns about a horizontal hinge at its lower or upper edge
(an oven door, a bureau flap, a lift-up wall-cabinet door).

A complete third-party kind in ~80 lines: it builds on the core's robust line and circle fits.
"""

from __future__ import annotations

import numpy as np

from imfurn.geometry import fit_circle, fit_line, revolute_motion, unit
from imfurn.models import Articulation, BoardGeometry, KindInfo
from imfurn.plugin.hookspecs import hookimpl
from imfurn.plugin.scoring import KindFit, Track

KIND = "flap"
PRIORS = {"min_radius": 0.1, "max_radius": 1.0, "min_swept_deg": 10.0}


@hookimpl
def imfurn_kinds() -> list[KindInfo]:
    return [
        KindInfo(
            name=KIND,
            joint_type="revolute",
            description="a flap: the front board turns about a horizontal hinge at one edge",
            examples=["oven door", "bureau flap", "lift-up cabinet door"],
            motion="circular arc in a vertical plane about a horizontal axis",
            priors=PRIORS,
            variants=["bottom", "top"],
            prior_weight=0.3,
            moves="swings",  # about a horizontal hinge at the lower or upper edge
            pulls_out_cavity=False,
            handle="horizontal_bar",
            handle_place="free_edge",  # the edge away from the hinge
        )
    ]


@hookimpl
def imfurn_fit(kind: str, track: Track) -> KindFit | None:
    if kind != KIND:
        return None
    P = track.positions
    up = unit(track.up)
    # the hinge is horizontal, so the arc lies in a vertical plane: seen from above, the hand
    # moves along a straight line, perpendicular to the hinge
    flat = P - np.outer(P @ up, up)
    line = fit_line(flat, threshold=track.threshold, seed=track.rng)
    axis = unit(np.cross(up, line.direction))
    circ = fit_circle(
        P,
        axis=axis,
        threshold=track.threshold,
        seed=track.rng,
        radius_bounds=(PRIORS["min_radius"], PRIORS["max_radius"]),
    )
    rel = P - circ.centre
    rel -= np.outer(rel @ axis, axis)
    ref = unit(rel[0])
    ang = np.unwrap(np.arctan2(rel @ np.cross(axis, ref), rel @ ref))
    sign = 1.0 if np.median(ang[-3:]) >= 0 else -1.0
    q = sign * ang
    fit = KindFit(
        joint_type="revolute",
        axis=sign * axis,
        origin=circ.centre,
        residuals=circ.residuals,
        q=q,
        n_params=5,
        radius=circ.radius,
        scale=circ.radius,
        params={"swept_deg": float(np.degrees(np.ptp(q)))},
    )
    if line.inliers.mean() < 0.6:
        fit.reason = "seen from above, the motion is no straight line: the hinge is not level"
    elif circ.radius >= PRIORS["max_radius"] * 0.999 or circ.radius <= PRIORS["min_radius"]:
        fit.reason = f"radius {circ.radius:.2f} m is not a flap's"
    elif fit.params["swept_deg"] < PRIORS["min_swept_deg"]:
        fit.reason = f"it turns only {fit.params['swept_deg']:.0f}°"
    return fit


@hookimpl
def imfurn_board_motion(articulation: Articulation, q: float) -> np.ndarray | None:
    if articulation.kind != KIND:
        return None
    return revolute_motion(articulation.axis, articulation.origin, q)


@hookimpl
def imfurn_articulation_for_board(kind: str, board: BoardGeometry) -> Articulation | None:
    if kind != KIND:
        return None
    top = board.variant == "top"
    hinge = np.array([0.0, board.handle[0], (1 if top else -1) * board.height / 2])
    # board frame: x out of the board, z up, y = z x x.  A bottom hinge lets the top edge fall
    # toward the person: +q about +y takes +z toward +x.  A top hinge lifts the lower edge
    # toward the person: about -y
    axis = np.array([0.0, -1.0 if top else 1.0, 0.0])
    return Articulation(
        kind=KIND,
        joint_type="revolute",
        frame="board",
        axis=axis,
        origin=hinge,
        radius=abs(hinge[2] - board.handle[1]),
        q_range=(0.0, np.radians(85.0)),
        rms=0.0,
        n_samples=0,
        n_inliers=0,
        log_likelihood=0.0,
        n_params=5,
        bic=0.0,
        approach=np.array([-1.0, 0.0, 0.0]),
        params={"hinge_side": board.variant},
    )
