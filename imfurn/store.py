"""A database of IM-models, keyed by furniture id, with a version per re-teaching.

The paper registers every taught piece of furniture in a database so that the robot can look it
up again.  :class:`ModelStore` keeps them in SQLite (standard library): one row per version of a
furniture's model, the model as its JSON.  Re-teaching a furniture adds a version; lookups give
the latest unless a version is asked for.

Safe under concurrent writers (threads or processes): the database runs in WAL mode, and a
write takes SQLite's write lock (``BEGIN IMMEDIATE``) before it reads the next version number, so
two writers never get the same one; a busy database is waited for (``timeout``) rather than
failing.  A file that is not a store, or a corrupt one, gives :class:`~imfurn.errors.StoreError`.

Locations: a path (``models.db``) or an SQLite URL (``sqlite:///models.db``,
``sqlite:////abs/path/models.db``).
"""

from __future__ import annotations

import sqlite3
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from pydantic import ValidationError

from imfurn.errors import InputError, StoreError
from imfurn.models import IMModel

__all__ = ["ModelStore", "StoreEntry", "store_path"]

_APP_ID = 0x494D4652  # "IMFR": PRAGMA application_id of an imfurn store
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


@dataclass(frozen=True)
class StoreEntry:
    """One stored version: which furniture, which version, its kind, when and why."""

    furniture_id: str
    version: int
    kind: str
    created: str
    note: str


def store_path(location: str | Path) -> Path:
    """The file of a store given as a path or an ``sqlite:///`` URL."""
    text = str(location)
    if "://" in text:
        scheme, _, rest = text.partition("://")
        if scheme != "sqlite":
            raise InputError(
                f"unsupported store URL scheme {scheme!r} (use a path or sqlite:///path)",
                source=text,
            )
        if not rest.startswith("/"):
            raise InputError("an SQLite URL is sqlite:///relative or sqlite:////absolute",
                             source=text)
        return Path(rest[1:])
    return Path(text)


class ModelStore:
    """IM-models in an SQLite file (created on first use)."""

    def __init__(self, location: str | Path, *, timeout: float = 30.0) -> None:
        self.path = store_path(location)
        self.timeout = float(timeout)
        if self.path.exists() and self.path.is_dir():
            raise StoreError(f"{self.path}: is a folder, not a model store")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self._connect() as con:
            try:
                app = con.execute("PRAGMA application_id").fetchone()[0]
                tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master")}
                if app not in (0, _APP_ID) or (tables and "models" not in tables):
                    raise StoreError(f"{self.path}: an SQLite database, but not a model store")
                con.execute("PRAGMA journal_mode=WAL")
                con.execute(f"PRAGMA application_id={_APP_ID}")
                con.execute(_SCHEMA)
            except sqlite3.DatabaseError as exc:
                raise StoreError(f"{self.path}: not a model store or corrupt ({exc})") from exc

    @contextmanager
    def _connect(self) -> Iterator[sqlite3.Connection]:
        try:
            con = sqlite3.connect(self.path, timeout=self.timeout, isolation_level=None)
        except sqlite3.Error as exc:
            raise StoreError(f"{self.path}: cannot open ({exc})") from exc
        try:
            yield con
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"{self.path}: {exc}") from exc
        finally:
            con.close()

    # ------------------------------------------------------------------ writing

    def put(self, furniture_id: str, model: IMModel, *, note: str = "") -> int:
        """Store ``model`` as the next version of ``furniture_id``; returns that version."""
        if not isinstance(furniture_id, str) or not furniture_id.strip():
            raise InputError("must be a non-empty string", field="furniture_id")
        if not isinstance(model, IMModel):
            raise InputError(f"expected an IMModel, got {type(model).__name__}", field="model")
        text = model.model_dump_json()
        created = datetime.now(UTC).isoformat(timespec="milliseconds")
        with self._connect() as con:
            con.execute("BEGIN IMMEDIATE")  # the write lock first: versions never collide
            try:
                row = con.execute(
                    "SELECT COALESCE(MAX(version), 0) FROM models WHERE furniture_id = ?",
                    (furniture_id,),
                ).fetchone()
                version = int(row[0]) + 1
                con.execute(
                    "INSERT INTO models VALUES (?, ?, ?, ?, ?, ?)",
                    (furniture_id, version, model.kind, created, note, text),
                )
                con.execute("COMMIT")
            except BaseException:
                con.execute("ROLLBACK")
                raise
        return version

    def delete(self, furniture_id: str, version: int | None = None) -> int:
        """Remove one version, or every version when ``version`` is None; returns how many."""
        with self._connect() as con:
            if version is None:
                cur = con.execute("DELETE FROM models WHERE furniture_id = ?", (furniture_id,))
            else:
                cur = con.execute(
                    "DELETE FROM models WHERE furniture_id = ? AND version = ?",
                    (furniture_id, int(version)),
                )
            return int(cur.rowcount)

    # ------------------------------------------------------------------ reading

    def get(self, furniture_id: str, version: int | None = None) -> IMModel:
        """The model of ``furniture_id`` (its latest version unless ``version`` is given)."""
        with self._connect() as con:
            if version is None:
                row = con.execute(
                    "SELECT version, model FROM models WHERE furniture_id = ? "
                    "ORDER BY version DESC LIMIT 1",
                    (furniture_id,),
                ).fetchone()
            else:
                row = con.execute(
                    "SELECT version, model FROM models WHERE furniture_id = ? AND version = ?",
                    (furniture_id, int(version)),
                ).fetchone()
        if row is None:
            what = furniture_id if version is None else f"{furniture_id} version {version}"
            known = ", ".join(e.furniture_id for e in self.list()) or "none"
            raise StoreError(f"{self.path}: no model of {what} (stored: {known})")
        try:
            return IMModel.model_validate_json(row[1])
        except ValidationError as exc:
            raise StoreError(
                f"{self.path}: the stored model of {furniture_id} version {row[0]} is invalid: "
                f"{exc.errors()[0]['msg']}"
            ) from exc

    def list(self) -> list[StoreEntry]:
        """The latest version of every furniture, by id."""
        with self._connect() as con:
            rows = con.execute(
                "SELECT furniture_id, version, kind, created, note FROM models AS m "
                "WHERE version = (SELECT MAX(version) FROM models WHERE furniture_id = "
                "m.furniture_id) ORDER BY furniture_id"
            ).fetchall()
        return [StoreEntry(*r) for r in rows]

    def history(self, furniture_id: str) -> list[StoreEntry]:
        """Every version of ``furniture_id``, oldest first."""
        with self._connect() as con:
            rows = con.execute(
                "SELECT furniture_id, version, kind, created, note FROM models "
                "WHERE furniture_id = ? ORDER BY version",
                (furniture_id,),
            ).fetchall()
        return [StoreEntry(*r) for r in rows]

    def __contains__(self, furniture_id: object) -> bool:
        return isinstance(furniture_id, str) and bool(self.history(furniture_id))

    def __len__(self) -> int:
        return len(self.list())
