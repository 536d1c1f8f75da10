"""The hand holding a handle, physically: an impedance-controlled hand against a mechanism.

In: the hand's commanded pose (world frame, the true world), the furniture with its true
motion, the point of the handle the hand holds, the mechanism's :class:`Resistance` and the
robot's :class:`~imfurn.robot.Compliance`.  Out: a :class:`ContactState` -- where the
mechanism settles (its joint coordinate ``s``), the hand's actual pose (it moves with the
handle while the grip holds), the force and torque through the grip (world frame), and whether
the grip held.

The model is quasi-static.  The hand is a spring ``f = K (x_cmd - x)`` about the commanded
pose; the held point can only move along its path ``p(s)``; the mechanism moves when the
spring's generalised force along the path, ``Q(s) = f . dp/ds`` (N for a prismatic joint,
N·m for a revolute one), exceeds the joint's Coulomb friction, and settles where ``Q`` equals
it.  A jammed mechanism does not move past ``jam_at``.  The force across the path is what the
constraint takes from the commanded pose; the grip slips (the handle is "torn") when ``|f|``
exceeds the grip's force limit or the rotational spring's torque about axes other than a bar
handle's own axis exceeds the grip's torque limit.  See docs/control.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.optimize import brentq

from imfurn._types import FloatArray, Pose, Vec3
from imfurn.robot import Compliance
from imfurn.sim.furniture import Furniture
from imfurn.sim.knob_path import handle_axis

__all__ = ["ContactState", "GripContact", "Resistance", "bar_axis_board", "draw_resistance"]

#: Coulomb friction ranges drawn per session: prismatic (N), revolute (N·m)
FRICTION_RANGES = {"prismatic": (5.0, 15.0), "revolute": (1.0, 3.0)}


@dataclass(frozen=True)
class Resistance:
    """The mechanism's resistance: Coulomb ``friction`` in the joint's units (N for a prismatic
    joint, N·m for a revolute one); a jammed mechanism stops at ``jam_at`` (joint units)."""

    friction: float
    jam_at: float | None = None


def draw_resistance(joint_type: str, rng: np.random.Generator) -> Resistance:
    """A mechanism's friction drawn uniformly from :data:`FRICTION_RANGES` for its joint type
    (a drawer's runners 5-15 N, a door's hinges 1-3 N·m)."""
    lo, hi = FRICTION_RANGES["revolute" if joint_type == "revolute" else "prismatic"]
    return Resistance(friction=float(rng.uniform(lo, hi)))


@dataclass(frozen=True)
class ContactState:
    """The settled contact (world frame): joint coordinate, the hand's actual pose, the force
    (N) and torque (N·m) through the grip, their parts and whether the grip held."""

    s: float
    T_world_hand: Pose
    force: Vec3
    torque: Vec3
    force_along: float  # N, along the held point's path (what moves the mechanism)
    force_across: float  # N, across it (what the constraint takes)
    grip_torque: float  # N·m, about the axes the grip resists
    held: bool
    why: str | None


class GripContact:
    """The grip on one handle: the held point's path and the hand's pose relative to the board.

    ``T_board_hand`` is the hand's pose in the board frame at the grasp (the grip is rigid
    except about ``bar_board``, the handle's bar axis in the board frame, or not at all for a
    knob: ``None``).
    """

    def __init__(
        self,
        furniture: Furniture,
        T_board_hand: Pose,
        bar_board: Vec3 | None,
        resistance: Resistance,
        compliance: Compliance,
    ) -> None:
        self.furniture, self.T_board_hand = furniture, np.asarray(T_board_hand, dtype=np.float64)
        self.bar_board = None if bar_board is None else np.asarray(bar_board, dtype=np.float64)
        self.resistance, self.c = resistance, compliance
        lo, hi = furniture.joint_range
        jam = resistance.jam_at
        self.lo, self.hi = lo, (hi if jam is None else min(hi, max(lo, jam)))
        self._ds = 1e-5 * max(1.0, hi - lo)

    def hand(self, s: float) -> Pose:
        """The hand's pose (world) while it holds the handle at joint coordinate ``s``."""
        return self.furniture.board_pose_world(s) @ self.T_board_hand

    def point(self, s: float) -> Vec3:
        """The held point (the hand frame's origin, world) at ``s``."""
        return self.hand(s)[:3, 3]

    def tangent(self, s: float) -> Vec3:
        """``dp/ds`` of the held point (world; m per joint unit)."""
        a = max(self.lo, s - self._ds)
        b = min(self.furniture.joint_range[1], s + self._ds)
        return (self.point(b) - self.point(a)) / (b - a)

    def _Q(self, s: float, x_cmd: Vec3) -> float:
        """The spring's generalised force along the joint at ``s``."""
        return float(self.c.stiffness * (x_cmd - self.point(s)) @ self.tangent(s))

    def settle(self, T_cmd: Pose, s_prev: float) -> ContactState:
        """Where the mechanism settles from ``s_prev`` under the commanded hand pose ``T_cmd``
        (world), and the force and torque through the grip there."""
        x_cmd = np.asarray(T_cmd, dtype=np.float64)[:3, 3]
        F = self.resistance.friction
        s = float(np.clip(s_prev, self.lo, self.hi))
        q0 = self._Q(s, x_cmd)
        if q0 > F and s < self.hi:
            s = self._slide(s, self.hi, x_cmd, F)
        elif q0 < -F and s > self.lo:
            s = self._slide(s, self.lo, x_cmd, -F)
        return self.state(T_cmd, s)

    def _slide(self, a: float, limit: float, x_cmd: Vec3, F: float) -> float:
        """The coordinate from ``a`` towards ``limit`` where ``Q`` falls to ``F`` (the signed
        friction), or the limit when the spring still pushes there (against the stop)."""
        sign = 1.0 if limit > a else -1.0
        lo, hi = min(a, limit), max(a, limit)
        b = a
        while b != limit:
            c = float(np.clip(b + sign * 0.02, lo, hi))
            if sign * (self._Q(c, x_cmd) - F) <= 0.0:
                return float(brentq(lambda v: self._Q(v, x_cmd) - F, b, c, xtol=1e-8))
            b = c
        return limit

    def state(self, T_cmd: Pose, s: float) -> ContactState:
        """The contact at ``s`` under ``T_cmd``: force, torque, their parts, and the grip.

        The fingers turn freely about a bar handle: the hand's actual orientation is the
        board's, turned about the bar as far as the command turns it; the rotational spring's
        torque is then what the grip must resist."""
        c = self.c
        T_act = self.hand(s)
        w = pin.log3(T_cmd[:3, :3] @ T_act[:3, :3].T)
        if self.bar_board is not None:
            bar = self.furniture.board_pose_world(s)[:3, :3] @ self.bar_board
            T_act[:3, :3] = pin.exp3((w @ bar) * bar) @ T_act[:3, :3]
            w = w - (w @ bar) * bar
        tau = c.rot_stiffness * w
        f = c.stiffness * (T_cmd[:3, 3] - T_act[:3, 3])
        t = self.tangent(s)
        t = t / max(float(np.linalg.norm(t)), 1e-12)
        along = float(f @ t)
        across = float(np.linalg.norm(f - along * t))
        tg, fn = float(np.linalg.norm(tau)), float(np.linalg.norm(f))
        why = None
        if fn > c.grip_force:
            why = f"{fn:.1f} N through the grip (limit {c.grip_force:.0f} N)"
        elif tg > c.grip_torque:
            why = f"{tg:.2f} N·m about the grip (limit {c.grip_torque:.1f} N·m)"
        return ContactState(s, T_act, f, tau, along, across, tg, why is None, why)


def bar_axis_board(furniture: Furniture) -> FloatArray | None:
    """The handle's bar axis in the board frame B, or None for a knob (no free axis)."""
    _, u, half = handle_axis(furniture)
    return None if half <= 1e-9 else u
