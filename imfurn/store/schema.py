"""The model store's versioned schema, the same on SQLite and PostgreSQL, and its migrations.

Schema versions (the ``schema_version`` table holds one row with the store's version):

1. ``models(furniture_id, version, kind, created, note, model)``, one row per version of a
   furniture (SQLite only, marked by ``PRAGMA application_id`` "IMFR"); it had no
   ``schema_version`` table, which is how it is recognised.
2. adds to each row ``robot`` and ``taught_at`` (which robot taught it and when, NULL when
   unknown), ``digest`` (SHA-256 of the model's JSON text, hex) and ``record_id`` (the version's
   identity across stores, unique; see :func:`new_record_id`), and the ``schema_version`` table.

The model is kept as JSON *text* (not PostgreSQL ``jsonb``, which would reorder its keys), so
that a copy between stores keeps it byte for byte and its digest stays valid.  The front board's
appearance patch is part of the model (``board.appearance_png``) and is not stored twice.

A migration runs inside the transaction that opens the store for writing, so a store is
upgraded whole or not at all; a store of a newer version than :data:`CURRENT` is refused.
"""

from __future__ import annotations

import hashlib
import uuid
from collections.abc import Callable, Iterable, Sequence
from typing import Any

#: the schema version this imfurn writes
CURRENT = 2
#: PRAGMA application_id of an SQLite store ("IMFR"); also the class of PostgreSQL's advisory
#: locks of a store
APP_ID = 0x494D4652
V1_COLUMNS = ("furniture_id", "version", "kind", "created", "note", "model")
COLUMNS = (*V1_COLUMNS, "robot", "taught_at", "digest", "record_id")
ADDED_IN_2 = ("robot", "taught_at", "digest", "record_id")


def create_statements(dialect: str) -> list[str]:
    """The SQL that makes an empty database a store of schema :data:`CURRENT`."""
    integer = "BIGINT" if dialect == "postgresql" else "INTEGER"
    return [
        f"""CREATE TABLE models (
    furniture_id TEXT NOT NULL,
    version      {integer} NOT NULL CHECK (version >= 1),
    kind         TEXT NOT NULL,
    created      TEXT NOT NULL,
    note         TEXT NOT NULL DEFAULT '',
    model        TEXT NOT NULL,
    robot        TEXT,
    taught_at    TEXT,
    digest       TEXT NOT NULL,
    record_id    TEXT NOT NULL,
    PRIMARY KEY (furniture_id, version)
)""",
        "CREATE UNIQUE INDEX models_record_id ON models (record_id)",
        "CREATE TABLE schema_version (version INTEGER NOT NULL)",
        f"INSERT INTO schema_version VALUES ({CURRENT})",
    ]


def digest(model: object) -> str | None:
    """SHA-256 (hex) of a stored model's JSON text (any value a tampered row may hold)."""
    if model is None:
        return None
    raw = model if isinstance(model, bytes) else str(model).encode("utf-8", "surrogatepass")
    return hashlib.sha256(raw).hexdigest()


def new_record_id() -> str:
    """The identity of a newly stored version: a random UUID, kept by every copy of it, so that
    a copy knows which versions the other store already has (whatever their numbers there)."""
    return uuid.uuid4().hex


def legacy_record_id(key: object, row: Sequence[Any]) -> str:
    """The identity of a version stored before schema 2: derived from the row (``key`` its
    rowid, then furniture id, version, created and model), so that two copies of the same old
    store, upgraded apart, still agree on it."""
    h = hashlib.sha256(repr(key).encode())
    for value in row:
        h.update(b"\x1f" + repr(value).encode("utf-8", "surrogatepass"))
    return "v1-" + h.hexdigest()[:32]


def newer_message(found: int) -> str:
    return (
        f"a model store of schema version {found}, written by a newer imfurn; this one reads "
        f"versions 1 to {CURRENT}: upgrade imfurn to use it"
    )


Execute = Callable[[str, Sequence[Any]], Iterable[Sequence[Any]]]


def migrate(execute: Execute, found: int, param: str) -> None:
    """Upgrade a store of schema ``found`` to :data:`CURRENT` through ``execute(sql, params)``
    (inside the caller's write transaction); ``param`` is the driver's placeholder."""
    if found < 2:
        _migrate_1_to_2(execute, param)


def _migrate_1_to_2(execute: Execute, p: str) -> None:
    for column in ADDED_IN_2:
        execute(f"ALTER TABLE models ADD COLUMN {column} TEXT", ())
    key = "rowid" if p == "?" else "ctid::text"
    rows = list(execute(f"SELECT {key}, furniture_id, version, created, model FROM models", ()))
    for k, fid, version, created, model in rows:
        execute(
            f"UPDATE models SET digest = {p}, record_id = {p} WHERE {key} = {p}",
            (digest(model), legacy_record_id(k, (fid, version, created, digest(model))), k),
        )
    execute("CREATE UNIQUE INDEX models_record_id ON models (record_id)", ())
    execute("CREATE TABLE schema_version (version INTEGER NOT NULL)", ())
    execute(f"INSERT INTO schema_version VALUES ({CURRENT})", ())
