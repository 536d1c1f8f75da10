"""Core commands: ``imfurn plugins`` and ``imfurn fit-track``.

Output is written in one piece at the end (:func:`_emit`): a reader that stops early
(``imfurn fit-track --json track.csv | head -c 10``) ends the command quietly.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from imfurn.cli._common import EXIT_NO_KIND, EXIT_OK, aligned, silence_stdout, vector
from imfurn.errors import NoKindFits


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``plugins`` and ``fit-track``."""
    p = sub.add_parser("plugins", help="list the furniture-kind plugins and their status")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(handler=_plugins)

    p = sub.add_parser("fit-track", help="fit a hand track (CSV / text) and print its kind")
    p.add_argument("file", help="columns x y z [qx qy qz qw], optional header, optional t")
    p.add_argument("--up", type=vector, default=(0.0, 0.0, 1.0), help="gravity-up X,Y,Z")
    p.add_argument(
        "--approach",
        type=vector,
        default=None,
        help="direction X,Y,Z in which the hand approached the furniture",
    )
    p.add_argument("--kind", default=None, help="fit this kind only")
    p.add_argument("--json", action="store_true", help="print the Articulation as JSON")
    p.set_defaults(handler=_fit_track)


# ----------------------------------------------------------------------------- plugins


def _plugins(args: argparse.Namespace) -> int:
    from imfurn.plugin.registry import default_registry

    reg = default_registry()
    statuses = reg.statuses()
    if args.json:
        return _emit(json.dumps([s.__dict__ for s in statuses], indent=2) + "\n")
    if not statuses:
        return _emit("no imfurn plugins installed (entry-point group 'imfurn')\n")
    rows = [("plugin", "version", "kinds", "status")]
    for s in statuses:
        status = s.status if not s.reason else f"{s.status}: {s.reason}"
        rows.append((s.name, s.version or "-", ", ".join(s.kinds) or "-", status))
    return _emit("".join(line + "\n" for line in aligned(rows)))


# ----------------------------------------------------------------------------- fit-track


def _fit_track(args: argparse.Namespace) -> int:
    from imfurn.io.tracks import read_track
    from imfurn.model.analysis import analyse_track

    tf = read_track(args.file)
    try:
        an = analyse_track(
            tf.positions,
            times=tf.times,
            orientations=tf.orientations,
            up=args.up,
            approach=args.approach,
            kind=args.kind,
            source=str(args.file),
        )
    except NoKindFits as exc:
        print(f"imfurn: {args.file}: {exc}", file=sys.stderr)
        return EXIT_NO_KIND
    art = an.articulation
    if args.json:
        return _emit(art.model_dump_json(indent=2) + "\n")
    unit = "m" if art.joint_type == "prismatic" else "deg"
    lo, hi = art.q_range
    if unit == "deg":
        lo, hi = np.degrees(lo), np.degrees(hi)
    out = [f"kind        {art.kind} ({art.joint_type})"]
    out.append(f"axis        {_fmt(art.axis)}")
    out.append(f"origin      {_fmt(art.origin)} m")
    if art.radius is not None:
        out.append(f"radius      {art.radius:.3f} m")
    for key, value in art.params.items():
        out.append(f"{key:<11} {value:.1f}" if isinstance(value, float) else f"{key:<11} {value}")
    out.append(f"range       {lo:.3f} .. {hi:.3f} {unit}")
    out.append(
        f"fit         rms {art.rms * 1000:.1f} mm, {art.n_inliers}/{art.n_samples} inliers, "
        f"BIC {art.bic:.1f}"
    )
    a, b = an.phases.handle
    out.append(
        f"handling    samples {a}..{b - 1} of {len(tf.positions)}; "
        f"approach direction {an.approach_source}"
    )
    others = [c for c in an.candidates if c.kind != art.kind]
    for c in others:
        why = c.reason or f"score {c.score - an.candidates[0].score:+.1f} worse"
        out.append(f"not {c.kind:<14} {why}")
    for kind, why in an.failed.items():
        out.append(f"not {kind:<14} {why}")
    return _emit("".join(line + "\n" for line in out))


def _emit(text: str) -> int:
    """Write ``text`` to stdout in one piece; EXIT_OK, also when the reader has gone
    (a closed pipe) — the rest of the output is then dropped, not an error."""
    encoding = getattr(sys.stdout, "encoding", None) or "utf-8"
    text = text.encode(encoding, "replace").decode(encoding)  # "°" on an ASCII terminal
    try:
        sys.stdout.write(text)
        sys.stdout.flush()
    except BrokenPipeError:
        silence_stdout()
    return EXIT_OK


def _fmt(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{x:+.3f}" for x in v) + ")"
