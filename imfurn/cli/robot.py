"""``imfurn robot check SPEC``: a robot spec checked against its URDF, its chain and frames
printed, the usual mistakes named (:mod:`imfurn.robot.check`), and with ``--out`` a picture of
the robot at home (:mod:`imfurn.report.robot`).

Exit codes: 0 nothing found, 1 warnings, 2 a spec the URDF contradicts or that cannot be read.
"""

from __future__ import annotations

import argparse

from imfurn.cli._common import EXIT_OK, aligned

#: exit code when the check found mistakes (warnings)
EXIT_WARNINGS = 1


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``robot check``."""
    p = sub.add_parser(
        "robot",
        help="check a robot spec against its URDF",
        description="Commands about a robot's description (docs/robots.md).",
    )
    rsub = p.add_subparsers(dest="robot_command", required=True, metavar="COMMAND")
    c = rsub.add_parser(
        "check",
        help="validate a RobotSpec, print its chain and frames, flag the usual mistakes",
        description="Loads the spec and its URDF (unknown names, unsupported joints and values "
        "outside the limits are errors, exit code 2), prints the arm's chain, the hand, camera "
        "and laser frames at home and the locked joints, and flags the usual mistakes: a hand "
        "frame whose z does not point away from the wrist or whose x is not the fingers' "
        "closing direction, a camera that does not see a board at grasp height from home, a "
        "home posture in self-collision or stretched out, no home (exit code 1).",
    )
    c.add_argument("spec", help="RobotSpec file (.json or .toml)")
    c.add_argument("--out", default=None, help="draw the robot at home to this picture (PNG)")
    c.set_defaults(handler=_check)


def _check(args: argparse.Namespace) -> int:
    from imfurn.robot import MobileManipulator, RobotSpec
    from imfurn.robot.check import check_robot

    if args.out is not None:
        from imfurn.report.plan import check_figure_path

        check_figure_path(args.out, field="--out")  # before any work
    robot = MobileManipulator(RobotSpec.load(args.spec))
    found = check_robot(robot)
    print(f"{robot.name}: base {robot.base}, {robot.n_arm} arm joints, URDF {robot.spec.urdf}")
    print("\narm chain (theta order):")
    rows = [("  joint", "type", "limits", "home")]
    rows += [(f"  {n}", t, lim, h) for n, t, lim, h in found.chain]
    print("\n".join(aligned([(a, b, d, c) for a, b, c, d in rows])))
    print("\nframes at home (in the base frame):")
    print("\n".join(aligned([(f"  {role}", name, pose) for role, name, pose in found.frames])))
    if found.locked:
        print("\nlocked joints:")
        print("\n".join(aligned([(f"  {n}", v) for n, v in found.locked])))
    if args.out is not None:
        from imfurn.report.robot import robot_figure

        print(f"\nwrote {robot_figure(robot, args.out)}")
    print()
    for f in found.findings:
        print(f"warning [{f.code}]: {f.message}")
    if found.findings:
        print(f"{len(found.findings)} warning(s)")
        return EXIT_WARNINGS
    print("ok: no mistakes found")
    return EXIT_OK
