"""``imfurn store``: register, list and look up IM-models in a model store (SQLite)."""

from __future__ import annotations

import argparse

from imfurn._files import atomic_write_text
from imfurn.cli._common import EXIT_OK, read_model


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``store put | list | history | get``."""
    p = sub.add_parser("store", help="register and look up IM-models in a model store")
    ops = p.add_subparsers(dest="store_command", required=True, metavar="OP")

    q = ops.add_parser("put", help="store a model as the next version of a furniture")
    q.add_argument("db", help="store file or sqlite:/// URL (created if absent)")
    q.add_argument("furniture_id")
    q.add_argument("model", help="model.json (from `imfurn model`)")
    q.add_argument("--note", default="", help="why this version (e.g. 're-taught')")
    q.set_defaults(handler=_put)

    q = ops.add_parser("list", help="the latest version of every furniture")
    q.add_argument("db")
    q.set_defaults(handler=_list)

    q = ops.add_parser("history", help="every version of one furniture")
    q.add_argument("db")
    q.add_argument("furniture_id")
    q.set_defaults(handler=_history)

    q = ops.add_parser("get", help="write a stored model to a file (or print it)")
    q.add_argument("db")
    q.add_argument("furniture_id")
    q.add_argument("--version", type=int, default=None, help="default: the latest")
    q.add_argument("--out", default=None, help="model file (default: print the JSON)")
    q.set_defaults(handler=_get)


def _put(args: argparse.Namespace) -> int:
    from imfurn.store import ModelStore

    model = read_model(args.model)
    version = ModelStore(args.db).put(args.furniture_id, model, note=args.note)
    print(f"{args.furniture_id} version {version} ({model.kind})")
    return EXIT_OK


def _rows(entries) -> None:
    rows = [("furniture", "version", "kind", "stored", "note")]
    rows += [(e.furniture_id, str(e.version), e.kind, e.created, e.note) for e in entries]
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r[:4], widths, strict=True)) + "  " + r[4])


def _list(args: argparse.Namespace) -> int:
    from imfurn.store import ModelStore

    _rows(ModelStore(args.db).list())
    return EXIT_OK


def _history(args: argparse.Namespace) -> int:
    from imfurn.store import ModelStore

    _rows(ModelStore(args.db).history(args.furniture_id))
    return EXIT_OK


def _get(args: argparse.Namespace) -> int:
    from imfurn.store import ModelStore

    model = ModelStore(args.db).get(args.furniture_id, args.version)
    text = model.model_dump_json(indent=1)
    if args.out is None:
        print(text)
        return EXIT_OK
    out = atomic_write_text(args.out, text + "\n")
    print(f"wrote {out}")
    return EXIT_OK
