"""The whole story per session: teach, model, plan, then open -- closed loop, open loop under
impedance, and position-controlled as before -- on the same sessions.

Usage: python bench/bench_opening.py [--n 100] [--robot SPEC] [--kinds drawer,...] [--seed 0]

Per kind and mode: success rate; the largest force through the grip per session (median,
p95, worst); the model's hinge / axis error and the online estimate's final one; the grasp
error; the controller's time per control step; then every failed session with its reason.
Seeded: session ``i`` of a kind uses ``demo_seed(seed + i, kind)``, as ``imfurn demo`` does.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections import Counter
from dataclasses import replace

import numpy as np

from imfurn.errors import NoKindFits
from imfurn.model.build import build_model
from imfurn.planning import Planner
from imfurn.plugin.registry import default_registry
from imfurn.report.demo import demo_seed, start_pose
from imfurn.robot import MobileManipulator
from imfurn.sim import simulate_session
from imfurn.sim.closed_loop import run_opening
from imfurn.sim.execute import RobotCollisionModel, scene_from_session

MODES = ("closed", "impedance", "position")


def _q(v: list[float], p: float) -> float:
    v = [x for x in v if x is not None and math.isfinite(x)]
    return float(np.percentile(v, p)) if v else math.nan


def _stats(v: list[float], fmt: str = "{:.1f}") -> str:
    return " / ".join(fmt.format(_q(v, p)) for p in (50, 95, 100))


def _session(kind: str, seed: int, robot: MobileManipulator, col) -> dict:
    """One session through every mode; a row per mode (or why it never reached execution)."""
    sd = demo_seed(seed, kind)
    try:
        session, truth = simulate_session(kind, seed=sd, robot=robot)
    except Exception as exc:  # noqa: BLE001 - a scene the simulated person cannot teach
        return {"seed": seed, "before": f"teaching failed: {exc}"}
    try:
        model = build_model(session)
    except NoKindFits as exc:  # a failure of the modelling, counted as every mode's failure
        return {"seed": seed, "before": f"modelling failed: {exc}"}
    if model.kind != kind:
        return {"seed": seed, "before": f"modelled as a {model.kind}"}
    taught = scene_from_session(truth, model, robot)
    rng = np.random.default_rng([sd, 7])
    scene = replace(taught, q0=start_pose(robot, taught.q0, taught.world_map, rng))
    plan = Planner(robot, scene.world_map).plan(model, scene.T_world_furniture, scene.q0)
    if not plan.poses:
        return {"seed": seed, "before": f"planning failed at {plan.stage}: {plan.reason}"}
    out: dict = {"seed": seed, "before": None}
    for mode in MODES:
        rep = run_opening(
            plan,
            model,
            scene.furniture,
            robot,
            scene.world_map,
            mode=mode,
            seed=sd,
            collision_model=col,
        ).report
        out[mode] = rep
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--robot", default=None, help="robot spec (default: the bundled robot)")
    ap.add_argument("--kinds", default=",".join(sorted(default_registry().kinds())))
    args = ap.parse_args()
    robot = MobileManipulator.from_file(args.robot) if args.robot else MobileManipulator.bundled()
    col = RobotCollisionModel(robot)
    print(f"robot {robot.name}, {args.n} sessions per kind, seeds {args.seed}..")
    print()
    print(
        "| kind | mode | success | max force N (med / p95 / worst) | hinge or axis error: "
        "model → estimate (med / p95 / worst) | grasp error mm (med / p95 / worst) | "
        "step ms (med / p95) |"
    )
    # grasp error: the plan's grasp from the true handle, then (closed loop) after re-sensing
    print("|---|---|---|---|---|---|---|")
    failures: list[str] = []
    refusals: list[str] = []
    t0 = time.perf_counter()
    for kind in args.kinds.split(","):
        rows = [_session(kind, args.seed + i, robot, col) for i in range(args.n)]
        before = [r for r in rows if r["before"]]
        failures += [f"{kind} seed {r['seed']}: {r['before']}" for r in before]
        ran = [r for r in rows if not r["before"]]
        for mode in MODES:
            reps = [r[mode] for r in ran]
            ok = sum(r.success for r in reps)
            unit = reps[0].error_unit if reps else ""
            model_e = _stats([r.model_error for r in reps], "{:.2f}")
            est = (
                " → " + _stats([r.estimate_error for r in reps], "{:.2f}")
                if mode == "closed"
                else ""
            )
            step = (
                _stats([r.step_time_ms for r in reps], "{:.2f}").rsplit(" / ", 1)[0]
                if mode == "closed"
                else "-"
            )
            forces = _stats([r.max_force for r in reps]) if mode != "position" else "-"
            planned = _stats([1e3 * r.grasp_offset_planned for r in reps])
            grasped = _stats([1e3 * r.grasp_offset for r in reps])
            grasp = f"{planned} → {grasped}" if mode == "closed" else planned
            print(
                f"| {kind} | {mode} | {ok}/{len(rows)} ({100 * ok / max(len(rows), 1):.0f} %) "
                f"| {forces} | {model_e}{est} {unit} | "
                f"{grasp} | {step} |"
            )
            for r, rep in zip(ran, reps, strict=True):
                if mode == "closed" and not rep.resensed:
                    refusals.append(f"{kind} seed {r['seed']}: {rep.resense_reason}")
                if not rep.success:
                    failures.append(
                        f"{kind} {mode} seed {r['seed']}: stop {rep.stop}: "
                        + "; ".join(rep.reasons)[:220]
                    )
    print()
    print(f"{time.perf_counter() - t0:.0f} s")
    print()
    print("failures, one by one:")
    stops = Counter(f.split(": stop ")[1].split(":")[0] for f in failures if ": stop " in f)
    for f in failures:
        print(" -", f)
    print("stops of the failed runs:", dict(stops))
    print()
    print(f"re-sensing kept the plan's grasp in {len(refusals)} sessions:")
    for f in refusals:
        print(" -", f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
