"""Benchmark of the error-recovery manipulability C (paper eq. 3): fast vs exact mode.

Do the two modes rank poses alike?  Two sets of arm postures per robot (seeded):

* random  -- arm postures drawn uniformly inside the joint limits (0.15 rad margin);
* initial -- the initial handling poses the planner considers for random furniture scenes
  (every candidate base pose that reaches the grasp), the set the planner actually ranks.

For each set: Spearman's rank correlation between fast and exact C, how often both modes pick
the same best pose of a scene (initial set) or agree on the order of random pairs, and the cost
of one evaluation of C in each mode.

    python bench/bench_manipulability.py [--robot bundled|tiago] [--n 60] [--scenes 10]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.stats import spearmanr

from imfurn.planning import Planner
from imfurn.planning.manipulability import ErrorModel, Manipulability
from imfurn.robot import MobileManipulator
from imfurn.sim.execute import random_scene

KINDS = ("drawer", "sliding_door", "rotating_door")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot", default="bundled", choices=("bundled", "tiago"))
    ap.add_argument("--n", type=int, default=60, help="random postures")
    ap.add_argument("--scenes", type=int, default=10, help="scenes per kind (initial set)")
    ap.add_argument("--samples", type=int, default=24, help="exact-mode error samples")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    from bench_plan import load_robot  # same folder

    robot = load_robot(args.robot)
    err = ErrorModel(n_samples=args.samples)
    fast = Manipulability(robot, err, mode="fast")
    exact = Manipulability(robot, err, mode="exact")
    rng = np.random.default_rng(args.seed)

    print(f"## C fast vs exact, robot {robot.name}, {args.samples} exact error samples\n")
    print(
        "| set | poses | Spearman rho | same best pose / pair order | fast C per pose (ms) "
        "| exact C per pose (ms) | median exact/fast |"
    )
    print("|---|---|---|---|---|---|---|")
    print(random_postures_row(robot, fast, exact, rng, args.n))
    print(initial_poses_row(robot, fast, exact, args.seed, args.scenes))


def _timed_costs(m: Manipulability, th: np.ndarray) -> tuple[np.ndarray, float]:
    """``C`` of the postures ``th`` and the time (s) per posture."""
    t = time.perf_counter()
    c = m.costs(th)
    return c, (time.perf_counter() - t) / len(th)


def random_postures_row(
    robot: MobileManipulator,
    fast: Manipulability,
    exact: Manipulability,
    rng: np.random.Generator,
    n: int,
) -> str:
    """The table row of ``n`` random arm postures inside the joint limits (0.15 rad margin)."""
    th = rng.uniform(robot.lower + 0.15, robot.upper - 0.15, (n, robot.n_arm))
    cf, tf = _timed_costs(fast, th)
    ce, te = _timed_costs(exact, th)
    i, j = rng.integers(0, len(th), (2, 500))
    keep = i != j
    agree = np.mean(np.sign(cf[i] - cf[j])[keep] == np.sign(ce[i] - ce[j])[keep])
    rho = spearmanr(cf, ce).statistic
    return (
        f"| random postures | {len(th)} | {rho:.3f} | {100 * agree:.0f}% of 500 pairs | "
        f"{tf * 1e3:.2f} | {te * 1e3:.1f} | {np.median(ce / cf):.2f} |"
    )


def initial_poses_row(
    robot: MobileManipulator,
    fast: Manipulability,
    exact: Manipulability,
    seed: int,
    scenes: int,
) -> str:
    """The table row of the initial handling poses the planner considers in ``scenes``
    random scenes of each kind."""
    rhos, same, n_poses, tfs, tes = [], 0, 0, [], []
    n_sc = 0
    for ki, kind in enumerate(KINDS):
        for s in range(scenes):
            sc = random_scene(kind, np.random.default_rng([seed, 100 + ki, s]), robot)
            pl = Planner(robot, sc.world_map)
            task = pl.task(sc.model, sc.T_world_furniture)
            T_world_hand0 = task.hand_targets([0.0])[0]
            cands = pl.initial_candidates(
                task, sc.q0, T_world_hand0, pl._obstacles(task), task.board_quads([0.0])[0]
            )
            if len(cands) < 3:
                continue
            th = np.array([c.q[3:] for c in cands])
            a, tf = _timed_costs(fast, th)
            b, te = _timed_costs(exact, th)
            tfs.append(tf)
            tes.append(te)
            rhos.append(spearmanr(a, b).statistic)
            same += int(np.argmin(a) == np.argmin(b) or b[np.argmin(a)] <= 1.05 * b.min())
            n_poses += len(th)
            n_sc += 1
    return (
        f"| initial handling poses, {n_sc} scenes | {n_poses} | {np.median(rhos):.3f} "
        f"(median per scene) | {100 * same / max(n_sc, 1):.0f}% of scenes (within 5 % of "
        f"exact best) | {np.mean(tfs) * 1e3:.2f} | {np.mean(tes) * 1e3:.1f} | - |"
    )


if __name__ == "__main__":
    main()
