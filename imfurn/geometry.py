"""Plain-array geometry shared by the core and the kind plugins.

Two layers, after spatialmath-python's split: small functions on NumPy arrays (this module) and
data models that carry frames (:mod:`imfurn.models`).  Everything here is frame-agnostic: the
caller's docstring names the frame.  Poses are 4×4 float64; points are (N, 3).

Robust fits (sample consensus, then refinement on the inliers):

* :func:`fit_line` — a 3D line, optionally constrained to be perpendicular to ``up``;
* :func:`fit_circle` — a circle whose axis is a known direction (a hinge about ``up``);
* :func:`fit_plane` — a plane.

Each returns residuals for **all** points (distance from the fitted curve or surface), so the
core can score every kind the same way.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.signal import savgol_coeffs
from scipy.spatial.transform import Rotation

# ----------------------------------------------------------------------------- SE(3) helpers


def unit(v: np.ndarray) -> np.ndarray:
    """``v`` scaled to unit length (raises ValueError for a zero vector)."""
    v = np.asarray(v, dtype=np.float64)
    n = float(np.linalg.norm(v))
    if n < 1e-12:
        raise ValueError("zero-length direction")
    return v / n


def make_pose(R: np.ndarray | None = None, t: np.ndarray | None = None) -> np.ndarray:
    """4×4 homogeneous transform from a rotation matrix and a translation."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if t is not None:
        T[:3, 3] = t
    return T


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform, using R^T rather than a general inverse."""
    R = T[:3, :3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ T[:3, 3]
    return out


def planar_pose(x: float, y: float, phi: float) -> np.ndarray:
    """``T_a_b`` of a planar pose: translation ``(x, y, 0)``, rotation ``phi`` about z."""
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s, 0.0, x], [s, c, 0.0, y], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


def wrap_angle(a: Any) -> Any:
    """Angles wrapped into ``[-pi, pi)`` (a float for a float, an array for an array)."""
    w = (np.asarray(a, dtype=np.float64) + np.pi) % (2.0 * np.pi) - np.pi
    return float(w) if np.ndim(w) == 0 else w


def damped_pinv(J: np.ndarray, damping: float) -> np.ndarray:
    """Damped least-squares pseudo-inverse ``J^T (J J^T + mu^2 I)^-1`` of one ``(m, n)`` matrix
    or a stack ``(K, m, n)`` (Nakamura's singularity-robust inverse)."""
    Jt = np.swapaxes(J, -1, -2)
    A = J @ Jt + (damping * damping) * np.eye(J.shape[-2])
    return np.swapaxes(np.linalg.solve(A, J), -1, -2)


def convex_signed_distance(
    points: np.ndarray, polygons: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance ``(N,)`` of planar points ``(N, 2)`` to convex polygons ``(N, k, 2)`` (one
    per point; either orientation; negative inside) and its gradient ``(N, 2)``."""
    P = np.asarray(points, dtype=np.float64)
    Q = np.asarray(polygons, dtype=np.float64)
    A = Q
    AB = np.roll(Q, -1, axis=1) - A
    AP = P[:, None, :] - A
    t = np.clip(
        np.einsum("nki,nki->nk", AP, AB) / np.maximum(np.einsum("nki,nki->nk", AB, AB), 1e-18),
        0.0,
        1.0,
    )
    E = AP - t[..., None] * AB
    d2 = np.einsum("nki,nki->nk", E, E)
    cross = AB[..., 0] * AP[..., 1] - AB[..., 1] * AP[..., 0]
    inside = np.all(cross > 0, axis=1) | np.all(cross < 0, axis=1)
    k = np.argmin(d2, axis=1)
    rows = np.arange(P.shape[0])
    d = np.sqrt(d2[rows, k])
    e = E[rows, k]
    g = e / np.maximum(d, 1e-12)[:, None]
    g = np.where(inside[:, None], -g, g)
    return np.where(inside, -d, d), g


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply ``T`` to (N, 3) points (or one (3,) point)."""
    p = np.asarray(points, dtype=np.float64)
    return p @ T[:3, :3].T + T[:3, 3]


def rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of ``angle`` (rad) about unit ``axis`` (Rodrigues)."""
    k = unit(axis)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def prismatic_motion(axis: np.ndarray, q: float) -> np.ndarray:
    """Displacement of a body sliding by ``q`` metres along unit ``axis``."""
    return make_pose(t=unit(axis) * q)


def revolute_motion(axis: np.ndarray, origin: np.ndarray, q: float) -> np.ndarray:
    """Displacement of a body turning by ``q`` rad about ``axis`` through point ``origin``."""
    R = rotation_about(axis, q)
    o = np.asarray(origin, dtype=np.float64)
    return make_pose(R, o - R @ o)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) from quaternions (N, 4) in ``x, y, z, w`` order."""
    return Rotation.from_quat(np.asarray(q, dtype=np.float64)).as_matrix()


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Quaternions (N, 4) ``x, y, z, w`` from rotation matrices (N, 3, 3)."""
    return Rotation.from_matrix(np.asarray(R, dtype=np.float64)).as_quat()


def frame_from_up(up: np.ndarray, forward: np.ndarray | None = None) -> np.ndarray:
    """Orthonormal basis (3, 3) with rows ``(e1, e2, up)``.

    ``e1`` is ``forward`` made perpendicular to ``up`` when given (else any horizontal
    direction), ``e2 = up × e1``.
    """
    u = unit(up)
    if forward is None:
        forward = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.asarray(forward, dtype=np.float64) - np.dot(forward, u) * u
    e1 = unit(e1)
    return np.stack([e1, np.cross(u, e1), u])


def horizontal_unit(v: np.ndarray, up: np.ndarray, min_norm: float = 1e-9) -> np.ndarray | None:
    """``v`` without its component along the unit vector ``up``, made unit; None when that
    part is shorter than ``min_norm`` (``v`` too close to vertical to give a direction)."""
    h = np.asarray(v, dtype=np.float64) - (np.dot(v, up)) * np.asarray(up, dtype=np.float64)
    n = float(np.linalg.norm(h))
    return h / n if n > min_norm else None


def angle_between(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (rad) between two directions, in [0, π]."""
    c = float(np.dot(unit(a), unit(b)))
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def axis_angle_to(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (rad) between two *lines* (sign of either direction ignored), in [0, π/2]."""
    c = abs(float(np.dot(unit(a), unit(b))))
    return float(np.arccos(np.clip(c, 0.0, 1.0)))


# ----------------------------------------------------------------------------- noise


#: Savitzky–Golay smoothing weights, five samples, quadratic: the centre of the least-squares
#: parabola through a five-sample window.
_SAVGOL_5_2 = savgol_coeffs(5, 2)


def local_noise(points: np.ndarray) -> float:
    """Robust estimate of the per-axis position noise σ (m) of a densely sampled smooth track.

    The residual of a local quadratic fit over five samples (Savitzky–Golay) removes the motion
    itself, accelerations included; its variance is ``(1 - 17/35) σ²`` for white noise.  One
    outlier spoils the five windows around it, so the scale comes from the lower quartile of
    the absolute residuals (``0.3186 σ`` for a Gaussian), which tolerates that.
    """
    p = np.asarray(points, dtype=np.float64)
    if len(p) < 5:
        return 0.0
    # interior samples only: each against the quadratic through its five-sample window
    c = _SAVGOL_5_2
    e = p[2:-2] - sum(c[k] * p[k : len(p) - 4 + k] for k in range(5))
    q25 = np.percentile(np.abs(e - np.median(e, axis=0)), 25, axis=0)
    return float(np.sqrt(np.mean((q25 / 0.3186) ** 2) / (1.0 - 17.0 / 35.0)))


# ----------------------------------------------------------------------------- robust fits


@dataclass(frozen=True)
class LineFit:
    """A line ``point + s * direction``; ``residuals`` are distances of every input point."""

    point: np.ndarray
    direction: np.ndarray
    residuals: np.ndarray
    inliers: np.ndarray


@dataclass(frozen=True)
class CircleFit:
    """A circle of ``radius`` about ``axis`` through ``centre`` (at the points' mean height).

    ``residuals`` are 3D distances of every input point from the circle.
    """

    centre: np.ndarray
    axis: np.ndarray
    radius: float
    residuals: np.ndarray
    inliers: np.ndarray


@dataclass(frozen=True)
class PlaneFit:
    """A plane through ``point`` with unit ``normal``; ``residuals`` are point distances."""

    point: np.ndarray
    normal: np.ndarray
    residuals: np.ndarray
    inliers: np.ndarray


def _rng(seed: int | np.random.Generator | None) -> np.random.Generator:
    return seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)


def _pairs(n: int, k: int, rng: np.random.Generator, m: int = 2) -> np.ndarray:
    """``k`` random index tuples of ``m`` distinct indices in ``range(n)`` (k, m)."""
    idx = rng.integers(0, n, size=(k, m))
    # redraw tuples with a repeated index (rare for n >> m)
    for _ in range(8):
        dup = np.zeros(k, dtype=bool)
        for i in range(m):
            for j in range(i + 1, m):
                dup |= idx[:, i] == idx[:, j]
        if not dup.any():
            break
        idx[dup] = rng.integers(0, n, size=(int(dup.sum()), m))
    return idx


def _ordered_tuples(n: int, k: int, rng: np.random.Generator, m: int) -> np.ndarray:
    """``k`` tuples of ``m`` increasing indices spread over a random stretch of a sequence
    (gaps of 1 to n/(2m) samples): for time-ordered samples, where the model holds on one
    contiguous stretch (a hand on a handle), such tuples are far likelier all to be inliers than
    uniform draws."""
    gap = max(1, n // (2 * m))
    steps = rng.integers(1, gap + 1, size=(k, m - 1))
    offsets = np.concatenate([np.zeros((k, 1), dtype=np.int64), np.cumsum(steps, axis=1)], axis=1)
    first = rng.integers(0, np.maximum(n - offsets[:, -1], 1))
    return np.minimum(first[:, None] + offsets, n - 1)


def _line_distances(points: np.ndarray, point: np.ndarray, direction: np.ndarray) -> np.ndarray:
    d = points - point
    return np.linalg.norm(d - np.outer(d @ direction, direction), axis=1)


def fit_line(
    points: np.ndarray,
    *,
    threshold: float,
    up: np.ndarray | None = None,
    iterations: int = 64,
    seed: int | np.random.Generator | None = 0,
    max_elevation_deg: float = 90.0,
) -> LineFit:
    """Fit a 3D line robustly: 2-point sample consensus, then least squares on the inliers.

    With ``up`` given the refined line is constrained perpendicular to ``up`` (horizontal),
    its height the inliers' mean height; the consensus step only considers lines within
    ``max_elevation_deg`` of the horizontal (the refinement would tilt a steeper one off its
    inliers).

    Points that all coincide (within 1 nm) define no direction: the answer is then degenerate
    but valid -- the line through that point with an arbitrary unit direction (horizontal with
    ``up``), every point an inlier at distance 0.  Raises ValueError for no points.
    """
    P = np.asarray(points, dtype=np.float64)
    n = len(P)
    if n == 0:
        raise ValueError("fit_line needs at least one point")
    rng = _rng(seed)
    if n > 2 and float(np.ptp(P, axis=0).max()) <= 1e-9:
        inl = np.ones(n, dtype=bool)  # all points coincide: no hypothesis to score
    elif n > 2:
        k = min(iterations, n * (n - 1) // 2)
        idx = np.concatenate([_pairs(n, k // 2, rng), _ordered_tuples(n, k - k // 2, rng, m=2)])
        a, b = P[idx[:, 0]], P[idx[:, 1]]
        dirs = b - a
        norms = np.linalg.norm(dirs, axis=1)
        ok = norms > 1e-9
        a, dirs = a[ok], dirs[ok] / norms[ok, None]
        # distances of all points to all hypotheses, (k, n), by matrix products:
        # |p - a|^2 - ((p - a) . d)^2
        sq = (P * P).sum(axis=1)[None, :] - 2.0 * (a @ P.T) + (a * a).sum(axis=1)[:, None]
        along = dirs @ P.T - (a * dirs).sum(axis=1)[:, None]
        dist = np.sqrt(np.maximum(sq - along * along, 0.0))
        # MSAC score: truncated squared residuals
        cost = (np.minimum(dist, threshold) ** 2).sum(axis=1)
        if up is not None and max_elevation_deg < 90.0:
            steep = np.abs(dirs @ unit(up)) > np.sin(np.radians(max_elevation_deg))
            if not steep.all():
                cost[steep] = np.inf
        best = int(np.argmin(cost))
        inl = dist[best] < threshold
        if inl.sum() < 2:
            inl = np.ones(n, dtype=bool)
    else:
        inl = np.ones(n, dtype=bool)
    for _ in range(2):  # refine, re-select inliers, refine
        point, direction = _line_lsq(P[inl], up)
        res = _line_distances(P, point, direction)
        new = res < threshold
        if new.sum() < 2 or np.array_equal(new, inl):
            break
        inl = new
    point, direction = _line_lsq(P[inl], up)
    res = _line_distances(P, point, direction)
    return LineFit(point, direction, res, res < threshold)


def _line_lsq(P: np.ndarray, up: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    c = P.mean(axis=0)
    X = P - c
    if up is None:
        _, _, vt = np.linalg.svd(X, full_matrices=False)
        return c, vt[0]
    B = frame_from_up(up)
    xy = X @ B[:2].T
    _, _, vt = np.linalg.svd(xy, full_matrices=False)
    direction = vt[0] @ B[:2]
    return c, unit(direction)


def _circumcircles(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centres (k, 2) and radii (k,) of circles through 2D point triples (NaN if collinear)."""
    ax, ay = a[:, 0], a[:, 1]
    bx, by = b[:, 0], b[:, 1]
    cx, cy = c[:, 0], c[:, 1]
    d = 2.0 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    with np.errstate(divide="ignore", invalid="ignore"):
        a2, b2, c2 = ax * ax + ay * ay, bx * bx + by * by, cx * cx + cy * cy
        ux = (a2 * (by - cy) + b2 * (cy - ay) + c2 * (ay - by)) / d
        uy = (a2 * (cx - bx) + b2 * (ax - cx) + c2 * (bx - ax)) / d
    centres = np.stack([ux, uy], axis=1)
    radii = np.linalg.norm(a - centres, axis=1)
    return centres, radii


def fit_circle(
    points: np.ndarray,
    *,
    axis: np.ndarray,
    threshold: float,
    iterations: int = 96,
    seed: int | np.random.Generator | None = 0,
    radius_bounds: tuple[float, float] = (0.0, 10.0),
) -> CircleFit:
    """Fit a circle about a known axis direction robustly (3-point consensus, then geometric
    least squares with a soft-L1 loss on the inliers).

    The points are projected on the plane perpendicular to ``axis``; the circle's height along
    ``axis`` is the inliers' mean; residuals are 3D distances to the circle.
    """
    P = np.asarray(points, dtype=np.float64)
    n = len(P)
    rng = _rng(seed)
    B = frame_from_up(axis)
    uv = P @ B[:2].T
    h = P @ B[2]

    def dist(centre: np.ndarray, r: float, h0: float) -> np.ndarray:
        radial = np.linalg.norm(uv - centre, axis=1) - r
        return np.hypot(radial, h - h0)

    inl = np.ones(n, dtype=bool)
    init: tuple[np.ndarray, float] | None = None
    if n > 3:
        # half uniform draws, half spread along the sequence (tracks are time-ordered)
        idx = np.concatenate(
            [
                _pairs(n, iterations // 2, rng, m=3),
                _ordered_tuples(n, iterations - iterations // 2, rng, m=3),
            ]
        )
        centres, radii = _circumcircles(uv[idx[:, 0]], uv[idx[:, 1]], uv[idx[:, 2]])
        lo, hi = radius_bounds
        ok = np.isfinite(radii) & (radii >= lo) & (radii <= hi)
        if ok.any():
            centres, radii = centres[ok], radii[ok]
            # |uv - c|² by matrix products, not a (hypotheses × points × 2) array
            sq = (uv * uv).sum(axis=1)[None, :] - 2.0 * (centres @ uv.T)
            sq += (centres * centres).sum(axis=1)[:, None]
            radial = np.abs(np.sqrt(np.maximum(sq, 0.0)) - radii[:, None])
            cost = np.minimum(radial, threshold) ** 2
            best = int(np.argmin(cost.sum(axis=1)))
            inl = radial[best] < threshold
            init = (centres[best], float(radii[best]))
            if inl.sum() < 3:
                inl, init = np.ones(n, dtype=bool), None
    centre, r = _circle_lsq(uv[inl], threshold, radius_bounds, init)
    h0 = float(np.mean(h[inl]))
    res = dist(centre, r, h0)
    new = res < threshold
    if new.sum() >= 3 and not np.array_equal(new, inl):
        inl = new
        centre, r = _circle_lsq(uv[inl], threshold, radius_bounds, (centre, r))
        h0 = float(np.mean(h[inl]))
        res = dist(centre, r, h0)
    c3 = centre[0] * B[0] + centre[1] * B[1] + h0 * B[2]
    return CircleFit(c3, B[2].copy(), float(r), res, res < threshold)


def _circle_lsq(
    uv: np.ndarray,
    scale: float,
    bounds: tuple[float, float],
    init: tuple[np.ndarray, float] | None = None,
) -> tuple[np.ndarray, float]:
    """Geometric circle fit in 2D (Levenberg–Marquardt) with the radius kept in ``bounds``,
    started from Kåsa's algebraic fit (or ``init``).

    Outliers are removed by the caller's consensus step.  When the free optimum leaves the
    bounds, the radius is fixed at the nearer bound and only the centre is refined.
    """
    del scale  # the inliers are already selected; plain least squares on them
    if init is None:
        A = np.column_stack([2 * uv, np.ones(len(uv))])
        sol, _, rank, _ = np.linalg.lstsq(A, (uv**2).sum(axis=1), rcond=None)
        c0 = sol[:2]
        r0 = float(np.sqrt(max(sol[2] + c0 @ c0, 1e-12)))
        if rank < 3:  # collinear points: the widest circle allowed is the best start
            r0 = float("inf")
            c0 = uv.mean(axis=0) + _normal_2d(uv)
    else:
        c0, r0 = init
    lo, hi = bounds

    J = np.empty((len(uv), 3))
    J[:, 2] = -1.0

    def fj(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = uv - x[:2]
        rho = np.sqrt(np.einsum("ij,ij->i", d, d))
        J[:, :2] = -d / np.maximum(rho, 1e-12)[:, None]
        return rho - x[2], J.copy()

    if lo < r0 < hi and len(uv) >= 3:
        # a nearly straight arc runs off toward an unbounded radius: stop once it leaves the
        # bounds well, and fit the centre at the bound instead
        x = _levenberg_marquardt(fj, np.r_[c0, r0], leave=lambda x: x[2] > 1.5 * hi)
        if lo <= x[2] <= hi:
            return x[:2], float(x[2])
        r0 = float(x[2])
        c0 = x[:2]
    # radius at the bound: move the start centre onto the same side of the points
    r_fix = float(np.clip(r0, lo, hi))
    mid = uv.mean(axis=0)
    away = c0 - mid
    n = float(np.linalg.norm(away))
    c0 = mid + (away / n if n > 1e-12 else np.array([1.0, 0.0])) * r_fix

    def fj2(c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = uv - c
        rho = np.sqrt(np.einsum("ij,ij->i", d, d))
        return rho - r_fix, -d / np.maximum(rho, 1e-12)[:, None]

    c = _levenberg_marquardt(fj2, c0) if len(uv) >= 2 else c0
    return c, r_fix


def _levenberg_marquardt(
    fj: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    x0: np.ndarray,
    iterations: int = 30,
    tol: float = 1e-7,
    leave: Callable[[np.ndarray], bool] | None = None,
) -> np.ndarray:
    """Minimise ``|f(x)|²`` for a problem of two or three parameters (a circle's centre and
    radius) from a good start; ``fj(x)`` returns the residuals and their Jacobian.  A dozen
    lines of numpy instead of :func:`scipy.optimize.least_squares`, whose set-up costs more
    than the whole solve at this size and is called hundreds of times per track.  ``leave(x)``
    ends it early (the solution left its domain)."""
    x = np.asarray(x0, dtype=np.float64).copy()
    r, J = fj(x)
    cost = float(r @ r)
    lam = 1e-3
    for _ in range(iterations):
        A = J.T @ J
        g = J.T @ r
        damped = A + lam * np.diag(np.diag(A) + 1e-12)
        try:
            step = np.linalg.solve(damped, -g)
        except np.linalg.LinAlgError:  # degenerate points (all in one place)
            break
        x_new = x + step
        r_new, J_new = fj(x_new)
        cost_new = float(r_new @ r_new)
        if cost_new < cost:
            done = cost - cost_new < tol * max(cost, 1e-12) or np.abs(step).max() < 1e-8
            x, r, J, cost, lam = x_new, r_new, J_new, cost_new, lam * 0.3
            if done or (leave is not None and leave(x)):
                break
        else:
            lam *= 10.0
            if lam > 1e8:
                break
    return x


def _normal_2d(uv: np.ndarray) -> np.ndarray:
    """A unit normal to the principal direction of 2D points."""
    X = uv - uv.mean(axis=0)
    d = np.linalg.svd(X, full_matrices=False)[2][0] if len(uv) >= 2 else np.array([1.0, 0.0])
    return np.array([-d[1], d[0]])


def fit_plane(
    points: np.ndarray,
    *,
    threshold: float,
    iterations: int = 64,
    seed: int | np.random.Generator | None = 0,
) -> PlaneFit:
    """Fit a plane robustly: 3-point consensus, then total least squares on the inliers."""
    P = np.asarray(points, dtype=np.float64)
    n = len(P)
    rng = _rng(seed)
    inl = np.ones(n, dtype=bool)
    if n > 3:
        idx = _pairs(n, iterations, rng, m=3)
        a, b, c = P[idx[:, 0]], P[idx[:, 1]], P[idx[:, 2]]
        normals = np.cross(b - a, c - a)
        norms = np.linalg.norm(normals, axis=1)
        ok = norms > 1e-12
        if ok.any():
            normals = normals[ok] / norms[ok, None]
            dist = np.abs(np.einsum("knj,kj->kn", P[None] - a[ok][:, None], normals))
            best = int(np.argmin((np.minimum(dist, threshold) ** 2).sum(axis=1)))
            inl = dist[best] < threshold
            if inl.sum() < 3:
                inl = np.ones(n, dtype=bool)
    c = P[inl].mean(axis=0)
    _, _, vt = np.linalg.svd(P[inl] - c, full_matrices=False)
    normal = vt[2]
    res = np.abs((P - c) @ normal)
    return PlaneFit(c, normal, res, res < threshold)


#: how far a pose may be from rigid (rotation orthonormality, last row)
RIGID_TOL = 1e-6


def rigid_problem(T: np.ndarray) -> str | None:
    """Why the 4x4 ``T`` is not a rigid transform, or None when it is (within
    :data:`RIGID_TOL`; a NaN or an overflow is a reason too)."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        return "it is not a finite 4x4 matrix"
    if np.max(np.abs(T[3] - [0.0, 0.0, 0.0, 1.0])) > RIGID_TOL:
        return f"its last row is {T[3].tolist()}, not [0, 0, 0, 1]"
    R = T[:3, :3]
    if np.max(np.abs(R)) > 1.0 + RIGID_TOL:  # no rotation has such an entry (and R^T R overflows)
        return "its rotation is not orthonormal (an entry exceeds 1)"
    err = float(np.max(np.abs(R.T @ R - np.eye(3))))
    if err > RIGID_TOL:
        return f"its rotation is not orthonormal (R^T R differs from I by {err:.3g})"
    if np.linalg.det(R) < 0:
        return "its rotation is a reflection (determinant -1)"
    return None
