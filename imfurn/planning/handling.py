"""The handling motion: the eq. (1) loop that keeps the hand on the handle through the opening.

In: the initial handling pose ``q_init`` (hand at ``targets[0]``), the hand targets
``T_world_hand`` ``(N, 4, 4)`` along the opening, the openings, the static obstacles and the
board's footprints per opening (world xy).  Out: a :class:`HandlingRun` -- one configuration
per opening step with its hand error, platform clearance, ``C`` and joint-limit margin, and
why it stopped when it did not reach the end.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from imfurn._types import Config, FloatArray, Poses
from imfurn.geometry import planar_pose, wrap_angle
from imfurn.planning.clearance import Footprints, platform_clearance
from imfurn.planning.config import HandlingConfig, RepulsionConfig
from imfurn.planning.manipulability import Manipulability
from imfurn.planning.maps import Map2D
from imfurn.planning.task import planar_hand
from imfurn.robot import Base, MobileManipulator
from imfurn.robot.kinematics import HandKinematics

__all__ = ["Handling", "HandlingRun", "carried_bases", "limit_gradient", "repulsion"]


@dataclass
class HandlingRun:
    """One run of the eq. (1) loop (arrays per opening step done)."""

    ok: bool
    reason: str | None
    poses: FloatArray
    openings: FloatArray
    err_p: FloatArray
    err_r: FloatArray
    clearance: FloatArray
    C: FloatArray
    margin: FloatArray
    iters: FloatArray
    best: FloatArray
    time: float
    steps_done: int


class Handling:
    """The eq. (1) loop of one robot with one set of parameters (:meth:`run`).

    ``handling`` are the loop's parameters, ``repulsion`` those of ``r`` (the cautious retry
    passes its own), ``clearance_min`` the platform clearance a run must keep.
    """

    def __init__(
        self,
        robot: MobileManipulator,
        kin: HandKinematics,
        manip: Manipulability,
        handling: HandlingConfig,
        repulsion: RepulsionConfig,
        clearance_min: float,
    ) -> None:
        self.robot, self.kin, self.manip = robot, kin, manip
        self.cfg, self.rep = handling, repulsion
        self.clearance_min = clearance_min

    def run(
        self,
        q_init: Config,
        targets: Poses,
        openings: FloatArray,
        obstacles: Map2D,
        quads: FloatArray,
    ) -> HandlingRun:
        """Run eq. (1) from ``q_init`` (hand at ``targets[0]``) through ``targets``
        ``(N, 4, 4)`` (world), the board at ``openings`` with footprints ``quads``."""
        t0 = time.perf_counter()
        n, r = len(targets), self.robot
        poses = np.empty((n, r.nq))
        err_p, err_r, iters, best = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
        C = np.full(n, np.nan)
        q = np.asarray(q_init, dtype=np.float64).copy()
        terms = _NullSpaceTerms(self, q, targets, obstacles, quads)
        reason: str | None = None
        done = 0
        self.kin.pose_jacobian(q)
        for j in range(n):
            z = None
            if terms.active and j > 0:
                z, C[j - 1], best[j - 1] = terms.at(j, q)
            q, ep, er, it = self._follow(q, targets[j], z)
            poses[j] = q
            err_p[j], err_r[j], iters[j] = ep, er, it
            done = j + 1
            if ep > self.cfg.track_tol or er > self.cfg.track_tol_rot:
                reason = (
                    f"the hand cannot follow the handle at step {j} (opening "
                    f"{openings[j]:.3f}): error {ep * 1e3:.1f} mm / {math.degrees(er):.2f} deg "
                    f"after {it} sub-iterations (out of reach or blocked by joint limits)"
                )
                break
        poses, op = poses[:done], np.asarray(openings[:done], dtype=np.float64)
        C = self._fill_costs(poses, C[:done])
        clear = platform_clearance(r, obstacles, poses, quads[:done])
        if reason is None:
            reason = self._clearance_failure(clear, op)
        return HandlingRun(
            ok=reason is None,
            reason=reason,
            poses=poses,
            openings=op,
            err_p=err_p[:done],
            err_r=err_r[:done],
            clearance=clear,
            C=C,
            margin=np.minimum(poses[:, 3:] - r.lower, r.upper - poses[:, 3:]).min(axis=1),
            iters=iters[:done],
            best=best[:done],
            time=time.perf_counter() - t0,
            steps_done=done,
        )

    def _follow(
        self, q: Config, T: FloatArray, z: FloatArray | None
    ) -> tuple[Config, float, float, int]:
        """Sub-iterations of eq. (1) towards the hand target ``T`` (world) from ``q`` (the
        null-space motion ``z`` in the first only).  Returns ``(q, position error, rotation
        error, sub-iterations)``."""
        cfg, r = self.cfg, self.robot
        lo, hi = r.lower, r.upper
        it = 0
        while True:
            R_, p_, J_ = self.kin.pose_jacobian(q)
            e = np.empty(6)
            e[:3] = T[:3, 3] - p_
            e[3:] = pin.log3(T[:3, :3] @ R_.T)
            ep, er = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
            if (ep < cfg.tol_pos and er < cfg.tol_rot and (it > 0 or z is None)) or (
                it >= cfg.max_subiter
            ):
                return q, ep, er, it
            u = whole_body_step(
                J_,
                e,
                z if it == 0 else None,
                q[3:],
                lo,
                hi,
                r.drive.nu,
                cfg.damping,
                cfg.singular_eps,
            )
            scale = _step_scale(u, r.drive.nu, cfg.max_step)
            if scale < 1.0:  # bound the step (keeps the linearisation valid)
                u = u * scale
            q = r.integrate(q, u)
            th = q[3:]
            np.minimum(np.maximum(th, lo, out=th), hi, out=th)  # clamp (np.clip: slower)
            it += 1

    def _fill_costs(self, poses: FloatArray, C: FloatArray) -> FloatArray:
        """``C`` with the poses the loop did not compute it for (the last one, or every one
        without ``m``) filled in."""
        miss = np.flatnonzero(np.isnan(C))
        if miss.size:
            C[miss] = self.manip.costs(poses[miss, 3:])
        return C

    def _clearance_failure(self, clear: FloatArray, openings: FloatArray) -> str | None:
        """Why a run whose platform clearances per step are ``clear`` fails (None when it
        keeps ``clearance_min``; a fixed base has none to keep)."""
        if not self.robot.drive.mobile:
            return None
        bad = np.flatnonzero(clear < self.clearance_min - 1e-9)
        if not bad.size:
            return None
        jb = int(bad[0])
        return (
            f"platform clearance {clear[jb] * 100:.1f} cm below the required "
            f"{self.clearance_min * 100:.1f} cm at step {jb} (opening {openings[jb]:.3f})"
        )


class _NullSpaceTerms:
    """The null-space vector ``z`` of eq. (1) per opening step for one run: ``m`` (eq. 3, 4),
    ``K r`` (eq. 5), the limit gradient ``l``, the carry pull ``g`` and the posture pull.

    It keeps where the map's distance was last measured: the exact queries only run when an
    obstacle may lie within the influence distance of ``r``.
    """

    def __init__(
        self,
        handling: Handling,
        q: Config,
        targets: Poses,
        obstacles: Map2D,
        quads: FloatArray,
    ) -> None:
        cfg, r = handling.cfg, handling.robot
        self.h, self.obstacles, self.n = handling, obstacles, len(targets)
        self.active = cfg.null_space and cfg.lam > 0
        self.platform = r.drive.mobile
        self.theta_ref = q[3:].copy()
        # bounding circles of the board footprints and a reference distance to the map
        self.q_cent = quads.mean(axis=1)
        self.q_rad = np.max(np.linalg.norm(quads - self.q_cent[:, None], axis=2), axis=1)
        self.feet = Footprints(quads)
        self.p_ref = q[:2].copy()
        self.d_map_ref = float(obstacles.signed_distance(q[:2])) if self.platform else math.inf
        with_carry = self.platform and self.active and cfg.carry_gain > 0
        self.carried = carried_bases(q, targets) if with_carry else None

    def at(self, j: int, q: Config) -> tuple[FloatArray, float, float]:
        """``z`` (nu,) at opening step ``j`` from ``q``, with ``C`` of ``q`` and the Fig. 7
        trial chosen (nan and 0 when ``m`` is not used)."""
        h = self.h
        cfg, r = h.cfg, h.robot
        k = r.drive.nu
        z = np.zeros(r.nu)
        C, best = math.nan, 0.0
        if self.platform and cfg.use_m:
            m, res = h.manip.platform_term(q[3:], cfg.w_m, cfg.m_rule)
            z[:k] += cfg.lam * m
            C, best = res.costs[0], res.best
        if self.platform and cfg.use_r:
            rep = self._repulsion(j, q)
            if rep is not None:
                z[:k] += cfg.lam * cfg.K * rep
        if cfg.use_limits:
            z[k:] += limit_gradient(q[3:], r.lower, r.upper, cfg.limit_buffer, cfg.limit_gain)
        if self.carried is not None:
            step = self.carried[j] - self.carried[j - 1]
            z[:k] += carry_pull(q, self.carried[j], step, r.drive, cfg)
        if self.platform and cfg.posture_gain > 0:
            z[k:] += cfg.posture_gain * (self.theta_ref - q[3:])
        return z, C, best

    def _repulsion(self, j: int, q: Config) -> FloatArray | None:
        """``r`` at step ``j`` from the map (when near) and the board's coming footprints, or
        None when a cheap lower bound of the clearance puts both out of its reach."""
        h = self.h
        rep_cfg, radius = h.rep, h.robot.footprint_radius
        hi_j = min(self.n, j + 1 + rep_cfg.lookahead)
        moved = math.hypot(q[0] - self.p_ref[0], q[1] - self.p_ref[1])
        lb_map = self.d_map_ref - moved
        lb_board = float(
            np.min(
                np.hypot(self.q_cent[j:hi_j, 0] - q[0], self.q_cent[j:hi_j, 1] - q[1])
                - self.q_rad[j:hi_j]
            )
        )
        near_map = lb_map - radius < rep_cfg.influence
        if not (near_map or lb_board - radius < rep_cfg.influence_board):
            return None
        ahead = self.feet.slice(j, hi_j)
        rep, d_map = repulsion(
            q, self.obstacles if near_map else None, ahead, h.robot, rep_cfg, h.clearance_min
        )
        if near_map:
            self.d_map_ref, self.p_ref = d_map, q[:2].copy()
        return rep


def whole_body_step(
    J: FloatArray,
    e: FloatArray,
    z: FloatArray | None,
    th: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    k: int,
    damping: float,
    singular_eps: float,
) -> FloatArray:
    """One whole-body step: ``u = J^+ e + (null-space motion for z)``; ``k`` base inputs,
    joint angles ``th`` within ``[lo, hi]``.

    ``J^+`` is the singularity-damped least-squares inverse (damping up to ``damping`` below
    ``sigma_min = singular_eps``).  The null-space motion realises ``z`` without disturbing
    the hand: its platform part is matched as closely as the null space allows, its arm part
    projected.  Joints at a limit that the step would push further drop out and the step is
    solved again.
    """
    nu = J.shape[1]
    act = np.ones(nu, dtype=bool)
    u = np.zeros(nu)
    for _ in range(3):
        Ja = J[:, act]
        U, S, Vt = np.linalg.svd(Ja, full_matrices=True)
        r = S.size
        smin = S[-1]
        mu2 = 0.0
        if smin < singular_eps:
            mu2 = (1.0 - (smin / singular_eps) ** 2) * damping**2
        f = S / (S * S + mu2)
        ua = Vt[:r].T @ (f * (U[:, :r].T @ e))
        if z is not None and Vt.shape[0] > r:
            za = z[act]
            N = Vt[r:].T  # orthonormal basis of the null space (active columns)
            un = N @ (N.T @ np.concatenate((np.zeros(k), za[k:])))
            if k:
                Np = N[:k]  # platform rows
                un = un + N @ (Np.T @ _solve_small(Np @ Np.T, za[:k], 1e-6))
            ua = ua + un
        u[:] = 0.0
        u[act] = ua
        ut = u[k:]
        blocked = act[k:] & (((th <= lo + 1e-9) & (ut < 0)) | ((th >= hi - 1e-9) & (ut > 0)))
        if not blocked.any():
            return u
        act[k:] &= ~blocked
    return u


def _step_scale(u: FloatArray, k: int, max_step: tuple[float, float, float]) -> float:
    """Factor (at most 1) that bounds the step ``u``: the base's translation speed and turn
    rate (its inputs are the translational ones, then the turn rate) and each joint's step."""
    max_v, max_w, max_j = max_step
    scale = 1.0
    if k:
        v = math.hypot(*u[: k - 1])
        scale = min(scale, max_v / max(v, 1e-12), max_w / max(abs(u[k - 1]), 1e-12))
    amax = float(np.max(np.abs(u[k:]))) if len(u) > k else 0.0
    return min(scale, max_j / max(amax, 1e-12))


