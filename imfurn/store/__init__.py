"""A database of IM-models, keyed by furniture id, with a version per re-teaching.

The paper registers every taught piece of furniture in a database so that the robot can look it
up again.  :class:`ModelStore` keeps them in SQLite (standard library): one row per version of a
furniture's model, the model as its JSON.  Re-teaching a furniture adds a version; lookups give
the latest unless a version is asked for.

Safe under concurrent writers (threads or processes): the database runs in WAL mode, and a
write takes SQLite's write lock (``BEGIN IMMEDIATE``) before it reads the next version number, so
two writers never get the same one; a busy database is waited for (``timeout``) rather than
failing.  A writer that dies mid-write leaves nothing behind: its version is rolled back.

Reading (``get``, ``list``, ``history``) never writes: it opens the file read-only, so a store
that is read-only for the user (a file or folder without write permission) can still be read,
and ``ModelStore(path, readonly=True)`` neither creates a missing store nor changes the file.

What is allowed:

* a **furniture id** (:func:`check_furniture_id`) is 1 to :data:`MAX_ID_LENGTH` characters of
  text, not blank, without control characters or line breaks; anything else, ``/`` included,
  is allowed (``kitchen/drawer-1``).  Lookups accept any text id, so ids stored before these
  rules stay reachable.
* a **note** is at most :data:`MAX_NOTE_LENGTH` characters on one line.
* a **version** is a whole number from 1 to :data:`MAX_VERSION` (SQLite's largest integer).

Text given to the store must be valid Unicode: a string holding a byte that was not UTF-8 (a
command-line argument in another encoding arrives as ``"\\udcff"``) is an
:class:`~imfurn.errors.InputError` naming the field.  A file that is not a store, a corrupt one,
or a row changed behind the store's back (a version that is not a number, a model that is not
JSON or not a valid IM-model, a NULL) gives :class:`~imfurn.errors.StoreError` naming the store,
the furniture and the version; :meth:`ModelStore.scan` lists the sound rows and describes the
damaged ones (``list`` checks each latest row's columns, ``get`` also the model itself).

Locations: a path (``models.db``) or an SQLite URL (``sqlite:///models.db``,
``sqlite:////abs/path/models.db``).
"""

from __future__ import annotations

import math
import os
import sqlite3
import stat
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from pydantic import ValidationError

from imfurn._files import loads_json
from imfurn.errors import FormatError, InputError, StoreError
from imfurn.models import IMModel
from imfurn.store.checks import (  # noqa: F401 - re-exported
    MAX_ID_LENGTH,
    MAX_NOTE_LENGTH,
    MAX_VERSION,
    _bad_char,
    _BadText,
    _check_text,
    _decode,
    _lookup_id,
    _name,
    _reason,
    _show,
    check_furniture_id,
    check_version,
    store_path,
)

__all__ = [
    "MAX_ID_LENGTH",
    "MAX_NOTE_LENGTH",
    "MAX_VERSION",
    "ModelStore",
    "StoreEntry",
    "check_furniture_id",
    "check_version",
    "store_path",
]

_APP_ID = 0x494D4652  # "IMFR": PRAGMA application_id of an imfurn store
_COLUMNS = ("furniture_id", "version", "kind", "created", "note", "model")
_SCHEMA = """
CREATE TABLE IF NOT EXISTS models (
    furniture_id TEXT NOT NULL,
    version      INTEGER NOT NULL,
    kind         TEXT NOT NULL,
    created      TEXT NOT NULL,
    note         TEXT NOT NULL DEFAULT '',
    model        TEXT NOT NULL,
    PRIMARY KEY (furniture_id, version)
)
"""
# the metadata of a row, and the type of its model (the model itself is read by get only)
_ENTRY = "furniture_id, version, kind, created, note, typeof(model)"
_INT = "typeof(version) = 'integer'"
_MAX_SHOWN = 5  # damaged rows / known ids named in one message
_MAX_TIMEOUT = 2_000_000  # seconds; SQLite keeps its busy timeout in int milliseconds


@dataclass(frozen=True)
class StoreEntry:
    """One stored version: which furniture, which version, its kind, when and why."""

    furniture_id: str
    version: int
    kind: str
    created: str
    note: str


