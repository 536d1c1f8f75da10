"""Session commands: ``imfurn simulate`` (a simulated teaching bundle) and ``imfurn model``."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from imfurn._files import atomic_write_text, check_output_path
from imfurn.cli._common import EXIT_NO_KIND, EXIT_OK, seed
from imfurn.errors import NoKindFits
from imfurn.models import IMModel


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``simulate`` and ``model``."""
    p = sub.add_parser(
        "simulate",
        help="simulate a teaching session of a furniture kind and write its bundle",
        description="Writes DIR/session.json, before.png, after.png, scan.npy and "
        "DIR/teaching.png (top view with the phases, and the two camera images).",
    )
    p.add_argument("kind", help="furniture kind (see `imfurn plugins`)")
    p.add_argument(
        "--seed", type=seed, default=0, help="random seed >= 0 (same seed, same session)"
    )
    p.add_argument("--robot", default=None, help="RobotSpec file (default: the bundled robot)")
    p.add_argument("--out", default=None, help="bundle folder (default: session-KIND-SEED)")
    p.add_argument("--force", action="store_true", help="replace an existing bundle")
    p.add_argument(
        "--base-scans",
        action="store_true",
        help="record the base laser's level scans during teaching (the model's odometry fix)",
    )
    p.set_defaults(handler=_simulate)

    p = sub.add_parser(
        "model",
        help="build the IM-model of the furniture taught in a session bundle",
        description="Reads a session bundle (docs/formats.md) and writes the IM-model as JSON.",
    )
    p.add_argument("bundle", help="session bundle folder")
    p.add_argument("--kind", default=None, help="fit this kind only (default: select)")
    p.add_argument("--out", default=None, help="model file (default: BUNDLE/model.json)")
    p.add_argument("--json", action="store_true", help="print the model as JSON")
    p.set_defaults(handler=_model)

    p = sub.add_parser(
        "import-bag",
        help="assemble a session bundle from a ROS 1 / ROS 2 bag (extra: imfurn[ros])",
        description="Joint states and odometry resampled every --period s; the first and last "
        "image are the before and after captures; the first point cloud is the scan.",
    )
    p.add_argument("bag", help="a ROS 1 .bag file or a ROS 2 bag folder")
    p.add_argument("--out", required=True, help="bundle folder to write")
    p.add_argument("--robot", default=None, help="RobotSpec file (default: the bundled robot)")
    p.add_argument("--period", type=float, default=0.3, help="sampling period, s (0.001 to 60)")
    p.add_argument("--kind", default=None, help="furniture kind, when known")
    for field, default in BAG_TOPICS.items():
        p.add_argument(f"--{field.replace('_', '-')}", default=default, help=f"default: {default}")
    p.set_defaults(handler=_import_bag)


#: topic options of import-bag and their defaults (imfurn.io.rosbag.BagTopics)
BAG_TOPICS = {
    "joint_states": "/joint_states",
    "odometry": "/odom",
    "image": "/camera/image_raw",
    "camera_info": "/camera/camera_info",
    "points": "/scan_cloud",
    "gripper_joint": None,
}


def _import_bag(args: argparse.Namespace) -> int:
    from imfurn.io.rosbag import BagTopics, session_from_bag
    from imfurn.io.session import check_bundle_target

    out = check_bundle_target(args.out, hint="choose another --out")
    topics = BagTopics(**{k: getattr(args, k) for k in BAG_TOPICS})
    session = session_from_bag(
        args.bag, robot=args.robot, topics=topics, period=args.period, kind=args.kind
    )
    session.save(out)
    print(f"wrote {out}/ ({session.n_samples} samples)")
    return EXIT_OK