def carry_pull(
    q: Config, ref: FloatArray, ref_step: FloatArray, drive: Base, cfg: HandlingConfig
) -> FloatArray:
    """Platform inputs pulling the base at ``q`` towards its carried pose ``ref``
    ``(x, y, phi)`` (world; ``ref_step`` its motion over this opening step): the pose
    error in base axes times ``carry_gain``; a nonholonomic base turns towards a sideways
    error (in the direction it is driving, ``carry_lateral_gain``)."""
    c, s = math.cos(q[2]), math.sin(q[2])
    dx, dy = ref[0] - q[0], ref[1] - q[1]
    ex, ey = c * dx + s * dy, -s * dx + c * dy
    ephi = wrap_angle(ref[2] - q[2])
    g = cfg.carry_gain
    if not drive.holonomic:
        ahead = c * ref_step[0] + s * ref_step[1]
        sign = 1.0 if ahead >= 0.0 else -1.0
        return g * np.array([ex, ephi + cfg.carry_lateral_gain * sign * ey])
    return g * np.array([ex, ey, ephi])


def repulsion(
    q: Config,
    obstacles: Map2D | None,
    quads: Footprints | FloatArray,
    robot: MobileManipulator,
    cfg: RepulsionConfig,
    clearance_min: float,
) -> tuple[FloatArray, float]:
    """Platform part of ``r`` (eq. 5, Fig. 8): push away from the nearest map obstacle and
    from the board at its coming openings (footprints ``quads`` (L, 4, 2), or their
    :class:`~imfurn.planning.clearance.Footprints`), each growing as its clearance shrinks
    (the moving board acts from farther away, ``influence_board``); the two pushes add.
    Returns ``(r, distance of the base centre to the map)``; ``obstacles=None`` skips the
    map (known to be out of r's reach).

    Nonholonomic base: ``(w21 r_d, w22 r_phi)`` -- drive along the escape direction and turn
    the nearer of forward/backward towards it; holonomic: ``(x, y, 0)`` in base axes.
    """
    p = q[:2]
    if obstacles is None:  # known to be out of reach of r: the board only
        d1, g1 = math.inf, np.zeros(2)
    else:
        d1, g1 = obstacles.distance_and_gradient(p)
    feet = quads if isinstance(quads, Footprints) else Footprints(quads)
    d2, g2 = feet.nearest(p)
    out = np.zeros(robot.drive.nu)
    for d, g, infl in (
        (float(d1), g1, cfg.influence),
        (d2, g2, max(cfg.influence_board, cfg.influence)),
    ):
        c = d - robot.footprint_radius
        if c >= infl:
            continue
        # Fig. 8: zero at the influence distance, 1 at the required clearance plus a
        # safety margin, growing steeply beyond
        x = (infl - c) / max(infl - clearance_min - cfg.r_margin, 1e-9)
        f = min(x * x, cfg.r_max)
        ph = q[2]
        h = np.array([math.cos(ph), math.sin(ph)])
        along = float(g @ h)
        lateral = float(h[0] * g[1] - h[1] * g[0])
        if not robot.drive.holonomic:
            turn = lateral if along >= 0 else -lateral
            out += f * np.array([cfg.w_r[0] * along, cfg.w_r[1] * turn])
        else:
            gb = np.array([h[0] * g[0] + h[1] * g[1], -h[1] * g[0] + h[0] * g[1]])
            out += f * np.array([cfg.w_r[0] * gb[0], cfg.w_r[0] * gb[1], 0.0])
    return out, float(d1)


