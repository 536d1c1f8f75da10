"""imfurn kind ``flap``: a board that turns about a horizontal hinge at its lower or upper edge
(an oven door, a bureau flap, a lift-up wall-cabinet door).

A complete third-party kind, built on the core's robust line fit and hinge primitive; the
plugin guide (docs/plugin-guide.md) shows this module piece by piece.  Frames: a fit is in the
track's frame; a ground-truth articulation in the board's (x out of the board, z up).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial.transform import Rotation

from imfurn.geometry import LineFit, fit_line, revolute_motion, unit
from imfurn.models import Articulation, BoardGeometry, KindInfo
from imfurn.plugin.hookspecs import hookimpl
from imfurn.plugin.primitives import vertical_hinge
from imfurn.plugin.scoring import KindFit, Track

KIND = "flap"
PRIORS = {
    "min_radius": 0.1,  # m, the grasp's distance from the hinge
    "max_radius": 1.0,
    "min_swept_deg": 10.0,
    "max_hinge_tilt_deg": 20.0,  # the hand's turning axis off the level
    "max_opening_deg": 85.0,  # the flap's stop
    "max_hinge_off_plane_deg": 50.0,  # seen from the grasp, the hinge lies in the board's plane
    "hinge_plane_free_deg": 25.0,  # soft: within this, any angle off the plane is as likely
    "hinge_plane_sigma_deg": 10.0,  # and beyond it the prior falls off with this scale
}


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
            moves="swings",  # about a hinge, here a horizontal one
            pulls_out_cavity=False,  # no drawer box comes out with the board
            handle="horizontal_bar",  # the handle the simulator puts on the board...
            handle_place="free_edge",  # ...near the edge away from the hinge
        )
    ]


@hookimpl
def imfurn_fit(kind: str, track: Track) -> KindFit | None:
    if kind != KIND:
        return None
    return fit(track)


def fit(track: Track) -> KindFit:
    """A flap's hinge fitted to the handling phase ``track`` (the track's frame)."""
    P = track.positions
    up = unit(track.up)
    # the hinge is horizontal, so the arc lies in a vertical plane: seen from above, the hand
    # moves along a straight line, perpendicular to the hinge
    flat = P - np.outer(P @ up, up)
    line = fit_line(flat, threshold=track.threshold, seed=track.rng)
    axis = unit(np.cross(up, line.direction))
    turn = _turning(track.orientations)
    tilt = 0.0
    if turn is not None:  # the hand holds the handle, so it turns about the hinge too
        axis, tilt = _fused_axis(axis, _line_variance(flat, line), turn, up)
    # the core's hinge primitive fits a hinge about ``track.up`` from the positions and, when
    # known, the hand's turning: give it the level hinge direction as ``up``
    hinge = vertical_hinge(
        dataclasses.replace(track, up=axis),
        min_radius=PRIORS["min_radius"],
        max_radius=PRIORS["max_radius"],
    )
    radius = float(hinge.radius or 0.0)
    result = KindFit(
        joint_type="revolute",
        axis=hinge.axis,  # +q opens by the right-hand rule about it
        origin=hinge.origin,  # on the hinge, level with the arc: across from the grasp
        residuals=hinge.residuals,
        q=hinge.q,
        n_params=5,  # hinge heading, its position across it (2), the radius, the arc's plane
        radius=radius,
        scale=radius,
        params={"swept_deg": hinge.params["swept_deg"]},
        at_bound=hinge.at_bound,
    )
    if line.inliers.mean() < 0.6:
        result.reason = "seen from above, the motion is no straight line: the hinge is not level"
    elif tilt > PRIORS["max_hinge_tilt_deg"]:
        result.reason = f"the hand turned about an axis {tilt:.0f}° off the level"
    elif not PRIORS["min_radius"] < radius < PRIORS["max_radius"] * 0.999:
        result.reason = f"radius {radius:.2f} m is not a flap's"
    elif result.params["swept_deg"] < PRIORS["min_swept_deg"]:
        result.reason = f"it turns only {result.params['swept_deg']:.0f}°"
    elif result.params["swept_deg"] > PRIORS["max_opening_deg"] + 10.0:
        result.reason = f"it turns {result.params['swept_deg']:.0f}°; a flap stops at 85°"
    _hinge_in_the_board(result, track, P[int(np.argmin(np.abs(hinge.q)))])
    return result


def _hinge_in_the_board(result: KindFit, track: Track, grasp: np.ndarray) -> None:
    """The hinge lies in the board's plane, above or below the ``grasp`` (the hand's position
    with the flap closed): off that plane it is less likely (``log_prior``, weighed by how
    far the approach is trusted), and far off it, with a trusted approach, refused."""
    if track.approach is None or result.reason is not None:
        return
    lever = result.origin - grasp  # grasp -> hinge, across the hinge
    lever -= (lever @ result.axis) * result.axis
    if np.linalg.norm(lever) < 1e-9:
        return
    cos = float(unit(lever) @ unit(track.approach))
    off = abs(90.0 - float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))))
    result.params["hinge_off_plane_deg"] = off
    confidence = float(np.clip(track.approach_confidence, 0.0, 1.0))
    if confidence >= 0.5 and off > PRIORS["max_hinge_off_plane_deg"]:
        result.reason = f"the hinge would stand {off:.0f}° out of the board's plane"
    beyond = max(0.0, off - PRIORS["hinge_plane_free_deg"]) / PRIORS["hinge_plane_sigma_deg"]
    result.log_prior -= 0.5 * beyond**2 * confidence


def _turning(R: np.ndarray | None) -> np.ndarray | None:
    """The hand's rotation since the first sample, as rotation vectors (N, 3), from its
    orientations ``R`` (N, 3, 3); None without orientations or when it hardly turned."""
    if R is None:
        return None
    turn = Rotation.from_matrix(R @ R[0].T).as_rotvec()
    if np.ptp(np.linalg.norm(turn, axis=1)) < np.radians(PRIORS["min_swept_deg"]):
        return None
    return turn


def _line_variance(flat: np.ndarray, line: LineFit) -> float:
    """Variance (rad²) of the heading of the line fitted to the floor projection ``flat``."""
    inl = line.inliers if line.inliers.sum() >= 3 else np.ones(len(flat), dtype=bool)
    s = (flat[inl] - flat[inl].mean(axis=0)) @ line.direction
    return float(np.mean(line.residuals[inl] ** 2) / max(float(s @ s), 1e-12))


def _fused_axis(
    axis: np.ndarray, var_line: float, turn: np.ndarray, up: np.ndarray
) -> tuple[np.ndarray, float]:
    """The level hinge direction from the line seen from above (``axis``, heading variance
    ``var_line``) and from the hand's turning (rotation vectors ``turn``), each weighted by its
    noise; and how far (degrees) the hand's turning axis is off the level.  The rotation
    vectors lie on a line along the hinge, through the first sample's own error."""
    centred = turn - turn.mean(axis=0)
    d = np.linalg.svd(centred, full_matrices=False)[2][0]
    d = d if d @ axis >= 0 else -d
    level = d - (d @ up) * up
    tilt = float(np.degrees(np.arccos(np.clip(np.linalg.norm(level), 0.0, 1.0))))
    s = centred @ d
    var_turn = 0.5 * float(np.mean(np.sum((centred - np.outer(s, d)) ** 2, axis=1)))
    var_turn /= max(float(s @ s), 1e-12)
    side = np.cross(up, axis)
    yaw = float(np.arctan2(level @ side, level @ axis))  # the turning's heading from the line's
    if abs(yaw) > np.radians(10.0):
        return axis, tilt  # the hand turned about something else: leave it to the line
    yaw *= var_line / (var_line + var_turn)
    return unit(np.cos(yaw) * axis + np.sin(yaw) * side), tilt


