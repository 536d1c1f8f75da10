"""Generic simulated furniture: a carcass with an opening, a front board with a handle, and a
moving part driven by a board motion callable given from outside.

Nothing here names a furniture kind.  The kind lives in the ``motion`` callable:
``motion(q) -> D(q)``, the 4x4 rigid displacement of the board in the furniture frame, with
``D(0) = I``; the board at joint coordinate ``q`` has pose ``T_furniture_board(q) = D(q)``
(the closed board frame coincides with F).

Frames (SI units, 4x4 float64 poses, ``T_a_b`` = pose of frame b in frame a)
--------------------------------------------------------------------------
- **F** (furniture): origin at the centre of the closed front board's outer face; x = outward
  normal of the board (towards a person in front), z = up, y = z x x (the right-hand side of a
  person facing the furniture).  The closed board occupies y in [-w/2, w/2], z in [-h/2, h/2],
  x in [-t, 0].  The carcass front face is at x = -board_protrusion; its opening is the board
  rectangle grown by ``gap`` on every side; the carcass stands on the floor.
- **B** (board): attached to the board, origin at its outer-face centre, equal to F when closed:
  ``T_world_board(q) = T_world_furniture @ D(q)``.
- **W** (world): z up, floor z = 0.  ``FurnitureSpec.pose = (x, y, yaw)`` places F: origin at
  (x, y, board_height_above_floor), F's x axis at heading ``yaw``.
- **H** (grasp / hand): origin at the grasp point on the handle (the bar's axis centre, or the
  knob head's centre).  z_H = approach direction, INTO the board (-x_B).  For a vertical bar and
  for a knob x_H = +z_B (along the board's vertical; the fingers close along y_H = +y_B); for a
  horizontal bar x_H = +y_B (along the bar; fingers close along y_H = -z_B).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Any, Literal

import numpy as np
import trimesh
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator
from pydantic_core import PydanticCustomError
from scipy.spatial import ConvexHull

from imfurn.errors import InputError
from imfurn.sim.sensors import Material, Scene, SceneObject, _stable_seed

__all__ = ["Furniture", "FurnitureSpec", "Motion", "room_meshes"]

#: Board motion: joint coordinate q -> (4,4) displacement D(q) of the board in frame F.
Motion = Callable[[float], np.ndarray]

Color = tuple[
    Annotated[int, Field(ge=0, le=255)],
    Annotated[int, Field(ge=0, le=255)],
    Annotated[int, Field(ge=0, le=255)],
]
Pos = Annotated[float, Field(gt=0.0)]

_MIN_FRAME = 0.005  # the carcass frame round the opening must be at least this wide (m)
_DRAWER_SIDE_INSET = 0.010  # drawer box sides sit this far inside the board's outline (m)
_DRAWER_TOP_DROP = 0.020  # drawer box top is this far below the board's top edge (m)


def _geom_error(field: str, msg: str) -> PydanticCustomError:
    return PydanticCustomError("geometry", "{field}: {msg}", {"field": field, "msg": msg})


def _to_input_error(exc: ValidationError) -> InputError:
    err = exc.errors()[0]
    ctx = err.get("ctx") or {}
    if isinstance(ctx.get("error"), InputError):  # raised by __init__ inside model_validate
        return ctx["error"]
    if "field" in ctx:
        field, msg = str(ctx["field"]), str(ctx.get("msg", err["msg"]))
    else:
        field = ".".join(str(p) for p in err["loc"]) or "FurnitureSpec"
        msg = err["msg"]
    out = InputError(msg, source="FurnitureSpec", field=field)
    out.__cause__ = exc
    return out


class FurnitureSpec(BaseModel):
    """Geometry and appearance of one piece of simulated furniture (frame F, metres, radians).

    Any invalid value raises :class:`imfurn.errors.InputError` whose ``field`` names the
    offending field (also through :meth:`model_validate` / :meth:`model_validate_json`).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """(x, y, yaw) of frame F in the world; F's origin height is ``board_height_above_floor``."""
    board_width: Pos = 0.40
    board_height: Pos = 0.20
    board_thickness: Pos = 0.018
    board_height_above_floor: Pos = 0.55
    """Height of the board's centre above the floor (= z of F's origin in the world)."""
    board_protrusion: Annotated[float, Field(ge=0.0)] = 0.0
    """How far the board's outer face stands proud of the carcass front face (<= thickness).

    0: an inset board (drawer fronts, inset doors).  A board that slides sideways must sit in
    front of the carcass: use ``board_protrusion = board_thickness``."""
    gap: Pos = 0.003
    """Clearance between the board's edges and the carcass opening."""
    carcass_width: Pos = 0.50
    carcass_height: Pos = 0.80
    """Height of the carcass top above the floor (it stands on the floor)."""
    carcass_depth: Pos = 0.45
    carcass_center_y: float = 0.0
    """y (in F) of the carcass's centre: the board need not be centred in the carcass."""
    wall_thickness: Pos = 0.015
    """Carcass back panel, shelves and drawer-box walls."""
    handle_type: Literal["bar", "knob"] = "bar"
    handle_orientation: Literal["horizontal", "vertical"] = "horizontal"
    """Direction of a bar's length on the board (ignored for a knob)."""
    handle_position: tuple[float, float] = (0.0, 0.0)
    """(y, z) of the handle's centre on the board, in F."""
    handle_length: Pos = 0.12
    handle_diameter: Pos = 0.012
    """Bar diameter or knob head diameter."""
    handle_standoff: Pos = 0.035
    """Distance from the board's outer face to the bar axis / knob head centre (the grasp)."""
    moving_body: Literal["board", "drawer_box"] = "drawer_box"
    """What moves with D(q): the board alone (a door) or the board with a drawer box behind."""
    drawer_depth: Pos | None = None
    """Depth of the drawer box behind the board; None: as deep as the carcass allows."""
    shelves: Annotated[int, Field(ge=0)] | None = None
    """Shelves in the carcass cavity; None: 1 for a board, 0 for a drawer box."""
    joint_range: tuple[float, float] = (0.0, 0.30)
    """(q_min, q_max) of the joint coordinate; must contain 0 (closed)."""
    board_color: Color = (95, 140, 185)
    carcass_color: Color = (78, 118, 160)
    handle_color: Color = (75, 75, 80)
    wall_color: Color = (205, 210, 214)
    floor_color: Color = (150, 155, 160)
    texture_seed: int = 0

    def __init__(self, **data: Any) -> None:
        try:
            super().__init__(**data)
        except ValidationError as exc:
            raise _to_input_error(exc) from exc

    @classmethod
    def model_validate(cls, obj: Any, *args: Any, **kwargs: Any) -> FurnitureSpec:  # type: ignore[override]
        try:
            return super().model_validate(obj, *args, **kwargs)
        except ValidationError as exc:
            raise _to_input_error(exc) from exc

    @classmethod
    def model_validate_json(cls, data: Any, *args: Any, **kwargs: Any) -> FurnitureSpec:  # type: ignore[override]
        try:
            return super().model_validate_json(data, *args, **kwargs)
        except ValidationError as exc:
            raise _to_input_error(exc) from exc

    # ---- derived geometry (all in F) ---------------------------------------------------------

    @property
    def carcass_bounds(self) -> np.ndarray:
        """(2,3) [min, max] corners of the carcass's outer box in F."""
        xf = -self.board_protrusion
        hc = self.board_height_above_floor
        cy = self.carcass_center_y
        return np.array(
            [
                [xf - self.carcass_depth, cy - self.carcass_width / 2, -hc],
                [xf, cy + self.carcass_width / 2, self.carcass_height - hc],
            ]
        )

    @property
    def opening(self) -> tuple[float, float, float, float]:
        """(y_min, y_max, z_min, z_max) of the carcass opening in F."""
        w2, h2, g = self.board_width / 2, self.board_height / 2, self.gap
        return (-w2 - g, w2 + g, -h2 - g, h2 + g)

    @property
    def cavity_back_x(self) -> float:
        """x (in F) of the cavity's back wall (inner face of the carcass back panel)."""
        return float(self.carcass_bounds[0, 0] + self.wall_thickness)

    @property
    def max_drawer_depth(self) -> float:
        """Space between the closed board's back face and the cavity's back wall."""
        return -self.board_thickness - self.cavity_back_x

    @property
    def effective_drawer_depth(self) -> float:
        """Depth of the drawer box actually built (``drawer_depth`` or the default)."""
        return self.drawer_depth if self.drawer_depth is not None else self.max_drawer_depth - 0.01

    @property
    def n_shelves(self) -> int:
        """Number of shelves actually built (``shelves`` or the default)."""
        if self.shelves is not None:
            return self.shelves
        return 1 if self.moving_body == "board" else 0

    @property
    def handle_half_extent(self) -> tuple[float, float]:
        """(half size along y, half size along z) of the handle's outline on the board."""
        r = self.handle_diameter / 2
        if self.handle_type == "knob":
            return (r, r)
        if self.handle_orientation == "horizontal":
            return (self.handle_length / 2, r)
        return (r, self.handle_length / 2)

    @model_validator(mode="after")
    def _check_geometry(self) -> FurnitureSpec:
        w2, h2 = self.board_width / 2, self.board_height / 2
        hy, hz = self.handle_position
        ey, ez = self.handle_half_extent
        if abs(hy) + ey > w2 + 1e-12 or abs(hz) + ez > h2 + 1e-12:
            raise _geom_error(
                "handle_position",
                f"handle at (y={hy:.3f}, z={hz:.3f}) with half extents ({ey:.3f}, {ez:.3f}) "
                f"does not fit on the {self.board_width:.3f} x {self.board_height:.3f} board",
            )
        if self.handle_type == "bar" and self.handle_length < 3 * self.handle_diameter:
            raise _geom_error("handle_length", "a bar must be at least 3 diameters long")
        if self.handle_standoff <= self.handle_diameter / 2 + 0.002:
            raise _geom_error("handle_standoff", "the handle must stand off the board")
        if self.board_protrusion > self.board_thickness:
            raise _geom_error("board_protrusion", "cannot exceed the board thickness")
        lo, hi = self.carcass_bounds
        y0, y1, z0, z1 = self.opening
        if y0 < lo[1] + _MIN_FRAME or y1 > hi[1] - _MIN_FRAME:
            raise _geom_error(
                "board_width",
                f"opening y in [{y0:.3f}, {y1:.3f}] does not fit inside the carcass front "
                f"y in [{lo[1]:.3f}, {hi[1]:.3f}] (carcass_width, carcass_center_y)",
            )
        if z0 < lo[2] + _MIN_FRAME or z1 > hi[2] - _MIN_FRAME:
            raise _geom_error(
                "board_height_above_floor",
                f"opening z in [{z0 - lo[2]:.3f}, {z1 - lo[2]:.3f}] above the floor does not fit "
                f"inside the carcass front (0 .. carcass_height={self.carcass_height:.3f})",
            )
        if self.max_drawer_depth < 0.02:
            raise _geom_error("carcass_depth", "the carcass is too shallow for its board")
        if self.moving_body == "drawer_box":
            if self.effective_drawer_depth > self.max_drawer_depth + 1e-12:
                raise _geom_error(
                    "drawer_depth", f"at most {self.max_drawer_depth:.3f} m fits in the carcass"
                )
            if self.effective_drawer_depth < 3 * self.wall_thickness:
                raise _geom_error("drawer_depth", "the drawer box is too shallow")
            inner_w = self.board_width - 2 * _DRAWER_SIDE_INSET - 2 * self.wall_thickness
            inner_h = self.board_height - _DRAWER_SIDE_INSET - _DRAWER_TOP_DROP
            if inner_w <= 0.0 or inner_h <= 2 * self.wall_thickness:
                raise _geom_error("wall_thickness", "the board is too small for a drawer box")
            if self.n_shelves > 0:
                raise _geom_error("shelves", "a drawer box leaves no room for shelves")
        q0, q1 = self.joint_range
        if not (q0 <= 0.0 <= q1) or q0 >= q1:
            raise _geom_error("joint_range", f"need q_min <= 0 <= q_max, q_min < q_max: {q0, q1}")
        return self


