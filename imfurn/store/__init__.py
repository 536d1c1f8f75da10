"""A database of IM-models, keyed by furniture id, with a version per re-teaching.

The paper registers every taught piece of furniture in a database so that the robot can look it
up again.  :class:`ModelStore` keeps one row per version of a furniture's model: the model as its
JSON (which holds the front board and its appearance patch, ``board.appearance_png``), which
robot taught it and when, a digest of the model and the version's identity across stores.
Re-teaching a furniture adds a version; lookups give the latest unless a version is asked for.

Back ends, chosen by the location, with the same API and guarantees:

* an SQLite file (:mod:`imfurn.store.sqlite`, the embedded default): a path (``models.db``) or
  an SQLite URL (``sqlite:///models.db``, ``sqlite:////abs/path/models.db``);
* a PostgreSQL server (:mod:`imfurn.store.postgres`, ``pip install 'imfurn[postgres]'``) that
  the robots of a fleet share: ``postgresql://user@host:port/dbname`` or any libpq URL.

Versions are assigned inside one transaction per write, under a lock (SQLite's write lock, a
PostgreSQL advisory lock on the furniture), so concurrent writers never share nor skip a
number; a writer that dies mid-write leaves nothing behind.  The schema is versioned
(:mod:`imfurn.store.schema`): an older store is upgraded when opened for writing, a newer one
refused.  :func:`~imfurn.store.copy.copy_store` moves versions between stores.

What is allowed:

* a **furniture id** (:func:`check_furniture_id`) is 1 to :data:`MAX_ID_LENGTH` characters of
  text, not blank, without control characters or line breaks; anything else, ``/`` included,
  is allowed (``kitchen/drawer-1``).  Lookups accept any text id, so ids stored before these
  rules stay reachable.
* a **note** is at most :data:`MAX_NOTE_LENGTH` characters on one line; a **robot** one line of
  1 to :data:`MAX_ID_LENGTH` characters; **taught_at** a datetime or ISO 8601 text.
* a **version** is a whole number from 1 to :data:`MAX_VERSION` (SQLite's largest integer).

Text given to the store must be valid Unicode: a string holding a byte that was not UTF-8 (a
command-line argument in another encoding arrives as ``"\\udcff"``) is an
:class:`~imfurn.errors.InputError` naming the field.  A database that is not a store, a corrupt
one, an unreachable server, or a row changed behind the store's back (a version that is not a
number, a model that is not JSON, not a valid IM-model or not the one its digest names, a NULL)
gives :class:`~imfurn.errors.StoreError` naming the store, the furniture and the version;
:meth:`ModelStore.scan` lists the sound rows and describes the damaged ones (``list`` checks
each latest row's columns, ``get`` also the model itself).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from pydantic import ValidationError

from imfurn._files import loads_json
from imfurn.errors import FormatError, InputError, StoreError
from imfurn.models import IMModel
from imfurn.store import schema
from imfurn.store.backend import Backend, Record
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
    _show,
    check_furniture_id,
    check_robot,
    check_taught_at,
    check_version,
    store_path,
)
from imfurn.store.copy import CopyReport, copy_store

__all__ = [
    "MAX_ID_LENGTH",
    "MAX_NOTE_LENGTH",
    "MAX_VERSION",
    "CopyReport",
    "ModelStore",
    "StoreEntry",
    "check_furniture_id",
    "check_version",
    "copy_store",
    "store_path",
]

_MAX_SHOWN = 5  # damaged rows / known ids named in one message
_MAX_TIMEOUT = 2_000_000  # seconds; SQLite keeps its busy timeout in int milliseconds


@dataclass(frozen=True)
class StoreEntry:
    """One stored version: which furniture, which version, its kind, when and why; which
    robot taught it and when (None: not known); ``digest`` (SHA-256 of the model's JSON) and
    ``record_id`` (the version's identity in every store it is copied to; None for a read-only
    store of schema 1)."""

    furniture_id: str
    version: int
    kind: str
    created: str
    note: str
    robot: str | None = None
    taught_at: str | None = None
    digest: str | None = None
    record_id: str | None = None


class ModelStore:
    """IM-models in an SQLite file or on a PostgreSQL server (created on first use unless
    ``readonly``).

    ``readonly=True``: the store must exist; it is only read, never created or changed
    (:meth:`put` and :meth:`delete` are refused).  ``timeout``: seconds a write waits for
    another writer before it gives up with a StoreError (and, on PostgreSQL, how long to try
    to connect).  ``path`` is the SQLite file (None on PostgreSQL); ``name`` the store as
    messages name it (a PostgreSQL URL without its password).
    """

    def __init__(
        self, location: str | Path, *, timeout: float = 30.0, readonly: bool = False
    ) -> None:
        from imfurn.store import postgres

        text = str(location)
        is_pg = isinstance(location, str) and postgres.is_postgres_url(text)
        self.path: Path | None = None if is_pg else store_path(location)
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
        if self.path is None:
            self.backend: Backend = postgres.PostgresBackend(
                text, timeout=self.timeout, readonly=self.readonly
            )
        else:
            from imfurn.store.sqlite import SQLiteBackend

            self.backend = SQLiteBackend(self.path, timeout=self.timeout, readonly=self.readonly)
        self.name = self.backend.name

    def close(self) -> None:
        """Close the store's connection (PostgreSQL); it is opened again when needed."""
        self.backend.close()

    def __enter__(self) -> ModelStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _writable(self) -> None:
        if self.readonly:
            raise StoreError(f"{self.name}: opened read-only; cannot change the store")
        if self.backend.layout < schema.CURRENT:
            raise StoreError(
                f"{self.name}: a store of schema version {self.backend.layout} that could not "
                f"be upgraded to {schema.CURRENT} (no permission to write it?); it can be read "
                "but not changed"
            )

    # ------------------------------------------------------------------ writing

    def put(
        self,
        furniture_id: str,
        model: IMModel,
        *,
        note: str = "",
        robot: str | None = None,
        taught_at: datetime | str | None = None,
    ) -> int:
        """Store ``model`` as the next version of ``furniture_id``; returns that version.

        The id must pass :func:`check_furniture_id`; the note is at most
        :data:`MAX_NOTE_LENGTH` characters on one line.  ``robot`` and ``taught_at`` say which
        robot taught the model and when; by default they are read from the model's
        ``provenance`` (``robot``: the taught robot's spec, ``taught_at``), else left unknown.
        """
        self._writable()
        furniture_id = check_furniture_id(furniture_id)
        note = _check_text(note, "note", MAX_NOTE_LENGTH)
        if not isinstance(model, IMModel):
            raise InputError(f"expected an IMModel, got {type(model).__name__}", field="model")
        kind = _check_text(model.kind, "model.kind", MAX_ID_LENGTH)
        robot, taught_at = _teaching(model, robot, taught_at)
        try:
            text = model.model_dump_json()
        except ValueError as exc:  # e.g. a string holding a byte that was not UTF-8
            raise InputError(f"cannot be stored as JSON: {exc}", field="model") from exc
        created = datetime.now(UTC).isoformat(timespec="milliseconds")
        digest, record_id = schema.digest(text) or "", schema.new_record_id()
        with self.backend.write(furniture_id) as w:
            version = w.last() + 1
            if version > MAX_VERSION:
                raise StoreError(
                    f"{self.name}: furniture {_name(furniture_id)} has reached "
                    f"the largest version number {MAX_VERSION}"
                )
            w.insert(
                Record(furniture_id, version, kind, created, note, text, robot, taught_at,
                       digest, record_id)
            )  # fmt: skip
        return version

    def delete(self, furniture_id: str, version: int | None = None) -> int:
        """Remove one version, or every version when ``version`` is None; returns how many."""
        self._writable()
        furniture_id = _lookup_id(furniture_id)
        if version is not None:
            version = check_version(version)
        return self.backend.delete(furniture_id, version)

    # ------------------------------------------------------------------ reading

    def get(self, furniture_id: str, version: int | None = None) -> IMModel:
        """The model of ``furniture_id`` (its latest version unless ``version`` is given)."""
        furniture_id = _lookup_id(furniture_id)
        if version is None:
            row = self.backend.latest(furniture_id)
            if row is None and self.backend.only_damaged(furniture_id):
                raise StoreError(
                    f"{self.name}: furniture {_name(furniture_id)} has only damaged "
                    "versions (not whole numbers); see `imfurn store history`"
                )
        else:
            row = self.backend.version(furniture_id, check_version(version))
        if row is None:
            what = (
                _name(furniture_id)
                if version is None
                else f"{_name(furniture_id)} version {version}"
            )
            raise StoreError(f"{self.name}: no model of {what} (stored: {self._known()})")
        return self._model(furniture_id, *row)

    def _model(
        self, furniture_id: str, version: int, kind: object, text: object, digest: object
    ) -> IMModel:
        where = f"{self.name}: the stored model of {_name(furniture_id)} version {version}"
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
        if digest is not None and digest != schema.digest(text):
            raise StoreError(
                f"{where} is damaged: the model is not the one its digest names "
                "(changed behind the store's back)"
            )
        return model

    def _known(self) -> str:
        """The ids of the store, for a message."""
        ids = self.backend.ids(_MAX_SHOWN + 1)
        if not ids:
            return "none"
        count = self.backend.count()
        shown = ", ".join(_name(i) for i in ids[:_MAX_SHOWN])
        return shown + (f" and {count - _MAX_SHOWN} more" if count > _MAX_SHOWN else "")

    def _entry(self, row: tuple) -> StoreEntry | str:
        """The entry of a row, or what is wrong with it."""
        fid, version, kind, created, note, model_type, robot, taught_at, digest, rid = row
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
        problems += [
            f"{name} is {_show(value)}, not text"
            for name, value in (("robot", robot), ("taught_at", taught_at), ("record_id", rid))
            if value is not None and not isinstance(value, str)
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
        digest = digest if isinstance(digest, str) else None
        return StoreEntry(fid, version, kind, created, note, robot, taught_at, digest, rid)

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
                f"{self.name}: "
                + "; ".join(damaged[:_MAX_SHOWN])
                + (f"; and {more} more damaged rows" if more > 0 else "")
            )
        return entries

    def scan(self, furniture_id: str | None = None) -> tuple[list[StoreEntry], list[str]]:
        """What :meth:`list` (or, given an id, :meth:`history`) gives, without the damaged
        rows, and a description of each damaged row (changed behind the store's back), such
        as ``"furniture x version 'abc' is damaged: version is 'abc', not a whole number"``."""
        if furniture_id is not None:
            return self._entries(self.backend.history(_lookup_id(furniture_id)))
        return self._entries(self.backend.latest_entries())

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
        return self.backend.contains(furniture_id)

    def __len__(self) -> int:
        """How many furniture ids are stored."""
        return self.backend.count()


def _teaching(model: IMModel, robot: object, taught_at: object) -> tuple[str | None, str | None]:
    """Which robot taught ``model`` and when: the arguments, else the model's provenance."""
    prov = model.provenance
    if robot is None and prov.get("robot") is not None:
        robot = check_robot(prov["robot"], "model.provenance.robot")
    elif robot is not None:
        robot = check_robot(robot)
    if taught_at is None and prov.get("taught_at") is not None:
        taught_at = check_taught_at(prov["taught_at"], "model.provenance.taught_at")
    elif taught_at is not None:
        taught_at = check_taught_at(taught_at)
    return robot, taught_at  # type: ignore[return-value]
