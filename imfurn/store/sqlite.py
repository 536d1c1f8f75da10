"""The model store in an SQLite file (standard library), the embedded default back end.

Safe under concurrent writers (threads or processes): the database runs in WAL mode, and a
write takes SQLite's write lock (``BEGIN IMMEDIATE``) before it reads the next version number, so
two writers never get the same one; a busy database is waited for (``timeout``) rather than
failing.  A writer that dies mid-write leaves nothing behind: its version is rolled back.

Reading never writes: the file is opened read-only, so a store that is read-only for the user
(a file or folder without write permission) can still be read, and a read-only store of an
older schema is read as it is (upgraded the next time it is opened for writing).
"""

from __future__ import annotations

import os
import sqlite3
import stat
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

from imfurn.errors import StoreError
from imfurn.store import schema
from imfurn.store.backend import Record, Row
from imfurn.store.checks import _decode

_INT = "typeof(version) = 'integer'"


def _reason(exc: sqlite3.Error, timeout: float) -> str:
    """What an SQLite error means for the user of a store."""
    name = getattr(exc, "sqlite_errorname", "") or ""
    if name.startswith("SQLITE_READONLY"):
        return "the store is read-only (no permission to write the file or its folder)"
    if name.startswith("SQLITE_BUSY") or name.startswith("SQLITE_LOCKED"):
        return f"the store stayed busy (locked by another writer) for more than {timeout:g} s"
    if name.startswith("SQLITE_NOTADB"):
        return "not a model store or corrupt (not an SQLite database)"
    if name.startswith("SQLITE_CORRUPT"):
        return f"the store is corrupt ({exc})"
    if name.startswith("SQLITE_FULL"):
        return "the disk is full"
    if name.startswith("SQLITE_CANTOPEN"):
        return f"cannot open the store ({exc})"
    return str(exc)


def _may_write(path: Path) -> bool:
    """Whether this process (its effective user) may write ``path`` and its folder."""
    eff = os.access in os.supports_effective_ids
    return all(os.access(p, os.W_OK, effective_ids=eff) for p in (path, path.parent))


class _Writer:
    def __init__(self, con: sqlite3.Connection, furniture_id: str) -> None:
        self.con, self.fid = con, furniture_id

    def last(self) -> int:
        # versions that are not whole numbers (a tampered row) are left out of the count
        last = self.con.execute(
            f"SELECT MAX(version) FROM models WHERE furniture_id = ? AND {_INT}", (self.fid,)
        ).fetchone()[0]
        return max(int(last or 0), 0)

    def known(self) -> dict[str, tuple[int, str | None]]:
        rows = self.con.execute(
            "SELECT record_id, version, digest FROM models WHERE furniture_id = ?", (self.fid,)
        )
        return {r[0]: (r[1], r[2]) for r in rows if isinstance(r[0], str)}

    def insert(self, r: Record) -> None:
        self.con.execute(
            "INSERT INTO models VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (r.furniture_id, r.version, r.kind, r.created, r.note, r.model, r.robot,
             r.taught_at, r.digest, r.record_id),
        )  # fmt: skip


