"""The geometry and appearance of one piece of simulated furniture, validated.

In: sizes in metres in the furniture frame F (origin at the closed board's outer-face centre,
x out of the board, z up; ``pose`` places F in the world).  Out: a frozen
:class:`FurnitureSpec` and the derived geometry (carcass bounds, opening, cavity) in F; any
invalid value raises :class:`~imfurn.errors.InputError` naming the field.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator
from pydantic_core import PydanticCustomError

from imfurn._types import FloatArray
from imfurn.errors import InputError

__all__ = ["DRAWER_SIDE_INSET", "DRAWER_TOP_DROP", "FurnitureSpec"]

Color = tuple[
    Annotated[int, Field(ge=0, le=255)],
    Annotated[int, Field(ge=0, le=255)],
    Annotated[int, Field(ge=0, le=255)],
]
Pos = Annotated[float, Field(gt=0.0)]

_MIN_FRAME = 0.005  # the carcass frame round the opening must be at least this wide (m)
DRAWER_SIDE_INSET = 0.010  # drawer box sides sit this far inside the board's outline (m)
DRAWER_TOP_DROP = 0.020  # drawer box top is this far below the board's top edge (m)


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
    def carcass_bounds(self) -> FloatArray:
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
            inner_w = self.board_width - 2 * DRAWER_SIDE_INSET - 2 * self.wall_thickness
            inner_h = self.board_height - DRAWER_SIDE_INSET - DRAWER_TOP_DROP
            if inner_w <= 0.0 or inner_h <= 2 * self.wall_thickness:
                raise _geom_error("wall_thickness", "the board is too small for a drawer box")
            if self.n_shelves > 0:
                raise _geom_error("shelves", "a drawer box leaves no room for shelves")
        q0, q1 = self.joint_range
        if not (q0 <= 0.0 <= q1) or q0 >= q1:
            raise _geom_error("joint_range", f"need q_min <= 0 <= q_max, q_min < q_max: {q0, q1}")
        return self
