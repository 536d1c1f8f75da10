"""How a robot's base moves: the strategy (:class:`Fixed`, :class:`DiffDrive`, :class:`Omni`)
the planner, the teacher and the manipulability criterion ask instead of branching on the
spec's ``base`` string.

In: the planar pose ``(x, y, phi)`` = ``T_world_base`` and the base inputs ``u``.  Out: the
planar velocity ``(x_dot, y_dot, phi_dot)`` in **world** axes (:meth:`Base.S`, the top-left
block of the paper's eq. 2), the pose after ``dt`` and the directions the base can drive in.
"""

from __future__ import annotations

import math

import numpy as np

from imfurn._types import FloatArray

__all__ = ["BASES", "Base", "DiffDrive", "Fixed", "Omni"]


class Base:
    """How a robot's base moves: the strategy the planner, the teacher and the manipulability
    criterion ask instead of branching on the base type.

    A base has ``nu`` planar inputs ``u``; :meth:`S` maps them to the planar velocity
    ``(x_dot, y_dot, phi_dot)`` (world axes) at heading ``phi`` (the top-left block of the
    paper's eq. 2 ``S(phi)``).
    """

    #: the RobotSpec's ``base`` value
    name: str = ""
    #: number of base inputs
    nu: int = 0
    #: whether the base moves at all
    mobile: bool = False
    #: whether it can move in any planar direction (no nonholonomic constraint)
    holonomic: bool = True

    def S(self, phi: float) -> FloatArray:
        """``(3, nu)``: planar velocity (world axes) from the base inputs at heading ``phi``."""
        return np.zeros((3, self.nu))

    def integrate(self, x: float, y: float, phi: float, u: FloatArray, dt: float) -> FloatArray:
        """The planar pose ``(x, y, phi)`` after the base inputs ``u`` for ``dt`` seconds."""
        return np.array([x, y, phi], dtype=np.float64)

    def drive_directions(self, phi: float) -> FloatArray:
        """``(k, 2)`` unit directions (world axes) in which the base can translate at heading
        ``phi``; none for a fixed base."""
        return np.zeros((0, 2))

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class Fixed(Base):
    """A base that does not move (an arm on a table): ``nu = 0``."""

    name = "none"


class DiffDrive(Base):
    """A differential-drive base: ``u = (v, omega)``, forward speed and turn rate; it cannot
    move sideways (the nonholonomic constraint of Bayle et al.)."""

    name, nu, mobile, holonomic = "diff_drive", 2, True, False

    def S(self, phi: float) -> FloatArray:
        return np.array([[math.cos(phi), 0.0], [math.sin(phi), 0.0], [0.0, 1.0]])

    def integrate(self, x: float, y: float, phi: float, u: FloatArray, dt: float) -> FloatArray:
        """The exact arc of constant ``(v, omega)``."""
        v, w = float(u[0]), float(u[1])
        dphi = w * dt
        if abs(dphi) > 1e-9:
            r = v / w
            x += r * (math.sin(phi + dphi) - math.sin(phi))
            y -= r * (math.cos(phi + dphi) - math.cos(phi))
        else:
            mid = phi + 0.5 * dphi
            x += v * dt * math.cos(mid)
            y += v * dt * math.sin(mid)
        return np.array([x, y, phi + dphi], dtype=np.float64)

    def drive_directions(self, phi: float) -> FloatArray:
        return np.array([[math.cos(phi), math.sin(phi)]])


class Omni(Base):
    """An omnidirectional base: ``u = (x_dot, y_dot, phi_dot)`` in world axes."""

    name, nu, mobile, holonomic = "omni", 3, True, True

    def S(self, phi: float) -> FloatArray:
        return np.eye(3)

    def integrate(self, x: float, y: float, phi: float, u: FloatArray, dt: float) -> FloatArray:
        return np.array([x + dt * u[0], y + dt * u[1], phi + dt * u[2]], dtype=np.float64)

    def drive_directions(self, phi: float) -> FloatArray:
        return np.eye(2)


#: the base strategy of each RobotSpec ``base`` value
BASES: dict[str, type[Base]] = {b.name: b for b in (Fixed, DiffDrive, Omni)}