def _simulate(args: argparse.Namespace) -> int:
    from imfurn.io.session import check_bundle_target
    from imfurn.plugin.registry import default_registry
    from imfurn.report.teaching import teaching_figure
    from imfurn.sim import simulate_session

    default_registry().owner(args.kind)  # UnknownKind, before --out is built from the name
    out = check_bundle_target(
        args.out or f"session-{args.kind}-{args.seed}",
        overwrite=args.force,
        hint="pass --force to replace it",
    )
    session, truth = simulate_session(
        args.kind, seed=args.seed, robot=args.robot, base_scans=args.base_scans
    )
    session.save(out, overwrite=args.force)
    fig = teaching_figure(session, truth.teach.phases, out / "teaching.png")
    art = truth.articulation_world
    prismatic = art.joint_type == "prismatic"
    opened, unit = (truth.opening, "m") if prismatic else (math.degrees(truth.opening), "deg")
    print(
        f"wrote {out}/ ({session.n_samples} samples, {truth.variant} {args.kind}, "
        f"opened {opened:.2f} {unit}) and {fig.name}"
    )
    return EXIT_OK


def uncertainty_lines(model: IMModel) -> list[str]:
    """The model's 95 % half-widths and its odometry fix, as ``imfurn model`` prints them."""
    unc, out = model.uncertainty, []
    fix = model.provenance.get("odometry_fix") or {}
    if fix.get("status") == "applied" and fix.get("source") == "base_scans":
        lo, hi = fix["heading_deg"]
        out.append(
            f"odometry    heading corrected {lo:+.2f}° to {hi:+.2f}° by the base laser "
            f"({fix.get('scans_used', 0)} of {fix.get('scans_tried', 0)} scans matched)"
        )
    elif fix.get("status") == "applied":
        out.append(f"odometry    heading corrected {fix['heading_deg']:+.2f}° by the second scan")
    elif fix.get("status") == "kept_odometry":
        out.append(f"odometry    as recorded: {fix.get('reason', '')}")
    elif fix.get("status") == "no_second_scan":
        out.append("odometry    as recorded (no second scan)")
    if unc is None:
        return out
    k = 1.96  # the half-width of a 95 % interval per coordinate
    if unc.axis is not None:
        yaw, pitch = np.degrees(k * unc.sd("axis"))
        out.append(f"95 %        axis ±{yaw:.2f}° (yaw), ±{pitch:.2f}° (pitch)")
    if unc.hinge is not None:
        a, b = 1000 * k * unc.sd("hinge")
        out.append(f"95 %        hinge ±{a:.1f} mm, ±{b:.1f} mm")
    gx, gy, gz = 1000 * k * unc.sd("grasp")
    out.append(f"95 %        grasp ±{gx:.1f} / ±{gy:.1f} / ±{gz:.1f} mm (x / y / z)")
    return out


def _model(args: argparse.Namespace) -> int:
    from imfurn.io.session import TeachSession
    from imfurn.model.build import build_model

    bundle = Path(args.bundle)
    out = Path(args.out) if args.out else bundle / "model.json"
    session = TeachSession.load(bundle)
    check_output_path(out, "model")
    try:
        model = build_model(session, kind=args.kind, source=str(bundle))
    except NoKindFits as exc:
        print(f"imfurn: {bundle}: {exc}", file=sys.stderr)
        return EXIT_NO_KIND
    text = model.model_dump_json(indent=1)
    atomic_write_text(out, text + "\n", "model")
    if args.json:
        print(text)
        return EXIT_OK
    art = model.articulation
    lo, hi = art.q_range
    span = hi - lo
    rng = f"{span:.3f} m" if art.joint_type == "prismatic" else f"{math.degrees(span):.1f}°"
    print(f"kind        {model.kind} ({art.joint_type}, plugin {model.provenance['plugin']})")
    print(
        f"opening     {rng}; fit rms {art.rms * 1000:.1f} mm, "
        f"{art.n_inliers}/{art.n_samples} inliers"
    )
    if art.radius is not None:
        side = art.params.get("hinge_side", "?")
        print(f"hinge       radius {art.radius:.3f} m, on the {side}")
    ph = model.provenance["phases"]
    print("phases      " + ", ".join(f"{k} {a}..{b - 1}" for k, (a, b) in ph.items() if b > a))
    if model.board.width is not None:
        print(f"board       {model.board.width:.3f} x {model.board.height:.3f} m")
    for line in uncertainty_lines(model):
        print(line)
    print(f"wrote {out}")
    return EXIT_OK


__all__ = ["add_commands"]
