"""Benchmark of kind selection and articulation accuracy on synthetic teaching tracks.

Tracks sampled every 300 ms, 5 mm Gaussian position noise per axis, 10 % gross outliers
(5–20 cm), with the approach, insertion, release and return around the handling phase — see
imfurn.sim.synthetic.  Seeded: the same command prints the same table.

    python bench/bench_fit.py [--n 100] [--seed 0]

Times are the process CPU time of one thread (BLAS limited to one), so that a shared machine
inflates them little; the wall time of the 300-sample fits is printed beside.

Modes: how much the fitter is told besides positions.
  orientations   hand orientations too (what forward kinematics gives a teaching session)
  approach       the approach direction given
  gripper        orientations and the gripper signal
  positions      positions alone (approach inferred from the insertion)

Positions-only section: positions alone, with the approach given within ±5° (the true one
turned about the vertical by a random angle up to 5°) and without it — per kind, and for the
motions no kind explains (imfurn.sim.negatives: random walk, 2 cm circle, 3 m pull, vertical
lift, flap about a horizontal hinge), which must be refused.  Fitted with the built-in kinds
only (a third-party flap kind, if installed, would rightly take the flaps).

    python bench/bench_fit.py --positions-only --n 200 --seed 7
"""

from __future__ import annotations

import argparse
import os
import time

# one core: the figures are what fitting costs a single thread
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import imfurn  # noqa: E402
from imfurn.errors import NoKindFits  # noqa: E402
from imfurn.geometry import axis_angle_to, rotation_about  # noqa: E402
from imfurn.plugin.registry import KindRegistry, get_plugin_manager  # noqa: E402
from imfurn.sim.negatives import NEGATIVE_MOTIONS, negative_track  # noqa: E402
from imfurn.sim.synthetic import synthetic_track  # noqa: E402

KINDS = ("drawer", "sliding_door", "rotating_door")
MODES = ("orientations", "approach", "gripper", "positions")


def run(kind: str, mode: str, n: int, seed: int) -> dict[str, float]:
    rng = np.random.default_rng([seed, KINDS.index(kind)])
    right, dir_err, hinge_err, radius_err, start_err, stop_err, times = 0, [], [], [], [], [], []
    for _ in range(n):
        st = synthetic_track(kind, rng)
        kw: dict = {"times": st.times}
        if mode in ("orientations", "gripper"):
            kw["orientations"] = st.orientations
        if mode == "approach":
            kw["approach"] = st.approach
        if mode == "gripper":
            kw["gripper"] = st.gripper
        t0 = time.process_time()
        try:
            an = imfurn.analyse_track(st.positions, **kw)
        except NoKindFits:
            times.append(time.process_time() - t0)
            continue
        times.append(time.process_time() - t0)
        a, t = an.articulation, st.truth
        if a.kind != kind:
            continue
        right += 1
        (s, e), (ts, te) = an.phases.handle, st.phases.handle
        start_err.append(abs(s - ts))
        stop_err.append(abs(e - te))
        if t.joint_type == "prismatic":
            dir_err.append(np.degrees(axis_angle_to(a.axis, t.axis)))
        else:
            d = a.origin - t.origin
            d -= (d @ t.axis) * t.axis
            hinge_err.append(np.linalg.norm(d))
            radius_err.append(abs(float(a.radius) - float(st.radius)))

    def med(x: list[float], scale: float = 1.0) -> float:
        return float(np.median(x)) * scale if x else float("nan")

    return {
        "right": 100.0 * right / n,
        "dir": med(dir_err),
        "hinge": med(hinge_err, 1000),
        "radius": med(radius_err, 1000),
        "bound": 100.0 * float(np.mean(np.r_[start_err, stop_err] <= 1)) if start_err else 0,
        "ms": med(times, 1000),
    }


POSITIONS_MODES = ("approach ±5°", "none")


def built_ins() -> KindRegistry:
    """The registry of the built-in kinds alone."""
    return get_plugin_manager(only=list(KINDS))


