"""Motion primitives that kind plugins build on: a horizontal line and a vertical hinge.

Each helper fits its primitive robustly to a :class:`~imfurn.plugin.scoring.Track` and returns a
:class:`~imfurn.plugin.scoring.KindFit` with the residuals and joint coordinates the core needs; the
plugin adds its prior knowledge (limits, ``reason``, ``log_prior``).  Frames: the track's.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from typing import Any

import numpy as np

from imfurn.geometry import (
    angle_between,
    axis_angle_to,
    fit_circle,
    fit_line,
    rotation_about,
    unit,
    wrap_angle,
)
from imfurn.plugin.scoring import KindFit, Track


def _start_index(inliers: np.ndarray) -> int:
    idx = np.flatnonzero(inliers)
    return int(idx[0]) if len(idx) else 0


#: Lines steeper than this are no horizontal line's consensus (the kinds reject far less).
CONSENSUS_MAX_ELEVATION_DEG = 30.0
#: A bounded parameter within this fraction of its bound is held there (``KindFit.at_bound``).
BOUND_TOLERANCE = 1e-3

#: Robust fits by their input within one :func:`shared_fits` block: the kinds that share a
#: primitive, and the segmentation's fit of a track that is all handling phase, fit the same
#: points once.
_FITS: ContextVar[dict[tuple[Any, ...], Any] | None] = ContextVar("imfurn_fits", default=None)


@contextmanager
def shared_fits() -> Iterator[None]:
    """Within this block, the primitives fit the same points (with the same threshold and
    bounds) once; :func:`imfurn.analyse_track` opens one per track."""
    token = _FITS.set({})
    try:
        yield
    finally:
        _FITS.reset(token)


def _shared_fit(name: str, track: Track, compute: Callable[[], Any], *extra: Any) -> Any:
    """``compute()``, or its result for the same points, threshold, up and ``extra`` inside a
    :func:`shared_fits` block (results are read-only by convention)."""
    cache = _FITS.get()
    if cache is None:
        return compute()
    P = np.ascontiguousarray(track.positions)
    key = (name, P.shape, P.tobytes(), track.threshold, tuple(track.up), *extra)
    if key not in cache:
        cache[key] = _frozen(compute())
    return cache[key]


def _frozen(result: Any) -> Any:
    """``result`` with its array fields made read-only: a shared fit is handed to several
    kinds' plugins, and one that changed it in place would change the others' fits."""
    if dataclasses.is_dataclass(result):
        for f in dataclasses.fields(result):
            value = getattr(result, f.name)
            if isinstance(value, np.ndarray):
                value.flags.writeable = False
    return result


def horizontal_line(track: Track) -> KindFit:
    """A prismatic joint along a horizontal line (drawer, sliding door).

    ``axis`` points in the taught direction of motion; ``origin`` is the first inlier's
    projection on the line (``q = 0``).  ``params``: ``elevation_deg`` of the unconstrained line
    above the horizontal, ``approach_angle_deg`` between the line and the approach direction (when
    known; 0° = along the approach, 90° = across).  Several kinds share one fit per track.
    """
    base = _shared_fit("horizontal line", track, lambda: _horizontal_line(track))
    fit = dataclasses.replace(base, params=dict(base.params))
    if track.approach is not None:
        angle = axis_angle_to(fit.axis, track.approach)
        fit.params["approach_angle_deg"] = float(np.degrees(angle))
    return fit


def _horizontal_line(track: Track) -> KindFit:
    """The line's geometry (everything but what depends on the approach)."""
    P = track.positions
    line = fit_line(
        P,
        threshold=track.threshold,
        up=track.up,
        seed=track.rng,
        max_elevation_deg=CONSENSUS_MAX_ELEVATION_DEG,
    )
    s = (P - line.point) @ line.direction
    inl = line.inliers if line.inliers.sum() >= 2 else np.ones(len(P), dtype=bool)
    si = s[inl]
    k = max(1, min(3, len(si) // 5))
    direction = line.direction if np.median(si[-k:]) >= np.median(si[:k]) else -line.direction
    s = (P - line.point) @ direction
    s0 = float(np.median(s[inl][:k]))
    origin = line.point + s0 * direction
    # elevation above the horizontal: of the unconstrained line through the inliers, and of the
    # chord from the first to the last samples (a vertical arc has horizontal-looking inliers)
    X = P[inl] - P[inl].mean(axis=0)
    free = np.linalg.svd(X, full_matrices=False)[2][0] if len(X) >= 2 else direction
    # the chord over the samples near a free line (any elevation: a vertical arc keeps its
    # rise, while outliers at the ends — which the medians alone may not outvote — drop out)
    near = fit_line(P, threshold=track.threshold, seed=track.rng).inliers
    E = P[near] if near.sum() >= 2 else P
    m = min(5, max(3, len(E) // 4), len(E))  # medians of 3-5 samples shrug off an outlier
    chord = np.median(E[-m:], axis=0) - np.median(E[:m], axis=0)
    elevations = [np.pi / 2 - axis_angle_to(free, track.up)]
    if np.linalg.norm(chord) > 1e-6:
        elevations.append(np.pi / 2 - axis_angle_to(chord, track.up))
    params: dict[str, float | str] = {"elevation_deg": float(np.degrees(max(elevations)))}
    return KindFit(
        joint_type="prismatic",
        axis=direction,
        origin=origin,
        residuals=line.residuals,
        q=s - s0,
        n_params=3,  # heading, and the line's offset (2) in the plane normal to it
        params=params,
    )


def square_to_board(track: Track, fit: KindFit, *, across: bool, kind_sigma_deg: float) -> KindFit:
    """A horizontal line's direction drawn toward what the kind knows of it: along the board's
    normal (a drawer, ``across=False``) or across it (a sliding door, ``across=True``), with the
    approach standing for the normal.

    A maximum a posteriori direction: the line fit's own information about its heading (the
    spread of the inliers along it over their perpendicular noise, counted as independent only
    as far as the residuals are uncorrelated) against a Gaussian prior of variance
    ``kind_sigma_deg² + approach_sigma_deg²`` (how square the kind's motion is to its board,
    and how square the approach is).  The line keeps its centroid.  Unchanged when the
    approach or its accuracy is unknown, or when they disagree by more than three prior σ (the
    prior does not hold there).  ``q``, ``origin`` and ``residuals`` follow the new direction;
    ``params`` are kept (the selection priors are judged on the line as fitted).
    """
    if track.approach is None or track.approach_sigma_deg is None:
        return fit
    up = unit(track.up)
    d = unit(fit.axis - (fit.axis @ up) * up)
    target = unit(track.approach - (track.approach @ up) * up)
    if across:
        target = np.cross(up, target)
    if target @ d < 0:
        target = -target
    sigma = np.radians(np.hypot(kind_sigma_deg, track.approach_sigma_deg))
    angle = float(np.arctan2(np.cross(d, target) @ up, d @ target))
    P = track.positions
    inl = fit.residuals < track.threshold
    if abs(angle) > 3 * sigma or inl.sum() < 3:
        return fit
    X = P[inl] - P[inl].mean(axis=0)
    X -= np.outer(X @ up, up)
    along, perp = X @ d, X @ np.cross(up, d)
    r = perp - perp.mean()
    rho = float(np.clip((r[1:] @ r[:-1]) / max(float(r @ r), 1e-12), 0.0, 0.95))
    noise2 = max(float(np.var(perp)), track.noise**2, 1e-8)
    info_fit = max(float(along @ along - perp @ perp), 0.0) / noise2 * (1 - rho) / (1 + rho)
    info_prior = 1.0 / sigma**2
    axis = rotation_about(up, angle * info_prior / (info_fit + info_prior)) @ d
    centre = P[inl].mean(axis=0)
    rel = P - centre
    q = rel @ axis
    k = max(1, min(3, int(inl.sum()) // 5))
    q0 = float(np.median(q[inl][:k]))
    return dataclasses.replace(
        fit,
        axis=axis,
        origin=centre + q0 * axis,
        residuals=np.linalg.norm(rel - np.outer(q, axis), axis=1),
        q=q - q0,
        params=dict(fit.params),
    )


def vertical_hinge(track: Track, *, min_radius: float, max_radius: float) -> KindFit:
    """A revolute joint about a vertical axis (rotating door): a circle about ``up``.

    The radius is bounded to ``[min_radius, max_radius]`` during refinement so that a nearly
    straight swing gives the largest plausible door rather than an unbounded circle; a radius
    held at either bound is reported in ``at_bound`` (``("radius",)``).  ``axis`` is
    ``±up`` so that the taught motion is a positive rotation; ``origin`` the hinge at the grasp's
    height; ``q`` the rotation (rad) from the first inlier.  ``params``: ``hinge_side``
    (``"left"``/``"right"`` of the grasp as seen facing the furniture, when the approach is known
    or inferred from the motion) and ``swept_deg``.
    """
    P = track.positions
    circ = _shared_fit(
        "circle",
        track,
        lambda: fit_circle(
            P,
            axis=track.up,
            threshold=track.threshold,
            seed=track.rng,
            radius_bounds=(min_radius, max_radius),
        ),
        min_radius,
        max_radius,
    )
    inl = circ.inliers if circ.inliers.sum() >= 3 else np.ones(len(P), dtype=bool)
    up = unit(track.up)
    centre, radius, residuals = circ.centre, circ.radius, circ.residuals
    i0 = _start_index(inl)
    ang = _arc_angles(P, centre, up, i0)
    k = max(1, min(3, int(inl.sum()) // 5))
    sign = 1.0 if np.median(ang[inl][-k:]) >= 0 else -1.0
    door_angles = None
    if track.orientations is not None:
        better = _hinge_from_turning(P, track.orientations, inl, up, sign * ang, i0)
        if better is not None and min_radius <= better[1] <= max_radius:
            centre, radius, door_angles = better
            residuals = _circle_residuals(P, centre, radius, up)
            ang = _arc_angles(P, centre, up, i0)
    rel = P - centre
    rel -= np.outer(rel @ up, up)
    q = sign * ang
    if door_angles is not None:
        # the door angles fitted from positions and turning together, where they were fitted
        idx = np.flatnonzero(inl)
        q[idx] = door_angles - door_angles[0]
    axis = sign * up
    # a door swings one way from where it was grasped: a point behind the start lies on the
    # circle but not on any swing, and is as far from the swing as from the start of its arc
    behind = 2.0 * radius * np.sin(np.minimum(np.maximum(-q, 0.0), np.pi) / 2.0)
    residuals = np.hypot(residuals, behind)
    inl = inl & (behind < track.threshold)
    params: dict[str, float | str] = {"swept_deg": float(np.degrees(np.ptp(q[inl])))}
    approach = track.approach
    if approach is None:
        # a door opens toward the person: the hand's first motion is against the approach
        tangent = np.cross(axis, rel[i0])
        approach = -unit(tangent) if np.linalg.norm(tangent) > 1e-9 else None
    if approach is not None:
        right = np.cross(approach, up)
        params["hinge_side"] = "right" if float(-rel[i0] @ right) > 0 else "left"
        params["hinge_approach_deg"] = float(np.degrees(angle_between(-rel[i0], approach)))
    held = radius >= max_radius * (1 - BOUND_TOLERANCE) or radius <= min_radius * (
        1 + BOUND_TOLERANCE
    )
    return KindFit(
        joint_type="revolute",
        axis=axis,
        origin=centre,
        residuals=residuals,
        q=q,
        n_params=4,  # hinge position (2), radius, height
        radius=radius,
        scale=radius,
        params=params,
        at_bound=("radius",) if held else (),
    )


def _arc_angles(P: np.ndarray, centre: np.ndarray, up: np.ndarray, i0: int) -> np.ndarray:
    """Unwrapped angle (rad) of each point about the vertical through ``centre``, 0 at ``i0``,
    counter-clockwise about ``up``."""
    rel = P - centre
    rel -= np.outer(rel @ up, up)
    ref = unit(rel[i0]) if np.linalg.norm(rel[i0]) > 1e-9 else unit(np.cross(up, [1.0, 0, 0]))
    ortho = np.cross(up, ref)
    ang = np.unwrap(np.arctan2(rel @ ortho, rel @ ref))
    return ang - ang[i0]


def _circle_residuals(P: np.ndarray, centre: np.ndarray, r: float, up: np.ndarray) -> np.ndarray:
    """3D distance of each point to the circle of radius ``r`` about the vertical at ``centre``
    (at the height of ``centre``)."""
    rel = P - centre
    h = rel @ up
    radial = np.linalg.norm(rel - np.outer(h, up), axis=1) - r
    return np.hypot(radial, h)


#: how far (rad) the hand's own turning may disagree with the arc before it is not trusted
_TURN_TOLERANCE = np.radians(8.0)


def _hinge_from_turning(
    P: np.ndarray,
    R: np.ndarray,
    inliers: np.ndarray,
    up: np.ndarray,
    q_arc: np.ndarray,
    i0: int,
) -> tuple[np.ndarray, float, np.ndarray] | None:
    """The hinge from the hand's positions AND its turning: ``(centre, radius, the inliers'
    door angles in the opening sense)`` or None.

    A hand that holds a door's knob turns with the door, so its yaw gives the door angle of
    every sample directly; with the angles known, ``p_i = c + Rot(up, ψ_i) w`` is linear in
    the hinge ``c`` and the lever ``w``.  That is far better conditioned than the circle's
    curvature over a short arc, which a few millimetres of smooth hand compliance bend.
    Used only when the hand turned as the arc did (``q_arc``: the arc's angles, positive in
    the opening sense, about ``up``); a hand that slipped about the knob is ignored.
    """
    idx = np.flatnonzero(inliers)
    if len(idx) < 4:
        return None
    Rrel = np.einsum("nij,kj->nik", R, R[i0])  # R_i R_0^T: the turn since the first inlier
    x0 = np.cross(up, unit(np.cross([0.0, 0.0, 1.0], up)) if abs(up[2]) < 0.9 else [1.0, 0, 0])
    x0 = unit(x0 - (x0 @ up) * up)
    y0 = np.cross(up, x0)
    rx = Rrel @ x0
    psi = np.unwrap(np.arctan2(rx @ y0, rx @ x0))
    psi = psi - psi[i0]
    sign = 1.0 if float(psi[idx] @ q_arc[idx]) >= 0 else -1.0  # q_arc may turn about -up
    lag = np.median(sign * psi[idx] - q_arc[idx])
    if np.ptp(psi[idx]) < np.radians(10.0):
        return None
    if np.max(np.abs(sign * psi[idx] - q_arc[idx] - lag)) > max(
        _TURN_TOLERANCE, 0.15 * np.ptp(q_arc[idx])
    ):
        return None
    uv = np.column_stack([P[idx] @ x0, P[idx] @ y0])
    turned = sign * psi[idx] - lag  # the door angle the hand's yaw measures, arc sense
    sol = _hinge_for_angles(uv, sign * turned)
    theta, var_pos, var_yaw = _fused_angles(uv, sol, sign, turned)
    sol = _hinge_for_angles(uv, sign * theta)
    theta, var_pos, var_yaw = _fused_angles(uv, sol, sign, turned)
    x = _hinge_ml(uv, turned, sign, sol, theta, var_pos, var_yaw)
    height = float(np.mean(P[idx] @ up))
    centre = x[0] * x0 + x[1] * y0 + height * up
    return centre, float(np.hypot(x[2], x[3])), x[4:]


#: Gauss–Newton steps of the joint fit of positions and yaw in :func:`_hinge_ml`.
_ML_STEPS = 6
#: Floor (rad) of the yaw's noise scale: encoders are not perfect either.
_MIN_YAW_SIGMA = np.radians(0.2)


def _hinge_for_angles(uv: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """``(cx, cy, wx, wy)``: least squares of ``p_i = c + Rot(ψ_i) w`` in the horizontal plane
    (2D coordinates ``uv``), linear in the hinge ``c`` and the lever ``w``."""
    c, s = np.cos(psi), np.sin(psi)
    n = len(uv)
    A = np.zeros((2 * n, 4))
    A[0::2, 0], A[1::2, 1] = 1.0, 1.0
    A[0::2, 2], A[0::2, 3] = c, -s
    A[1::2, 2], A[1::2, 3] = s, c
    return np.linalg.lstsq(A, uv.reshape(-1), rcond=None)[0]


def _fused_angles(
    uv: np.ndarray, sol: np.ndarray, sign: float, turned: np.ndarray
) -> tuple[np.ndarray, float, float]:
    """Each sample's door angle (arc sense) from where its position lies about the hinge
    ``sol`` and from the hand's yaw ``turned``, weighted by their noise; and the two noise
    variances: the positions' (m², from the radial residuals) and the yaw's (rad², its
    disagreement with the positions beyond what their noise explains).  A precise yaw
    (encoders) dominates; a noisy one (a tracker's orientation) only steadies the positions."""
    centre, w = sol[:2], sol[2:]
    radius = max(float(np.hypot(*w)), 1e-6)
    rel = uv - centre
    rho = np.linalg.norm(rel, axis=1)
    # the angle that turns w onto the sample, in the arc's sense, unwrapped next to `turned`
    phi = sign * (np.arctan2(rel[:, 1], rel[:, 0]) - np.arctan2(w[1], w[0]))
    phi = turned + wrap_angle(phi - turned)
    var_pos = (1.4826 * float(np.median(np.abs(rho - radius))) + 1e-4) ** 2
    var_phi = var_pos / radius**2
    dev = phi - turned
    offset = float(np.median(dev))  # the grip's yaw relative to the lever w
    var_yaw = (1.4826 * float(np.median(np.abs(dev - offset)))) ** 2 - var_phi
    var_yaw = max(var_yaw, _MIN_YAW_SIGMA**2)
    theta = (phi / var_phi + (turned + offset) / var_yaw) / (1 / var_phi + 1 / var_yaw)
    return theta, var_pos, var_yaw


def _hinge_ml(
    uv: np.ndarray,
    turned: np.ndarray,
    sign: float,
    sol: np.ndarray,
    theta: np.ndarray,
    var_pos: float,
    var_yaw: float,
) -> np.ndarray:
    """The hinge, lever and door angles ``(cx, cy, wx, wy, θ_1, …)`` that best explain the
    positions ``uv`` and the yaw-measured door angles ``turned`` together (errors in both,
    angles in the opening sense): Gauss–Newton over the hinge,
    the lever and every sample's door angle ``θ_i``, with residuals
    ``(p_i − c − Rot(±θ_i) w) / σ_pos`` and ``(θ_i − turned_i − δ) / σ_yaw``.  The yaw offset
    ``δ`` of the grip is the lever's direction, so it is held at its starting value."""
    n = len(uv)
    sp, sy = np.sqrt(var_pos), np.sqrt(var_yaw)
    delta = float(np.median(theta - turned))
    x = np.r_[sol, theta]
    # per sample i, rows (x_i, y_i, yaw_i): A[i] (3, 4) on the hinge and lever, b[i] (3,) on θ_i
    # alone — the Jacobian is block-arrow, so θ is eliminated sample by sample (an orthogonal
    # projection, as stable as least squares on the whole) and a step costs O(n), not O(n³)
    A = np.zeros((n, 3, 4))
    A[:, 0, 0] = A[:, 1, 1] = -1.0 / sp
    b = np.zeros((n, 3))
    b[:, 2] = 1.0 / sy
    for _ in range(_ML_STEPS):
        c, s = np.cos(sign * x[4:]), np.sin(sign * x[4:])
        wx, wy = x[2], x[3]
        pred = np.column_stack([x[0] + c * wx - s * wy, x[1] + s * wx + c * wy])
        r = np.concatenate([(uv - pred) / sp, ((x[4:] - turned - delta) / sy)[:, None]], axis=1)
        A[:, 0, 2], A[:, 0, 3] = -c / sp, s / sp
        A[:, 1, 2], A[:, 1, 3] = -s / sp, -c / sp
        b[:, 0] = sign * (s * wx + c * wy) / sp
        b[:, 1] = -sign * (c * wx - s * wy) / sp
        bn = np.linalg.norm(b, axis=1)
        u = b / bn[:, None]
        M = A - u[:, :, None] * np.einsum("ni,nij->nj", u, A)[:, None, :]
        z = -(r - u * np.einsum("ni,ni->n", u, r)[:, None])
        dg = np.linalg.lstsq(M.reshape(-1, 4), z.reshape(-1), rcond=None)[0]
        dtheta = np.einsum("ni,ni->n", u, -r - A @ dg) / bn
        x = x + np.r_[dg, dtheta]
        if np.abs(dg).max() < 1e-6:
            break
    return x


def level_line_reason(
    fit: KindFit,
    priors: dict[str, float],
    one: str,
    many: str,
    threshold: float | None = None,
) -> str | None:
    """Why a :func:`horizontal_line` fit is no ``one`` (e.g. ``"drawer"``, plural ``many``): it
    rises more than ``priors["max_elevation_deg"]`` from the horizontal, or its travel lies
    outside ``[priors["min_travel"], priors["max_travel"]]`` (m); None when it passes.  The
    travel is that of the samples within ``threshold`` (m) of the line when given (an outlier
    displaced along the line does not lengthen it), else of all; it must reach the minimum
    both as its range and as the net progress from its first samples to its last (medians of
    three: the noise at the ends of a hand wobbling on the spot is no travel)."""
    q = np.asarray(fit.q, dtype=np.float64)
    if threshold is not None:
        inl = np.asarray(fit.residuals) < threshold
        q = q[inl] if inl.sum() >= 2 else q
    travel = float(np.ptp(q))
    k = max(1, min(3, len(q) // 3))
    net = abs(float(np.median(q[-k:]) - np.median(q[:k])))  # medians: noise at the ends
    elevation = fit.params["elevation_deg"]
    if elevation > priors["max_elevation_deg"]:
        return f"the line rises {elevation:.0f}° from the horizontal; {many} run level"
    if travel > priors["max_travel"]:
        return f"it moves {travel:.2f} m; no {one} runs further than {priors['max_travel']:g} m"
    if min(travel, net) < priors["min_travel"]:
        return f"it moves only {min(travel, net) * 1000:.0f} mm"
    return None


def half_normal_log_prior(angle_deg: float, sigma_deg: float, confidence: float) -> float:
    """Log density (per radian) of a half-normal prior on an angle that should be near zero,
    weighed by how much the approach direction is trusted (0 = not at all).

    Normalised, so that it compares fairly with :func:`uniform_angle_log_prior`.
    """
    sigma = np.radians(sigma_deg)
    logpdf = np.log(2.0 / (sigma * np.sqrt(2 * np.pi))) - 0.5 * (angle_deg / sigma_deg) ** 2
    return float(logpdf) * float(np.clip(confidence, 0.0, 1.0))


def uniform_angle_log_prior(confidence: float) -> float:
    """Log density (per radian) of an angle spread evenly over [0, π/2], weighed like
    :func:`half_normal_log_prior`: for kinds whose motion has no preferred direction."""
    return float(np.log(2.0 / np.pi)) * float(np.clip(confidence, 0.0, 1.0))
