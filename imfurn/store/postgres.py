"""The model store on a PostgreSQL server (psycopg 3), for a fleet of robots writing at once.

Location: a libpq URL, ``postgresql://user[:password]@host[:port]/dbname`` (``postgres://``
too), with any libpq parameter in the query: ``?host=/run/postgresql`` for a Unix socket,
``?options=-csearch_path%3Dimfurn`` for a schema of its own, ``sslmode=...``.  A password may
also come from ``PGPASSWORD`` or ``~/.pgpass``, as for every libpq client; messages show the
URL with its password replaced by ``***``.

The store's tables live in the connection's current schema (the first of its ``search_path``);
an empty schema becomes a store on first use, one holding other tables is refused.

Versions: a write runs in one transaction that first takes a transaction-scoped advisory lock
on the furniture id (class :data:`~imfurn.store.schema.APP_ID`, key ``hashtext(id)``), then reads
the highest version and inserts the next.  A lock rather than "unique constraint and retry":
the first version of a new furniture has no row to lock, and eight robots re-teaching the
same furniture would otherwise retry each other in a loop; the lock serialises only writers
of the same furniture, never readers, and the server releases it when the transaction ends,
whether committed, rolled back or its client killed.  The primary key (furniture_id, version)
stays as the guarantee that no number is ever given twice.

Each store keeps one connection (opened lazily, again after a fork, and again when the server
dropped it); operations from several threads take turns on it.  A read that finds its
connection gone is retried once on a new one; a write never is (it may have committed).
"""

from __future__ import annotations

import math
import os
import re
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any
from urllib.parse import parse_qsl, urlencode, urlsplit, urlunsplit

from imfurn.errors import InputError, StoreError
from imfurn.store import schema
from imfurn.store.backend import Record, Row

_C = 'COLLATE "C"'  # code-point order, as SQLite's, whatever the database's collation
_LOCK = f"SELECT pg_advisory_xact_lock({schema.APP_ID}, hashtext(%s))"
_STORE_LOCK = f"SELECT pg_advisory_xact_lock({schema.APP_ID}, 0)"


def is_postgres_url(text: str) -> bool:
    return text.startswith(("postgresql://", "postgres://"))


def redact(url: str) -> str:
    """``url`` without its password (in the user part or the query)."""
    parts = urlsplit(url)
    netloc = parts.netloc
    user, at, host = netloc.rpartition("@")
    if at and ":" in user:
        netloc = f"{user.split(':', 1)[0]}:***@{host}"
    query = parts.query
    if "password" in query:
        pairs = parse_qsl(query, keep_blank_values=True)
        query = urlencode([(k, "***" if k == "password" else v) for k, v in pairs], safe="/*")
    return urlunsplit((parts.scheme, netloc, parts.path, query, parts.fragment))


def _psycopg() -> Any:
    try:
        import psycopg
    except ImportError as exc:
        raise StoreError(
            "a PostgreSQL store needs the psycopg driver: pip install 'imfurn[postgres]'"
        ) from exc
    return psycopg


def _one_line(text: str) -> str:
    return re.sub(r"\s+", " ", text).strip()


def _connect_reason(exc: Exception) -> str:
    """What a failed connection means, and what to do."""
    text = _one_line(str(exc))
    low = text.lower()
    if (
        "password authentication failed" in low
        or "no password supplied" in low
        or ("role" in low and "does not exist" in low)
    ):
        return (
            f"the server refused the login ({text}): check the user and password in the URL, "
            "PGPASSWORD or ~/.pgpass"
        )
    if "database" in low and "does not exist" in low:
        return (
            f"{text}: create it (createdb NAME, or CREATE DATABASE) or fix the database name "
            "in the URL"
        )
    if any(w in low for w in ("refused", "no such file", "timeout", "timed out", "translate")):
        return (
            f"cannot reach the server ({text}): is PostgreSQL running there and accepting "
            "connections? check the host and port in the URL"
        )
    return f"cannot connect to the server: {text}"


