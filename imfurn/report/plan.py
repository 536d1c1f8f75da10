"""A picture of a plan: top view of the base path and the furniture at several openings, and
the clearance, ``C`` and hand error along the handling stream (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from imfurn._files import atomic_write_with, check_output_path
from imfurn._types import FloatArray, Points2
from imfurn.errors import InputError, OutputError
from imfurn.models import IMModel
from imfurn.planning.maps import Map2D
from imfurn.planning.plan import Plan
from imfurn.plugin.registry import KindRegistry, default_registry

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from imfurn.planning.planner import TaskGeometry

__all__ = ["FIGURE_FORMATS", "check_figure_path", "plan_figure"]

#: picture formats :func:`plan_figure` writes (by file extension; none: PNG)
FIGURE_FORMATS = ("png", "pdf", "svg", "svgz", "eps", "ps", "jpg", "jpeg", "tif", "tiff")


def _figure_format(path: Path, field: str) -> str:
    fmt = path.suffix[1:].lower() or "png"
    if fmt not in FIGURE_FORMATS:
        raise InputError(
            f"cannot write a picture as {path.suffix!r} ({str(path)!r}); use one of "
            + ", ".join(f".{f}" for f in FIGURE_FORMATS),
            field=field,
        )
    return fmt


def check_figure_path(path: str | Path, *, field: str = "--figure") -> Path:
    """``path`` if a picture can be written there: a format :func:`plan_figure` knows (from
    the extension; none means PNG) at a writable place -- checked before any work
    (:class:`~imfurn.errors.InputError` naming ``field``, or
    :class:`~imfurn.errors.OutputError`)."""
    path = check_output_path(path, "figure")
    _figure_format(path, field)
    return path


def plan_figure(
    plan: Plan,
    model: IMModel,
    path: str | Path,
    *,
    world_map: Map2D | None = None,
    footprint_radius: float | None = None,
    registry: KindRegistry | None = None,
    n_boards: int = 6,
    dpi: int = 110,
) -> Path:
    """Draw ``plan`` for ``model`` to an image file ``path`` and return the path.

    The format comes from the extension (:data:`FIGURE_FORMATS`; none: PNG, written to
    ``path`` as given); the file is written to a temporary file renamed into place, so a
    failure leaves nothing behind (:class:`~imfurn.errors.OutputError`).

    Left: top view (world frame, metres) -- the map's obstacles, the board's footprint at
    ``n_boards`` openings, the base path (approach, handling, store) with the footprint disc
    drawn every few poses, the hand path and the place point.  Right: platform clearance,
    error-recovery manipulability ``C`` and hand tracking error along the handling stream.
    """
    out = check_output_path(path, "figure")
    fmt = _figure_format(out, "path")

    from matplotlib.figure import Figure  # not pyplot: no global figure to close on failure

    from imfurn.planning.planner import TaskGeometry

    task = TaskGeometry(
        model, np.asarray(plan.T_world_furniture, dtype=np.float64), registry or default_registry()
    )
    fig = Figure(figsize=(12, 6.5))
    ax = fig.add_axes((0.05, 0.08, 0.5, 0.84))
    _draw_top_view(
        ax,
        plan,
        task,
        world_map,
        footprint_radius if footprint_radius is not None else 0.3,
        n_boards,
    )
    _draw_streams(fig, plan)

    def write(tmp: Path) -> None:
        try:
            fig.savefig(tmp, dpi=dpi, format=fmt)
        except (ValueError, RuntimeError) as exc:  # e.g. an image too large for the format
            raise OutputError(f"cannot write figure {str(out)!r}: {exc}") from exc

    atomic_write_with(out, write, "figure")
    return out


def _draw_top_view(
    ax: Axes,
    plan: Plan,
    task: TaskGeometry,
    world_map: Map2D | None,
    footprint_radius: float,
    n_boards: int,
) -> None:
    """The top view (world frame, metres): obstacles, board footprints, base and hand paths,
    the place point; the view fits what is drawn."""
    ax.set_aspect("equal")
    ax.set_title(
        f"{plan.kind} with {plan.robot}: " + ("ok" if plan.success else f"FAILED ({plan.stage})")
    )
    if world_map is not None:
        _draw_obstacles(ax, world_map)
    openings = np.linspace(0.0, plan.reached_opening or plan.target_opening, n_boards)
    quads = task.board_quads(openings)
    _draw_boards(ax, quads)
    pts = _draw_base_paths(ax, plan, footprint_radius)
    if plan.openings:
        H = task.hand_targets(plan.openings)[:, :3, 3]
        ax.plot(H[:, 0], H[:, 1], "r-", lw=1.5, label="hand (grasp path)")
        pts.append(H[:, :2])
    if plan.place_point is not None:
        ax.plot(*plan.place_point[:2], "g*", ms=12, label="place point")
    if pts:
        allp = np.concatenate(pts + [quads.reshape(-1, 2)])
        lo, hi = allp.min(axis=0) - 0.6, allp.max(axis=0) + 0.6
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(fontsize=7, loc="best")


def _draw_obstacles(ax: Axes, world_map: Map2D) -> None:
    """The map's obstacle polygons, named at their centroid."""
    from matplotlib.patches import Polygon

    for poly, name in zip(world_map.polygons, world_map.names, strict=True):
        ax.add_patch(Polygon(poly, closed=True, fc="0.75", ec="0.3", lw=0.8))
        c = poly.mean(axis=0)
        if name:
            ax.text(c[0], c[1], name, fontsize=7, ha="center", va="center", color="0.2")


