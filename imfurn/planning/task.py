"""The task: what the IM-model says about the furniture, placed in the world.

In: an :class:`~imfurn.models.IMModel`, ``T_world_furniture`` and the kind registry (for the
board motion ``D(s)`` of the model's kind).  Out, all in the **world** frame: hand targets
along the opening, board footprints (xy), the assumed furniture body, the boxes of the
furniture the model knows and place points inside the opening.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from imfurn._types import FloatArray, Points3, Pose, Poses
from imfurn.errors import InputError, PlanningError
from imfurn.geometry import convex_signed_distance
from imfurn.models import IMModel
from imfurn.planning.collision import Box
from imfurn.plugin.registry import KindRegistry

__all__ = ["TaskGeometry", "planar_hand"]

#: the furniture frame's y axis: the hand's fingers close across the board
_Y_F = np.array([0.0, 1.0, 0.0])
#: how far (m) back from a place point the hand and the wrist reach along the approach
_PLACE_REACH = 0.25


def planar_hand(targets: Poses) -> Poses:
    """Hand poses ``(N, 4, 4)`` (world) as a base can follow them over the floor: each hand's
    position and the heading of its approach axis (of its x axis where the approach points
    within about 6 degrees of straight down or up), with no tilt.  A hand that holds a board
    turning about a horizontal hinge pitches with it: a base kept rigidly to the hand itself
    would be swung into the furniture, one kept to these poses backs away as the hand does."""
    T = np.asarray(targets, dtype=np.float64)
    z, x = T[:, :3, 2], T[:, :3, 0]
    ax = np.where((np.hypot(z[:, 0], z[:, 1]) > 0.1)[:, None], z, x)
    head = np.arctan2(ax[:, 1], ax[:, 0])
    out = np.tile(np.eye(4), (len(T), 1, 1))
    out[:, 0, 0] = out[:, 1, 1] = np.cos(head)
    out[:, 1, 0], out[:, 0, 1] = np.sin(head), -np.sin(head)
    out[:, :3, 3] = T[:, :3, 3]
    return out


def _below(poly: FloatArray, z: float) -> FloatArray:
    """The part of the planar polygon ``poly`` ``(k, 3)`` (world) at or below height ``z``:
    its vertices there and its edges' crossings of that height."""
    out = []
    for p, q in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        if p[2] <= z:
            out.append(p)
        if (p[2] - z) * (q[2] - z) < 0.0:
            out.append(p + (z - p[2]) / (q[2] - p[2]) * (q - p))
    return np.array(out).reshape(-1, 3)


def _segment_rect_distance(p: FloatArray, q: FloatArray, rect: FloatArray) -> float:
    """Smallest distance (m) of the segment ``p``-``q`` (sampled every 2 cm) from the
    rectangle with corners ``rect`` ``(4, 3)`` in order."""
    n = max(2, int(math.ceil(float(np.linalg.norm(q - p)) / 0.02)) + 1)
    pts = p + np.linspace(0.0, 1.0, n)[:, None] * (q - p)
    u, v = rect[1] - rect[0], rect[3] - rect[0]
    lu, lv = max(float(u @ u), 1e-12), max(float(v @ v), 1e-12)
    rel = pts - rect[0]
    a = np.clip(rel @ u / lu, 0.0, 1.0)
    b = np.clip(rel @ v / lv, 0.0, 1.0)
    nearest = rect[0] + a[:, None] * u + b[:, None] * v
    return float(np.min(np.linalg.norm(pts - nearest, axis=1)))


