"""The meshes of a simulated furniture, built from its :class:`FurnitureSpec`.

In: a validated spec.  Out: watertight trimesh meshes in the furniture frame F with the board
closed: the static parts (``carcass``, ``shelf``) and the parts that move with the board's
displacement (``board``, ``handle``, ``drawer_box``); and the room behind (``floor``, ``wall``).
"""

from __future__ import annotations

import numpy as np
import trimesh

from imfurn._types import FloatArray, Vec3
from imfurn.sim.furniture_spec import DRAWER_SIDE_INSET, DRAWER_TOP_DROP, FurnitureSpec

__all__ = ["moving_meshes", "room_meshes_furniture", "static_meshes"]


def _box(lo: FloatArray | list[float], hi: FloatArray | list[float]) -> trimesh.Trimesh:
    return trimesh.creation.box(bounds=np.array([lo, hi], dtype=np.float64))


def _open_box(
    outer_lo: FloatArray,
    outer_hi: FloatArray,
    hole: tuple[float, float, float, float],
    floor: float,
    axis: int,
) -> trimesh.Trimesh:
    """Watertight box with a rectangular pocket open on its ``+axis`` face.

    ``hole`` = (u0, u1, v0, v1): the pocket's extent along the two other axes (in cyclic order
    axis+1, axis+2); ``floor``: the pocket bottom's coordinate along ``axis``.
    """
    perm = [(axis + 1) % 3, (axis + 2) % 3, axis]  # canonical (u, v, w) <- F columns
    lo, hi = np.asarray(outer_lo)[perm], np.asarray(outer_hi)[perm]
    u0, u1, v0, v1 = hole
    w0, w1 = lo[2], hi[2]
    outer = [
        (lo[0], lo[1]), (hi[0], lo[1]), (hi[0], hi[1]), (lo[0], hi[1]),
    ]  # fmt: skip
    inner = [(u0, v0), (u1, v0), (u1, v1), (u0, v1)]
    verts = (
        [(u, v, w0) for u, v in outer]  # 0-3 bottom ring
        + [(u, v, w1) for u, v in outer]  # 4-7 top outer ring
        + [(u, v, w1) for u, v in inner]  # 8-11 hole ring
        + [(u, v, floor) for u, v in inner]  # 12-15 pocket floor ring
    )
    quads = [(3, 2, 1, 0)]  # bottom (normal -w)
    for k in range(4):
        j = (k + 1) % 4
        quads.append((k, j, 4 + j, 4 + k))  # outer sides
        quads.append((4 + k, 4 + j, 8 + j, 8 + k))  # top frame
        quads.append((8 + k, 8 + j, 12 + j, 12 + k))  # pocket walls
    quads.append((12, 13, 14, 15))  # pocket floor (normal +w)
    faces = [f for a, b, c, d in quads for f in ((a, b, c), (a, c, d))]
    v_can = np.asarray(verts, dtype=np.float64)
    v_f = np.empty_like(v_can)
    v_f[:, perm] = v_can
    mesh = trimesh.Trimesh(v_f, np.asarray(faces), process=True)
    trimesh.repair.fix_normals(mesh)
    return mesh


def _cylinder(p0: Vec3, p1: Vec3, radius: float) -> trimesh.Trimesh:
    return trimesh.creation.cylinder(
        radius=radius, segment=np.array([p0, p1], dtype=np.float64), sections=24
    )


def static_meshes(s: FurnitureSpec) -> dict[str, trimesh.Trimesh]:
    """The carcass (a box with the opening's pocket) and its shelves, if any (frame F)."""
    lo, hi = s.carcass_bounds
    y0, y1, z0, z1 = s.opening
    static: dict[str, trimesh.Trimesh] = {
        "carcass": _open_box(lo, hi, (y0, y1, z0, z1), s.cavity_back_x, axis=0)
    }
    if s.n_shelves > 0:
        c = 0.0005
        zs = z0 + (z1 - z0) * np.arange(1, s.n_shelves + 1) / (s.n_shelves + 1)
        parts = [
            _box(
                [s.cavity_back_x + c, y0 + c, z - s.wall_thickness / 2],
                [-s.board_thickness - 0.02, y1 - c, z + s.wall_thickness / 2],
            )
            for z in zs
        ]
        static["shelf"] = trimesh.util.concatenate(parts)
    return static


