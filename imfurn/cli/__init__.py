"""The ``imfurn`` command.

Each area of the library adds its sub-commands from its own module here (``add_commands``).
Exit codes: 0 success, 1 a furniture motion no kind explains or a plan that failed, 2 bad input
(one line on stderr saying what and where).
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys
from collections.abc import Sequence

from imfurn.cli._common import EXIT_BAD_INPUT, EXIT_NO_KIND, EXIT_OK, silence_stdout
from imfurn.errors import ImfurnError

__all__ = ["EXIT_BAD_INPUT", "EXIT_NO_KIND", "EXIT_OK", "build_parser", "main"]

#: command modules, in the order their commands appear in ``imfurn --help``
_MODULES = ("demo", "core", "session", "board", "plan", "store", "export", "robot")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``imfurn`` command."""
    from imfurn import __version__

    parser = argparse.ArgumentParser(
        prog="imfurn",
        description="Learn to open furniture from one demonstration (IM-model).",
    )
    parser.add_argument("--version", action="version", version=f"imfurn {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in _MODULES:
        importlib.import_module(f"imfurn.cli.{name}").add_commands(sub)
    return parser


_NEGATIVE_LIST = re.compile(r"^-(\d|\.\d)[^,\s]*(,[^,\s]*)+$")


def _join_negative_lists(argv: Sequence[str]) -> list[str]:
    """``--approach -1,0,0`` as ``--approach=-1,0,0``: argparse takes a value that starts with
    ``-`` for an option unless it is a single number, and vector flags take comma lists."""
    out: list[str] = []
    for tok in argv:
        prev = out[-1] if out else ""
        if _NEGATIVE_LIST.match(tok) and prev.startswith("--") and "=" not in prev:
            out[-1] = f"{prev}={tok}"
        else:
            out.append(tok)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``imfurn`` command; returns the exit code."""
    parser = build_parser()
    argv = _join_negative_lists(sys.argv[1:] if argv is None else argv)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: usage errors exit 2 with a message already printed
        return int(exc.code or 0)
    try:
        code = int(args.handler(args))
        sys.stdout.flush()
        return code
    except ImfurnError as exc:
        print(f"imfurn: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # the reader took what it wanted (``| head``): not a failure
        silence_stdout()
        return EXIT_OK
    except KeyboardInterrupt:
        print("imfurn: interrupted", file=sys.stderr)
        return 130
