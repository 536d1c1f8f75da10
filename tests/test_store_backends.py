"""The model store's API, schema, copy and command on both back ends: every test runs on an
SQLite file and on a PostgreSQL server (``store_url``, tests/conftest.py)."""

from __future__ import annotations

import threading
from datetime import datetime, timedelta, timezone

import numpy as np
import pytest

from imfurn.cli import main
from imfurn.errors import InputError, StoreError
from imfurn.model.build import build_model
from imfurn.models import IMModel
from imfurn.sim import simulate_session
from imfurn.store import MAX_VERSION, ModelStore, copy_store, schema

from .postgres_fixture import raw_sql

V1_TABLE = (
    "CREATE TABLE models (furniture_id TEXT NOT NULL, version INTEGER NOT NULL, "
    "kind TEXT NOT NULL, created TEXT NOT NULL, note TEXT NOT NULL DEFAULT '', "
    "model TEXT NOT NULL, PRIMARY KEY (furniture_id, version))"
)


@pytest.fixture(scope="module")
def model() -> IMModel:
    session, _ = simulate_session("drawer", seed=4)
    return build_model(session)


def _variant(model: IMModel, i: int) -> IMModel:
    return model.model_copy(update={"provenance": {**model.provenance, "teaching": i}})


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1, err
    return err


def test_versions_lookup_and_teaching(store_url, model) -> None:
    store = ModelStore(store_url)
    assert len(store) == 0 and "kitchen/drawer-1" not in store
    assert model.board.appearance_png  # the patch travels inside the model
    assert store.put("kitchen/drawer-1", model) == 1
    when = datetime(2026, 3, 1, 14, 5, tzinfo=timezone(timedelta(hours=1)))
    again = _variant(model, 2)
    assert store.put("kitchen/drawer-1", again, note="re-taught", robot="tiago-2", taught_at=when)
    assert store.put("office/cabinet", model, taught_at="2026-02-01T08:00:00") == 1
    assert store.get("kitchen/drawer-1").provenance["teaching"] == 2
    first = store.get("kitchen/drawer-1", version=1)
    assert "teaching" not in first.provenance
    assert first.board.appearance_png == model.board.appearance_png
    assert np.allclose(first.articulation.axis, model.articulation.axis)
    hist = store.history("kitchen/drawer-1")
    assert [e.version for e in hist] == [1, 2] and hist[1].note == "re-taught"
    assert hist[0].robot == model.provenance["robot"] and hist[0].taught_at is None
    assert hist[1].robot == "tiago-2" and hist[1].taught_at == "2026-03-01T13:05:00.000+00:00"
    assert hist[0].digest == schema.digest(model.model_dump_json())
    assert hist[0].record_id != hist[1].record_id and hist[0].created <= hist[1].created
    listed = ModelStore(store_url, readonly=True).list()
    assert [(e.furniture_id, e.version) for e in listed] == [
        ("kitchen/drawer-1", 2),
        ("office/cabinet", 1),
    ]
    assert listed[1].taught_at == "2026-02-01T08:00:00.000+00:00"
    assert len(store) == 2 and "office/cabinet" in store and 7 not in store
    assert store.delete("kitchen/drawer-1", 1) == 1 and store.delete("nothing") == 0
    assert [e.version for e in store.history("kitchen/drawer-1")] == [2]
    assert store.delete("kitchen/drawer-1") == 1 and "kitchen/drawer-1" not in store


def test_missing_entries_and_bad_arguments(store_url, model) -> None:
    store = ModelStore(store_url)
    store.put("a", model)
    with pytest.raises(StoreError, match="no model of b .*stored: a"):
        store.get("b")
    with pytest.raises(StoreError, match="no model of a version 9223372036854775807"):
        store.get("a", version=MAX_VERSION)
    for bad in (0, -1, MAX_VERSION + 1, True, 1.0, "1"):
        with pytest.raises(InputError, match="'version'"):
            store.get("a", version=bad)  # type: ignore[arg-type]
    for fid in ("a\nb", "a\x00", "x\udcff", "  ", "x" * 257):
        with pytest.raises(InputError, match="'furniture_id'"):
            store.put(fid, model)
    for kwargs, field in (
        ({"note": "two\nlines"}, "note"),
        ({"robot": ""}, "robot"),
        ({"robot": "r\x1b"}, "robot"),
        ({"taught_at": "yesterday"}, "taught_at"),
        ({"taught_at": 17}, "taught_at"),
    ):
        with pytest.raises(InputError, match=f"'{field}'"):
            store.put("a", model, **kwargs)
    bad_prov = model.model_copy(update={"provenance": {"robot": "r", "taught_at": "soon"}})
    with pytest.raises(InputError, match="'model.provenance.taught_at'"):
        store.put("a", bad_prov)
    # ids stored before the rules, control characters or NUL included, are looked up safely
    assert "a\x00" not in store and store.delete("a\x00") == 0
    with pytest.raises(StoreError, match="no model of"):
        store.get("a\x00")
    assert store.history("a\x00") == [] and [e.version for e in store.history("a")] == [1]


