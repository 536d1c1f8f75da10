"""What a model store's back end does (SQLite: :mod:`imfurn.store.sqlite`, PostgreSQL:
:mod:`imfurn.store.postgres`): rows in, rows out, each operation its own transaction.

:class:`~imfurn.store.ModelStore` checks everything it is given and reads everything it gets
back; a back end only runs SQL, assigns version numbers under its lock and turns the driver's
errors into :class:`~imfurn.errors.StoreError` naming the store (:attr:`Backend.name`).

Rows: an *entry row* is ``(furniture_id, version, kind, created, note, model_type, robot,
taught_at, digest, record_id)`` where ``model_type`` is SQLite's ``typeof(model)`` ("text" when
sound); a *model row* ``(version, kind, model, digest)``.  Values of a row changed behind the
store's back may be of any type (SQLite does not enforce column types).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import AbstractContextManager
from dataclasses import dataclass
from typing import Any, Protocol

Row = tuple[Any, ...]


@dataclass(frozen=True)
class Record:
    """One version as it is stored: everything a copy moves to another store."""

    furniture_id: str
    version: int
    kind: str
    created: str
    note: str
    model: str
    robot: str | None
    taught_at: str | None
    digest: str
    record_id: str


class Writer(Protocol):
    """One furniture's versions inside a write transaction, under the furniture's lock."""

    def last(self) -> int:
        """The furniture's highest whole-number version, 0 if none."""

    def known(self) -> dict[str, tuple[int, str | None]]:
        """``{record_id: (version, digest)}`` of the furniture's stored versions."""

    def insert(self, record: Record) -> None:
        """Store ``record`` (its version must be free)."""


class Backend(Protocol):
    """A store's database.  ``layout`` is the schema version of the database as opened (older
    than :data:`~imfurn.store.schema.CURRENT` only when it could not be upgraded: read-only)."""

    name: str
    layout: int

    def write(self, furniture_id: str) -> AbstractContextManager[Writer]:
        """A transaction holding ``furniture_id``'s lock: no other writer of that furniture
        runs until it ends; committed on a clean exit, rolled back otherwise."""

    def delete(self, furniture_id: str, version: int | None) -> int: ...

    def latest(self, furniture_id: str) -> Row | None:
        """The model row of the highest whole-number version."""

    def only_damaged(self, furniture_id: str) -> bool:
        """Rows of ``furniture_id`` exist, none with a whole-number version."""

    def version(self, furniture_id: str, version: int) -> Row | None: ...

    def history(self, furniture_id: str) -> list[Row]:
        """Entry rows of every version, oldest first (unorderable versions last)."""

    def latest_entries(self) -> list[Row]:
        """Entry rows of each furniture's latest version by id, then unorderable rows."""

    def ids(self, limit: int) -> list[Any]:
        """The first ``limit`` furniture ids, in code-point order."""

    def count(self) -> int:
        """How many furniture ids are stored."""

    def contains(self, furniture_id: str) -> bool: ...

    def records(self, furniture_id: str, after: int, limit: int) -> list[Row]:
        """Up to ``limit`` rows ``(furniture_id, version, kind, created, note, model, robot,
        taught_at, digest, record_id)`` of whole-number versions above ``after``, by version;
        ``digest`` and ``record_id`` computed for rows stored before schema 2."""

    def close(self) -> None: ...


def chunks(backend: Backend, furniture_id: str, size: int) -> Iterator[list[Row]]:
    """:meth:`Backend.records` of ``furniture_id``, ``size`` rows at a time."""
    after = 0
    while True:
        rows = backend.records(furniture_id, after, size)
        if not rows:
            return
        yield rows
        after = rows[-1][1]
