"""How low can the mean error-recovery manipulability C of an opening go at all?

For every kind the planner handles here the hand's pose in the world only ever turns about the
vertical while the furniture opens (drawers and sliding doors translate, doors turn about a
vertical hinge), and its height stays that of the handle.  The arm posture ``theta`` decides
``C`` (:mod:`imfurn.planning.manipulability`); the base's planar pose decides nothing else.
So every posture of every plan -- whatever the planner, the base path or the collisions -- lies
in the set of postures whose hand is at the handle's height with the grasp's tilt, and

    mean C over any plan  >=  min C over that set.

This script finds that minimum (SLSQP from many starts: the rest pose, the planner's and the
front pose's initial postures, random postures within the limits) on the scenes of
``bench_plan.py`` and sets it beside the mean C of the planner and of the plain pseudo-inverse
from the pose in front.  Collisions and the base's clearance are ignored, which can only lower
the minimum: it is a lower bound.  "-20 % attainable" counts the scenes where the bound is at
least 20 % below the baseline's mean C (the plain pseudo-inverse from the pose in front, or from
the planner's own start).

    python bench/bench_c_bound.py [--n 20] [--robot bundled|tiago] [--seed 0] [--starts 24]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import warnings

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from scipy.optimize import minimize  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_plan import KINDS, load_robot  # noqa: E402

from imfurn.planning import Planner, PlannerConfig  # noqa: E402
from imfurn.planning.manipulability import Manipulability  # noqa: E402
from imfurn.robot import MobileManipulator  # noqa: E402
from imfurn.sim.execute import random_scene  # noqa: E402

FEASIBLE = 1e-5  # m / rad residual of the height and tilt constraints


def lower_bound(
    robot: MobileManipulator,
    manip: Manipulability,
    T_grasp: np.ndarray,
    starts: list[np.ndarray],
) -> tuple[float, np.ndarray | None]:
    """min C over arm postures with the hand at ``T_grasp``'s height and tilt (world)."""
    up_g = T_grasp[:3, :3].T @ np.array([0.0, 0.0, 1.0])  # world vertical in the grasp frame
    # two directions orthogonal to it: the hand's vertical must have no component along them
    E = np.linalg.svd(up_g[None])[2][1:]
    h = float(T_grasp[2, 3])

    def cons(th: np.ndarray) -> np.ndarray:
        T = robot.hand_pose_base(th)
        up = T[:3, :3].T @ np.array([0.0, 0.0, 1.0])
        return np.concatenate(([T[2, 3] - h], E @ up))

    def cost(th: np.ndarray) -> float:
        return float(manip.fast_costs(th[None])[0])

    bounds = list(zip(robot.lower, robot.upper, strict=True))
    best, arg = np.inf, None
    for th0 in starts:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = minimize(
                cost,
                np.clip(th0, robot.lower, robot.upper),
                method="SLSQP",
                bounds=bounds,
                constraints=[{"type": "eq", "fun": cons}],
                options={"maxiter": 200, "ftol": 1e-7},
            )
        th = res.x
        T = robot.hand_pose_base(th)
        upright = float((T[:3, :3].T @ np.array([0.0, 0.0, 1.0])) @ up_g) > 0.0
        if np.max(np.abs(cons(th))) < FEASIBLE and upright:
            c = cost(th)
            if c < best:
                best, arg = c, th
    return best, arg


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--robot", default="bundled")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--starts", type=int, default=24)
    args = ap.parse_args()
    robot = load_robot(args.robot)
    manip = Manipulability(robot)
    configs = {
        "planner": PlannerConfig(approach=False, store=False),
        "pinv": PlannerConfig(null_space=False, approach=False, store=False),
        "pinv_front": PlannerConfig(null_space=False, initial="front", approach=False, store=False),
    }
    rows = []
    for ki, kind in enumerate(KINDS):
        planner_c, pinv_c, front_c, bound_c, init_c = [], [], [], [], []
        attainable, attainable_pinv, below = 0, 0, 0
        for i in range(args.n):
            sc = random_scene(kind, np.random.default_rng([args.seed, ki, i]), robot)
            plans = {}
            for name, cfg in configs.items():  # pinv starts where the planner starts
                q_init = plans["planner"].q_init if name == "pinv" else None
                plans[name] = Planner(robot, sc.world_map, cfg).plan(
                    sc.model, sc.T_world_furniture, sc.q0, q_init=q_init
                )
            if not all(p.manipulability for p in plans.values()):
                continue
            task = Planner(robot, sc.world_map).task(sc.model, sc.T_world_furniture)
            T_grasp = task.hand_targets([0.0])[0]
            rng = np.random.default_rng([args.seed, ki, i, 1])
            starts = [robot.neutral_arm()]
            starts += [np.asarray(p.q_init)[3:] for p in plans.values() if p.q_init is not None]
            starts += [
                rng.uniform(robot.lower, robot.upper) for _ in range(args.starts - len(starts))
            ]
            b, _ = lower_bound(robot, manip, T_grasp, starts)
            mp = plans["planner"].mean_manipulability
            mf = plans["pinv_front"].mean_manipulability
            mi = plans["pinv"].mean_manipulability
            planner_c.append(mp)
            pinv_c.append(mi)
            front_c.append(mf)
            bound_c.append(b)
            init_c.append(plans["planner"].manipulability[0])
            attainable += b <= 0.8 * mf
            attainable_pinv += b <= 0.8 * mi
            below += min(plans["planner"].manipulability) < b - 1e-6  # would break the bound
            print(f"  {kind} {i + 1}/{args.n}", file=sys.stderr, end="\r")
        print(file=sys.stderr)
        m = len(bound_c)
        ratio = [b / f for b, f in zip(bound_c, front_c, strict=True)]
        rows.append(
            (
                kind,
                m,
                statistics.fmean(planner_c),
                statistics.fmean(pinv_c),
                statistics.fmean(front_c),
                statistics.fmean(bound_c),
                statistics.fmean(init_c),
                statistics.fmean(ratio) - 1.0,
                min(ratio) - 1.0,
                attainable,
                attainable_pinv,
                below,
            )
        )
    print(
        f"robot {robot.name}, scenes {args.n} per kind (seed {args.seed}), "
        f"{args.starts} starts per bound\n"
    )
    print(
        "| kind | scenes | mean C planner | mean C pinv (same start) | mean C pinv_front "
        "| lower bound on mean C | planner's initial C "
        "| bound vs pinv_front (mean / best scene) "
        "| scenes where -20 % is attainable vs pinv_front / vs pinv | plans below the bound |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for kind, m, mp, mi, mf, b, c0, r, rmin, att, att_i, bel in rows:
        print(
            f"| {kind} | {m} | {mp:.3f} | {mi:.3f} | {mf:.3f} | {b:.3f} | {c0:.3f} | "
            f"{r * 100:+.0f} % / {rmin * 100:+.0f} % | {att}/{m} / {att_i}/{m} | {bel} |"
        )


if __name__ == "__main__":
    main()
