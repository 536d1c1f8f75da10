"""Benchmark of the whole-body planner (paper section IV) in the simulated world.

Random scenes per kind (seeded; :func:`imfurn.sim.execute.random_scene`): board size and
handle, furniture pose, a wall behind it and a side wall or a box near it, the taught opening
(drawers and sliding doors 60-100 % of their travel, doors 90-110 degrees), the robot's start
pose 1.3-2.5 m in front facing anywhere.  The IM-model is the kind's true articulation with the
instructed trajectory recorded with 3 mm noise (what a perfect modelling gives), so the table
measures the planner, not the modelling.  Every plan is played in the simulated world
(:func:`imfurn.sim.execute.execute`: true furniture motion, coal link-furniture distances).

    python bench/bench_plan.py [--n 20] [--robot bundled|tiago] [--seed 0] [--sessions 0]
                               [--timing-reps 5] [--exact-reps 1]

Methods compared on the same scenes (opening stage only, no approach / store):
  planner   eq. (1): J+ dx + lambda (I - J+ J)(m + K r + g), initial pose chosen by C and
            its predicted carried motion, g the pull towards the carried base pose
  pinv      plain damped pseudo-inverse J+ dx from the same initial pose (no null-space terms)
  pinv_front  the same from a base pose straight in front of the grasp (no C anywhere)
  taught    the instructed hand trajectory followed by J+ dx from the pose straight in front

``--sessions M`` also runs M full-pipeline sessions per kind (imfurn.sim.simulate_session ->
build_model -> plan -> execute), where the model's own errors show.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

# one core: the planner's matrices are small, BLAS threads would only add overhead and make
# the process CPU time count more than one core
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from imfurn.errors import ImfurnError  # noqa: E402
from imfurn.planning import Planner, PlannerConfig  # noqa: E402
from imfurn.robot import MobileManipulator  # noqa: E402
from imfurn.sim.execute import (  # noqa: E402
    RobotCollisionModel,
    execute,
    opening_required,
    random_scene,
    scene_from_session,
)

KINDS = ("drawer", "sliding_door", "rotating_door")


def load_robot(name: str) -> MobileManipulator:
    """``bundled`` or the name of a spec under ``robots/``."""
    if name == "bundled":
        return MobileManipulator.bundled()
    return MobileManipulator.from_file(
        Path(__file__).resolve().parent.parent / "robots" / f"{name}.json"
    )


@dataclass
class Stats:
    n: int = 0
    ok: int = 0
    plan_ok: int = 0
    fails: list[str] = field(default_factory=list)
    hand_err: list[float] = field(default_factory=list)
    dev: list[float] = field(default_factory=list)
    clear: list[float] = field(default_factory=list)
    link: list[float] = field(default_factory=list)
    limits: int = 0
    opening_ok: int = 0
    open_frac: list[float] = field(default_factory=list)
    meanC: list[float] = field(default_factory=list)
    collide: int = 0
    n_exec: int = 0
    store_ok: int = 0
    store_col: int = 0
    t_plan: list[float] = field(default_factory=list)
    t_open: list[float] = field(default_factory=list)


def _record(st: Stats, plan, rep, joint_type: str, t: float) -> None:  # type: ignore[no-untyped-def]
    st.n += 1
    st.t_plan.append(t)
    st.plan_ok += plan.success
    if "opening" in plan.timings:
        st.t_open.append(plan.timings["opening"])
    if plan.hand_error:
        st.hand_err.append(plan.max_hand_error)
        st.meanC.append(plan.mean_manipulability)
    if rep is None:
        st.fails.append(f"plan: {plan.stage}: {plan.reason}")
        return
    st.n_exec += 1
    if plan.success:  # a plan the planner rejects is a failure, its numbers are not
        st.dev.append(rep.max_handle_deviation)
        st.clear.append(rep.min_base_clearance)
        st.link.append(rep.min_link_distance)
    st.limits += rep.limits_held
    st.opening_ok += rep.opening_ok
    need = opening_required(joint_type, plan.target_opening)
    st.open_frac.append(rep.reached_opening / max(plan.target_opening, 1e-9))
    del need
    collided = rep.collisions > 0 or rep.min_base_clearance < 0.03 - 1e-9
    st.collide += collided
    st.store_ok += plan.success and bool(plan.store)
    st.store_col += rep.store_collisions > 0
    good = plan.success and rep.success and rep.min_base_clearance >= 0.03 - 1e-9
    st.ok += good
    if not good:
        why = (
            plan.reason
            if not plan.success
            else "; ".join(rep.reasons) or (f"clearance {rep.min_base_clearance * 100:.1f} cm")
        )
        st.fails.append(why)


def run_scenes(
    robot: MobileManipulator,
    n: int,
    seed: int,
    col: RobotCollisionModel,
    seed_log: list | None = None,
) -> dict:
    out: dict[str, dict[str, Stats]] = {}
    configs = {
        "planner": PlannerConfig(),
        "pinv": PlannerConfig(null_space=False, approach=False, store=False),
        "pinv_front": PlannerConfig(null_space=False, initial="front", approach=False, store=False),
        "taught": PlannerConfig(
            null_space=False, follow="taught", initial="front", approach=False, store=False
        ),
    }
    for ki, kind in enumerate(KINDS):
        out[kind] = {k: Stats() for k in configs}
        for i in range(n):
            rng = np.random.default_rng([seed, ki, i])
            sc = random_scene(kind, rng, robot)
            jt = sc.model.articulation.joint_type
            q_init = None
            for name, cfg in configs.items():
                pl = Planner(robot, sc.world_map, cfg)
                t = time.perf_counter()
                try:
                    plan = pl.plan(
                        sc.model,
                        sc.T_world_furniture,
                        sc.q0,
                        q_init=q_init if name == "pinv" else None,
                    )
                except ImfurnError as exc:  # pragma: no cover - reported, not expected
                    out[kind][name].fails.append(f"error: {exc}")
                    out[kind][name].n += 1
                    continue
                t = time.perf_counter() - t
                if name == "planner" and plan.q_init is not None:
                    q_init = plan.q_init
                rep = None
                if plan.poses:
                    rep = execute(
                        plan,
                        sc.furniture,
                        robot,
                        sc.world_map,
                        collision_model=col,
                        include_store=name == "planner",
                    )
                before = len(out[kind][name].fails)
                _record(out[kind][name], plan, rep, jt, t)
                if seed_log is not None and len(out[kind][name].fails) > before:
                    seed_log.append((kind, i, name, out[kind][name].fails[-1]))
            s = out[kind]["planner"]
            print(f"  {kind} {i + 1}/{n}: planner ok {s.ok}/{s.n}", file=sys.stderr, end="\r")
        print(file=sys.stderr)
    return out


def run_sessions(robot: MobileManipulator, m: int, col: RobotCollisionModel) -> dict:
    from imfurn.model.build import build_model
    from imfurn.sim import simulate_session

    out: dict[str, Stats] = {}
    for kind in KINDS:
        st = out[kind] = Stats()
        for seed in range(m):
            try:
                session, truth = simulate_session(kind, seed=seed, robot=robot.spec)
            except Exception as exc:  # the simulated teacher could not teach this one
                st.fails.append(f"session {seed} not simulated: {type(exc).__name__}")
                continue
            model = build_model(session)
            sc = scene_from_session(truth, model, robot)
            t = time.perf_counter()
            plan = Planner(robot, sc.world_map).plan(model, sc.T_world_furniture, sc.q0)
            t = time.perf_counter() - t
            rep = (
                execute(plan, sc.furniture, robot, sc.world_map, collision_model=col)
                if plan.poses
                else None
            )
            _record(st, plan, rep, model.articulation.joint_type, t)
    return out


def timing(robot: MobileManipulator, reps: int, exact_reps: int, seed: int) -> list[tuple]:
    """Time of the eq. (1) loop over a 50-step opening (fast and exact C) and of the whole
    plan, per kind: the median process CPU time of repeated runs (one core; other jobs on the
    machine do not inflate it as they do the wall time).  The repetitions go round the kinds
    in turn, so a slow spell of the machine hits every kind alike instead of one kind's
    whole sample."""
    jobs: list[tuple[str, str, object]] = []  # (kind, what, callable)
    for ki, kind in enumerate(KINDS):
        sc = random_scene(kind, np.random.default_rng([seed, ki, 0]), robot)
        base = Planner(robot, sc.world_map, PlannerConfig(approach=False, store=False))
        plan0 = base.plan(sc.model, sc.T_world_furniture, sc.q0)
        for mode in ("fast", "exact"):
            if plan0.q_init is None:
                continue
            pl = Planner(
                robot,
                sc.world_map,
                PlannerConfig(c_mode=mode, approach=False, store=False, n_steps=50),
            )
            task = pl.task(sc.model, sc.T_world_furniture)
            op = np.linspace(0.0, sc.model.articulation.q_range[1], 51)
            args = (
                np.asarray(plan0.q_init),
                task.hand_targets(op),
                op,
                pl._obstacles(task),
                task.board_quads(op),
            )
            jobs.append((kind, mode, lambda pl=pl, args=args: pl.track(*args)))
        jobs.append(
            (
                kind,
                "plan",
                lambda sc=sc: Planner(robot, sc.world_map).plan(
                    sc.model, sc.T_world_furniture, sc.q0
                ),
            )
        )
    times: dict[tuple[str, str], list[float]] = {(k, w): [] for k, w, _ in jobs}
    n_rep = {"fast": reps, "exact": exact_reps, "plan": max(1, reps)}
    for rep in range(max(n_rep.values())):
        for kind, what, fn in jobs:
            if rep >= n_rep[what]:
                continue
            t = time.process_time()
            fn()  # type: ignore[operator]
            times[(kind, what)].append(time.process_time() - t)

    def med(kind: str, what: str) -> float:
        v = times.get((kind, what), [])
        return statistics.median(v) if v else math.nan

    return [(k, med(k, "fast"), med(k, "exact"), med(k, "plan")) for k in KINDS]


def _pct(a: int, n: int) -> str:
    return f"{100.0 * a / n:.0f}% ({a}/{n})" if n else "-"


def _mx(v: list[float], scale: float = 1.0, f: str = ".2f") -> str:
    return format(max(v) * scale, f) if v else "-"


def _mn(v: list[float], scale: float = 1.0, f: str = ".1f") -> str:
    return format(min(v) * scale, f) if v else "-"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=20, help="scenes per kind")
    ap.add_argument("--robot", default="bundled", choices=("bundled", "tiago"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sessions", type=int, default=0, help="full-pipeline sessions per kind")
    ap.add_argument("--timing-reps", type=int, default=5)
    ap.add_argument("--exact-reps", type=int, default=1)
    args = ap.parse_args()
    robot = load_robot(args.robot)
    col = RobotCollisionModel(robot)
    print(f"## robot {robot.name}: {args.n} random scenes per kind, seed {args.seed}\n")
    log: list = []
    res = run_scenes(robot, args.n, args.seed, col, log)
    print(
        "| kind | success (exec. check) | max hand error (plan) mm | max dev. from knob "
        "path (sim) mm | min base clearance cm | min link distance cm | limits held | "
        "opening reached | min opening / taught | store planned | store with a link "
        "collision |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for kind in KINDS:
        s = res[kind]["planner"]
        print(
            f"| {kind} | {_pct(s.ok, s.n)} | {_mx(s.hand_err, 1e3)} | {_mx(s.dev, 1e3)} | "
            f"{_mn(s.clear, 100)} | {_mn(s.link, 100)} | {_pct(s.limits, s.n_exec)} | "
            f"{_pct(s.opening_ok, s.n_exec)} | {_mn(s.open_frac, 1, '.3f')} | "
            f"{_pct(s.store_ok, s.n)} | {_pct(s.store_col, s.store_ok)} |"
        )
    print(
        "\n| kind | method | success | mean C (rad) | C vs planner | scenes with a collision "
        "or clearance < 3 cm | max hand error mm |"
    )
    print("|---|---|---|---|---|---|---|")
    for kind in KINDS:
        cp = statistics.mean(res[kind]["planner"].meanC) if res[kind]["planner"].meanC else 0
        for name in ("planner", "pinv", "pinv_front", "taught"):
            s = res[kind][name]
            c = statistics.mean(s.meanC) if s.meanC else math.nan
            rel = f"{100 * (c - cp) / cp:+.0f}%" if cp else "-"
            print(
                f"| {kind} | {name} | {_pct(s.ok, s.n)} | {c:.3f} | {rel} | "
                f"{_pct(s.collide, s.n_exec)} | {_mx(s.hand_err, 1e3)} |"
            )
    import re
    from collections import Counter

    for name in ("planner", "pinv", "pinv_front", "taught"):
        fails = Counter(
            (k, re.sub(r"[-+]?\d+(\.\d+)?", "#", f)[:110])
            for k in KINDS
            for f in res[k][name].fails
        )
        if fails:
            print(f"\n{name} failures (numbers replaced by #):")
            for (k, f), c in fails.most_common(12):
                print(f"- {k} x{c}: {f}")
    print("\nplanner failures by scene (rng = [seed, kind index, scene]):")
    for kind, i, name, why in log:
        if name == "planner":
            print(f"- {kind} scene {i}: {why[:160]}")
    print(
        "\n| kind | eq. (1) loop, 50 steps, fast C (ms) | exact C (ms) | whole plan "
        "incl. initial pose, approach, store (ms) |"
    )
    print("|---|---|---|---|")
    for kind, tf, te, tp in timing(robot, args.timing_reps, args.exact_reps, args.seed):
        print(f"| {kind} | {tf * 1e3:.1f} | {te * 1e3:.0f} | {tp * 1e3:.0f} |")
    if args.sessions:
        print(
            f"\n## full pipeline: {args.sessions} simulated sessions per kind "
            "(simulate_session -> build_model -> plan -> execute)\n"
        )
        ss = run_sessions(robot, args.sessions, col)
        print("| kind | success | max dev. from knob path mm | min clearance cm | failures |")
        print("|---|---|---|---|---|")
        for kind in KINDS:
            s = ss[kind]
            why = "; ".join(sorted(set(s.fails)))[:300] or "-"
            print(
                f"| {kind} | {_pct(s.ok, s.n)} | {_mx(s.dev, 1e3)} | {_mn(s.clear, 100)} | {why} |"
            )


if __name__ == "__main__":
    main()