def moving_meshes(s: FurnitureSpec) -> dict[str, trimesh.Trimesh]:
    """The board, its handle and (``moving_body="drawer_box"``) the drawer box, board closed."""
    w2, h2, t = s.board_width / 2, s.board_height / 2, s.board_thickness
    moving: dict[str, trimesh.Trimesh] = {"board": _box([-t, -w2, -h2], [0.0, w2, h2])}
    moving["handle"] = _knob(s) if s.handle_type == "knob" else _bar(s)
    if s.moving_body == "drawer_box":
        moving["drawer_box"] = _drawer_box(s)
    return moving


def _knob(s: FurnitureSpec) -> trimesh.Trimesh:
    hy, hz = s.handle_position
    r, so = s.handle_diameter / 2, s.handle_standoff
    stem_r = 0.45 * r
    head_len = max(0.6 * r, 0.004)
    return trimesh.util.concatenate(
        [
            _cylinder(np.array([0.0, hy, hz]), np.array([so, hy, hz]), stem_r),
            _cylinder(
                np.array([so - head_len / 2, hy, hz]),
                np.array([so + head_len / 2, hy, hz]),
                r,
            ),
        ]
    )


def _bar(s: FurnitureSpec) -> trimesh.Trimesh:
    hy, hz = s.handle_position
    r, so = s.handle_diameter / 2, s.handle_standoff
    axis = (
        np.array([0.0, 1.0, 0.0])
        if s.handle_orientation == "horizontal"
        else np.array([0.0, 0.0, 1.0])
    )
    c = np.array([so, hy, hz])
    half = s.handle_length / 2
    post_off = half - 1.5 * r
    post_r = 0.8 * r
    return trimesh.util.concatenate(
        [
            _cylinder(c - half * axis, c + half * axis, r),
            *[
                _cylinder(
                    np.array([0.0, *(c[1:] + k * post_off * axis[1:])]),
                    np.array([so, *(c[1:] + k * post_off * axis[1:])]),
                    post_r,
                )
                for k in (-1.0, 1.0)
            ],
        ]
    )


def _drawer_box(s: FurnitureSpec) -> trimesh.Trimesh:
    w2, h2, t = s.board_width / 2, s.board_height / 2, s.board_thickness
    dy = w2 - DRAWER_SIDE_INSET
    dlo = np.array([-t - s.effective_drawer_depth, -dy, -h2 + DRAWER_SIDE_INSET])
    dhi = np.array([-t, dy, h2 - DRAWER_TOP_DROP])
    wt = s.wall_thickness
    # pocket open on +z: hole extents along (x, y) = cyclic axes (z+1, z+2) = (x, y)
    hole = (dlo[0] + wt, dhi[0] - wt, dlo[1] + wt, dhi[1] - wt)
    return _open_box(dlo, dhi, hole, dlo[2] + wt, axis=2)


def room_meshes_furniture(
    s: FurnitureSpec, floor_size: float, wall_width: float, wall_height: float, wall_gap: float
) -> dict[str, trimesh.Trimesh]:
    """The floor slab (top face at z = 0 of the world) centred below the carcass and the wall,
    ``wall_gap`` behind the carcass's back, in frame F."""
    lo, hi = s.carcass_bounds
    hc = s.board_height_above_floor
    fl = _box([-floor_size / 2, -floor_size / 2, -0.05 - hc], [floor_size / 2, floor_size / 2, -hc])
    fl.apply_translation([lo[0] + 0.5 * (hi[0] - lo[0]), 0.5 * (lo[1] + hi[1]), 0.0])
    xb = lo[0] - wall_gap
    cy = 0.5 * (lo[1] + hi[1])
    wall = _box([xb - 0.10, cy - wall_width / 2, -hc], [xb, cy + wall_width / 2, wall_height - hc])
    return {"floor": fl, "wall": wall}