def test_read_only_and_missing_stores(store_url, model) -> None:
    with pytest.raises(StoreError, match="no model store"):
        ModelStore(store_url, readonly=True)
    ModelStore(store_url).put("a", model)
    ro = ModelStore(store_url, readonly=True)
    assert ro.get("a").kind == model.kind
    for change in (lambda: ro.put("b", model), lambda: ro.delete("a")):
        with pytest.raises(StoreError, match="opened read-only"):
            change()


def test_the_last_version_number_is_not_exceeded(store_url, model) -> None:
    store = ModelStore(store_url)
    store.put("a", model)
    raw_sql(store_url, "UPDATE models SET version = ?", (MAX_VERSION,))
    with pytest.raises(StoreError, match="largest version number"):
        store.put("a", model)
    assert [e.version for e in store.history("a")] == [MAX_VERSION]


def test_a_model_changed_behind_the_stores_back(store_url, model) -> None:
    store = ModelStore(store_url)
    store.put("x", model)
    store.put("y", model)
    other = _variant(model, 9).model_dump_json()
    raw_sql(store_url, "UPDATE models SET model = ? WHERE furniture_id = 'x'", (other,))
    with pytest.raises(StoreError, match="x version 1 is damaged: .*not the one its digest"):
        store.get("x")
    raw_sql(store_url, "UPDATE models SET model = '{\"kind\": 3}' WHERE furniture_id = 'y'")
    with pytest.raises(StoreError, match="y version 1 is invalid"):
        store.get("y")


def test_threads_sharing_one_store(store_url, model) -> None:
    store = ModelStore(store_url)
    got: list[int] = []
    errors: list[BaseException] = []

    def work() -> None:
        try:
            got.extend(store.put("shared", model) for _ in range(5))
        except BaseException as exc:  # reported below
            errors.append(exc)

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and sorted(got) == list(range(1, 21))
    assert [e.version for e in store.history("shared")] == list(range(1, 21))


# ------------------------------------------------------------------ the schema


def test_a_new_store_is_of_the_current_schema(store_url, model) -> None:
    ModelStore(store_url).put("a", model)
    assert raw_sql(store_url, "SELECT version FROM schema_version") == [(schema.CURRENT,)]


def test_a_schema_1_store_is_upgraded_when_opened_for_writing(store_url, model) -> None:
    if store_url.startswith("postgresql"):
        raw_sql(store_url, V1_TABLE)
    else:
        raw_sql(store_url, f"PRAGMA application_id={schema.APP_ID}")
        raw_sql(store_url, V1_TABLE)
    t = "2025-01-01T00:00:00.000+00:00"
    text = model.model_dump_json()
    for v in (1, 2):
        raw_sql(store_url, "INSERT INTO models VALUES ('old', ?, 'drawer', ?, '', ?)", (v, t, text))
    ro = ModelStore(store_url, readonly=True)  # read as it is, not upgraded
    assert [(e.version, e.record_id) for e in ro.history("old")] == [(1, None), (2, None)]
    assert ro.get("old").kind == model.kind
    with pytest.raises(Exception, match="schema_version"):
        raw_sql(store_url, "SELECT version FROM schema_version")
    store = ModelStore(store_url)
    assert raw_sql(store_url, "SELECT version FROM schema_version") == [(schema.CURRENT,)]
    hist = store.history("old")
    assert [e.version for e in hist] == [1, 2] and {e.robot for e in hist} == {None}
    assert {e.digest for e in hist} == {schema.digest(text)}
    assert all(e.record_id.startswith("v1-") for e in hist)
    assert hist[0].record_id != hist[1].record_id
    assert store.put("old", model, robot="r1") == 3 and store.get("old", 1).kind == model.kind


def test_a_newer_or_foreign_database_is_refused(store_url, model, capsys) -> None:
    ModelStore(store_url).put("a", model)
    raw_sql(store_url, "UPDATE schema_version SET version = 99")
    for readonly in (False, True):
        with pytest.raises(StoreError, match="schema version 99, written by a newer imfurn"):
            ModelStore(store_url, readonly=readonly)
    assert main(["store", "list", store_url]) == 2
    assert "upgrade imfurn" in _one_line_error(capsys)
    raw_sql(store_url, "DELETE FROM schema_version")
    with pytest.raises(StoreError, match="damaged model store: its schema_version table"):
        ModelStore(store_url)
    raw_sql(store_url, "DROP TABLE schema_version")
    raw_sql(store_url, "DROP TABLE models")
    raw_sql(store_url, "CREATE TABLE customers (name TEXT)")
    for readonly in (False, True):
        with pytest.raises(StoreError, match="database, but not a model store"):
            ModelStore(store_url, readonly=readonly)