def carried_bases(q: Config, targets: Poses) -> FloatArray:
    """Base poses ``(N, 3)`` (world x, y, heading) that keep the base at ``q`` in its pose
    relative to the hand as the hand goes through ``targets`` ``(N, 4, 4)`` (world,
    ``targets[0]`` the hand's pose at ``q``); headings continuous.  The base is carried with
    the hand's motion over the floor (:func:`~imfurn.planning.task.planar_hand`): a hand that
    pitches with a board about a horizontal hinge would otherwise swing the base into the
    furniture."""
    targets = planar_hand(targets)
    T_hand0_world = np.linalg.inv(targets[0])
    T_hand_base = T_hand0_world @ planar_pose(float(q[0]), float(q[1]), float(q[2]))
    T_world_base = targets @ T_hand_base
    phi = np.unwrap(np.arctan2(T_world_base[:, 1, 0], T_world_base[:, 0, 0]))
    phi += q[2] - phi[0]
    return np.column_stack((T_world_base[:, 0, 3], T_world_base[:, 1, 3], phi))


def _solve_small(A: FloatArray, b: FloatArray, reg: float) -> FloatArray:
    """``(A + reg I)^-1 b`` for a small symmetric ``A`` (2x2 in closed form)."""
    if A.shape == (2, 2):
        a, c, d = A[0, 0] + reg, A[0, 1], A[1, 1] + reg
        det = a * d - c * c
        return np.array([d * b[0] - c * b[1], a * b[1] - c * b[0]]) / det
    return np.linalg.solve(A + reg * np.eye(len(A)), b)


def limit_gradient(
    th: FloatArray, lo: FloatArray, hi: FloatArray, buffer: float, gain: float
) -> FloatArray:
    """Joint-limit avoidance step (rad per step): zero outside a ``buffer`` from the limits,
    growing linearly to ``gain`` at a limit, pointing away from it."""
    if buffer <= 0 or gain <= 0:
        return np.zeros_like(th)
    a = np.minimum(np.maximum((buffer - (th - lo)) / buffer, 0.0), 1.0)
    b = np.minimum(np.maximum((buffer - (hi - th)) / buffer, 0.0), 1.0)
    return gain * (a - b)