# ---- mesh helpers (frame F) ------------------------------------------------------------------


def _box(lo: np.ndarray | list[float], hi: np.ndarray | list[float]) -> trimesh.Trimesh:
    return trimesh.creation.box(bounds=np.array([lo, hi], dtype=np.float64))


def _open_box(
    outer_lo: np.ndarray,
    outer_hi: np.ndarray,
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


def _cylinder(p0: np.ndarray, p1: np.ndarray, radius: float) -> trimesh.Trimesh:
    return trimesh.creation.cylinder(
        radius=radius, segment=np.array([p0, p1], dtype=np.float64), sections=24
    )


def _transform(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    return p @ T[:3, :3].T + T[:3, 3]


class Furniture:
    """A simulated piece of furniture: :class:`FurnitureSpec` geometry + a board motion.

    ``motion(q)`` returns D(q), the board's rigid displacement in frame F (``D(0) = I``); every
    part listed in :attr:`moving_parts` moves with it.  All ``*_world`` results are in WORLD
    coordinates; ``q`` must lie in ``spec.joint_range`` (else :class:`InputError`).
    """

    def __init__(self, spec: FurnitureSpec, motion: Motion) -> None:
        if not isinstance(spec, FurnitureSpec):
            raise InputError(f"expected FurnitureSpec, got {type(spec).__name__}", field="spec")
        if not callable(motion):
            raise InputError("the board motion must be callable q -> 4x4", field="motion")
        self.spec = spec
        self.motion = motion
        D0 = self.displacement(0.0)
        if not np.allclose(D0, np.eye(4), atol=1e-9):
            raise InputError("motion(0) must be the identity (board closed)", field="motion")
        x, y, yaw = spec.pose
        c, s = np.cos(yaw), np.sin(yaw)
        T = np.eye(4)
        T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
        T[:3, 3] = [x, y, spec.board_height_above_floor]
        self._T_wf = T
        self._static_f, self._moving_f = self._build_meshes()

    # ---- frames ------------------------------------------------------------------------------

    @property
    def T_world_furniture(self) -> np.ndarray:
        """(4,4) pose of frame F in the world."""
        return self._T_wf.copy()

    @property
    def joint_range(self) -> tuple[float, float]:
        return self.spec.joint_range

    @property
    def moving_parts(self) -> tuple[str, ...]:
        """Names of the meshes that move with D(q)."""
        return tuple(self._moving_f)

    @property
    def static_parts(self) -> tuple[str, ...]:
        return tuple(self._static_f)

    def displacement(self, q: float) -> np.ndarray:
        """D(q): (4,4) board displacement in F, checked to be a finite rigid transform."""
        q0, q1 = self.spec.joint_range
        if not np.isfinite(q) or q < q0 - 1e-9 or q > q1 + 1e-9:
            raise InputError(f"q={q!r} outside the joint range [{q0}, {q1}]", field="q")
        D = np.asarray(self.motion(float(q)), dtype=np.float64)
        if D.shape != (4, 4) or not np.all(np.isfinite(D)):
            raise InputError(f"motion({q}) is not a finite 4x4 array", field="motion")
        R = D[:3, :3]
        if (
            not np.allclose(R.T @ R, np.eye(3), atol=1e-6)
            or np.linalg.det(R) < 0
            or not np.allclose(D[3], [0.0, 0.0, 0.0, 1.0])
        ):
            raise InputError(f"motion({q}) is not a rigid transform", field="motion")
        return D

    def T_furniture_board(self, q: float) -> np.ndarray:
        """(4,4) pose of the board frame B in F at q (= D(q))."""
        return self.displacement(q)

    def board_pose_world(self, q: float) -> np.ndarray:
        """T_world_board(q): origin at the board's outer-face centre, axes as F when closed."""
        return self._T_wf @ self.displacement(q)

    # ---- ground truth in the board frame -------------------------------------------------------

    @property
    def board_size(self) -> tuple[float, float, float]:
        """(width, height, thickness) of the front board."""
        s = self.spec
        return (s.board_width, s.board_height, s.board_thickness)

    @property
    def board_corners_board(self) -> np.ndarray:
        """(4,3) outer-face corners in B: top-left, top-right, bottom-right, bottom-left as
        seen from the front (left = -y)."""
        w2, h2 = self.spec.board_width / 2, self.spec.board_height / 2
        return np.array([[0, -w2, h2], [0, w2, h2], [0, w2, -h2], [0, -w2, -h2]], dtype=float)

    @property
    def handle_point_board(self) -> np.ndarray:
        """(3,) the grasp point on the handle in B."""
        hy, hz = self.spec.handle_position
        return np.array([self.spec.handle_standoff, hy, hz])

    @property
    def T_board_grasp(self) -> np.ndarray:
        """(4,4) grasp frame H in B (see the module docstring for the axes)."""
        s = self.spec
        z_h = np.array([-1.0, 0.0, 0.0])
        if s.handle_type == "bar" and s.handle_orientation == "horizontal":
            x_h = np.array([0.0, 1.0, 0.0])
        else:
            x_h = np.array([0.0, 0.0, 1.0])
        T = np.eye(4)
        T[:3, :3] = np.column_stack([x_h, np.cross(z_h, x_h), z_h])
        T[:3, 3] = self.handle_point_board
        return T

    def board_corners_world(self, q: float) -> np.ndarray:
        """(4,3) board outer-face corners in the world (order of :attr:`board_corners_board`)."""
        return _transform(self.board_pose_world(q), self.board_corners_board)

    def board_center_world(self, q: float) -> np.ndarray:
        """(3,) the board's outer-face centre in the world."""
        return self.board_pose_world(q)[:3, 3].copy()

    def handle_point_world(self, q: float) -> np.ndarray:
        """(3,) the grasp point on the handle in the world."""
        return _transform(self.board_pose_world(q), self.handle_point_board[None])[0]

    def grasp_pose_world(self, q: float) -> np.ndarray:
        """T_world_hand(q): the grasp frame H at the handle (z into the board)."""
        return self.board_pose_world(q) @ self.T_board_grasp

    # ---- meshes ----------------------------------------------------------------------------------

    def _build_meshes(self) -> tuple[dict[str, trimesh.Trimesh], dict[str, trimesh.Trimesh]]:
        s = self.spec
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
        w2, h2, t = s.board_width / 2, s.board_height / 2, s.board_thickness
        moving: dict[str, trimesh.Trimesh] = {"board": _box([-t, -w2, -h2], [0.0, w2, h2])}
        hy, hz = s.handle_position
        r, so = s.handle_diameter / 2, s.handle_standoff
        if s.handle_type == "knob":
            stem_r = 0.45 * r
            head_len = max(0.6 * r, 0.004)
            moving["handle"] = trimesh.util.concatenate(
                [
                    _cylinder(np.array([0.0, hy, hz]), np.array([so, hy, hz]), stem_r),
                    _cylinder(
                        np.array([so - head_len / 2, hy, hz]),
                        np.array([so + head_len / 2, hy, hz]),
                        r,
                    ),
                ]
            )
        else:
            axis = (
                np.array([0.0, 1.0, 0.0])
                if s.handle_orientation == "horizontal"
                else np.array([0.0, 0.0, 1.0])
            )
            c = np.array([so, hy, hz])
            half = s.handle_length / 2
            post_off = half - 1.5 * r
            post_r = 0.8 * r
            moving["handle"] = trimesh.util.concatenate(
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
        if s.moving_body == "drawer_box":
            dy = w2 - _DRAWER_SIDE_INSET
            dlo = np.array([-t - s.effective_drawer_depth, -dy, -h2 + _DRAWER_SIDE_INSET])
            dhi = np.array([-t, dy, h2 - _DRAWER_TOP_DROP])
            wt = s.wall_thickness
            # pocket open on +z: hole extents along (x, y) = cyclic axes (z+1, z+2) = (x, y)
            hole = (dlo[0] + wt, dhi[0] - wt, dlo[1] + wt, dhi[1] - wt)
            moving["drawer_box"] = _open_box(dlo, dhi, hole, dlo[2] + wt, axis=2)
        return static, moving

    def meshes_furniture(self, q: float) -> dict[str, trimesh.Trimesh]:
        """Meshes at q in frame F (fresh copies)."""
        D = self.displacement(q)
        out = {k: m.copy() for k, m in self._static_f.items()}
        out.update({k: m.copy().apply_transform(D) for k, m in self._moving_f.items()})
        return out

    def meshes(self, q: float) -> dict[str, trimesh.Trimesh]:
        """Meshes at q in the WORLD frame: "carcass", ["shelf"], "board", "handle",
        ["drawer_box"] (fresh copies)."""
        return {k: m.apply_transform(self._T_wf) for k, m in self.meshes_furniture(q).items()}

    def scene_mesh(self, q: float) -> trimesh.Trimesh:
        """All furniture meshes at q concatenated (WORLD frame)."""
        return trimesh.util.concatenate(list(self.meshes(q).values()))

    def materials(self) -> dict[str, Material]:
        """Materials of the parts (wood for carcass, shelf, board, drawer box; metal handle)."""
        s = self.spec

        def off(name: str) -> tuple[float, float]:
            r = np.random.default_rng(_stable_seed("offset", s.texture_seed, name))
            return (float(r.uniform(0, 2)), float(r.uniform(0, 2)))

        def wood(color: tuple[int, int, int], name: str, k: float = 1.0) -> Material:
            bgr = (k * color[0], k * color[1], k * color[2])
            return Material(bgr, "wood", s.texture_seed, texture_offset=off(name))

        return {
            "carcass": wood(s.carcass_color, "carcass"),
            "shelf": wood(s.carcass_color, "shelf"),
            "board": wood(s.board_color, "board"),
            "drawer_box": wood(s.board_color, "drawer_box", 0.9),
            "handle": Material(
                tuple(map(float, s.handle_color)), "metal", s.texture_seed, 0.6, 40.0
            ),
            "floor": Material(tuple(map(float, s.floor_color)), "tiles", s.texture_seed + 1),
            "wall": Material(tuple(map(float, s.wall_color)), "plain", s.texture_seed + 2),
        }

    def scene(self, q: float, room: bool = True) -> Scene:
        """A renderable :class:`Scene` at q (WORLD frame), with the room when ``room``.

        Moving parts carry the board frame as texture frame, so their grain moves with them.
        """
        mats = self.materials()
        T_wb = self.board_pose_world(q)
        objs = [
            SceneObject(name, mesh, mats[name], T_wb if name in self._moving_f else self._T_wf)
            for name, mesh in self.meshes(q).items()
        ]
        if room:
            objs += [
                SceneObject(name, mesh, mats[name], self._T_wf)
                for name, mesh in room_meshes(self).items()
            ]
        return Scene(objs)

    # ---- footprints --------------------------------------------------------------------------

    def footprint_parts_world(self, q: float) -> dict[str, np.ndarray]:
        """{name: (k,2) counter-clockwise convex hull in world xy} of every mesh at q."""
        out = {}
        for name, m in self.meshes(q).items():
            xy = np.asarray(m.vertices)[:, :2]
            out[name] = xy[ConvexHull(xy).vertices]
        return out

    def footprint_world(self, q: float) -> list[np.ndarray]:
        """[carcass, moving part] (k,2) counter-clockwise polygons in world xy at q.

        The carcass is its outer rectangle (shelves are inside it); the moving part is the
        convex hull of everything in :attr:`moving_parts`.
        """
        meshes = self.meshes(q)
        carcass = np.asarray(meshes["carcass"].vertices)[:, :2]
        moving = np.vstack([np.asarray(meshes[k].vertices)[:, :2] for k in self._moving_f])
        return [carcass[ConvexHull(carcass).vertices], moving[ConvexHull(moving).vertices]]


def room_meshes(
    furniture: Furniture,
    floor_size: float = 8.0,
    wall_width: float = 5.0,
    wall_height: float = 2.6,
    wall_gap: float = 0.03,
) -> dict[str, trimesh.Trimesh]:
    """Background for images and scans, in the WORLD frame: {"floor", "wall"}.

    The floor is a ``floor_size`` square slab (top face at z = 0) centred below the furniture;
    the wall is a slab parallel to the board, ``wall_gap`` behind the carcass's back.
    """
    if min(floor_size, wall_width, wall_height) <= 0 or wall_gap < 0:
        raise InputError("room sizes must be positive", field="room")
    s = furniture.spec
    lo, hi = s.carcass_bounds
    hc = s.board_height_above_floor
    fl = _box([-floor_size / 2, -floor_size / 2, -0.05 - hc], [floor_size / 2, floor_size / 2, -hc])
    fl.apply_translation([lo[0] + 0.5 * (hi[0] - lo[0]), 0.5 * (lo[1] + hi[1]), 0.0])
    xb = lo[0] - wall_gap
    cy = 0.5 * (lo[1] + hi[1])
    wall = _box([xb - 0.10, cy - wall_width / 2, -hc], [xb, cy + wall_width / 2, wall_height - hc])
    T = furniture.T_world_furniture
    return {"floor": fl.apply_transform(T), "wall": wall.apply_transform(T)}
