"""Motion primitives that kind plugins build on: a horizontal line and a vertical hinge.

Each helper fits its primitive robustly to a :class:`~imfurn.fitting.Track` and returns a
:class:`~imfurn.fitting.KindFit` with the residuals and joint coordinates the core needs; the
plugin adds its prior knowledge (limits, ``reason``, ``log_prior``).  Frames: the track's.
"""

from __future__ import annotations

import dataclasses
import weakref

import numpy as np

from imfurn.fitting import KindFit, Track
from imfurn.geometry import angle_between, axis_angle_to, fit_circle, fit_line, unit


def _start_index(inliers: np.ndarray) -> int:
    idx = np.flatnonzero(inliers)
    return int(idx[0]) if len(idx) else 0


_line_cache: weakref.WeakKeyDictionary[Track, KindFit] = weakref.WeakKeyDictionary()


def horizontal_line(track: Track) -> KindFit:
    """A prismatic joint along a horizontal line (drawer, sliding door).

    ``axis`` points in the taught direction of motion; ``origin`` is the first inlier's
    projection on the line (``q = 0``).  ``params``: ``elevation_deg`` of the unconstrained line
    above the horizontal, ``approach_angle_deg`` between the line and the approach direction (when
    known; 0° = along the approach, 90° = across).  Several kinds share one fit per track.
    """
    cached = _line_cache.get(track)
    if cached is None:
        cached = _line_cache[track] = _horizontal_line(track)
    return dataclasses.replace(cached, params=dict(cached.params))


def _horizontal_line(track: Track) -> KindFit:
    P = track.positions
    line = fit_line(P, threshold=track.threshold, up=track.up, seed=track.rng)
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
    m = max(1, min(5, len(P) // 4))  # medians of a few samples shrug off an outlier or two
    chord = np.median(P[-m:], axis=0) - np.median(P[:m], axis=0)
    elevations = [np.pi / 2 - axis_angle_to(free, track.up)]
    if np.linalg.norm(chord) > 1e-6:
        elevations.append(np.pi / 2 - axis_angle_to(chord, track.up))
    params: dict[str, float | str] = {"elevation_deg": float(np.degrees(max(elevations)))}
    if track.approach is not None:
        params["approach_angle_deg"] = float(np.degrees(axis_angle_to(direction, track.approach)))
    return KindFit(
        joint_type="prismatic",
        axis=direction,
        origin=origin,
        residuals=line.residuals,
        q=s - s0,
        n_params=3,  # heading, and the line's offset (2) in the plane normal to it
        params=params,
    )


def vertical_hinge(track: Track, *, min_radius: float, max_radius: float) -> KindFit:
    """A revolute joint about a vertical axis (rotating door): a circle about ``up``.

    The radius is bounded to ``[min_radius, max_radius]`` during refinement so that a nearly
    straight swing gives the largest plausible door rather than an unbounded circle.  ``axis`` is
    ``±up`` so that the taught motion is a positive rotation; ``origin`` the hinge at the grasp's
    height; ``q`` the rotation (rad) from the first inlier.  ``params``: ``hinge_side``
    (``"left"``/``"right"`` of the grasp as seen facing the furniture, when the approach is known
    or inferred from the motion) and ``swept_deg``.
    """
    P = track.positions
    circ = fit_circle(
        P,
        axis=track.up,
        threshold=track.threshold,
        seed=track.rng,
        radius_bounds=(min_radius, max_radius),
    )
    inl = circ.inliers if circ.inliers.sum() >= 3 else np.ones(len(P), dtype=bool)
    up = unit(track.up)
    rel = P - circ.centre
    rel -= np.outer(rel @ up, up)
    i0 = _start_index(inl)
    ref = unit(rel[i0]) if np.linalg.norm(rel[i0]) > 1e-9 else np.array([1.0, 0.0, 0.0])
    ortho = np.cross(up, ref)
    ang = np.unwrap(np.arctan2(rel @ ortho, rel @ ref))
    ang = ang - ang[i0]
    k = max(1, min(3, int(inl.sum()) // 5))
    sign = 1.0 if np.median(ang[inl][-k:]) >= 0 else -1.0
    q = sign * ang
    axis = sign * up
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
    return KindFit(
        joint_type="revolute",
        axis=axis,
        origin=circ.centre,
        residuals=circ.residuals,
        q=q,
        n_params=4,  # hinge position (2), radius, height
        radius=circ.radius,
        scale=circ.radius,
        params=params,
    )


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
