"""The IM-model's covariances: the fit's own precision and the odometry drift left over.

In: the chosen articulation in the teach frame, the handling phase's hand positions (teach
frame) with the fit's inliers, the odometry (corrected or not) with its heading variance per
sample, and ``T_furniture_teach``.  Out: :class:`~imfurn.models.ModelUncertainty` in the
furniture frame.

The fit part is generic over the two joint types, whatever plugin fitted them: a prismatic
joint is a line (direction and offset, residuals normal to it), a revolute one a circle about
its axis (hinge point and radius, radial residuals).  Its covariance is Gauss-Newton's at the
optimum, ``s² (JᵀJ)⁻¹``, with ``s²`` from the residuals and widened by ``(1 + ρ) / (1 − ρ)``
for their lag-one correlation ``ρ`` (a hand's wobble spans several samples, so the samples
are not independent).  The drift part: a heading error ``δ`` rotates everything the base
carried about the base, so a point ``L`` metres from the base moves ``δ L`` across; the wheel
scale leaves a position error that grows with the distance driven, and while the hand
handles the furniture, one that grows with the base's displacement there (the taught track
bends by it: the axis turns by the share across it over the stroke).
"""

from __future__ import annotations

import numpy as np

from imfurn._types import FloatArray, Points3, Pose
from imfurn.geometry import invert, unit
from imfurn.model.drift import HeadingDrift, OdometryNoise, body_increments
from imfurn.models import Articulation
from imfurn.models.uncertainty import ModelUncertainty

__all__ = ["model_uncertainty"]

_STEP = 1e-6
_MAX_WIDENING = 25.0


def _basis(axis: FloatArray, up: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Two unit directions normal to ``axis``: the first horizontal (a turn about ``up``
    moves a horizontal axis along it), the second completing the frame."""
    u = np.cross(up, axis)
    if np.linalg.norm(u) < 1e-6:  # a vertical axis: any horizontal pair
        u = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    u = unit(u)
    return u, unit(np.cross(axis, u))


def _line_residuals(theta: FloatArray, P: Points3, a: FloatArray, o: FloatArray, B) -> FloatArray:
    u, w = B
    ax = unit(a + theta[0] * u + theta[1] * w)
    d = P - (o + theta[2] * u + theta[3] * w)
    d = d - np.outer(d @ ax, ax)
    return np.concatenate((d @ u, d @ w))


def _circle_residuals(
    theta: FloatArray, P: Points3, a: FloatArray, o: FloatArray, r, B
) -> FloatArray:
    u, v = B
    d = P - (o + theta[0] * u + theta[1] * v)
    d = d - np.outer(d @ a, a)
    return np.linalg.norm(d, axis=1) - (r + theta[2])


def _gauss_newton_cov(fun, k: int, m_per: int) -> tuple[FloatArray, float]:
    """``s² (JᵀJ)⁻¹`` widened for the residuals' correlation, and the residuals' rms."""
    r0 = fun(np.zeros(k))
    J = np.empty((r0.size, k))
    for i in range(k):
        e = np.zeros(k)
        e[i] = _STEP
        J[:, i] = (fun(e) - r0) / _STEP
    dof = max(r0.size - k, 1)
    s2 = float(r0 @ r0) / dof
    widen = 1.0
    for part in r0.reshape(-1, m_per):  # each residual component along the samples
        if part.size > 3 and np.std(part) > 0:
            rho = float(np.corrcoef(part[:-1], part[1:])[0, 1])
            if np.isfinite(rho):
                widen = max(widen, min((1 + rho) / max(1 - rho, 1e-3), _MAX_WIDENING))
    cov = np.linalg.pinv(J.T @ J) * s2 * widen
    return cov, float(np.sqrt(s2))


def _across(direction: FloatArray, up: FloatArray) -> FloatArray:
    """The horizontal unit direction normal to ``direction`` (what a turn moves a point along)."""
    h = direction - (direction @ up) * up
    return unit(np.cross(up, h)) if np.linalg.norm(h) > 1e-9 else np.zeros(3)


def _handling_drift(
    odo: FloatArray, s: int, e: int, noise: OdometryNoise, track: float
) -> tuple[FloatArray, float]:
    """The base's displacement over the handling (3,) and the variance (m², per horizontal
    direction) of the slip noise it gathered there: the wheels' common scale error moves the
    base by ``wheel_scale`` times its displacement, each wheel's slip by half its share of
    that wheel's travel in each step (turning on the spot included: ``track`` m wide)."""
    disp = np.zeros(3)
    if e - s < 2:
        return disp, 0.0
    disp[:2] = odo[e - 1, :2] - odo[s, :2]
    inc = body_increments(odo[s:e])
    wheel = np.abs(inc[:, 0]) + 0.5 * track * np.abs(inc[:, 2])
    slip = noise.slip**2 + noise.slip_events * noise.slip_event_size**2
    return disp, 0.5 * slip * float(np.sum(wheel**2))


