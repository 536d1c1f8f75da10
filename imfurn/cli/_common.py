"""Shared pieces of the ``imfurn`` command: exit codes, argument types and output helpers."""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from imfurn._files import read_model_file
from imfurn.limits import MAX_SEED
from imfurn.models import IMModel

EXIT_OK = 0
EXIT_NO_KIND = 1  # a motion no furniture kind explains / a plan that failed
EXIT_BAD_INPUT = 2


def floats(text: str, n: int, names: str) -> tuple[float, ...]:
    """``n`` comma-separated finite numbers, e.g. ``X,Y,Z``; an argparse type error otherwise."""
    try:
        parts = [float(p) for p in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {names} numbers, got {text!r}") from None
    if len(parts) != n or not np.all(np.isfinite(parts)):
        raise argparse.ArgumentTypeError(f"expected {n} finite numbers {names}, got {text!r}")
    return tuple(parts)


def int_in(lo: int, hi: int) -> Callable[[str], int]:
    """An argparse type: a whole number in ``[lo, hi]``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"must be between {lo} and {hi}, got {value}")
        return value

    return parse


#: an argparse type for ``--seed``
seed = int_in(0, MAX_SEED)


def vector(text: str) -> tuple[float, float, float]:
    """``X,Y,Z`` on the command line."""
    x, y, z = floats(text, 3, "X,Y,Z")
    return x, y, z


def read_model(path: str | Path) -> IMModel:
    """An IM-model JSON file, or a FormatError naming the file and the bad field."""
    return read_model_file(IMModel, path, "IM-model")


def aligned(rows: Sequence[Sequence[str]]) -> list[str]:
    """The lines of a plain-text table: every column but the last padded to its widest cell,
    two spaces apart (the last, free text, is not padded)."""
    k = len(rows[0]) - 1
    widths = [max(len(r[i]) for r in rows) for i in range(k)]
    return [
        "  ".join(c.ljust(w) for c, w in zip(r[:k], widths, strict=True)) + "  " + r[k]
        for r in rows
    ]


def silence_stdout() -> None:
    """Point stdout at /dev/null after its reader went away (``imfurn ... | head``), so the
    interpreter's final flush does not raise again."""
    with contextlib.suppress(OSError, ValueError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