def _reason(exc: Exception, timeout: float) -> str:
    """What an error of a connected session means for the user of a store."""
    state = getattr(exc, "sqlstate", None) or ""
    text = _one_line(str(exc))
    if state == "55P03":
        return f"the store stayed busy (locked by another writer) for more than {timeout:g} s"
    if state == "25006":
        return "the store is read-only (the session or server allows no writes)"
    if state == "42501":
        return (
            f"no permission ({text}): ask the database's owner for the rights on the store's "
            "schema and tables"
        )
    if state == "53100":
        return "the server's disk is full"
    if not state or state.startswith(("08", "57P")):
        return (
            f"lost the connection to the server ({text}): the operation was stored whole or "
            "not at all; check the server, then see `imfurn store history` and retry"
        )
    return text


class _Writer:
    def __init__(self, con: Any, furniture_id: str) -> None:
        self.con, self.fid = con, furniture_id

    def last(self) -> int:
        row = self.con.execute(
            "SELECT MAX(version) FROM models WHERE furniture_id = %s", (self.fid,)
        ).fetchone()
        return int(row[0] or 0)

    def known(self) -> dict[str, tuple[int, str | None]]:
        rows = self.con.execute(
            "SELECT record_id, version, digest FROM models WHERE furniture_id = %s", (self.fid,)
        )
        return {r[0]: (r[1], r[2]) for r in rows}

    def insert(self, r: Record) -> None:
        self.con.execute(
            "INSERT INTO models VALUES (%s, %s, %s, %s, %s, %s, %s, %s, %s, %s)",
            (r.furniture_id, r.version, r.kind, r.created, r.note, r.model, r.robot,
             r.taught_at, r.digest, r.record_id),
        )  # fmt: skip