def _perturbed(approach: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``approach`` turned about the vertical by a random angle of up to 5°."""
    return rotation_about(np.array([0.0, 0.0, 1.0]), np.radians(rng.uniform(-5, 5))) @ approach


def run_positions(
    kind: str, mode: str, n: int, seed: int, reg: KindRegistry
) -> tuple[dict[str, float], dict[str, int]]:
    """Positions alone: right kind %, the handling bounds' error (samples), and what the
    others were taken for (or refused)."""
    rng = np.random.default_rng([seed, KINDS.index(kind), 7])
    right, bound_err, wrong = 0, [], {}
    for _ in range(n):
        st = synthetic_track(kind, rng)
        kw: dict = {"times": st.times}
        if mode != "none":
            kw["approach"] = _perturbed(st.approach, rng)
        try:
            an = imfurn.analyse_track(st.positions, registry=reg, **kw)
        except NoKindFits:
            wrong["refused"] = wrong.get("refused", 0) + 1
            continue
        if an.articulation.kind != kind:
            wrong[an.articulation.kind] = wrong.get(an.articulation.kind, 0) + 1
            continue
        right += 1
        (s, e), (ts, te) = an.phases.handle, st.phases.handle
        bound_err.append(max(abs(s - ts), abs(e - te)))
    return {"right": 100.0 * right / n, **_spread(bound_err)}, wrong


def run_negative(
    motion: str, mode: str, n: int, seed: int, reg: KindRegistry
) -> tuple[float, dict[str, int]]:
    """Motions no kind explains: % refused, and what the others were taken for."""
    rng = np.random.default_rng([seed, 100 + NEGATIVE_MOTIONS.index(motion)])
    refused, taken = 0, {}
    for _ in range(n):
        t = negative_track(motion, rng)
        kw: dict = {"times": t.times}
        if mode != "none":
            kw["approach"] = _perturbed(t.approach, rng)
        try:
            k = imfurn.analyse_track(t.positions, registry=reg, **kw).articulation.kind
        except NoKindFits:
            refused += 1
            continue
        taken[k] = taken.get(k, 0) + 1
    return 100.0 * refused / n, taken


def _spread(x: list[float]) -> dict[str, float]:
    if not x:
        return {"median": float("nan"), "p95": float("nan"), "worst": float("nan")}
    return {
        "median": float(np.median(x)),
        "p95": float(np.percentile(x, 95)),
        "worst": float(np.max(x)),
    }


def positions_only(n: int, seed: int, every_kind: bool = False) -> None:
    reg = get_plugin_manager() if every_kind else built_ins()
    among = (
        f"every installed kind ({', '.join(sorted(reg.kinds()))})"
        if every_kind
        else ("the built-in kinds only")
    )
    print(
        f"\nPositions only (no orientations, no gripper), {n} tracks each, seed {seed}, "
        f"{among}\n"
        "\n| approach | kind | right kind % | taken for | bounds err. median / p95 / worst "
        "(samples) |\n|---|---|---|---|---|"
    )
    for mode in POSITIONS_MODES:
        for kind in KINDS:
            r, wrong = run_positions(kind, mode, n, seed, reg)
            other = ", ".join(f"{k} {v}" for k, v in sorted(wrong.items())) or "-"
            print(
                f"| {mode} | {kind} | {r['right']:.1f} | {other} | {r['median']:.0f} / "
                f"{r['p95']:.0f} / {r['worst']:.0f} |"
            )
    print(
        "\nNegatives: motions no kind explains, positions only\n"
        "\n| approach | motion | refused % | taken for |\n|---|---|---|---|"
    )
    for mode in POSITIONS_MODES:
        for motion in NEGATIVE_MOTIONS:
            pct, taken = run_negative(motion, mode, n, seed, reg)
            other = ", ".join(f"{k} {v}" for k, v in sorted(taken.items())) or "-"
            print(f"| {mode} | {motion} | {pct:.1f} | {other} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=100, help="cases per kind and mode")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--positions-only", action="store_true", help="only the positions-only section")
    ap.add_argument(
        "--every-kind",
        action="store_true",
        help="positions only, fitted among every installed kind (a third party's included)",
    )
    args = ap.parse_args()
    if args.positions_only or args.every_kind:
        positions_only(args.n, args.seed, args.every_kind)
        return
    print(f"{args.n} synthetic tracks per kind and mode, seed {args.seed}\n")
    print(
        "| mode | kind | right kind % | line dir. err. median (°) | hinge err. median (mm) "
        "| radius err. median (mm) | handling bounds ±1 sample % | CPU time median (ms) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for mode in MODES:
        for kind in KINDS:
            r = run(kind, mode, args.n, args.seed)
            print(
                f"| {mode} | {kind} | {r['right']:.0f} | {r['dir']:.2f} | {r['hinge']:.1f} "
                f"| {r['radius']:.1f} | {r['bound']:.0f} | {r['ms']:.1f} |"
            )

    positions_only(args.n, args.seed)

    # the speed figure of the issue: fitting 300 samples of a handling phase
    rng = np.random.default_rng(args.seed)
    print(
        "\n| track | samples | CPU time median (ms) | CPU p90 (ms) | wall median (ms) |"
        "\n|---|---|---|---|---|"
    )
    for kind, free in (("drawer", False), ("rotating_door", False), ("rotating_door", True)):
        st = synthetic_track(
            kind, rng, period=0.3 * (40 if not free else 60) / 300, free_motion=free
        )
        P = st.positions[:300]
        ts, cpu = [], []
        for _ in range(30):
            t0, c0 = time.perf_counter(), time.process_time()
            imfurn.fit_track(P)
            ts.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        label = f"{kind} {'teaching session' if free else 'handling only'}"
        print(
            f"| {label} | {len(P)} | {np.median(cpu) * 1000:.1f} | "
            f"{np.percentile(cpu, 90) * 1000:.1f} | {np.median(ts) * 1000:.1f} |"
        )


if __name__ == "__main__":
    main()