def _position_variance(
    odo: FloatArray, mid: int, driven: float, noise: OdometryNoise, track: float
) -> float:
    """The base's position variance (m², per horizontal direction) at sample ``mid``: the
    wheels' scale over the distance driven, their slip (turns on the spot included), and the
    encoders' share."""
    slip = _handling_drift(odo, 0, mid + 1, noise, track)[1]
    return (noise.wheel_scale * driven) ** 2 + slip + (0.5e-3) ** 2


def model_uncertainty(
    art: Articulation,
    positions: Points3,
    handle: tuple[int, int],
    inliers: np.ndarray | None,
    drift: HeadingDrift,
    T_furniture_teach: Pose,
    noise: OdometryNoise | None = None,
    footprint_radius: float = 0.3,
) -> ModelUncertainty:
    """The covariances of ``art`` (teach frame) fitted to ``positions[handle]`` (see the
    module docstring), expressed in the furniture frame; ``footprint_radius`` (m) of the base
    gives its track width unless ``noise`` states one."""
    noise = noise or OdometryNoise()
    s, e = handle
    P = positions[s:e]
    if inliers is not None and len(inliers) == len(P) and inliers.sum() >= 3:
        P = P[inliers]
    up, a, o = art.up, unit(art.axis), art.origin
    B = _basis(a, up)
    R = T_furniture_teach[:3, :3]
    odo = drift.odometry
    mid = (s + e) // 2
    heading_var = float(np.mean(drift.variance[s:e])) if e > s else 0.0
    driven = float(np.sum(np.linalg.norm(np.diff(odo[: mid + 1, :2], axis=0), axis=1)))
    track = noise.track_width or 1.4 * footprint_radius
    pos_var = _position_variance(odo, mid, driven, noise, track)
    base = np.append(odo[mid, :2], 0.0)
    grasp = invert(T_furniture_teach)[:3, 3]  # the model's grasp: the furniture frame's origin
    lever_g = grasp - base
    lever_g[2] = 0.0
    n_g = _across(lever_g, up)
    grasp_cov = heading_var * np.linalg.norm(lever_g) ** 2 * np.outer(n_g, n_g)
    grasp_cov += pos_var * (np.eye(3) - np.outer(up, up))
    out: dict = {}
    # the base's position drift during the handling bends the taught track: the wheels'
    # common scale error by its displacement there, the slip by its steps
    disp, slip_var = _handling_drift(odo, s, e, noise, track)
    if art.joint_type == "prismatic":
        cov, rms = _gauss_newton_cov(lambda t: _line_residuals(t, P, a, o, B), 4, len(P))
        axis_cov = cov[:2, :2].copy()
        axis_cov[0, 0] += heading_var  # the drift turns the line about up
        stroke = float(np.ptp(P @ a)) if len(P) > 1 else 0.0
        if stroke > 1e-3:  # the drift across the axis over the stroke turns it
            across = (noise.wheel_scale * float(disp @ B[0])) ** 2 + slip_var
            axis_cov[0, 0] += across / stroke**2
        out["axis"] = axis_cov
        u, w = B
        along = rms**2 / max(len(P), 1)
        grasp_cov += cov[2, 2] * np.outer(u, u) + cov[3, 3] * np.outer(w, w)
        grasp_cov += along * np.outer(a, a)
    else:
        r = float(art.radius or 0.0)
        cov, rms = _gauss_newton_cov(lambda t: _circle_residuals(t, P, a, o, r, B), 3, len(P))
        u, v = B
        Bm = np.vstack((u, v))
        lever_h = o - base
        lever_h[2] = 0.0
        n_h = _across(lever_h, up)
        drift_h = heading_var * np.linalg.norm(lever_h) ** 2 * np.outer(n_h, n_h)
        drift_h += pos_var * (np.eye(3) - np.outer(up, up))
        bend = (noise.wheel_scale * float(np.linalg.norm(disp))) ** 2 + slip_var
        drift_h += bend * (np.eye(3) - np.outer(up, up))
        out["hinge"] = cov[:2, :2] + Bm @ drift_h @ Bm.T
        out["hinge_basis"] = Bm @ R.T
        out["radius"] = float(cov[2, 2])
        radial = unit(grasp - o - ((grasp - o) @ a) * a)
        Jg = np.column_stack((u, v, radial))  # the grasp moves with the hinge and the radius
        grasp_cov += Jg @ cov @ Jg.T
        grasp_cov += rms**2 / max(len(P), 1) * np.outer(up, up)  # the height, from the samples
    return ModelUncertainty(
        axis=out.get("axis"),
        hinge=out.get("hinge"),
        hinge_basis=out.get("hinge_basis"),
        radius=out.get("radius"),
        grasp=R @ grasp_cov @ R.T,
        heading_sd=float(np.sqrt(heading_var)),
    )