class PostgresBackend:
    """A schema of a PostgreSQL database as a model store."""

    def __init__(self, url: str, *, timeout: float, readonly: bool) -> None:
        self._pg = _psycopg()
        self.name = redact(url)
        try:
            params = self._pg.conninfo.conninfo_to_dict(url)
        except self._pg.Error as exc:
            raise InputError(
                f"not a valid PostgreSQL URL: {_one_line(str(exc))}", source=self.name
            ) from None
        self.url, self.timeout, self.readonly = url, timeout, readonly
        self._kwargs: dict[str, Any] = {"autocommit": True}
        if "connect_timeout" not in params:
            self._kwargs["connect_timeout"] = max(2, math.ceil(min(timeout, 3600)))
        if "application_name" not in params:
            self._kwargs["application_name"] = "imfurn"
        self._con: Any = None
        self._pid = 0
        self._lock = threading.RLock()
        self.layout = 0
        self.layout = self._open_store()

    # ------------------------------------------------------------------ connection

    def _fail(self, why: str) -> StoreError:
        return StoreError(f"{self.name}: {why}")

    def _connection(self) -> tuple[Any, bool]:
        """The store's connection and whether it was just opened."""
        con = self._con
        if con is not None and self._pid == os.getpid() and not con.closed and not con.broken:
            return con, False
        if con is not None and self._pid == os.getpid():
            self._drop()
        # after a fork the parent's connection is left alone: closing it would end the
        # parent's session (psycopg does not close it when it is collected in the child)
        try:
            con = self._pg.connect(self.url, **self._kwargs)
        except self._pg.Error as exc:
            raise self._fail(_connect_reason(exc)) from exc
        try:
            wait = max(1, round(self.timeout * 1000))  # 0 would mean "wait for ever"
            con.execute(f"SET lock_timeout = {wait}")
            if self.readonly:
                con.execute("SET default_transaction_read_only = on")
        except self._pg.Error as exc:
            con.close()
            raise self._fail(_reason(exc, self.timeout)) from exc
        self._con, self._pid = con, os.getpid()
        return con, True

    def _drop(self) -> None:
        con, self._con = self._con, None
        if con is not None and self._pid == os.getpid():
            try:
                con.close()
            except self._pg.Error:
                pass

    def _run(self, work: Callable[[Any], Any], *, write: bool = False) -> Any:
        """``work(connection)`` in one transaction; StoreError on any failure."""
        with self._lock:
            for attempt in (0, 1):
                con, fresh = self._connection()
                try:
                    with con.transaction():
                        return work(con)
                except self._pg.Error as exc:
                    lost = con.closed or con.broken
                    if lost:
                        self._drop()
                    if lost and not (write or fresh or attempt):
                        continue  # a read on a connection the server dropped meanwhile
                    raise self._fail(_reason(exc, self.timeout)) from exc
        raise AssertionError("unreachable")

    def close(self) -> None:
        with self._lock:
            self._drop()

    # ------------------------------------------------------------------ the schema

    def _open_store(self) -> int:
        layout = self._run(self._check_schema)
        if layout == schema.CURRENT or (layout and self.readonly):
            return layout
        if self.readonly:
            raise self._fail("no model store in this database (its schema holds no tables)")
        return self._run(self._create_or_upgrade, write=True)

    def _create_or_upgrade(self, con: Any) -> int:
        con.execute(_STORE_LOCK)  # processes creating or upgrading the store at once agree
        layout = self._check_schema(con)
        if layout == 0:
            for sql in schema.create_statements("postgresql"):
                con.execute(sql)
        elif layout < schema.CURRENT:
            schema.migrate(con.execute, layout, "%s")
        return schema.CURRENT

    def _check_schema(self, con: Any) -> int:
        where = con.execute("SELECT current_schema()").fetchone()[0]
        if where is None:
            raise self._fail(self._no_schema(con))
        tables = {
            r[0]
            for r in con.execute(
                "SELECT table_name FROM information_schema.tables WHERE table_schema = %s",
                (where,),
            )
        }
        if not tables:
            return 0
        columns = tuple(
            r[0]
            for r in con.execute(
                "SELECT column_name FROM information_schema.columns WHERE table_schema = %s "
                "AND table_name = 'models' ORDER BY ordinal_position",
                (where,),
            )
        )
        if "schema_version" not in tables:
            if tables == {"models"} and columns == schema.V1_COLUMNS:
                return 1
            shown = ", ".join(sorted(tables)[:3]) + (", ..." if len(tables) > 3 else "")
            raise self._fail(
                f"a PostgreSQL database, but not a model store (schema {where!r} holds other "
                f"tables: {shown}); give the store a database or a schema of its own"
            )
        versions = con.execute("SELECT version FROM schema_version").fetchall()
        if len(versions) != 1:
            raise self._fail(
                f"a damaged model store: its schema_version table holds {len(versions)} rows, "
                "not one version number"
            )
        found = versions[0][0]
        if found > schema.CURRENT:
            raise self._fail(schema.newer_message(found))
        if columns != schema.COLUMNS:
            raise self._fail("a damaged model store: its models table has other columns")
        return found

    def _no_schema(self, con: Any) -> str:
        """Why the session has no current schema: none of its search_path exists, or the
        user may not use the one that does."""
        path, user = con.execute("SELECT current_setting('search_path'), current_user").fetchone()
        names = [n.strip().strip('"') for n in path.split(",")]
        names = [user if n == "$user" else n for n in names if n]
        found = con.execute(
            "SELECT nspname FROM pg_namespace WHERE nspname = ANY(%s) ORDER BY 1", (names,)
        ).fetchall()
        if found:
            return (
                f"no permission to use schema {found[0][0]!r}: ask the database's owner to "
                f"GRANT USAGE, CREATE ON SCHEMA {found[0][0]} TO {user}"
            )
        return (
            f"no schema to keep the store in: none of the search_path ({path}) exists; "
            "create it or fix options=-csearch_path in the URL"
        )

    # ------------------------------------------------------------------ writing

    @contextmanager
    def write(self, furniture_id: str) -> Iterator[_Writer]:
        with self._lock:
            con, _ = self._connection()
            try:
                with con.transaction():
                    con.execute(_LOCK, (furniture_id,))
                    yield _Writer(con, furniture_id)
            except self._pg.Error as exc:
                if con.closed or con.broken:
                    self._drop()
                raise self._fail(_reason(exc, self.timeout)) from exc

    def delete(self, furniture_id: str, version: int | None) -> int:
        if "\x00" in furniture_id:  # PostgreSQL text holds no NUL: no such row
            return 0
        if version is None:
            sql, args = "DELETE FROM models WHERE furniture_id = %s", (furniture_id,)
        else:
            sql = "DELETE FROM models WHERE furniture_id = %s AND version = %s"
            args = (furniture_id, version)
        return self._run(lambda con: int(con.execute(sql, args).rowcount), write=True)

    # ------------------------------------------------------------------ reading

    @property
    def _extra(self) -> str:
        """The columns of schema 2, or what an older store holds instead."""
        return ", ".join(schema.ADDED_IN_2) if self.layout >= 2 else "NULL, NULL, NULL, NULL"

    @property
    def _entry(self) -> str:
        return f"furniture_id, version, kind, created, note, 'text', {self._extra}"

    @property
    def _model(self) -> str:
        return "version, kind, model, " + ("digest" if self.layout >= 2 else "NULL")

    def _all(self, sql: str, args: tuple = ()) -> list[Row]:
        return self._run(lambda con: con.execute(sql, args).fetchall())

    def _one(self, sql: str, args: tuple = ()) -> Row | None:
        return self._run(lambda con: con.execute(sql, args).fetchone())

    def latest(self, furniture_id: str) -> Row | None:
        if "\x00" in furniture_id:
            return None
        return self._one(
            f"SELECT {self._model} FROM models WHERE furniture_id = %s "
            "ORDER BY version DESC LIMIT 1",
            (furniture_id,),
        )

    def only_damaged(self, furniture_id: str) -> bool:
        return False  # the server keeps every version a whole number

    def version(self, furniture_id: str, version: int) -> Row | None:
        if "\x00" in furniture_id:
            return None
        return self._one(
            f"SELECT {self._model} FROM models WHERE furniture_id = %s AND version = %s",
            (furniture_id, version),
        )

    def history(self, furniture_id: str) -> list[Row]:
        if "\x00" in furniture_id:
            return []
        return self._all(
            f"SELECT {self._entry} FROM models WHERE furniture_id = %s ORDER BY version",
            (furniture_id,),
        )

    def latest_entries(self) -> list[Row]:
        return self._all(
            f"SELECT * FROM (SELECT DISTINCT ON (furniture_id) {self._entry} FROM models "
            f"ORDER BY furniture_id, version DESC) AS latest ORDER BY furniture_id {_C}"
        )

    def ids(self, limit: int | None) -> list[Any]:
        return [
            r[0]
            for r in self._all(
                f"SELECT DISTINCT furniture_id {_C} FROM models ORDER BY 1 LIMIT %s", (limit,)
            )
        ]

    def count(self) -> int:
        return int(self._one("SELECT COUNT(DISTINCT furniture_id) FROM models")[0])

    def contains(self, furniture_id: str) -> bool:
        if "\x00" in furniture_id:
            return False
        return (
            self._one("SELECT 1 FROM models WHERE furniture_id = %s LIMIT 1", (furniture_id,))
            is not None
        )

    def records(self, furniture_id: str, after: int, limit: int) -> list[Row]:
        extra = self._extra if self.layout >= 2 else "ctid::text, NULL, NULL, NULL"
        rows = self._all(
            f"SELECT furniture_id, version, kind, created, note, model, {extra} FROM models "
            "WHERE furniture_id = %s AND version > %s ORDER BY version LIMIT %s",
            (furniture_id, after, limit),
        )
        if self.layout >= 2:
            return rows
        out = []
        for fid, version, kind, created, note, model, key, *_ in rows:
            d = schema.digest(model)
            rid = schema.legacy_record_id(key, (fid, version, created, d))
            out.append((fid, version, kind, created, note, model, None, None, d, rid))
        return out
