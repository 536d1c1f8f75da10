"""Random furniture of any kind for the simulated sessions: a carcass, a front board of the
kind's motion class with its handle, wood and lighting, drawn from a seeded generator.

In: a kind (through its plugin's :class:`~imfurn.models.KindInfo`) and a generator.  Out
(:func:`random_furniture`): the :class:`~imfurn.sim.furniture.FurnitureSpec` (world frame: z
up, floor at z = 0), the :class:`~imfurn.models.BoardGeometry` and the true articulation in the
board's frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from imfurn.errors import InputError
from imfurn.geometry import transform_points
from imfurn.models import Articulation, BoardGeometry, KindInfo
from imfurn.plugin.registry import KindRegistry, default_registry
from imfurn.sim.furniture import FurnitureSpec

__all__ = ["board_from_spec", "kind_info", "random_furniture"]

#: texture seeds drawn from a small pool: procedural textures are cached per seed
_TEXTURE_POOL = 8


def _wood(rng: np.random.Generator) -> tuple[int, int, int]:
    """A random BGR wood or paint colour."""
    if rng.random() < 0.7:  # wood: brown-orange in BGR
        base = np.array([60.0, 110.0, 170.0]) * rng.uniform(0.7, 1.25)
    else:  # paint: a muted colour
        base = 0.35 * rng.uniform(40, 230, 3) + 0.65 * rng.uniform(90, 220)
    return tuple(int(v) for v in np.clip(base + rng.normal(0, 10, 3), 20, 240))  # type: ignore[return-value]


def kind_info(reg: KindRegistry, kind: str) -> KindInfo:
    """The kind's description (raises UnknownKind with the list of known kinds)."""
    info = reg.kinds().get(kind)
    if info is None:
        reg.owner(kind)  # raises UnknownKind with the list of known kinds
        raise AssertionError  # pragma: no cover
    return info


@dataclass(frozen=True)
class _Front:
    """The random board and handle: board size (m), handle type and orientation, its diameter
    and length (m)."""

    w: float
    h: float
    handle_type: str
    orient: str
    diam: float
    length: float


def _draw_front(rng: np.random.Generator, info: KindInfo) -> _Front:
    """A drawer-like front (wide, low, a drawer box behind: ``info.pulls_out_cavity``) or a
    door-like one moving alone, with the handle the kind declares (``info.handle``; a bar is
    a knob on some fronts)."""
    if info.pulls_out_cavity:
        w, h = rng.uniform(0.35, 0.65), rng.uniform(0.14, 0.30)
        handle_type = "bar" if rng.random() < 0.8 else "knob"
    else:
        w, h = rng.uniform(0.35, 0.6), rng.uniform(0.4, 0.75)
        handle_type = "bar" if rng.random() < 0.7 else "knob"
    if info.handle == "knob":
        handle_type = "knob"
    orient = "horizontal" if info.handle == "horizontal_bar" else "vertical"
    diam = rng.uniform(0.010, 0.016) if handle_type == "bar" else rng.uniform(0.022, 0.035)
    length = rng.uniform(0.09, 0.16)
    return _Front(w, h, handle_type, orient, diam, length)


def _handle_position(
    reg: KindRegistry,
    kind: str,
    rng: np.random.Generator,
    front: _Front,
    probe: BoardGeometry,
    info: KindInfo,
) -> tuple[float, float]:
    """``(hy, hz)`` of the handle on the board, as the kind declares (``info.handle_place``):
    centred across the board, or near its free edge -- the point of the board that moves the
    most when it swings (beside a vertical hinge: across the board; from a horizontal one: up
    or down), the trailing edge when it slides."""
    w, h = front.w, front.h
    knob = front.handle_type == "knob"
    ey = front.diam / 2 if (knob or front.orient == "vertical") else front.length / 2
    ez = front.diam / 2 if (knob or front.orient == "horizontal") else front.length / 2
    margin_y = w / 2 - ey - 0.02
    hz = float(np.clip(rng.uniform(-0.1, 0.25) * h, -(h / 2 - ez - 0.02), h / 2 - ez - 0.02))
    art_c = reg.articulation_for_board(
        kind,
        BoardGeometry(
            width=w,
            height=h,
            thickness=probe.thickness,
            handle=(0.0, hz),
            depth=0.45,
            variant=probe.variant,
        ),
    )
    ys = np.array([-margin_y * rng.uniform(0.8, 1.0), 0.0, margin_y * rng.uniform(0.8, 1.0)])
    q = 0.25 * float(art_c.q_range[1]) if art_c.q_range[1] > 0 else 0.1
    if info.handle_place == "centred":
        hy = float(rng.uniform(-0.03, 0.03) * w)
    elif info.moves == "swings" and abs(float(art_c.axis[2])) < math.sqrt(0.5):
        # a horizontal hinge: the free edge is the top or the bottom one, centred across
        margin_z = h / 2 - ez - 0.02
        zs = np.array([-margin_z, hz, margin_z])
        D = reg.board_motion(art_c, q)
        pts = np.stack([np.full(3, 0.03), np.zeros(3), zs], axis=1)
        moved = np.linalg.norm(transform_points(D, pts) - pts, axis=1)
        hy, hz = 0.0, float(zs[int(np.argmax(moved))])
    elif info.moves == "swings":
        D = reg.board_motion(art_c, 0.25 * float(art_c.q_range[1]))
        pts = np.stack([np.full(3, 0.03), ys, np.full(3, hz)], axis=1)
        moved = np.linalg.norm(transform_points(D, pts) - pts, axis=1)
        hy = float(ys[int(np.argmax(moved))])
    else:  # the board slides: the trailing edge
        t = reg.board_motion(art_c, q)[:3, 3]
        n = float(np.linalg.norm(t))
        tdir = t / n if n > 1e-9 else np.zeros(3)
        if abs(tdir[1]) > 0.5:
            hy = float(ys[0] if tdir[1] > 0 else ys[2])
        else:
            hy = 0.0
    return float(np.clip(hy, -margin_y, margin_y)), hz


