"""Online estimate of the articulation while the robot opens: the IM-model as the prior, the
hand's sensed path as the data.

In: the joint type, the prior's axis (and, for a revolute joint, a point of its hinge line) in
the **world** frame, the hand's sensed position at the grasp and the prior's opening direction
there; then the hand's sensed positions (world) as the mechanism moves.  Out: the maximum a
posteriori axis and hinge line (world), the opening ``s`` (m or rad) of a sensed position, and
the data's residual from the estimated path.

Both joint types are estimated the same way: a Gauss-Newton step on the prior's parameters
(the axis direction: two small angles; the hinge line's position across the axis: two
lengths; a prismatic path's offset from the grasp: two lengths), weighted by the
:class:`PriorSpread` and the sensing noise.  With a short stretch of data the prior dominates;
as the path grows it takes over.  No kind is named: the estimate is of the
:class:`~imfurn.models.Articulation`'s own parameters, and the board motion of the estimate
comes from the kind's plugin (:mod:`imfurn.control.opening`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from imfurn._types import FloatArray, Vec3
from imfurn.errors import InputError

__all__ = ["OnlineArticulation", "PriorSpread"]


@dataclass(frozen=True)
class PriorSpread:
    """One-sigma spread of the prior where the IM-model states none, and of the sensing.

    ``axis`` (rad): the axis direction; ``origin`` (m): a hinge line's position across its
    axis; ``sensing`` (m): the hand position's noise (encoders and odometry); ``offset`` (m):
    a straight path's offset from the sensed grasp point; ``bow`` (m):
    how far the sensed path may bend as a whole (the odometry's heading wobbles by tenths of
    a degree, metres from the hand): a hinge's radius shows only in the bend of its arc (2 cm
    over 0.65 rad at 0.4 m), so the data tell it no better than a bend of ``bow`` allows,
    however many points they hold.  Defaults: the
    teaching's typical errors (``docs/benchmarks.md``: a drawer's axis 1-3 deg, a hinge 5-30
    mm off).
    """

    axis: float = math.radians(3.0)
    origin: float = 0.02
    sensing: float = 0.003
    offset: float = 0.002
    bow: float = 0.003


def _basis(u: Vec3) -> FloatArray:
    """(3, 2): an orthonormal basis of the plane perpendicular to the unit vector ``u``."""
    a = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    b1 = np.cross(u, a)
    b1 /= np.linalg.norm(b1)
    return np.column_stack([b1, np.cross(u, b1)])


class OnlineArticulation:
    """MAP estimate of a prismatic or revolute joint from the prior and the sensed path (world).

    ``axis`` is oriented so that the opening grows along it (prismatic) or about it by the
    right-hand rule (revolute); ``origin`` is a point of the hinge line (ignored for a
    prismatic joint); ``start`` the hand's sensed position at the grasp.
    """

    def __init__(
        self,
        joint_type: str,
        axis: Vec3,
        origin: Vec3,
        start: Vec3,
        spread: PriorSpread | None = None,
        min_step: float = 0.0015,
        max_points: int = 240,
    ) -> None:
        if joint_type not in ("prismatic", "revolute"):
            raise InputError(f"unknown joint type {joint_type!r}", field="joint_type")
        a = np.asarray(axis, dtype=np.float64)
        n = float(np.linalg.norm(a))
        if not math.isfinite(n) or n < 1e-9:
            raise InputError("the prior's axis is not a direction", field="axis")
        self.joint_type = joint_type
        self.revolute = joint_type == "revolute"
        self.spread = spread or PriorSpread()
        self.a0 = a / n
        self.B = _basis(self.a0)
        o = np.asarray(origin, dtype=np.float64)
        self.start = np.asarray(start, dtype=np.float64).copy()
        # the hinge line's point level with the grasp: its tilt and its offset then act apart
        self.o0 = o + ((self.start - o) @ self.a0) * self.a0
        self.theta = np.zeros(4)  # (axis tilt, line offset) in the prior's basis
        self.min_step, self.max_points = min_step, max_points
        self.points: list[Vec3] = [self.start.copy()]
        self.residual_rms = 0.0
        self._lam = 1e-3  # Levenberg-Marquardt damping, carried between refits
        self._update()

    # -- the estimate ------------------------------------------------------------------------

    def _update(self) -> None:
        a = self.a0 + self.B @ self.theta[:2]
        self.axis: Vec3 = a / np.linalg.norm(a)
        self.origin: Vec3 = self.o0 + self.B @ self.theta[2:]

    def add(self, p: Vec3) -> bool:
        """Add a sensed hand position (world) when it moved ``min_step`` from the last one kept
        (the oldest half is thinned when ``max_points`` are kept); True when it was added."""
        p = np.asarray(p, dtype=np.float64)
        if float(np.linalg.norm(p - self.points[-1])) < self.min_step:
            return False
        self.points.append(p.copy())
        if len(self.points) > self.max_points:
            half = len(self.points) // 2
            self.points = [self.points[0], *self.points[1:half:2], *self.points[half:]]
        return True

    def refit(self, iterations: int = 1) -> None:
        """Gauss-Newton steps on the parameters (warm-started from the last estimate)."""
        P = np.asarray(self.points[1:])
        if len(P) < 3:
            return
        w = np.full(len(P), 1.0 / self.spread.sensing**2)  # per point
        for _ in range(iterations):
            if self.revolute:
                self.theta = self._revolute_step(P, w)
            else:
                self.theta = self._prismatic_solve(P, w)
        self._update()
        r = self._residuals(P, self.theta)
        if self.revolute:  # what the sensing's bend explains is no sign of another motion
            wu, c, u = self._bow(P, self._jacobian(P, self.theta, r), np.r_[w, w])
            r = r - u * (float(wu @ r) / c)
        self.residual_rms = float(np.sqrt(np.mean(r**2)))

    def _prior_weights(self) -> FloatArray:
        sp = self.spread
        second = sp.origin if self.revolute else sp.offset
        return 1.0 / np.array([sp.axis, sp.axis, second, second]) ** 2

    def _prismatic_solve(self, P: FloatArray, w: FloatArray) -> FloatArray:
        """The straight path's tilt and offset: weighted linear least squares about the prior
        (the residual of ``d`` across the axis is ``B^T d - offset - (a0 . d) tilt``; ``w``
        the points' weights, 1/m^2)."""
        d = P - self.start
        y = d @ self.B  # (n, 2)
        t = d @ self.a0  # (n,)
        A = np.zeros((4, 4))
        b = np.zeros(4)
        stt, st = float(w @ t**2), float(w @ t)
        A[:2, :2] = stt * np.eye(2)
        A[:2, 2:] = A[2:, :2] = st * np.eye(2)
        A[2:, 2:] = float(w.sum()) * np.eye(2)
        b[:2], b[2:] = (w * t) @ y, w @ y
        A = A + np.diag(self._prior_weights())
        return np.linalg.solve(A, b)

    def _residuals(self, P: FloatArray, theta: FloatArray) -> FloatArray:
        """The data's residuals (m) from the path of the parameters ``theta``."""
        a = self.a0 + self.B @ theta[:2]
        a /= np.linalg.norm(a)
        if not self.revolute:
            d = P - self.start - self.B @ theta[2:]
            return np.linalg.norm(d - np.outer(d @ a, a), axis=1)
        o = self.o0 + self.B @ theta[2:]
        ws = self.start - o
        rs = np.linalg.norm(ws - (ws @ a) * a)
        W = P - o
        h = W @ a
        radial = np.linalg.norm(W - np.outer(h, a), axis=1) - rs
        axial = h - ws @ a
        return np.concatenate([radial, axial])

    def _cost(
        self, P: FloatArray, theta: FloatArray, w: FloatArray, bow: tuple[FloatArray, float]
    ) -> float:
        r = self._residuals(P, theta)
        wu, c = bow
        return float(w @ r**2) - float(wu @ r) ** 2 / c + float(self._prior_weights() @ theta**2)

    def _jacobian(self, P: FloatArray, th: FloatArray, r0: FloatArray) -> FloatArray:
        """d residuals / d parameters at ``th`` (forward differences; ``r0`` the residuals)."""
        eps = 1e-7
        J = np.empty((r0.size, 4))
        for k in range(4):
            e = th.copy()
            e[k] += eps
            J[:, k] = (self._residuals(P, e) - r0) / eps
        return J

    def _bow(
        self, P: FloatArray, J: FloatArray, w: FloatArray
    ) -> tuple[FloatArray, float, FloatArray]:
        """The sensing's bend as a rank-one error: ``bow`` (m) times the pattern ``u`` the
        residuals take when the hinge moves towards the middle of the sensed arc (scaled to
        1 m at its largest).  Returns ``(w u, c, u)`` with ``c = 1/bow^2 + u' w u``: the
        residuals' weight matrix is then ``diag(w) - (w u)(w u)' / c``."""
        a = self.axis

        def across(v: Vec3) -> Vec3:  # the part of v across the axis, unit length
            v = v - (v @ a) * a
            return v / max(float(np.linalg.norm(v)), 1e-12)

        # the middle of the arc by angle (halfway from the grasp to the last point), so that
        # thinning the kept points does not move it
        mid = across(self.start - self.origin) + across(P[-1] - self.origin)
        n = float(np.linalg.norm(mid))
        u = J[:, 2:] @ (self.B.T @ (mid / max(n, 1e-9)))
        scale = float(np.max(np.abs(u[: len(P)])))
        if n < 1e-6 or scale < 1e-12:
            return np.zeros_like(w), 1.0, np.zeros_like(w)
        u = u / scale
        wu = w * u
        return wu, 1.0 / self.spread.bow**2 + float(u @ wu), u

    def _revolute_step(self, P: FloatArray, w_pt: FloatArray) -> FloatArray:
        """One Levenberg-Marquardt step on the hinge's tilt and position (forward differences):
        the short arcs of the first centimetres leave the circle's plane and radius weakly
        determined, so a step is only taken when it lowers the posterior cost."""
        th = self.theta
        r0 = self._residuals(P, th)
        J = self._jacobian(P, th, r0)
        w = np.concatenate([w_pt, w_pt])  # the radial, then the axial residuals
        wu, c, _ = self._bow(P, J, w)
        bow = (wu, c)
        Jwu = J.T @ wu
        pw = self._prior_weights()
        H = (J.T * w) @ J - np.outer(Jwu, Jwu) / c + np.diag(pw)
        g = (J.T * w) @ r0 - Jwu * float(wu @ r0) / c + pw * th
        c0 = float(w @ r0**2) - float(wu @ r0) ** 2 / c + float(pw @ th**2)
        lam = self._lam
        for _ in range(6):
            step = np.linalg.solve(H + lam * np.diag(np.diag(H)), -g)
            if self._cost(P, th + step, w, bow) < c0:
                self._lam = max(lam / 3.0, 1e-4)
                return th + step
            lam *= 4.0
        self._lam = lam
        return th

    # -- what the estimate says ---------------------------------------------------------------

    def opening(self, p: Vec3) -> float:
        """The opening (m or rad) at the sensed hand position ``p`` (world) on the estimate."""
        d = np.asarray(p, dtype=np.float64) - self.start
        if not self.revolute:
            return float(d @ self.axis)
        u = self.axis
        w0 = self.start - self.origin
        w1 = np.asarray(p, dtype=np.float64) - self.origin
        w0 = w0 - (w0 @ u) * u
        w1 = w1 - (w1 @ u) * u
        return float(math.atan2(np.cross(w0, w1) @ u, w0 @ w1))

    def radius(self) -> float:
        """The held point's distance (m) from the hinge line (0 for a prismatic joint)."""
        if not self.revolute:
            return 0.0
        w = self.start - self.origin
        return float(np.linalg.norm(w - (w @ self.axis) * self.axis))

    def point(self, s: float) -> Vec3:
        """Where the estimate puts the held point (world) at opening ``s``."""
        if not self.revolute:
            return self.start + self.B @ self.theta[2:] + s * self.axis
        u, w = self.axis, self.start - self.origin
        c, sn = math.cos(s), math.sin(s)
        rot = w * c + np.cross(u, w) * sn + u * (u @ w) * (1.0 - c)
        return self.origin + rot
