"""``imfurn demo``: teach, model, plan, open and store for each kind, with a report."""

from __future__ import annotations

import argparse
import sys
import time

from imfurn.cli._common import EXIT_NO_KIND, EXIT_OK, seed


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``demo``."""
    p = sub.add_parser(
        "demo",
        help="the whole story for each kind: teach, model, plan, open, store (with a report)",
        description="Simulates a teaching session per kind, builds the IM-model, plans from a "
        "different start pose, executes in the simulated world, places an object inside, and "
        "writes DIR/index.html with the figures and the JSON artefacts.",
    )
    p.add_argument(
        "--kind",
        action="append",
        default=None,
        help="a kind to run (repeatable; default: every installed kind)",
    )
    p.add_argument("--robot", default=None, help="RobotSpec file (default: the bundled robot)")
    p.add_argument("--seed", type=seed, default=0, help="random seed (a non-negative integer)")
    p.add_argument("--out", default="imfurn-demo", help="report folder (default: imfurn-demo)")
    p.set_defaults(handler=_demo)


def _demo(args: argparse.Namespace) -> int:
    from imfurn.report.demo import run_demo, summary_table

    t0 = time.perf_counter()

    def progress(message: str) -> None:
        print(f"[{time.perf_counter() - t0:6.1f} s] {message}", file=sys.stderr, flush=True)

    results = run_demo(args.kind, robot=args.robot, seed=args.seed, out=args.out, progress=progress)
    print(summary_table(results))
    print(f"\nreport: {args.out}/index.html")
    return EXIT_OK if all(r.ok for r in results) else EXIT_NO_KIND
