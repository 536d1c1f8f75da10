"""How far the robot's base stands from the furniture it is opening.

In: a base pose ``(x, y, phi)`` in the ``world`` frame and the furniture's joint coordinate.
Out: the signed clearance (m) of the base's footprint disc from the carcass front and the board.
"""

from __future__ import annotations

import numpy as np

from imfurn._types import FloatArray, Points2
from imfurn.geometry import convex_signed_distance, transform_points
from imfurn.robot import MobileManipulator
from imfurn.sim.furniture import Furniture

__all__ = ["Clearance"]


def _segment_distance(p: FloatArray, a: FloatArray, b: FloatArray) -> float:
    """Distance of the 2D point ``p`` from the segment ``a``–``b``."""
    ab = b - a
    t = float(np.clip(np.dot(p - a, ab) / max(float(np.dot(ab, ab)), 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


class Clearance:
    """Signed clearance (m) of the base disc from the furniture's front at the furniture's
    joint coordinate ``q`` (settable): the distance of the base centre from the carcass front
    edge and from the board's outer face seen from above (a board standing on its top edge,
    or lying over the floor when it swung about a horizontal hinge), minus the footprint
    radius (negative: overlap)."""

    def __init__(self, robot: MobileManipulator, furniture: Furniture) -> None:
        s = furniture.spec
        lo, hi = s.carcass_bounds
        front = np.array([[hi[0], lo[1], 0.0], [hi[0], hi[1], 0.0]])  # in the furniture frame
        self._carcass = transform_points(furniture.T_world_furniture, front)[:, :2]
        self._furniture = furniture
        self._r = robot.footprint_radius
        self._cache: dict[float, Points2] = {}
        self.q = 0.0

    def set_q(self, q: float) -> None:
        """Set the furniture's joint coordinate the clearance is measured at by default."""
        self.q = float(q)

    def _board(self, q: float) -> Points2:
        c = self._cache.get(q)
        if c is None:
            if len(self._cache) > 256:
                self._cache.clear()
            c = self._cache[q] = self._furniture.board_corners_world(q)[:, :2]
        return c

    def __call__(self, base: FloatArray, q: float | None = None) -> float:
        p = np.asarray(base[:2], dtype=np.float64)
        c = self._board(self.q if q is None else float(q))
        # the outer face's outline seen from above (either orientation; a board standing
        # upright folds it onto its top edge, whose distance it then is)
        d_board = float(convex_signed_distance(p[None], c[None])[0][0])
        d_carc = _segment_distance(p, self._carcass[0], self._carcass[1])
        return min(d_board, d_carc) - self._r
