"""Benchmark: does P(x_h) from the model's own uncertainty change the chosen poses where it should?

For N simulated sessions per kind (bundled robot unless ``--robot``), the model is planned
from the same start twice: with the planner's fixed P(x_h) (``model_uncertainty=False``) and
with P(x_h) widened by the model's covariance (the default).  Printed per kind: how much the
model widened the hand's error (sensing sigma, mm), how far the chosen initial base pose
moved (mm, degrees), and C (eq. 3, lower is better) of each plan's initial posture, both
scored under the widened P(x_h) — the error the robot will really meet.  A model that is less
sure (a door's hinge; no second scan) should move the poses more, towards a smaller C.
Seeded: the same command prints the same table.

    python bench/bench_model_error.py [--n 20] [--seed 0] [--robot SPEC]
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace

import numpy as np

from imfurn.model.build import build_model
from imfurn.planning import Planner, PlannerConfig
from imfurn.planning.manipulability import Manipulability
from imfurn.planning.model_error import model_error
from imfurn.report.demo import demo_seed, start_pose
from imfurn.robot import MobileManipulator, RobotSpec
from imfurn.sim import simulate_session
from imfurn.sim.execute import scene_from_session

KINDS = ("drawer", "sliding_door", "rotating_door")


def _stats(v: list[float], fmt: str = "{:.1f}") -> str:
    v = [x for x in v if math.isfinite(x)]
    if not v:
        return "-"
    return " / ".join(fmt.format(float(np.percentile(v, p))) for p in (50, 95, 100))


def one(kind: str, seed: int, robot: MobileManipulator, second_scan: bool) -> dict | None:
    sd = demo_seed(seed, kind)
    try:
        session, truth = simulate_session(kind, seed=sd, robot=robot, second_scan=second_scan)
    except Exception:  # noqa: BLE001 - a scene the simulated person cannot teach
        return None
    model = build_model(session)
    if model.kind != kind:
        return None
    taught = scene_from_session(truth, model, robot)
    rng = np.random.default_rng([sd, 7])
    scene = replace(taught, q0=start_pose(robot, taught.q0, taught.world_map, rng))
    plans = {}
    for aware in (False, True):
        cfg = PlannerConfig(model_uncertainty=aware)
        plans[aware] = Planner(robot, scene.world_map, cfg).plan(
            model, scene.T_world_furniture, scene.q0
        )
    if not all(p.poses for p in plans.values()):
        return None
    base = PlannerConfig().error
    widened = model_error(base, model)
    manip = Manipulability(robot, widened)
    q = {k: np.asarray(p.poses[0], dtype=np.float64) for k, p in plans.items()}
    dphi = math.atan2(math.sin(q[True][2] - q[False][2]), math.cos(q[True][2] - q[False][2]))
    return {
        "sigma": 1000 * widened.sensing_xyz,
        "moved": 1000 * float(np.linalg.norm(q[True][:2] - q[False][:2])),
        "turned": abs(math.degrees(dphi)),
        "C_fixed": manip.cost(q[False][3:]),
        "C_aware": manip.cost(q[True][3:]),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--robot", default=None)
    args = ap.parse_args()
    robot = (
        MobileManipulator(RobotSpec.load(args.robot)) if args.robot else MobileManipulator.bundled()
    )
    print(
        f"robot {robot.name}, {args.n} sessions per kind, seed {args.seed}; median / p95 / worst\n"
    )
    head = (
        "| kind | second scan | planned | sigma mm (fixed 10.0) | base moved mm | "
        "turned ° | C fixed P(x_h) | C model P(x_h) | C lower |"
    )
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for kind in KINDS:
        for scan in (True, False):
            rows = [one(kind, args.seed * 1000 + i, robot, scan) for i in range(args.n)]
            rows = [r for r in rows if r is not None]
            lower = [r["C_aware"] <= r["C_fixed"] + 1e-9 for r in rows]
            print(
                f"| {kind} | {'yes' if scan else 'no'} | {len(rows)}/{args.n} | "
                f"{_stats([r['sigma'] for r in rows])} | "
                f"{_stats([r['moved'] for r in rows], '{:.0f}')} | "
                f"{_stats([r['turned'] for r in rows])} | "
                f"{_stats([r['C_fixed'] for r in rows], '{:.3f}')} | "
                f"{_stats([r['C_aware'] for r in rows], '{:.3f}')} | "
                f"{100 * np.mean(lower):.0f}% |"
            )


if __name__ == "__main__":
    main()