@dataclass
class TaskGeometry:
    """The furniture in the world: hand targets, board footprints, obstacles, place point.

    ``T_world_furniture`` is the model's furniture frame in the world; ``corners_f`` the
    board's outer-face corners ``(4, 3)`` in the furniture frame (from the
    :class:`~imfurn.models.FrontBoardModel`, or assumed, see :meth:`board_corners`);
    ``D(s)`` comes from the kind's plugin through the registry.
    """

    model: IMModel
    T_world_furniture: FloatArray
    registry: KindRegistry
    thickness: float = 0.02
    corners_f: FloatArray = field(init=False)
    board_assumed: bool = field(init=False)

    def __post_init__(self) -> None:
        self.registry.owner(self.model.kind)  # UnknownKind when no plugin provides it
        info = self.registry.kinds()[self.model.kind]
        #: the kind declares that its board pulls a cavity (a drawer box) out of the carcass
        self.pulls_out_cavity = bool(info.pulls_out_cavity)
        self.corners_f, self.board_assumed = self.board_corners(self.model)
        self._D: dict[float, FloatArray] = {}

    def _pulled_out(self, D: Pose) -> bool:
        """Whether the board at ``D`` (furniture frame) has pulled its cavity out of the
        carcass: the kind declares one (``KindInfo.pulls_out_cavity``) and the board is out."""
        return self.pulls_out_cavity and float(D[0, 3]) > 1e-3

    @staticmethod
    def board_corners(model: IMModel) -> tuple[FloatArray, bool]:
        """Board corners ``(4, 3)`` in the furniture frame and whether they were assumed.

        Without a perceived board (``model.board.corners`` is None) the board is assumed:
        height 0.4 m centred on the grasp, its face 3 cm behind the grasp, width 0.5 m centred on
        the grasp; for a revolute articulation the board reaches from the hinge (the
        articulation's axis through ``origin``) ``radius + 0.05`` past the grasp instead: across
        (a vertical hinge, whose board keeps the 0.4 m height) or up / down (a horizontal hinge,
        whose board keeps the 0.5 m width).
        """
        if model.board.corners is not None:
            try:
                C = np.array(model.board.corners, dtype=np.float64)
            except (TypeError, ValueError):
                raise InputError(
                    "the board's corners must be 4 points (x, y, z)", field="board.corners"
                ) from None
            if C.shape != (4, 3) or not np.all(np.isfinite(C)):
                raise InputError(
                    f"the board's corners must be 4 finite points (x, y, z), got shape {C.shape}",
                    field="board.corners",
                )
            if float(np.hypot(*(C[1, :2] - C[0, :2]))) < 1e-3:
                raise InputError(
                    "the board's top edge (corners 0 to 1) must be at least 1 mm wide horizontally",
                    field="board.corners",
                )
            return C, False
        art = model.articulation
        x, h2 = -0.03, 0.2
        left, right, top, bottom = -0.25, 0.25, h2, -h2
        if art.joint_type == "revolute" and art.radius is not None:
            o = np.asarray(art.origin, dtype=np.float64)
            a = np.asarray(art.axis, dtype=np.float64)
            if abs(float(a[2])) >= math.sqrt(0.5):  # a vertical hinge, beside the grasp
                u = -o[:2] / max(float(np.linalg.norm(o[:2])), 1e-9)  # hinge -> grasp (y-ish)
                ya = float(o[1])
                yb = ya + u[1] * (art.radius + 0.05)
                left, right = min(ya, yb), max(ya, yb)
            else:  # a horizontal hinge, above or below the grasp
                za = float(o[2])
                zb = za + (1.0 if za <= 0.0 else -1.0) * (art.radius + 0.05)
                top, bottom = max(za, zb), min(za, zb)
        C = np.array([[x, left, top], [x, right, top], [x, right, bottom], [x, left, bottom]])
        return C, True

    # -- motion --------------------------------------------------------------------------------

    def D(self, s: float) -> FloatArray:
        """Board displacement ``D(s)`` in the furniture frame (cached)."""
        key = float(s)
        D = self._D.get(key)
        if D is None:
            D = self._D[key] = self.registry.board_motion(self.model.articulation, key)
        return D

    def hand_targets(self, openings: Sequence[float]) -> Poses:
        """``T_world_hand(s)`` ``(N, 4, 4)``: the grasp carried along the board motion."""
        T_furniture_hand = np.asarray(self.model.grasp.T_furniture_hand, dtype=np.float64)
        T_world_furniture = self.T_world_furniture
        return np.array([T_world_furniture @ self.D(s) @ T_furniture_hand for s in openings])

    def board_quads(self, openings: Sequence[float], below: float | None = None) -> FloatArray:
        """Footprints ``(N, 4, 2)`` of the board (world xy) at the given openings: the board's
        outline and its copy ``thickness`` behind it, seen from above (:meth:`footprint`); with
        ``below`` (m above the floor), of its part below that height only.

        A board whose kind declares that it pulls a cavity out (``KindInfo.pulls_out_cavity``,
        a drawer front) pulls the furniture's interior with it: once out, its footprint reaches
        back to the closed board's face, so the pulled-out body is an obstacle too.
        """
        out = np.empty((len(openings), 4, 2))
        a0, b0 = self.corners_f[0], self.corners_f[1]
        T_wf = self.T_world_furniture
        a00 = (T_wf[:3, :3] @ a0 + T_wf[:3, 3])[:2]
        b00 = (T_wf[:3, :3] @ b0 + T_wf[:3, 3])[:2]
        for i, s in enumerate(openings):
            D = self.D(s)
            T_world_board = T_wf @ D
            if self._pulled_out(D):
                R_wb, t_wb = T_world_board[:3, :3], T_world_board[:3, 3]
                a, b = R_wb @ a0 + t_wb, R_wb @ b0 + t_wb
                n = T_world_board[:2, 0] / max(float(np.linalg.norm(T_world_board[:2, 0])), 1e-12)
                t = self.thickness * n
                out[i] = [a[:2], b[:2], b00 - t, a00 - t]
            else:
                out[i] = self.footprint(T_world_board, below)
        return out

    def footprint(self, T_world_board: Pose, below: float | None = None) -> FloatArray:
        """The board's footprint ``(4, 2)`` (world xy) where ``T_world_board`` (the furniture
        frame moved by ``D(s)``) puts it: the rectangle along its top edge that holds the outer
        face's corners and their copies ``thickness`` behind, seen from above.  Whatever the
        hinge's direction: a board turned about a vertical hinge stands on its top edge (a
        thin strip), one turned about a horizontal hinge lies over the floor (up to its whole
        face).  With ``below`` (m above the floor), of the part of the board below that height
        (what a robot's base can hit); when none of it is, its edge that moved least (the
        hinge's, at the carcass)."""
        R, t = T_world_board[:3, :3], T_world_board[:3, 3]
        face = self.corners_f @ R.T + t
        pts = np.vstack([face, face - self.thickness * R[:, 0]])
        if below is not None:
            low = np.vstack([_below(face, below), _below(pts[4:], below)])
            if len(low) == 0:  # all of it above: its edge that moved least (at the carcass)
                mid = 0.5 * (self.corners_f + np.roll(self.corners_f, -1, axis=0))
                T_wf = self.T_world_furniture
                shut = mid @ T_wf[:3, :3].T + T_wf[:3, 3]
                k = int(np.argmin(np.linalg.norm(mid @ R.T + t - shut, axis=1)))
                low = np.array([face[k], face[(k + 1) % 4]])
            pts = low
        pts = pts[:, :2]
        u = face[1, :2] - face[0, :2]
        if float(np.linalg.norm(u)) < 1e-6:  # the top edge points up: along the side edge
            u = face[3, :2] - face[0, :2]
        if float(np.linalg.norm(u)) < 1e-6:
            u = np.array([1.0, 0.0])
        u = u / float(np.linalg.norm(u))
        v = np.array([-u[1], u[0]])
        a, b = pts @ u, pts @ v
        lo_a, hi_a, lo_b, hi_b = float(a.min()), float(a.max()), float(b.min()), float(b.max())
        return np.array(
            [lo_a * u + lo_b * v, hi_a * u + lo_b * v, hi_a * u + hi_b * v, lo_a * u + hi_b * v]
        )

    def body_polygon(self, depth: float) -> FloatArray:
        """The furniture body assumed behind the closed board: the board's footprint at
        ``s = 0`` extended ``depth`` backwards (world xy)."""
        T_wf = self.T_world_furniture
        a = (T_wf[:3, :3] @ self.corners_f[0] + T_wf[:3, 3])[:2]
        b = (T_wf[:3, :3] @ self.corners_f[1] + T_wf[:3, 3])[:2]
        n = T_wf[:2, 0] / max(float(np.linalg.norm(T_wf[:2, 0])), 1e-12)
        return np.array([a, b, b - depth * n, a - depth * n])

    def known_boxes(self, s: float, frame: float = 0.08, gap: float = 0.01) -> list[Box]:
        """What the model knows of the furniture, as boxes (world) with the board at opening
        ``s``: the board (``thickness`` behind its outer face); for a kind that declares a
        cavity (``KindInfo.pulls_out_cavity``, a drawer) the body it pulled out of the carcass,
        from the closed face to the board: its side walls and floor (2 cm thick, inside the
        board's outline; the interior is where the object goes); and the carcass's front
        round the closed board's outline (a band ``frame`` wide beyond a ``gap``, 2 cm deep
        behind the board's thickness)."""
        C = self.corners_f
        u, v = C[1] - C[0], C[3] - C[0]
        w, h = float(np.linalg.norm(u)), float(np.linalg.norm(v))
        ex = np.array([1.0, 0.0, 0.0])
        ey = u - (u @ ex) * ex
        ey /= max(float(np.linalg.norm(ey)), 1e-12)
        ez = np.cross(ex, ey)
        R = np.column_stack((ex, ey, ez))
        c = C.mean(axis=0)
        t = self.thickness
        T_wf = self.T_world_furniture
        D = self.D(s)

        def box(name: str, T_world_part: Pose, centre: FloatArray, half: tuple) -> Box:
            T_part_box = np.eye(4)
            T_part_box[:3, :3] = R
            T_part_box[:3, 3] = centre
            return (name, T_world_part @ T_part_box, np.asarray(half, dtype=np.float64))

        out = [box("board", T_wf @ D, c - 0.5 * t * ex, (0.5 * t, 0.5 * w, 0.5 * h))]
        d = D[:3, 3]
        if self._pulled_out(D):
            depth = float(d[0]) - t
            if depth > 0:
                mid = c + 0.5 * depth * ex
                wall = 0.01  # half thickness of the drawer's walls
                for name, off, half in (
                    ("drawer_left", -(0.5 * w - wall) * ey, (0.5 * depth, wall, 0.5 * h)),
                    ("drawer_right", (0.5 * w - wall) * ey, (0.5 * depth, wall, 0.5 * h)),
                    ("drawer_floor", -(0.5 * h - wall) * ez, (0.5 * depth, 0.5 * w, wall)),
                ):
                    out.append(box(name, T_wf, mid + off, half))
        back = c - (t + 0.01) * ex
        hw, hh = 0.5 * w + gap, 0.5 * h + gap
        for name, dy, dz, half in (
            ("carcass_top", 0.0, hh + 0.5 * frame, (0.01, hw + frame, 0.5 * frame)),
            ("carcass_bottom", 0.0, -hh - 0.5 * frame, (0.01, hw + frame, 0.5 * frame)),
            ("carcass_left", -hw - 0.5 * frame, 0.0, (0.01, 0.5 * frame, hh)),
            ("carcass_right", hw + 0.5 * frame, 0.0, (0.01, 0.5 * frame, hh)),
        ):
            out.append(box(name, T_wf, back + dy * ey + dz * ez, half))
        return out

    def taught_targets(self, n: int) -> tuple[FloatArray, FloatArray]:
        """The instructed hand trajectory in the world, resampled by arc length to ``n``
        poses, and the opening nearest to each (for the board obstacle)."""
        P = np.asarray(self.model.trajectory.poses, dtype=np.float64)
        if P.shape[0] < 2:
            raise PlanningError("the model's instructed trajectory has fewer than 2 poses")
        T_world_hand = self.T_world_furniture @ P
        pos = T_world_hand[:, :3, 3]
        arc = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(pos, axis=0), axis=1))))
        want = np.linspace(0.0, arc[-1], n)
        k = np.clip(np.searchsorted(arc, want, side="right") - 1, 0, len(arc) - 2)
        f = np.clip((want - arc[k]) / np.maximum(arc[k + 1] - arc[k], 1e-12), 0.0, 1.0)
        out = np.empty((n, 4, 4))
        for i in range(n):
            R0, R1 = T_world_hand[k[i], :3, :3], T_world_hand[k[i] + 1, :3, :3]
            out[i] = np.eye(4)
            out[i][:3, :3] = R0 @ pin.exp3(f[i] * pin.log3(R0.T @ R1))
            out[i][:3, 3] = (1 - f[i]) * pos[k[i]] + f[i] * pos[k[i] + 1]
        # nearest opening on the model's path for each pose
        lo, hi = self.model.articulation.q_range
        grid = np.linspace(min(lo, 0.0), hi, 200)
        path = self.hand_targets(grid)[:, :3, 3]
        d = np.linalg.norm(out[:, None, :3, 3] - path[None], axis=2)
        return out, grid[np.argmin(d, axis=1)]

    def place_target(self, s_end: float, depth: float) -> tuple[FloatArray, FloatArray] | None:
        """The preferred place point inside the opening and the hand pose to put an object
        there (world), or None when the opening leaves no room; see :meth:`place_targets`."""
        out = self.place_targets(s_end, depth)
        return out[0] if out else None

    def place_targets(self, s_end: float, depth: float) -> list[tuple[FloatArray, Pose]]:
        """Place points inside the opening and hand poses ``T_world_hand`` to put an object
        there (world), best first; empty when the opening leaves no room.

        The kind's declaration decides, without naming a kind: a board that pulls its cavity
        out (``KindInfo.pulls_out_cavity``, a drawer, :meth:`_drawer_places`) once it is out by
        more than 8 cm, or any other (doors, :meth:`_door_places`).
        """
        C = self.corners_f
        c = C.mean(axis=0)
        D = self.D(s_end)
        R, t = D[:3, :3], D[:3, 3]
        delta = (R @ c + t) - c
        if self.pulls_out_cavity and delta[0] > 0.08:
            return self._drawer_places(float(delta[0]))
        return self._door_places(D, depth)

    def _drawer_places(self, pulled: float) -> list[tuple[FloatArray, Pose]]:
        """A drawer pulled out by ``pulled`` (m) carries the interior with it: the point lies
        between the closed face and the pulled board (40 or 60 % of the way), at the board's
        top edge or up to 8 cm above, the hand pointing down or tilted up to 60 degrees
        towards the furniture, or level into it over the board (a low drawer: an arm from
        above would cross the board)."""
        C = self.corners_f
        c = C.mean(axis=0)
        top = float(C[:, 2].max())
        poses: list[tuple[FloatArray, Pose]] = []
        for lift in (0.04, 0.08, 0.0):
            for frac in (0.6, 0.4):
                for tilt in (45.0, 30.0, 60.0, 0.0, 90.0):
                    a = math.radians(tilt)
                    p_f = np.array([c[0] + frac * (pulled - self.thickness), c[1], top + lift])
                    z_h = np.array([-math.sin(a), 0.0, -math.cos(a)])
                    poses.append(self._hand_frame(self.T_world_furniture, p_f, z_h, _Y_F))
        return poses

    def _door_places(self, D: Pose, depth: float) -> list[tuple[FloatArray, Pose]]:
        """A board swung open by ``D`` (about a hinge of any direction): the point is
        ``depth`` behind the closed board's outline, centred across the part the open board no
        longer covers, 12 cm above the outline's lower edge (the cavity's floor) or above the
        uncovered part's middle (a shelf), below its top edge; the hand points in level, tilted
        20 or 45 degrees down / up, or from the uncovered part's middle to the point (over a
        board swung down, under one swung up), keeping only the hands whose last
        :data:`_PLACE_REACH` clear the open board."""
        free = self._uncovered_outline(D)
        if len(free) < 6:
            return []
        C = self.corners_f
        c = C.mean(axis=0)
        centre = free.mean(axis=0)
        floor, top = float(C[:, 2].min()), float(C[:, 2].max())
        gap = np.array([c[0], centre[1], centre[2]])
        open_board = C @ D[:3, :3].T + D[:3, 3]
        poses: list[tuple[FloatArray, Pose]] = []
        # the object rests on the cavity's floor (just above the opening's lower edge) or
        # on a shelf at mid-height; the interior is not modelled, so these are guesses
        for z in (floor + 0.12, float(centre[2]) + 0.12, floor + 0.2):
            if z > top - 0.04:
                continue
            p_f = np.array([c[0] - depth, centre[1], z])
            tilts = np.radians((0.0, 20.0, -20.0, 45.0, -45.0))
            dirs = [np.array([-math.cos(a), 0.0, -math.sin(a)]) for a in tilts]
            through = p_f - gap
            if float(np.linalg.norm(through)) > 1e-6 and through[0] < -0.3 * np.linalg.norm(
                through
            ):
                dirs.append(through / np.linalg.norm(through))
            for z_h in dirs:
                if _segment_rect_distance(p_f, p_f - _PLACE_REACH * z_h, open_board) > 0.03:
                    poses.append(self._hand_frame(self.T_world_furniture, p_f, z_h, _Y_F))
        return poses

    def _uncovered_outline(self, D: Pose) -> Points3:
        """Points of an 11 x 11 grid over the closed board's outline (furniture frame) that
        the board opened by ``D`` no longer covers (3 cm margin)."""
        C = self.corners_f
        c = C.mean(axis=0)
        R, t = D[:3, :3], D[:3, 3]
        ys = np.linspace(C[:, 1].min(), C[:, 1].max(), 11)
        zs = np.linspace(C[:, 2].min(), C[:, 2].max(), 11)
        Y, Z = np.meshgrid(ys, zs)
        pts = np.stack([np.full(Y.size, c[0]), Y.ravel(), Z.ravel()], axis=1)
        moved = C @ R.T + t  # open board corners (furniture frame)
        quad = moved[:, 1:]
        covered = np.zeros(len(pts), dtype=bool)
        area = 0.5 * abs(
            float(
                np.dot(quad[:, 0], np.roll(quad[:, 1], -1))
                - np.dot(quad[:, 1], np.roll(quad[:, 0], -1))
            )
        )
        if area > 1e-6:
            sd, _ = convex_signed_distance(pts[:, 1:], np.broadcast_to(quad, (len(pts), 4, 2)))
            covered = sd < 0.03
        return pts[~covered]

    @staticmethod
    def _hand_frame(
        T_world_furniture: FloatArray, p_f: FloatArray, z_h: FloatArray, ref: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """World place point and ``T_world_hand`` for a hand at ``p_f`` (furniture frame)
        approaching along ``z_h``, fingers closing along ``ref`` made orthogonal to it."""
        x_h = ref - (ref @ z_h) * z_h
        x_h /= np.linalg.norm(x_h)
        T_furniture_hand = np.eye(4)
        T_furniture_hand[:3, :3] = np.column_stack([x_h, np.cross(z_h, x_h), z_h])
        T_furniture_hand[:3, 3] = p_f
        T_world_hand = T_world_furniture @ T_furniture_hand
        return T_world_hand[:3, 3].copy(), T_world_hand