def _grey(rng: np.random.Generator, lo: float, hi: float, sigma: float) -> tuple[int, ...]:
    """A random BGR grey between ``lo`` and ``hi`` with a ``sigma`` tint per channel."""
    return tuple(int(v) for v in np.clip(rng.uniform(lo, hi) + rng.normal(0, sigma, 3), 0, 255))


def _spec_fields(
    rng: np.random.Generator,
    front: _Front,
    thick: float,
    handle: tuple[float, float],
    pulls_out: bool,
) -> dict[str, Any]:
    """The FurnitureSpec fields of the random furniture but its pose and joint range.

    ``pulls_out`` is the kind's ``KindInfo.pulls_out_cavity``: a board that pulls a drawer box
    out sits inset in the opening; any other sits proud of the carcass by its thickness (a
    board sliding across must pass in front of it; a swinging one, about a hinge of any
    direction at its outer face's edge, then turns clear of the carcass's frame)."""
    w, h = front.w, front.h
    hy, hz = handle
    hb = rng.uniform(0.45, 1.0) - hz  # the handle 0.45–1.0 m above the floor
    hb = max(hb, h / 2 + 0.06)  # keep the board off the floor
    top_extra = rng.uniform(0.03, 0.25)
    frame_w = rng.uniform(0.02, 0.05)
    return dict(
        board_width=float(w),
        board_height=float(h),
        board_thickness=thick,
        board_height_above_floor=float(hb),
        board_protrusion=0.0 if pulls_out else thick,
        carcass_depth=float(rng.uniform(0.38, 0.55)),
        gap=float(rng.uniform(0.002, 0.005)),
        carcass_width=float(w + 2 * frame_w),
        carcass_height=float(hb + h / 2 + top_extra),
        handle_type=front.handle_type,
        handle_orientation=front.orient,
        handle_position=(hy, float(hz)),
        handle_length=float(front.length),
        handle_diameter=float(front.diam),
        handle_standoff=float(rng.uniform(0.028, 0.045)),
        moving_body="drawer_box" if pulls_out else "board",
        board_color=_wood(rng),
        carcass_color=_wood(rng),
        handle_color=tuple(int(v) for v in rng.uniform(50, 180) * np.ones(3)),
        wall_color=_grey(rng, 170, 235, 6),
        floor_color=_grey(rng, 110, 180, 8),
        # a small pool of texture seeds: procedural textures are cached per seed
        texture_seed=int(rng.integers(0, _TEXTURE_POOL)),
    )


def random_furniture(
    kind: str,
    rng: np.random.Generator,
    *,
    registry: KindRegistry | None = None,
    variant: str | None = None,
) -> tuple[FurnitureSpec, BoardGeometry, Articulation]:
    """A random piece of furniture of ``kind`` standing 0.6–1.0 m in front of the origin.

    Returns its spec (frame F placed in the WORLD), the board's geometry and the kind's
    articulation in the ``board`` frame.  The variant (e.g. the hinge side) is drawn from the
    kind's ``variants`` unless given.  Nothing here names a kind: the kind's plugin gives the
    board's articulation and motion and declares what moves (``KindInfo``): a board that pulls
    a cavity out (``pulls_out_cavity``) pulls a drawer box, any other moves alone; the handle
    is ``handle`` placed by ``handle_place``.
    """
    reg = registry or default_registry()
    info = kind_info(reg, kind)
    var = variant if variant is not None else str(rng.choice(info.variants))
    if var not in info.variants:
        raise InputError(
            f"kind {kind!r} has variants {info.variants}, not {var!r}", field="variant"
        )
    thick = float(rng.uniform(0.016, 0.022))
    probe = BoardGeometry(width=0.5, height=0.5, thickness=thick, depth=0.45, variant=var)
    pulls_out = bool(info.pulls_out_cavity)
    front = _draw_front(rng, info)
    handle = _handle_position(reg, kind, rng, front, probe, info)
    spec_kw = _spec_fields(rng, front, thick, handle, pulls_out)
    # placement: the board's face 0.6–1.0 m ahead, facing the robot
    dist = float(rng.uniform(0.6, 1.0))
    lateral = float(rng.uniform(-0.12, 0.12))
    yaw = math.pi + float(rng.uniform(-0.25, 0.25))
    spec0 = FurnitureSpec(pose=(dist, lateral, yaw), joint_range=(0.0, 1.0), **spec_kw)
    depth = spec0.effective_drawer_depth if pulls_out else spec0.carcass_depth
    board = BoardGeometry(
        width=float(front.w),
        height=float(front.h),
        thickness=thick,
        handle=(handle[0], float(handle[1])),
        depth=float(depth),
        variant=var,
    )
    art = reg.articulation_for_board(kind, board)
    q_max = float(art.q_range[1])
    if pulls_out:
        q_max = min(q_max, spec0.effective_drawer_depth - 0.02)
    spec = spec0.model_copy(update={"joint_range": (0.0, q_max)})
    spec = FurnitureSpec.model_validate(spec.model_dump())
    return spec, board, art


def board_from_spec(spec: FurnitureSpec, variant: str) -> BoardGeometry:
    depth = spec.effective_drawer_depth if spec.moving_body == "drawer_box" else spec.carcass_depth
    return BoardGeometry(
        width=spec.board_width,
        height=spec.board_height,
        thickness=spec.board_thickness,
        handle=spec.handle_position,
        depth=depth,
        variant=variant,
    )
