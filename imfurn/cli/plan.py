"""Planning command: ``imfurn plan MODEL --furniture-pose X,Y,YAW --out PLAN.json``."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from imfurn.cli._common import EXIT_NO_KIND, EXIT_OK, floats, int_in, read_model
from imfurn.errors import InputError

#: ``imfurn.planning.planner.MAX_STEPS``, repeated so that building the parser does not import
#: the planner (pinocchio); a test checks that the two agree
MAX_STEPS = 10_000


def _pose3(text: str) -> tuple[float, float, float]:
    x, y, yaw = floats(text, 3, "X,Y,YAW")
    return x, y, yaw


def _opening(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return v


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``plan``."""
    p = sub.add_parser(
        "plan",
        help="plan the whole-body motion that opens a furniture from its IM-model",
        description="Places the IM-model's furniture frame (origin at the grasp, x out of the "
        "board) at X,Y (m) turned by YAW (rad) in the world, plans approach, opening (eq. 1 "
        "of the paper) and store, and writes the plan as JSON and a top-view picture. "
        "Exit code 1 when no plan is found (the reason is printed).",
    )
    p.add_argument("model", help="IM-model JSON (`imfurn model` writes one)")
    p.add_argument(
        "--furniture-pose",
        type=_pose3,
        required=True,
        metavar="X,Y,YAW",
        help="furniture frame in the world: metres, metres, radians",
    )
    p.add_argument("--robot", default=None, help="RobotSpec file (default: the bundled robot)")
    p.add_argument("--map", default=None, help="2D map JSON (imfurn-map2d; default: empty)")
    p.add_argument(
        "--start",
        type=_pose3,
        default=None,
        metavar="X,Y,PHI",
        help="robot start pose (default: 1.5 m in front of the furniture, facing it; at most "
        "100 m from it)",
    )
    p.add_argument(
        "--opening",
        type=_opening,
        default=None,
        help="target opening in m or rad (default: the taught range; at most pi rad for a "
        "door, 3 m for a drawer or a sliding door)",
    )
    p.add_argument(
        "--c-mode",
        choices=("fast", "exact"),
        default="fast",
        help="error-recovery manipulability: linearised (fast) or IK (exact)",
    )
    p.add_argument(
        "--steps",
        type=int_in(1, MAX_STEPS),
        default=50,
        help=f"opening steps (default 50, at most {MAX_STEPS})",
    )
    p.add_argument("--out", required=True, help="plan JSON file to write")
    p.add_argument(
        "--figure",
        default=None,
        help="picture file, its format from the extension (.png, .pdf, .svg, ...; default: "
        "the plan file with .png; 'none' for no picture)",
    )
    p.set_defaults(handler=_plan)


def _plan(args: argparse.Namespace) -> int:
    import numpy as np

    from imfurn._files import check_output_path
    from imfurn.planning import Planner, PlannerConfig, furniture_pose
    from imfurn.planning.maps import Map2D
    from imfurn.planning.planner import check_start, check_target_opening
    from imfurn.report.plan import check_figure_path, plan_figure
    from imfurn.robot import MobileManipulator, RobotSpec, bundled_robot_spec

    # every output is checked before the work: a plan is not computed to be thrown away
    out = check_output_path(args.out, "plan")
    fig: Path | None = None
    if args.figure != "none":
        fig = check_figure_path(Path(args.figure) if args.figure else out.with_suffix(".png"))
        if fig.resolve() == out.resolve():
            raise InputError("the picture would overwrite the plan file", field="--figure")
    model = read_model(args.model)
    check_target_opening(model, args.opening, field="--opening")
    spec = RobotSpec.load(args.robot) if args.robot else bundled_robot_spec()
    robot = MobileManipulator(spec)
    world_map = Map2D.load(args.map) if args.map else Map2D()
    T_wf = furniture_pose(model, args.furniture_pose, field="--furniture-pose")
    if args.start is not None:
        check_start(T_wf, args.start[:2], field="--start")
        q0 = robot.configuration(*args.start)
    else:
        n = T_wf[:2, 0] / max(float(np.linalg.norm(T_wf[:2, 0])), 1e-12)
        p = T_wf[:2, 3] + 1.5 * n
        q0 = robot.configuration(float(p[0]), float(p[1]), math.atan2(-n[1], -n[0]))
    cfg = PlannerConfig(c_mode=args.c_mode, n_steps=args.steps)
    plan = Planner(robot, world_map, cfg).plan(model, T_wf, q0, args.opening)
    plan.save(out)
    fig_note = ""
    if fig is not None:
        fig = plan_figure(
            plan, model, fig, world_map=world_map, footprint_radius=robot.footprint_radius
        )
        fig_note = f" and {fig}"
    print(plan.summary())
    t = plan.timings
    print(json.dumps({k: round(v, 4) for k, v in t.items()}))
    print(f"wrote {out}{fig_note}")
    return EXIT_OK if plan.success else EXIT_NO_KIND


__all__ = ["add_commands"]