class ModelStore:
    """IM-models in an SQLite file (created on first use unless ``readonly``).

    ``readonly=True``: the store must exist; it is only read, never created or changed
    (:meth:`put` and :meth:`delete` are refused).  ``timeout``: seconds a write waits for
    another writer before it gives up with a StoreError.
    """

    def __init__(
        self, location: str | Path, *, timeout: float = 30.0, readonly: bool = False
    ) -> None:
        self.path = store_path(location)
        try:
            self.timeout = float(timeout)
        except (TypeError, ValueError):
            raise InputError(
                f"must be a number of seconds, got {timeout!r}", field="timeout"
            ) from None
        if not (math.isfinite(self.timeout) and 0 <= self.timeout <= _MAX_TIMEOUT):
            raise InputError(
                f"must be from 0 to {_MAX_TIMEOUT} seconds, got {timeout!r}", field="timeout"
            )
        self.readonly = bool(readonly)
        # a URI, so that no character of the path is read as an SQLite URI parameter
        try:
            self._uri = Path(os.path.abspath(self.path)).as_uri()
        except OSError as exc:  # the working folder was removed
            raise StoreError(f"{self.path}: cannot open the store: {exc.strerror}") from exc
        if self._check_file():
            # an existing store is only read here, so that a read-only one can be opened
            with self._connect() as con:
                if self._check_schema(con):
                    return
            if readonly:
                raise StoreError(f"{self.path}: an empty SQLite database, not a model store")
        elif readonly:
            raise StoreError(f"{self.path}: no model store here (the file does not exist)")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise StoreError(
                f"{self.path}: cannot create the store's folder: {exc.strerror or exc}"
            ) from exc
        with self._connect(mode="rwc") as con:
            # a new store: WAL first (it cannot change inside a transaction), then the table
            # under the write lock, so that processes creating the store at once agree
            con.execute("PRAGMA journal_mode=WAL")
            with self._transaction(con):
                if not self._check_schema(con):
                    con.execute(f"PRAGMA application_id={_APP_ID}")
                    con.execute(_SCHEMA)

    # ------------------------------------------------------------------ the file

    def _check_file(self) -> bool:
        """Whether the store's file exists; StoreError if it is not a regular file."""
        try:
            st = os.stat(self.path)
        except FileNotFoundError:
            return False
        except NotADirectoryError:
            blocker = next(p for p in self.path.parents if p.exists() and not p.is_dir())
            raise StoreError(
                f"{self.path}: cannot be a store: {blocker} is a file, not a folder"
            ) from None
        except OSError as exc:
            raise StoreError(f"{self.path}: cannot open the store: {exc.strerror or exc}") from exc
        if stat.S_ISDIR(st.st_mode):
            raise StoreError(f"{self.path}: is a folder, not a model store")
        if not stat.S_ISREG(st.st_mode):
            raise StoreError(f"{self.path}: not a regular file, not a model store")
        return True

    def _check_schema(self, con: sqlite3.Connection) -> bool:
        """True if ``con`` holds a model store, False if it is empty; StoreError if it is some
        other database or not one at all."""
        try:
            app = con.execute("PRAGMA application_id").fetchone()[0]
            tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master")}
            if not tables and app == 0:
                return False
            columns = tuple(r[1] for r in con.execute("PRAGMA table_info(models)"))
        except sqlite3.Error as exc:
            why = _reason(exc, self.timeout)
            if str(exc) == why:  # no better explanation: most likely not a store at all
                why = f"not a model store or corrupt ({why})"
            raise StoreError(f"{self.path}: {why}") from exc
        if app not in (0, _APP_ID) or columns != _COLUMNS:
            raise StoreError(f"{self.path}: an SQLite database, but not a model store")
        return True

    def _open(self, mode: str) -> sqlite3.Connection:
        try:
            con = sqlite3.connect(
                f"{self._uri}?mode={mode}", uri=True, timeout=self.timeout, isolation_level=None
            )
        except sqlite3.Error as exc:
            raise StoreError(f"{self.path}: {_reason(exc, self.timeout)}") from exc
        con.text_factory = _decode
        return con

    @contextmanager
    def _connect(self, mode: str = "ro") -> Iterator[sqlite3.Connection]:
        """A connection; ``mode`` "ro" to read, "rw" to write, "rwc" to create the file."""
        con = self._open(mode)
        try:
            if mode == "ro":
                con = self._readable(con)
            yield con
        except sqlite3.Error as exc:
            raise StoreError(f"{self.path}: {_reason(exc, self.timeout)}") from exc
        finally:
            con.close()

    def _readable(self, con: sqlite3.Connection) -> sqlite3.Connection:
        """``con``, or, when the store's folder is read-only and no writer has a journal open
        (so SQLite cannot make its shared-memory file), a connection that reads the file as
        it is (``immutable``)."""
        try:
            con.execute("PRAGMA schema_version").fetchone()
            return con
        except sqlite3.OperationalError as exc:
            name = getattr(exc, "sqlite_errorname", "")
            wal = Path(f"{self.path}-wal")
            if name not in ("SQLITE_READONLY_DIRECTORY", "SQLITE_CANTOPEN") or wal.exists():
                raise
        con.close()
        return self._open("ro&immutable=1")

    @contextmanager
    def _transaction(self, con: sqlite3.Connection) -> Iterator[None]:
        con.execute("BEGIN IMMEDIATE")  # the write lock first, waiting up to timeout
        try:
            yield
            con.execute("COMMIT")
        except BaseException:
            if con.in_transaction:
                with suppress(sqlite3.Error):
                    con.execute("ROLLBACK")
            raise

    def _writable(self) -> None:
        if self.readonly:
            raise StoreError(f"{self.path}: opened read-only; cannot change the store")

    # ------------------------------------------------------------------ writing

    def put(self, furniture_id: str, model: IMModel, *, note: str = "") -> int:
        """Store ``model`` as the next version of ``furniture_id``; returns that version.

        The id must pass :func:`check_furniture_id`; the note is at most
        :data:`MAX_NOTE_LENGTH` characters on one line.
        """
        self._writable()
        furniture_id = check_furniture_id(furniture_id)
        note = _check_text(note, "note", MAX_NOTE_LENGTH)
        if not isinstance(model, IMModel):
            raise InputError(f"expected an IMModel, got {type(model).__name__}", field="model")
        kind = _check_text(model.kind, "model.kind", MAX_ID_LENGTH)
        try:
            text = model.model_dump_json()
        except ValueError as exc:  # e.g. a string holding a byte that was not UTF-8
            raise InputError(f"cannot be stored as JSON: {exc}", field="model") from exc
        created = datetime.now(UTC).isoformat(timespec="milliseconds")
        with self._connect("rw") as con, self._transaction(con):
            # versions that are not whole numbers (a tampered row) are left out of the count
            last = con.execute(
                f"SELECT MAX(version) FROM models WHERE furniture_id = ? AND {_INT}",
                (furniture_id,),
            ).fetchone()[0]
            version = max(int(last or 0), 0) + 1
            if version > MAX_VERSION:
                raise StoreError(
                    f"{self.path}: furniture {_name(furniture_id)} has reached "
                    f"the largest version number {MAX_VERSION}"
                )
            con.execute(
                "INSERT INTO models VALUES (?, ?, ?, ?, ?, ?)",
                (furniture_id, version, kind, created, note, text),
            )
        return version

    def delete(self, furniture_id: str, version: int | None = None) -> int:
        """Remove one version, or every version when ``version`` is None; returns how many."""
        self._writable()
        furniture_id = _lookup_id(furniture_id)
        with self._connect("rw") as con:
            if version is None:
                cur = con.execute("DELETE FROM models WHERE furniture_id = ?", (furniture_id,))
            else:
                cur = con.execute(
                    "DELETE FROM models WHERE furniture_id = ? AND version = ?",
                    (furniture_id, check_version(version)),
                )
            return int(cur.rowcount)

    # ------------------------------------------------------------------ reading

    def get(self, furniture_id: str, version: int | None = None) -> IMModel:
        """The model of ``furniture_id`` (its latest version unless ``version`` is given)."""
        furniture_id = _lookup_id(furniture_id)
        if version is not None:
            version = check_version(version)
        with self._connect() as con:
            if version is None:
                row = con.execute(
                    "SELECT version, kind, model FROM models WHERE furniture_id = ? "
                    f"AND {_INT} ORDER BY version DESC LIMIT 1",
                    (furniture_id,),
                ).fetchone()
                damaged = (
                    row is None
                    and con.execute(
                        "SELECT 1 FROM models WHERE furniture_id = ? LIMIT 1", (furniture_id,)
                    ).fetchone()
                )
            else:
                row = con.execute(
                    "SELECT version, kind, model FROM models WHERE furniture_id = ? "
                    "AND version = ?",
                    (furniture_id, version),
                ).fetchone()
                damaged = False
        if damaged:
            raise StoreError(
                f"{self.path}: furniture {_name(furniture_id)} has only damaged "
                "versions (not whole numbers); see `imfurn store history`"
            )
        if row is None:
            what = (
                _name(furniture_id)
                if version is None
                else f"{_name(furniture_id)} version {version}"
            )
            raise StoreError(f"{self.path}: no model of {what} (stored: {self._known()})")
        return self._model(furniture_id, *row)

    def _model(self, furniture_id: str, version: int, kind: object, text: object) -> IMModel:
        where = f"{self.path}: the stored model of {_name(furniture_id)} version {version}"
        if version < 1:
            raise StoreError(f"{where} is damaged: versions start at 1")
        if not isinstance(text, str):
            raise StoreError(
                f"{where} is damaged: the model column holds {_show(text)}, not JSON text"
            )
        try:
            data = loads_json(text, "the model column", what="IM-model")
            model = IMModel.model_validate(data)
        except FormatError as exc:
            raise StoreError(f"{where} is invalid: {exc}") from exc
        except ValidationError as exc:
            err = exc.errors()[0]
            loc = ".".join(str(p) for p in err["loc"])
            raise StoreError(
                f"{where} is invalid: {err['msg']}" + (f" (field {loc!r})" if loc else "")
            ) from exc
        except RecursionError as exc:
            raise StoreError(f"{where} is invalid: nested too deeply") from exc
        if kind != model.kind:
            raise StoreError(
                f"{where} is damaged: its row says kind {_show(kind)}, "
                f"the model {_show(model.kind)}"
            )
        return model

    def _known(self) -> str:
        """The ids of the store, for a message."""
        with self._connect() as con:
            ids = [
                r[0]
                for r in con.execute(
                    "SELECT DISTINCT furniture_id FROM models ORDER BY furniture_id "
                    f"LIMIT {_MAX_SHOWN + 1}"
                )
            ]
            count = con.execute("SELECT COUNT(DISTINCT furniture_id) FROM models").fetchone()[0]
        if not ids:
            return "none"
        shown = ", ".join(_name(i) for i in ids[:_MAX_SHOWN])
        return shown + (f" and {count - _MAX_SHOWN} more" if count > _MAX_SHOWN else "")

    def _entry(self, row: tuple) -> StoreEntry | str:
        """The entry of a row, or what is wrong with it."""
        fid, version, kind, created, note, model_type = row
        problems = [
            f"{name} is {_show(value)}, not text"
            for name, value in (
                ("furniture_id", fid),
                ("kind", kind),
                ("created", created),
                ("note", note),
            )
            if not isinstance(value, str)
        ]
        if isinstance(version, bool) or not isinstance(version, int) or version < 1:
            problems.append(f"version is {_show(version)}, not a whole number from 1")
        if model_type != "text":
            problems.append(
                f"the model is {'NULL' if model_type == 'null' else model_type}, not JSON text"
            )
        if problems:
            return f"furniture {_name(fid)} version {_show(version)} is damaged: " + "; ".join(
                problems
            )
        return StoreEntry(fid, version, kind, created, note)

    def _entries(self, rows: list[tuple]) -> tuple[list[StoreEntry], list[str]]:
        entries, damaged = [], []
        for row in rows:
            e = self._entry(row)
            (entries if isinstance(e, StoreEntry) else damaged).append(e)
        return entries, damaged

    def _strict(self, scanned: tuple[list[StoreEntry], list[str]]) -> list[StoreEntry]:
        entries, damaged = scanned
        if damaged:
            more = len(damaged) - _MAX_SHOWN
            raise StoreError(
                f"{self.path}: "
                + "; ".join(damaged[:_MAX_SHOWN])
                + (f"; and {more} more damaged rows" if more > 0 else "")
            )
        return entries

    def scan(self, furniture_id: str | None = None) -> tuple[list[StoreEntry], list[str]]:
        """What :meth:`list` (or, given an id, :meth:`history`) gives, without the damaged
        rows, and a description of each damaged row (changed behind the store's back), such
        as ``"furniture x version 'abc' is damaged: version is 'abc', not a whole number"``."""
        with self._connect() as con:
            if furniture_id is not None:
                rows = con.execute(
                    f"SELECT {_ENTRY} FROM models WHERE furniture_id = ? "
                    f"ORDER BY NOT {_INT}, version",
                    (_lookup_id(furniture_id),),
                ).fetchall()
                return self._entries(rows)
            rows = con.execute(
                f"SELECT {_ENTRY} FROM models AS m WHERE version = (SELECT MAX(version) "
                f"FROM models WHERE furniture_id = m.furniture_id AND {_INT}) "
                "ORDER BY furniture_id"
            ).fetchall()
            # rows whose version is no number at all cannot be ordered: named, not listed
            rows += con.execute(
                f"SELECT {_ENTRY} FROM models WHERE NOT {_INT} ORDER BY furniture_id"
            ).fetchall()
        return self._entries(rows)

    def list(self) -> list[StoreEntry]:
        """The latest version of every furniture, by id; a damaged row is a StoreError
        naming it (:meth:`scan` lists the others)."""
        return self._strict(self.scan())

    def history(self, furniture_id: str) -> list[StoreEntry]:
        """Every version of ``furniture_id``, oldest first; a damaged row is a StoreError
        naming it (:meth:`scan` lists the others)."""
        return self._strict(self.scan(_lookup_id(furniture_id)))

    def __contains__(self, furniture_id: object) -> bool:
        """Whether any row of ``furniture_id`` is stored (damaged or not)."""
        if not isinstance(furniture_id, str) or _bad_char(furniture_id, controls=False):
            return False
        with self._connect() as con:
            return (
                con.execute(
                    "SELECT 1 FROM models WHERE furniture_id = ? LIMIT 1", (furniture_id,)
                ).fetchone()
                is not None
            )

    def __len__(self) -> int:
        """How many furniture ids are stored."""
        with self._connect() as con:
            return int(con.execute("SELECT COUNT(DISTINCT furniture_id) FROM models").fetchone()[0])