def _draw_boards(ax: Axes, quads: FloatArray) -> None:
    """The board's footprints ``(n, 4, 2)`` (world), coloured from closed to open."""
    import matplotlib
    from matplotlib.patches import Polygon

    cmap = matplotlib.colormaps["viridis"]
    n_boards = len(quads)
    for i, q in enumerate(quads):
        ax.add_patch(
            Polygon(q, closed=True, fc=cmap(i / max(1, n_boards - 1)), ec="k", lw=0.5, alpha=0.8)
        )


def _draw_base_paths(ax: Axes, plan: Plan, footprint_radius: float) -> list[Points2]:
    """The base's paths (approach, handling, store) with the footprint disc and heading drawn
    every few poses; returns the drawn points ``(k, 2)`` of each."""
    from matplotlib.patches import Circle

    pts: list[Points2] = []
    for name, stream, color in (
        ("approach", plan.approach, "tab:gray"),
        ("handling", plan.poses, "tab:blue"),
        ("store", plan.store, "tab:green"),
    ):
        if not stream:
            continue
        Q = np.asarray(stream, dtype=np.float64)
        pts.append(Q[:, :2])
        ax.plot(Q[:, 0], Q[:, 1], "-", color=color, lw=1.2, label=f"base ({name})")
        every = max(1, len(Q) // 8)
        for qk in Q[::every]:
            ax.add_patch(Circle(qk[:2], footprint_radius, fill=False, ec=color, lw=0.5, alpha=0.6))
            ax.arrow(
                qk[0],
                qk[1],
                0.15 * np.cos(qk[2]),
                0.15 * np.sin(qk[2]),
                head_width=0.03,
                color=color,
                lw=0.6,
            )
    return pts


def _draw_streams(fig: Figure, plan: Plan) -> None:
    """Platform clearance, ``C`` and hand error along the handling stream, one panel each."""
    steps = np.arange(len(plan.poses))
    panels = (
        ("platform clearance (cm)", np.asarray(plan.clearance) * 100, "tab:blue"),
        ("C, error-recovery manipulability (rad)", np.asarray(plan.manipulability), "tab:orange"),
        ("hand error (mm)", np.asarray(plan.hand_error) * 1e3, "tab:red"),
    )
    for k, (label, vals, color) in enumerate(panels):
        a = fig.add_axes((0.63, 0.70 - 0.3 * k, 0.34, 0.22))
        if len(vals):
            a.plot(steps[: len(vals)], vals, "-", color=color)
        a.set_ylabel(label, fontsize=8)
        a.tick_params(labelsize=7)
        if k == 0 and plan.config.get("clearance_min") is not None:
            a.axhline(100 * plan.config["clearance_min"], color="k", ls="--", lw=0.7)
        if k == 2:
            a.set_xlabel("opening step")
