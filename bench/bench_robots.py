"""`imfurn demo` for several robots, kinds and seeds: how often it succeeds, and whether a plan
that said "ok" ever had a link of the robot inside the furniture.

    python bench/bench_robots.py [--robot robots/tiago.json ...] [--seeds 1-10] [--out DIR]

Each run is ``imfurn demo --robot SPEC --seed S --kind K`` for the three built-in kinds (the
closed-loop opening).  Columns per robot and kind: runs, successes, plans that said ok, and
of those the ones whose execution check found a collision (approach and opening streams;
the store stream is counted apart, as the demo does).  Failures are listed one line each.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from collections import defaultdict
from pathlib import Path

from imfurn.report.demo import run_demo

#: the three built-in kinds
KINDS = ("drawer", "rotating_door", "sliding_door")


def _seeds(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", action="append", default=None, help="RobotSpec (repeatable)")
    ap.add_argument("--seeds", default="1-10", help="seed range, e.g. 1-10")
    ap.add_argument("--out", default=None, help="keep the reports here")
    ap.add_argument("--kind", action="append", default=None, help="kind (repeatable)")
    args = ap.parse_args()
    robots = args.robot or ["robots/tiago.json", "robots/pr2.json"]
    root = Path(args.out or tempfile.mkdtemp(prefix="bench_robots_"))
    rows: dict[tuple[str, str], list[int]] = defaultdict(lambda: [0, 0, 0, 0])
    failures: list[str] = []
    for spec in robots:
        name = Path(spec).stem
        for seed in _seeds(args.seeds):
            out = root / f"{name}_{seed}"
            for res in run_demo(args.kind or KINDS, robot=spec, seed=seed, out=out):
                row = rows[(name, res.kind)]
                row[0] += 1
                row[1] += res.ok
                plan_ok, hits = False, 0
                plan_file = out / res.kind / "plan.json"
                exe_file = out / res.kind / "execution.json"
                if plan_file.exists():
                    plan_ok = bool(json.loads(plan_file.read_text())["success"])
                if exe_file.exists():
                    hits = int(json.loads(exe_file.read_text()).get("collisions", 0))
                row[2] += plan_ok
                row[3] += plan_ok and hits > 0
                if not res.ok:
                    failures.append(f"{name} {res.kind} seed {seed}: {res.stage}: {res.reason}")
                print(
                    f"{name} {res.kind} seed {seed}: {'ok' if res.ok else res.reason}", flush=True
                )
    print("\n| robot | kind | runs | succeeded | plan ok | plan ok, links collide |")
    print("|---|---|---|---|---|---|")
    for (name, kind), (n, ok, pok, bad) in sorted(rows.items()):
        print(f"| {name} | {kind} | {n} | {ok} ({100 * ok / n:.0f} %) | {pok} | {bad} |")
    print("\nfailures:")
    for line in failures:
        print(f"- {line}")


if __name__ == "__main__":
    main()
