"""``imfurn store``: register, list, look up and copy IM-models in a model store (an SQLite
file, or a PostgreSQL server given by a ``postgresql://`` URL).

``put`` creates the store if needed; ``list``, ``history`` and ``get`` only read it (it must
exist; a read-only store can be read).  ``copy SRC DST`` copies the versions DST lacks (DST
created if needed).  A store with damaged rows still lists (or copies) the others, names each
damaged row on stderr and exits 2.
"""

from __future__ import annotations

import argparse
import os
import sys
import unicodedata
from collections.abc import Sequence
from pathlib import Path

from imfurn._files import atomic_write_text, check_output_path
from imfurn.cli._common import EXIT_BAD_INPUT, EXIT_OK, aligned, read_model
from imfurn.errors import OutputError


def _version(text: str) -> int:
    """A ``--version``: a whole number from 1 to the store's largest; an argparse error
    otherwise."""
    from imfurn.store import MAX_VERSION

    digits = text.strip().removeprefix("+")
    if not (digits.isascii() and digits.isdigit()) or not 1 <= int(digits[:20]) <= MAX_VERSION:
        shown = text if len(text) <= 30 else text[:27] + "..."
        raise argparse.ArgumentTypeError(
            f"a version is a whole number from 1 to {MAX_VERSION}, got {shown!r}"
        )
    return int(digits)


_DB = "store file, sqlite:/// or postgresql:// URL"


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``store put | list | history | get | copy``."""
    p = sub.add_parser("store", help="register and look up IM-models in a model store")
    ops = p.add_subparsers(dest="store_command", required=True, metavar="OP")

    q = ops.add_parser("put", help="store a model as the next version of a furniture")
    q.add_argument("db", help=f"{_DB} (created if absent)")
    q.add_argument("furniture_id", help="up to 256 characters on one line, e.g. kitchen/drawer-1")
    q.add_argument("model", help="model.json (from `imfurn model`)")
    q.add_argument("--note", default="", help="why this version (e.g. 're-taught'), one line")
    q.add_argument(
        "--robot", default=None, help="which robot taught it (default: the model's provenance)"
    )
    q.add_argument(
        "--taught-at",
        default=None,
        help="when it was taught, ISO 8601 (default: the model's provenance, else unknown)",
    )
    q.set_defaults(handler=_put)

    q = ops.add_parser("list", help="the latest version of every furniture")
    q.add_argument("db", help=f"{_DB} (read only)")
    q.set_defaults(handler=_list)

    q = ops.add_parser("history", help="every version of one furniture")
    q.add_argument("db", help=f"{_DB} (read only)")
    q.add_argument("furniture_id")
    q.set_defaults(handler=_history)

    q = ops.add_parser("get", help="write a stored model to a file (or print it)")
    q.add_argument("db", help=f"{_DB} (read only)")
    q.add_argument("furniture_id")
    q.add_argument("--version", type=_version, default=None, help="default: the latest")
    q.add_argument("--out", default=None, help="model file (default: print the JSON)")
    q.set_defaults(handler=_get)

    q = ops.add_parser("copy", help="copy the versions another store lacks (idempotent)")
    q.add_argument("src", help=f"{_DB} to copy from (read only)")
    q.add_argument("dst", help=f"{_DB} to copy into (created if absent)")
    q.set_defaults(handler=_copy)


def _put(args: argparse.Namespace) -> int:
    from imfurn.store import ModelStore

    model = read_model(args.model)
    version = ModelStore(args.db).put(
        args.furniture_id, model, note=args.note, robot=args.robot, taught_at=args.taught_at
    )
    print(f"{args.furniture_id} version {version} ({model.kind})")
    return EXIT_OK


def _cell(text: str) -> str:
    """``text`` for one cell of a table: control characters (of an old row) escaped."""
    if any(unicodedata.category(ch) in ("Cc", "Cs", "Zl", "Zp") for ch in text):
        return text.encode("unicode_escape").decode("ascii")
    return text


def _rows(entries, damaged: Sequence[str], db: str) -> int:
    rows = [("furniture", "version", "kind", "stored", "robot", "taught", "note")]
    rows += [
        (
            _cell(e.furniture_id),
            str(e.version),
            _cell(e.kind),
            _cell(e.created),
            _cell(e.robot or "-"),
            _cell(e.taught_at or "-"),
            _cell(e.note),
        )
        for e in entries
    ]
    for line in aligned(rows):
        print(line)
    for what in damaged:
        print(f"imfurn: {db}: {what}", file=sys.stderr)
    return EXIT_BAD_INPUT if damaged else EXIT_OK


def _list(args: argparse.Namespace) -> int:
    from imfurn.store import ModelStore

    store = ModelStore(args.db, readonly=True)
    return _rows(*store.scan(), store.name)


def _history(args: argparse.Namespace) -> int:
    from imfurn.store import ModelStore

    store = ModelStore(args.db, readonly=True)
    return _rows(*store.scan(args.furniture_id), store.name)


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _get(args: argparse.Namespace) -> int:
    from imfurn.store import ModelStore

    if args.out is not None:
        check_output_path(args.out, "model")  # before the store is read
    store = ModelStore(args.db, readonly=True)
    model = store.get(args.furniture_id, args.version)
    text = model.model_dump_json(indent=1)
    if args.out is None:
        print(text)
        return EXIT_OK
    out = Path(args.out)
    if store.path is not None and any(
        _same_file(out, Path(f"{store.path}{end}")) for end in ("", "-wal", "-shm")
    ):
        raise OutputError(f"cannot write model {args.out!r}: it is the model store itself")
    out = atomic_write_text(out, text + "\n", "model")
    print(f"wrote {out}")
    return EXIT_OK


def _copy(args: argparse.Namespace) -> int:
    from imfurn.store import ModelStore, copy_store

    src = ModelStore(args.src, readonly=True)
    dst = ModelStore(args.dst)
    report = copy_store(src, dst)
    print(
        f"copied {report.copied} versions ({report.renumbered} renumbered) of "
        f"{report.furniture} furniture from {src.name} to {dst.name}; "
        f"{report.present} were there already"
    )
    for what in report.skipped:
        print(f"imfurn: {src.name}: {what}", file=sys.stderr)
    return EXIT_BAD_INPUT if report.skipped else EXIT_OK
