"""Benchmark of the flap kind with the kinds installed beside it: how many of its synthetic
teaching tracks are recognised (as ``bench/bench_fit.py`` does for the built-in kinds) and how
the demo ends over a range of seeds.  Seeded: the same command prints the same table (the times
aside).

    python bench_flap.py fits [--n 100] [--seed 0] [--floor 97]
    python bench_flap.py demo [--seeds 0-9] [--out DIR]

``fits`` exits with 1 when a mode recognises fewer than ``--floor`` % of the tracks; ``demo``
when a seed's demo does not succeed.  Frames: the synthetic tracks' world frame (z up); errors
in millimetres, perpendicular to the true hinge.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import imfurn
from imfurn.errors import NoKindFits
from imfurn.sim.synthetic import synthetic_track

KIND = "flap"
MODES = ("orientations", "approach", "gripper", "positions")


def fits(n: int, seed: int, mode: str) -> dict[str, float]:
    """Recognition and hinge accuracy over ``n`` synthetic tracks fitted in ``mode``."""
    rng = np.random.default_rng([seed, 3])
    right, hinge, radius = 0, [], []
    for _ in range(n):
        st = synthetic_track(KIND, rng)
        kw: dict = {"times": st.times}
        if mode in ("orientations", "gripper"):
            kw["orientations"] = st.orientations
        if mode == "approach":
            kw["approach"] = st.approach
        if mode == "gripper":
            kw["gripper"] = st.gripper
        try:
            art = imfurn.analyse_track(st.positions, **kw).articulation
        except NoKindFits:
            continue
        if art.kind != KIND:
            continue
        right += 1
        d = art.origin - st.truth.origin
        hinge.append(float(np.linalg.norm(d - (d @ st.truth.axis) * st.truth.axis)))
        radius.append(abs(float(art.radius) - float(st.radius)))
    return {
        "right": 100.0 * right / n,
        "hinge": 1000 * float(np.median(hinge)) if hinge else float("nan"),
        "radius": 1000 * float(np.median(radius)) if radius else float("nan"),
    }


def run_fits(n: int, seed: int, floor: float) -> int:
    print(f"{n} synthetic {KIND} tracks per mode, seed {seed}; kinds: {sorted(imfurn.kinds())}\n")
    print("| mode | right kind % | hinge err. median (mm) | radius err. median (mm) |")
    print("|---|---|---|---|")
    worst = 100.0
    for mode in MODES:
        r = fits(n, seed, mode)
        worst = min(worst, r["right"])
        print(f"| {mode} | {r['right']:.0f} | {r['hinge']:.1f} | {r['radius']:.1f} |")
    return 0 if worst >= floor else 1


def _seeds(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def run_demos(seeds: list[int], out: Path) -> int:
    from imfurn.report.demo import run_demo, summary_table

    failed = 0
    print("| seed | result | time (s) |")
    print("|---|---|---|")
    for s in seeds:
        t = time.perf_counter()
        (res,) = run_demo([KIND], seed=s, out=out / f"seed-{s}")
        failed += not res.ok
        row = summary_table([res]).splitlines()[2].split(" | ")[-1].rstrip(" |")
        print(f"| {s} | {row} | {time.perf_counter() - t:.0f} |", flush=True)
    print(f"\n{len(seeds) - failed} of {len(seeds)} seeds succeed")
    return 0 if failed == 0 else 1


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="what", required=True)
    f = sub.add_parser("fits")
    f.add_argument("--n", type=int, default=100)
    f.add_argument("--seed", type=int, default=0)
    f.add_argument("--floor", type=float, default=97.0)
    d = sub.add_parser("demo")
    d.add_argument("--seeds", default="0-9")
    d.add_argument("--out", type=Path, default=None)
    a = p.parse_args()
    if a.what == "fits":
        return run_fits(a.n, a.seed, a.floor)
    if a.out is not None:
        return run_demos(_seeds(a.seeds), a.out)
    with tempfile.TemporaryDirectory() as tmp:
        return run_demos(_seeds(a.seeds), Path(tmp))


if __name__ == "__main__":
    sys.exit(main())
