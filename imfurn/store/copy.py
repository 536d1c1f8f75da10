"""Copy a model store's versions into another (``imfurn store copy SRC DST``): a robot's SQLite
store into the fleet's PostgreSQL server, or back.

A version is identified across stores by its ``record_id`` (given once, when the version is
first stored; see :func:`imfurn.store.schema.new_record_id`) and checked by its ``digest``
(SHA-256 of the model's JSON), never by its number: two robots' stores both hold a version 1 of
``kitchen/drawer`` that are different teachings.  So the copy is idempotent: a version whose
record id the destination already holds is left alone, and running the copy again copies
nothing.  A copied version keeps its number when it is above every version of that furniture
in the destination (always, into an empty store: a round trip gives the same numbers), else it
becomes the destination's next version; everything else — model text byte for byte, kind,
note, robot, times, digest, record id — is kept.

Each furniture is copied in batches of ``batch`` versions, each batch one transaction under
the furniture's write lock, so writers may go on meanwhile and an interrupted copy leaves whole
versions only (run it again to finish).  Rows the source holds damaged (see
:meth:`~imfurn.store.ModelStore.scan`) are reported, not copied; models are copied as they
are, not validated again (``get`` checks them on either side).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

from imfurn.errors import InputError
from imfurn.store import schema
from imfurn.store.backend import Record, Row, chunks
from imfurn.store.checks import MAX_VERSION, _bad_char, _name, _show

if TYPE_CHECKING:
    from imfurn.store import ModelStore


@dataclass
class CopyReport:
    """What a copy did: versions ``copied`` (``renumbered`` of them under another number),
    versions the destination already had (``present``), the ``furniture`` ids seen, and a
    description of each source row that was not copied (``skipped``)."""

    copied: int = 0
    renumbered: int = 0
    present: int = 0
    furniture: int = 0
    skipped: list[str] = field(default_factory=list)


def _record(row: Row) -> Record | str:
    """The record of a source row, or why it cannot be copied."""
    fid, version, kind, created, note, model, robot, taught_at, digest, rid = row
    texts = {"kind": kind, "created": created, "note": note, "model": model, "record_id": rid}
    texts |= {k: v for k, v in (("robot", robot), ("taught_at", taught_at)) if v is not None}
    where = f"furniture {_name(fid)} version {version}"
    for name, value in texts.items():
        if not isinstance(value, str):
            return f"{where} is damaged: {name} is {_show(value)}, not text"
        if "\x00" in value or _bad_char(value, controls=False):
            return f"{where} cannot be copied: its {name} is not text every store can hold"
    if digest != schema.digest(model):
        return f"{where} is damaged: the model is not the one its digest names"
    return Record(fid, version, kind, created, note, model, robot, taught_at, digest, rid)


def copy_store(src: ModelStore, dst: ModelStore, *, batch: int = 100) -> CopyReport:
    """Copy every version of ``src`` that ``dst`` does not hold yet; ``dst`` is created if
    needed, ``src`` only read."""
    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
        raise InputError(f"must be a whole number from 1, got {batch!r}", field="batch")
    dst._writable()
    report = CopyReport()
    for fid in src.backend.ids(None):
        report.furniture += 1
        if not isinstance(fid, str) or "\x00" in fid or _bad_char(fid, controls=False):
            report.skipped.append(f"furniture {_show(fid)} cannot be copied: its id is not text")
            continue
        entries, damaged = src.scan(fid)
        report.skipped += damaged
        sound = {e.version for e in entries}
        for rows in chunks(src.backend, fid, batch):
            records = []
            for row in rows:
                if row[1] not in sound:
                    continue  # damaged: reported by the scan
                rec = _record(row)
                (records if isinstance(rec, Record) else report.skipped).append(rec)
            if records:
                _merge(dst, fid, records, report)
    return report


def _merge(dst: ModelStore, fid: str, records: list[Record], report: CopyReport) -> None:
    with dst.backend.write(fid) as w:
        known, last = w.known(), w.last()
        for rec in records:
            if rec.record_id in known:
                version, digest = known[rec.record_id]
                if digest == rec.digest:
                    report.present += 1
                else:
                    report.skipped.append(
                        f"furniture {_name(fid)} version {rec.version} is not copied: "
                        f"{dst.name} holds another model under its record id (version {version})"
                    )
                continue
            version = rec.version if rec.version > last else last + 1
            if version > MAX_VERSION:
                report.skipped.append(
                    f"furniture {_name(fid)} version {rec.version} is not copied: "
                    f"{dst.name} has reached the largest version number"
                )
                continue
            w.insert(replace(rec, version=version))
            known[rec.record_id] = (version, rec.digest)
            last = version
            report.copied += 1
            report.renumbered += version != rec.version
