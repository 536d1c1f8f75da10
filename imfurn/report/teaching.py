"""Picture of a teaching session, like Fig. 5 of the paper.

In: a session bundle and its phases.  Out: a PNG: the top view (teach frame, metres) of the base
path and of the hand trajectory coloured by phase, beside the before and after camera images.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from imfurn._files import atomic_write_with, check_output_path
from imfurn.models import PHASES, Phases

if TYPE_CHECKING:  # pragma: no cover
    from imfurn.io.session import TeachSession

PHASE_COLOURS = {
    "approach": "#1f77b4",
    "insert": "#ff7f0e",
    "handle": "#d62728",
    "release": "#9467bd",
    "return": "#2ca02c",
}


def teaching_figure(session: TeachSession, phases: Phases | None, out: str | Path) -> Path:
    """Draw the session (phases coloured when given) and write a PNG to ``out`` atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from imfurn.model.build import hand_trajectory

    out = check_output_path(out, "teaching figure")  # before any drawing
    traj = hand_trajectory(session)
    P = traj.positions
    odo = session.odometry()
    fig = plt.figure(figsize=(11, 5.5), dpi=100)
    ax = fig.add_axes((0.06, 0.1, 0.46, 0.82))
    ax.plot(odo[:, 0], odo[:, 1], "-", color="0.45", lw=2, label="base (odometry)")
    ax.plot(odo[0, 0], odo[0, 1], "s", color="0.3", ms=7)
    step = max(1, len(odo) // 12)
    for x, y, phi in odo[::step]:
        ax.arrow(x, y, 0.05 * np.cos(phi), 0.05 * np.sin(phi), width=0.004, color="0.45")
    if phases is None:
        ax.plot(P[:, 0], P[:, 1], ".-", color="k", ms=4, lw=0.8, label="hand")
    else:
        ranges = phases.as_dict()
        for name in PHASES:
            a, b = ranges[name]
            if b <= a:
                continue
            seg = P[max(0, a - 1) : b] if a > 0 else P[a:b]
            ax.plot(seg[:, 0], seg[:, 1], "-", color=PHASE_COLOURS[name], lw=1.0)
            ax.plot(P[a:b, 0], P[a:b, 1], "o", ms=3.5, color=PHASE_COLOURS[name], label=name)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m] (odometry frame)")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"teaching session: {len(P)} samples every {session.log.period:.2f} s")
    for k, name in enumerate(("before", "after")):
        if name not in session.images:
            continue
        axi = fig.add_axes((0.56, 0.52 - 0.46 * k, 0.42, 0.42))
        img = session.images[name]
        axi.imshow(img[..., ::-1] if img.ndim == 3 else img, cmap="gray")
        axi.set_title(f"{name} (sample {session.captures[name].sample})", fontsize=9)
        axi.axis("off")
    try:
        atomic_write_with(out, lambda tmp: fig.savefig(tmp, format="png"), "teaching figure")
    finally:
        plt.close(fig)
    return out
