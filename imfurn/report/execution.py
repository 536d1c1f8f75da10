"""A picture of one opening in the simulated world (matplotlib, Agg backend).

In: an :class:`~imfurn.sim.closed_loop.OpeningRun`.  Out: an image file with, left, the force
through the grip and the torque about it along the opening against the grip's limits;
middle, the commanded hand's distance from the held point's true path; right, a top view
(world frame, at the grasp's height) of the true joint, the IM-model's and the online
estimate's -- hinge points for a revolute joint, axis directions for a straight one.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from imfurn._files import atomic_write_with, check_output_path
from imfurn.errors import OutputError

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from imfurn.sim.closed_loop import OpeningRun

__all__ = ["execution_figure"]

_STYLE = {
    "truth": ("k", "true"),
    "model": ("tab:red", "IM-model"),
    "estimate": ("tab:blue", "online estimate"),
}


def execution_figure(run: OpeningRun, path: str | Path, *, dpi: int = 110) -> Path:
    """Draw ``run`` to the PNG ``path`` (written atomically) and return the path."""
    out = check_output_path(path, "figure")
    from matplotlib.figure import Figure

    rep, tr = run.report, run.trace
    fig = Figure(figsize=(15, 4.6))
    axes = fig.subplots(1, 3)
    s = np.asarray(tr.s_true)
    unit = "rad" if rep.error_unit == "mm" else "m"
    ax = axes[0]
    ax.plot(s, tr.force, color="tab:blue", label="force through the grip (N)")
    ax.axhline(rep.grip_force, color="tab:blue", ls="--", lw=1, label="grip force limit")
    ax.plot(s, 10.0 * np.asarray(tr.torque), color="tab:orange", label="torque × 10 (N·m)")
    ax.axhline(10.0 * rep.grip_torque, color="tab:orange", ls="--", lw=1, label="torque limit × 10")
    ax.set_xlabel(f"true opening ({unit})")
    ax.set_ylabel("N")
    ax.set_title(f"{rep.mode}: contact (friction {rep.friction:.1f})")
    ax.legend(fontsize=7, loc="upper left")
    ax = axes[1]
    ax.plot(s, 1e3 * np.asarray(tr.deviation), color="tab:green")
    ax.set_xlabel(f"true opening ({unit})")
    ax.set_ylabel("mm")
    ax.set_title("commanded hand from the true path")
    _joints(axes[2], rep.joints, rep.grasp_point, rep.error_unit)
    verdict = "ok" if rep.success else "failed: " + "; ".join(rep.reasons)
    fig.suptitle(verdict if len(verdict) < 140 else verdict[:137] + "...", fontsize=9)

    def write(tmp: Path) -> None:
        try:
            fig.savefig(tmp, dpi=dpi, format="png")
        except (ValueError, RuntimeError) as exc:
            raise OutputError(f"cannot write figure {str(out)!r}: {exc}") from exc

    atomic_write_with(out, write, "figure")
    return out


def _joints(
    ax: Axes, joints: dict[str, list[list[float]]], grasp: list[float] | None, unit: str
) -> None:
    """Each joint against the true one: a hinge's foot at the grasp's height (mm from the true
    one, world x and y), or a straight axis's heading and elevation (deg from the true ones)."""
    ax.set_title("joint: true, IM-model, online estimate")
    if "truth" not in joints or grasp is None:
        ax.text(0.5, 0.5, "no joint", ha="center", transform=ax.transAxes)
        return
    g = np.asarray(grasp)
    t_axis = np.asarray(joints["truth"][0])
    for key, (axis, origin) in joints.items():
        color, label = _STYLE.get(key, ("gray", key))
        a, o = np.asarray(axis), np.asarray(origin)
        if unit == "mm":
            t_o = np.asarray(joints["truth"][1])
            foot = o + ((g - o) @ a) * a
            t_foot = t_o + ((g - t_o) @ t_axis) * t_axis
            ax.plot(*(1e3 * (foot - t_foot))[:2], "o", color=color, label=label)
        else:
            ax.plot(*_heading_elevation(a, t_axis), "o", color=color, label=label)
    if unit == "mm":
        ax.set_xlabel("hinge x from the true one (mm, world)")
        ax.set_ylabel("hinge y from the true one (mm, world)")
    else:
        ax.set_xlabel("axis heading from the true one (deg)")
        ax.set_ylabel("axis elevation from the true one (deg)")
    ax.axhline(0.0, color="0.8", lw=0.8)
    ax.axvline(0.0, color="0.8", lw=0.8)
    ax.legend(fontsize=7)


def _heading_elevation(a: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """Heading and elevation (deg) of the direction ``a`` relative to ``truth``'s."""
    if a @ truth < 0:
        a = -a
    h = np.degrees(np.arctan2(a[1], a[0]) - np.arctan2(truth[1], truth[0]))
    e = np.degrees(np.arcsin(np.clip(a[2], -1, 1)) - np.arcsin(np.clip(truth[2], -1, 1)))
    return float((h + 180.0) % 360.0 - 180.0), float(e)