# ------------------------------------------------------------------ copy and the command


def _fill(store: ModelStore, model: IMModel, n: int) -> None:
    for i in range(n):
        store.put(f"room-{i % 3}/drawer", _variant(model, i), note=f"n{i}", robot=f"r{i % 2}")


def _same_versions(a: ModelStore, b: ModelStore) -> None:
    """The same ids, versions, metadata and model text, byte for byte."""
    ids = [e.furniture_id for e in a.list()]
    assert ids == [e.furniture_id for e in b.list()]
    for fid in ids:
        assert a.history(fid) == b.history(fid)
        assert a.backend.records(fid, 0, 10**6) == b.backend.records(fid, 0, 10**6)


def test_copy_round_trip_and_rerun(store_url, model, tmp_path) -> None:
    robot = ModelStore(tmp_path / "robot.db")
    _fill(robot, model, 12)
    robot.delete("room-0/drawer", 2)  # a gap, kept by the copy
    fleet = ModelStore(store_url)
    report = copy_store(robot, fleet)
    assert (report.copied, report.renumbered, report.present, report.skipped) == (11, 0, 0, [])
    again = copy_store(robot, fleet)
    assert (again.copied, again.present) == (0, 11)  # nothing copied twice
    back = ModelStore(tmp_path / "back.db")
    assert copy_store(fleet, back).copied == 11
    _same_versions(robot, fleet)
    _same_versions(robot, back)
    assert [e.version for e in fleet.history("room-0/drawer")] == [1, 3, 4]
    assert fleet.get("room-1/drawer", 2).provenance["teaching"] == 4


def test_copy_into_a_store_with_versions_of_its_own(store_url, model, tmp_path) -> None:
    fleet = ModelStore(store_url)
    fleet.put("hall/door", _variant(model, 100), robot="other")
    fleet.put("hall/door", _variant(model, 101), robot="other")
    robot = ModelStore(tmp_path / "robot.db")
    robot.put("hall/door", _variant(model, 1))
    robot.put("hall/door", _variant(model, 2))
    robot.put("hall/door", _variant(model, 3))
    report = copy_store(robot, fleet)
    assert (report.copied, report.renumbered) == (3, 3)
    hist = fleet.history("hall/door")
    # the robot's versions come after the fleet's own, in their order
    assert [fleet.get("hall/door", e.version).provenance["teaching"] for e in hist] == [
        100,
        101,
        1,
        2,
        3,
    ]
    assert [e.version for e in hist] == [1, 2, 3, 4, 5]
    assert copy_store(robot, fleet).copied == 0
    # and back: the robot gets the fleet's two, after its own three
    assert copy_store(fleet, robot).copied == 2 and len(robot.history("hall/door")) == 5


def test_copy_command(store_url, model, tmp_path, capsys) -> None:
    mfile = tmp_path / "model.json"
    mfile.write_text(model.model_dump_json())
    db = str(tmp_path / "robot.db")
    assert main(["store", "put", db, "hall/wardrobe", str(mfile), "--robot", "tiago-1",
                 "--taught-at", "2026-01-02T03:04:05Z"]) == 0  # fmt: skip
    assert main(["store", "put", db, "hall/wardrobe", str(mfile), "--note", "again"]) == 0
    capsys.readouterr()
    assert main(["store", "copy", db, store_url]) == 0
    out = capsys.readouterr().out
    assert "copied 2 versions (0 renumbered) of 1 furniture" in out
    assert "0 were there already" in out
    assert main(["store", "copy", db, store_url]) == 0
    assert "copied 0 versions" in capsys.readouterr().out
    assert main(["store", "list", store_url]) == 0
    row = capsys.readouterr().out.splitlines()[1].split()
    assert row[:3] == ["hall/wardrobe", "2", "drawer"] and row[-1] == "again"
    assert main(["store", "history", store_url, "hall/wardrobe"]) == 0
    first = capsys.readouterr().out.splitlines()[1].split()
    assert first[4:6] == ["tiago-1", "2026-01-02T03:04:05.000+00:00"]
    back = tmp_path / "back.json"
    assert main(["store", "get", store_url, "hall/wardrobe", "--version", "1", "--out",
                 str(back)]) == 0  # fmt: skip
    got = IMModel.model_validate_json(back.read_text())
    assert got.model_dump_json() == model.model_dump_json()
    assert main(["store", "put", store_url, "x", str(mfile), "--taught-at", "noon"]) == 2
    assert "taught_at" in _one_line_error(capsys)
    assert main(["store", "copy", str(tmp_path / "none.db"), store_url]) == 2
    assert "no model store here" in _one_line_error(capsys)
