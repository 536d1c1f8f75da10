"""``imfurn export-urdf``: the furniture of an IM-model as URDF."""

from __future__ import annotations

import argparse

from imfurn._files import atomic_write_text, check_output_path
from imfurn.cli._common import EXIT_OK, read_model


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``export-urdf``."""
    p = sub.add_parser(
        "export-urdf",
        help="write the model's furniture as URDF (carcass, board, one joint)",
        description="For pinocchio, PyBullet, MuJoCo (URDF import) or MoveIt. The root link is "
        "the model's furniture frame; the joint has the taught limits.",
    )
    p.add_argument("model", help="model.json (from `imfurn model`)")
    p.add_argument("--out", required=True, help="URDF file to write")
    p.add_argument("--name", default="furniture", help="robot name in the URDF")
    p.set_defaults(handler=_export)


def _export(args: argparse.Namespace) -> int:
    from imfurn.model.urdf import joint_from_motion, to_urdf

    check_output_path(args.out, "URDF")  # before any work
    model = read_model(args.model)
    j = joint_from_motion(model)
    text = to_urdf(model, name=args.name)
    out = atomic_write_text(args.out, text, "URDF")
    print(f"wrote {out} ({model.kind}: {j.type} joint, {j.lower:.3f} .. {j.upper:.3f})")
    return EXIT_OK
