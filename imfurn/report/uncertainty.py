"""Picture of how sure the IM-model is: its hinge or axis with the 95 % region, over the truth.

In: an :class:`~imfurn.models.IMModel` with its uncertainty and, in simulation, the true
articulation in the model's furniture frame.  Out: a PNG, top view of the furniture frame
(metres; x out of the board, y along it): the grasp and its 95 % ellipse, a revolute kind's
hinge and its ellipse with the swept arc, a prismatic kind's axis with its 95 % wedge of
directions, and the true hinge or axis where known.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from imfurn._files import atomic_write_with, check_output_path
from imfurn.models import Articulation, IMModel

__all__ = ["uncertainty_figure"]

_CHI2_2D_95 = 5.991


def _ellipse(center: np.ndarray, cov: np.ndarray, n: int = 64) -> np.ndarray:
    """(n, 2) outline of the 95 % ellipse of the 2x2 ``cov`` about ``center``."""
    w, V = np.linalg.eigh(0.5 * (cov + cov.T))
    t = np.linspace(0, 2 * np.pi, n)
    circle = np.column_stack((np.cos(t), np.sin(t)))
    return center + (circle * np.sqrt(np.maximum(w, 0) * _CHI2_2D_95)) @ V.T


def uncertainty_figure(model: IMModel, out: str | Path, truth: Articulation | None = None) -> Path:
    """Draw the model's articulation with its 95 % regions (and ``truth``, furniture frame,
    when given) and write a PNG to ``out`` atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = check_output_path(out, "uncertainty figure")
    unc, art = model.uncertainty, model.articulation
    fig, ax = plt.subplots(figsize=(6, 5.5), dpi=100)
    ax.plot([0], [0], "o", color="C0", label="grasp (model)")
    if unc is not None:
        ax.plot(*_ellipse(np.zeros(2), unc.grasp[:2, :2]).T, color="C0", lw=1)
    lo, hi = art.q_range
    if art.joint_type == "revolute":
        h = art.origin  # the hinge's point nearest the grasp
        ax.plot(h[0], h[1], "s", color="C3", label="hinge (model)")
        if unc is not None and unc.hinge is not None and unc.hinge_basis is not None:
            B = unc.hinge_basis[:, :2]  # the basis in the furniture plane (a vertical hinge)
            cov_xy = B.T @ unc.hinge @ B
            ax.plot(*_ellipse(h[:2], cov_xy).T, color="C3", lw=1, label="hinge 95 %")
        r = float(art.radius or np.linalg.norm(h[:2]))
        a0 = np.arctan2(-h[1], -h[0])
        sign = np.sign(art.axis[2]) or 1.0
        t = a0 + sign * np.linspace(lo, hi, 40)
        ax.plot(h[0] + r * np.cos(t), h[1] + r * np.sin(t), "--", color="C3", lw=0.8)
        if truth is not None:
            ax.plot(truth.origin[0], truth.origin[1], "x", color="k", ms=9, label="hinge (true)")
    else:
        d = art.axis[:2] / max(np.linalg.norm(art.axis[:2]), 1e-9)
        L = max(hi, 0.1)
        ax.plot([0, L * d[0]], [0, L * d[1]], "-", color="C3", label="axis (model)")
        if unc is not None and unc.axis is not None:
            s = 1.96 * float(np.sqrt(unc.axis[0, 0]))
            for sgn in (-1, 1):
                c, si = np.cos(sgn * s), np.sin(sgn * s)
                e = np.array([c * d[0] - si * d[1], si * d[0] + c * d[1]])
                ax.plot([0, L * e[0]], [0, L * e[1]], ":", color="C3", lw=1)
            ax.plot([], [], ":", color="C3", label="axis 95 %")
        if truth is not None:
            dt = truth.axis[:2] / max(np.linalg.norm(truth.axis[:2]), 1e-9)
            dt = dt if dt @ d > 0 else -dt
            o = truth.origin[:2]
            ax.plot(
                [o[0], o[0] + L * dt[0]],
                [o[1], o[1] + L * dt[1]],
                "-",
                color="k",
                lw=0.8,
                label="axis (true)",
            )
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m] (out of the board)")
    ax.set_ylabel("y [m] (along the board)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    status = (model.provenance.get("odometry_fix") or {}).get("status", "")
    words = {"applied": "heading fixed by the second scan", "kept_odometry": "odometry as recorded"}
    title = f"{model.kind}: the model and its 95 % regions"
    if status:
        title += f" ({words.get(status, 'no second scan')})"
    ax.set_title(title, fontsize=10)
    try:
        atomic_write_with(out, lambda tmp: fig.savefig(tmp, format="png"), "uncertainty figure")
    finally:
        plt.close(fig)
    return out
