"""``imfurn show``: the front-board model as a picture (:mod:`imfurn.report.board`)."""

from __future__ import annotations

import argparse

from imfurn._files import check_output_path
from imfurn.cli._common import EXIT_OK

__all__ = ["add_commands"]


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``show``."""
    p = sub.add_parser(
        "show", help="draw the front-board model (segments, candidates, predictions, selection)"
    )
    p.add_argument("model", help="IM-model JSON file, or a session bundle folder")
    p.add_argument("--out", required=True, help="output image (PNG)")
    p.add_argument(
        "--session", default=None, help="session bundle folder whose images to draw over"
    )
    p.set_defaults(handler=_show)


def _show(args: argparse.Namespace) -> int:
    out = check_output_path(args.out, "figure")  # before the (slow) model building
    from imfurn.model.build import model_from_path

    model, session = model_from_path(args.model, args.session)
    images = None if session is None else (session.before, session.after)
    from imfurn.report.board import render_board_figure, write_png

    fig = render_board_figure(model, images)
    write_png(out, fig)
    b = model.board
    print(
        f"{out}: {b.n_quadrangles} quadrangles, {b.n_candidates} candidates, {b.n_kept} kept"
        + (f"; board {b.width:.3f} x {b.height:.3f} m" if b.width and b.height else "")
        + (f" ({b.reason})" if b.reason else "")
    )
    return EXIT_OK