class SQLiteBackend:
    """An SQLite file as a model store (created on first use unless ``readonly``)."""

    def __init__(self, path: Path, *, timeout: float, readonly: bool) -> None:
        self.path, self.timeout, self.readonly = path, timeout, readonly
        self.name = str(path)
        # a URI, so that no character of the path is read as an SQLite URI parameter
        try:
            self._uri = Path(os.path.abspath(path)).as_uri()
        except OSError as exc:  # the working folder was removed
            raise StoreError(f"{path}: cannot open the store: {exc.strerror}") from exc
        self.layout = self._open_store()

    def _open_store(self) -> int:
        if self._check_file():
            # an existing store is only read here, so that a read-only one can be opened
            with self._connect() as con:
                layout = self._check_schema(con)
            if layout == schema.CURRENT or (layout and self.readonly):
                return layout
            if self.readonly:
                raise StoreError(f"{self.path}: an empty SQLite database, not a model store")
        elif self.readonly:
            raise StoreError(f"{self.path}: no model store here (the file does not exist)")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise StoreError(
                f"{self.path}: cannot create the store's folder: {exc.strerror or exc}"
            ) from exc
        try:
            return self._create_or_upgrade()
        except StoreError:
            if not self.path.exists() or _may_write(self.path):
                raise
            with self._connect() as con:  # an older store the user may not write: read it
                return self._check_schema(con)

    def _create_or_upgrade(self) -> int:
        with self._connect(mode="rwc") as con:
            # a new store: WAL first (it cannot change inside a transaction), then the tables
            # under the write lock, so that processes creating the store at once agree
            con.execute("PRAGMA journal_mode=WAL")
            with self._transaction(con):
                layout = self._check_schema(con)
                if layout == 0:
                    con.execute(f"PRAGMA application_id={schema.APP_ID}")
                    for sql in schema.create_statements("sqlite"):
                        con.execute(sql)
                elif layout < schema.CURRENT:
                    schema.migrate(con.execute, layout, "?")
        return schema.CURRENT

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

    def _check_schema(self, con: sqlite3.Connection) -> int:
        """The schema version of the store in ``con``, 0 if the database is empty; StoreError
        if it is some other database, a newer store, or not a database at all."""
        try:
            app = con.execute("PRAGMA application_id").fetchone()[0]
            tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master")}
            if not tables and app == 0:
                return 0
            columns = tuple(r[1] for r in con.execute("PRAGMA table_info(models)"))
            versions = (
                con.execute("SELECT version FROM schema_version").fetchall()
                if "schema_version" in tables
                else None
            )
        except sqlite3.Error as exc:
            why = _reason(exc, self.timeout)
            if str(exc) == why:  # no better explanation: most likely not a store at all
                why = f"not a model store or corrupt ({why})"
            raise StoreError(f"{self.path}: {why}") from exc
        if app not in (0, schema.APP_ID):
            raise StoreError(f"{self.path}: an SQLite database, but not a model store")
        if versions is None:
            if columns == schema.V1_COLUMNS:
                return 1
            raise StoreError(f"{self.path}: an SQLite database, but not a model store")
        found = versions[0][0] if len(versions) == 1 else None
        if isinstance(found, bool) or not isinstance(found, int) or found < 2:
            raise StoreError(
                f"{self.path}: a damaged model store: its schema_version table holds "
                f"{len(versions)} rows, not one version number"
            )
        if found > schema.CURRENT:
            raise StoreError(f"{self.path}: {schema.newer_message(found)}")
        if columns != schema.COLUMNS:
            raise StoreError(f"{self.path}: a damaged model store: its table has other columns")
        return found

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

    # ------------------------------------------------------------------ writing

    @contextmanager
    def write(self, furniture_id: str) -> Iterator[_Writer]:
        # SQLite has one write lock for the whole file: holding it holds every furniture
        with self._connect("rw") as con, self._transaction(con):
            yield _Writer(con, furniture_id)

    def delete(self, furniture_id: str, version: int | None) -> int:
        with self._connect("rw") as con:
            if version is None:
                cur = con.execute("DELETE FROM models WHERE furniture_id = ?", (furniture_id,))
            else:
                cur = con.execute(
                    "DELETE FROM models WHERE furniture_id = ? AND version = ?",
                    (furniture_id, version),
                )
            return int(cur.rowcount)

    # ------------------------------------------------------------------ reading

    @property
    def _extra(self) -> str:
        """The columns of schema 2, or what an older store holds instead."""
        return ", ".join(schema.ADDED_IN_2) if self.layout >= 2 else "NULL, NULL, NULL, NULL"

    @property
    def _entry(self) -> str:
        return f"furniture_id, version, kind, created, note, typeof(model), {self._extra}"

    @property
    def _model_cols(self) -> str:
        return "version, kind, model, " + ("digest" if self.layout >= 2 else "NULL")

    def latest(self, furniture_id: str) -> Row | None:
        with self._connect() as con:
            return con.execute(
                f"SELECT {self._model_cols} FROM models WHERE furniture_id = ? AND {_INT} "
                "ORDER BY version DESC LIMIT 1",
                (furniture_id,),
            ).fetchone()

    def only_damaged(self, furniture_id: str) -> bool:
        return self.contains(furniture_id)  # asked when latest() found no whole number

    def version(self, furniture_id: str, version: int) -> Row | None:
        with self._connect() as con:
            return con.execute(
                f"SELECT {self._model_cols} FROM models WHERE furniture_id = ? AND version = ?",
                (furniture_id, version),
            ).fetchone()

    def history(self, furniture_id: str) -> list[Row]:
        with self._connect() as con:
            return con.execute(
                f"SELECT {self._entry} FROM models WHERE furniture_id = ? "
                f"ORDER BY NOT {_INT}, version",
                (furniture_id,),
            ).fetchall()

    def latest_entries(self) -> list[Row]:
        with self._connect() as con:
            rows = con.execute(
                f"SELECT {self._entry} FROM models AS m WHERE version = (SELECT MAX(version) "
                f"FROM models WHERE furniture_id = m.furniture_id AND {_INT}) "
                "ORDER BY furniture_id"
            ).fetchall()
            # rows whose version is no number at all cannot be ordered: named, not listed
            rows += con.execute(
                f"SELECT {self._entry} FROM models WHERE NOT {_INT} ORDER BY furniture_id"
            ).fetchall()
        return rows

    def ids(self, limit: int | None) -> list[Any]:
        with self._connect() as con:
            return [
                r[0]
                for r in con.execute(
                    "SELECT DISTINCT furniture_id FROM models ORDER BY furniture_id LIMIT ?",
                    (-1 if limit is None else limit,),
                )
            ]

    def count(self) -> int:
        with self._connect() as con:
            return int(con.execute("SELECT COUNT(DISTINCT furniture_id) FROM models").fetchone()[0])

    def contains(self, furniture_id: str) -> bool:
        with self._connect() as con:
            return (
                con.execute(
                    "SELECT 1 FROM models WHERE furniture_id = ? LIMIT 1", (furniture_id,)
                ).fetchone()
                is not None
            )

    def records(self, furniture_id: str, after: int, limit: int) -> list[Row]:
        extra = ", ".join(schema.ADDED_IN_2) if self.layout >= 2 else "rowid, NULL, NULL, NULL"
        with self._connect() as con:
            rows = con.execute(
                f"SELECT furniture_id, version, kind, created, note, model, {extra} FROM models "
                f"WHERE furniture_id = ? AND {_INT} AND version > ? ORDER BY version LIMIT ?",
                (furniture_id, after, limit),
            ).fetchall()
        if self.layout >= 2:
            return rows
        out = []
        for fid, version, kind, created, note, model, rowid, *_ in rows:
            d = schema.digest(model)
            rid = schema.legacy_record_id(rowid, (fid, version, created, d))
            out.append((fid, version, kind, created, note, model, None, None, d, rid))
        return out

    def close(self) -> None:
        """Nothing to close: each operation opens its own connection."""