@hookimpl
def imfurn_board_motion(articulation: Articulation, q: float) -> np.ndarray | None:
    if articulation.kind != KIND:
        return None
    return revolute_motion(articulation.axis, articulation.origin, q)


@hookimpl
def imfurn_articulation_for_board(kind: str, board: BoardGeometry) -> Articulation | None:
    if kind != KIND:
        return None
    return articulation_for_board(board)


def articulation_for_board(board: BoardGeometry) -> Articulation:
    """The true hinge of a closed flap ``board`` (board frame: x out of the board, z up,
    y = z × x): on the outer face's lower (variant ``"bottom"``) or upper edge (``"top"``)."""
    top = board.variant == "top"
    # on the hinge, across the board from the grasp (the foot of the perpendicular from it)
    hinge = np.array([0.0, board.handle[0], (1 if top else -1) * board.height / 2])
    # a bottom hinge lets the top edge fall toward the person: +q about +y takes +z toward +x;
    # a top hinge lifts the lower edge toward the person: about -y
    axis = np.array([0.0, -1.0 if top else 1.0, 0.0])
    return Articulation(
        kind=KIND,
        joint_type="revolute",
        frame="board",
        axis=axis,
        origin=hinge,
        radius=abs(hinge[2] - board.handle[1]),
        q_range=(0.0, np.radians(PRIORS["max_opening_deg"])),
        rms=0.0,
        n_samples=0,
        n_inliers=0,
        log_likelihood=0.0,
        n_params=5,
        bic=0.0,
        approach=np.array([-1.0, 0.0, 0.0]),
        params={"hinge_side": board.variant},
    )
