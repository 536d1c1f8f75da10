"""The model store (imfurn.store): versions, lookup, concurrent writers, corrupt files."""

from __future__ import annotations

import contextlib
import hashlib
import multiprocessing as mp
import os
import shutil
import sqlite3
import tempfile
from pathlib import Path

import numpy as np
import pytest

from imfurn.cli import main
from imfurn.errors import InputError, OutputError, StoreError
from imfurn.model.build import build_model
from imfurn.models import IMModel
from imfurn.sim import simulate_session
from imfurn.store import MAX_ID_LENGTH, MAX_VERSION, ModelStore, store_path


@pytest.fixture(scope="module")
def model() -> IMModel:
    session, _ = simulate_session("drawer", seed=4)
    return build_model(session)


def test_versions_and_lookup(tmp_path, model) -> None:
    store = ModelStore(tmp_path / "models.db")
    assert len(store) == 0 and "kitchen/drawer-1" not in store
    assert store.put("kitchen/drawer-1", model) == 1
    retaught = model.model_copy(update={"provenance": {**model.provenance, "retaught": True}})
    assert store.put("kitchen/drawer-1", retaught, note="handle replaced") == 2
    assert store.put("office/cabinet", model) == 1
    latest = store.get("kitchen/drawer-1")
    assert latest.provenance["retaught"] is True
    first = store.get("kitchen/drawer-1", version=1)
    assert "retaught" not in first.provenance
    assert np.allclose(first.articulation.axis, model.articulation.axis)
    assert [(e.furniture_id, e.version) for e in store.list()] == [
        ("kitchen/drawer-1", 2),
        ("office/cabinet", 1),
    ]
    hist = store.history("kitchen/drawer-1")
    assert [e.version for e in hist] == [1, 2] and hist[1].note == "handle replaced"
    assert hist[0].kind == "drawer" and hist[0].created <= hist[1].created
    # a fresh handle on the same file sees the same
    assert [e.furniture_id for e in ModelStore(f"sqlite:///{tmp_path}/models.db").list()] == [
        "kitchen/drawer-1",
        "office/cabinet",
    ]
    assert store.delete("kitchen/drawer-1", 1) == 1
    assert [e.version for e in store.history("kitchen/drawer-1")] == [2]


def test_missing_entries_and_bad_arguments(tmp_path, model) -> None:
    store = ModelStore(tmp_path / "m.db")
    store.put("a", model)
    with pytest.raises(StoreError, match="no model of b .*stored: a"):
        store.get("b")
    with pytest.raises(StoreError, match="a version 7"):
        store.get("a", version=7)
    with pytest.raises(InputError, match="furniture_id"):
        store.put("  ", model)
    with pytest.raises(InputError, match="IMModel"):
        store.put("a", {"kind": "drawer"})  # type: ignore[arg-type]
    with pytest.raises(InputError, match="scheme"):
        store_path("postgres://db/models")


def test_corrupt_or_foreign_files(tmp_path) -> None:
    junk = tmp_path / "junk.db"
    junk.write_bytes(b"this is not a database at all" * 100)
    with pytest.raises(StoreError, match="not a model store or corrupt"):
        ModelStore(junk)
    other = tmp_path / "other.db"
    con = sqlite3.connect(other)
    con.execute("CREATE TABLE customers (name TEXT)")
    con.commit()
    con.close()
    with pytest.raises(StoreError, match="not a model store"):
        ModelStore(other)
    with pytest.raises(StoreError, match="folder"):
        ModelStore(tmp_path)


def test_a_stored_model_that_no_longer_validates(tmp_path, model) -> None:
    store = ModelStore(tmp_path / "m.db")
    store.put("x", model)
    con = sqlite3.connect(store.path)
    con.execute("UPDATE models SET model = '{\"kind\": 3}'")
    con.commit()
    con.close()
    with pytest.raises(StoreError, match="x version 1 is invalid"):
        store.get("x")


def _writer(path: str, text: str, tag: str, n: int, queue) -> None:
    store = ModelStore(path)
    m = IMModel.model_validate_json(text)
    got = [store.put("shared", m, note=f"{tag}{i}") for i in range(n)]
    for _ in range(n):
        store.put(f"own-{tag}", m)
    queue.put(got)


def test_two_processes_writing_at_once_lose_nothing(tmp_path, model) -> None:
    path = str(tmp_path / "busy.db")
    ModelStore(path)
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    n = 25
    procs = [
        ctx.Process(target=_writer, args=(path, model.model_dump_json(), tag, n, queue))
        for tag in ("a", "b")
    ]
    for p in procs:
        p.start()
    versions = [queue.get(timeout=120) for _ in procs]
    for p in procs:
        p.join(timeout=120)
        assert p.exitcode == 0
    store = ModelStore(path)
    hist = store.history("shared")
    assert [e.version for e in hist] == list(range(1, 2 * n + 1))
    assert sorted(versions[0] + versions[1]) == list(range(1, 2 * n + 1))
    assert {e.note for e in hist} == {f"{t}{i}" for t in "ab" for i in range(n)}
    assert [e.version for e in store.list() if e.furniture_id.startswith("own-")] == [n, n]


def test_store_commands(tmp_path, model, capsys) -> None:
    from imfurn.cli import main

    mfile = tmp_path / "model.json"
    mfile.write_text(model.model_dump_json())
    db = str(tmp_path / "s.db")
    assert main(["store", "put", db, "hall/wardrobe", str(mfile), "--note", "first"]) == 0
    assert main(["store", "put", db, "hall/wardrobe", str(mfile)]) == 0
    capsys.readouterr()
    assert main(["store", "list", db]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[1].split()[:3] == ["hall/wardrobe", "2", "drawer"]
    assert (
        main(
            [
                "store",
                "get",
                db,
                "hall/wardrobe",
                "--version",
                "1",
                "--out",
                str(tmp_path / "back.json"),
            ]
        )
        == 0
    )
    back = IMModel.model_validate_json((tmp_path / "back.json").read_text())
    assert np.allclose(back.T_teach_furniture, model.T_teach_furniture)
    assert main(["store", "get", db, "nowhere"]) == 2
    assert "no model of nowhere" in capsys.readouterr().err
    (tmp_path / "bad.json").write_text('{"kind": "drawer"}')
    assert main(["store", "put", db, "x", str(tmp_path / "bad.json")]) == 2
    assert "bad.json" in capsys.readouterr().err


# --------------------------------------------------------------------------------------------
# bad input (tracker: "Dependable on a fresh machine, and under bad input")
# --------------------------------------------------------------------------------------------


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1, err
    return err


def test_versions_are_whole_numbers_in_sqlites_range(tmp_path, model, capsys) -> None:
    store = ModelStore(tmp_path / "m.db")
    store.put("a", model)
    for bad in (0, -1, MAX_VERSION + 1, 10**20, 10**5000, True, 1.0, "1"):
        with pytest.raises(InputError, match=r"'version'.*whole number from 1 to 9223372036"):
            store.get("a", version=bad)  # type: ignore[arg-type]
        with pytest.raises(InputError, match="'version'"):
            store.delete("a", bad)  # type: ignore[arg-type]
    with pytest.raises(StoreError, match="no model of a version 9223372036854775807"):
        store.get("a", version=MAX_VERSION)
    assert store.get("a", version=np.int64(1)).kind == model.kind
    db = str(store.path)
    for bad in ("99999999999999999999", "0", "-3", "1.5", "one", "9" * 5000):
        assert main(["store", "get", db, "a", "--version", bad]) == 2
        err = capsys.readouterr().err
        assert "Traceback" not in err and "--version" in err and "1 to 9223372036854775807" in err
    assert main(["store", "get", db, "a", "--version", str(MAX_VERSION)]) == 2
    assert "no model of a version" in _one_line_error(capsys)


def test_the_last_version_number_is_not_exceeded(tmp_path, model) -> None:
    store = ModelStore(tmp_path / "m.db")
    store.put("a", model)
    con = sqlite3.connect(store.path)
    con.execute("UPDATE models SET version = ?", (MAX_VERSION,))
    con.commit()
    con.close()
    with pytest.raises(StoreError, match="largest version number"):
        store.put("a", model)
    assert [e.version for e in store.history("a")] == [MAX_VERSION]


def test_ids_and_notes_are_one_line_of_text(tmp_path, model, capsys) -> None:
    store = ModelStore(tmp_path / "m.db")
    for fid in ("x\udcff", "\udcff"):  # a byte that was not UTF-8, as Python keeps it
        with pytest.raises(InputError, match=r"'furniture_id'.*not valid UTF-8.*0xff"):
            store.put(fid, model)
        for read in (store.get, store.history, store.delete):
            with pytest.raises(InputError, match="'furniture_id'.*UTF-8"):
                read(fid)
        assert fid not in store
    with pytest.raises(InputError, match=r"'note'.*not valid UTF-8.*0xfe"):
        store.put("a", model, note="re-taught \udcfe")
    with pytest.raises(InputError, match="'furniture_id'.*surrogate"):
        store.put("a\ud800", model)
    for fid in ("a\nb", "a\x00", "\x1b[31mred", "a\u2028b", "tab\there"):
        with pytest.raises(InputError, match="'furniture_id'.*control character"):
            store.put(fid, model)
    with pytest.raises(InputError, match="'note'.*control character U\\+000A"):
        store.put("a", model, note="two\nlines")
    with pytest.raises(InputError, match=f"'furniture_id'.*at most {MAX_ID_LENGTH}"):
        store.put("x" * (MAX_ID_LENGTH + 1), model)
    with pytest.raises(InputError, match="'note'.*at most 1000"):
        store.put("a", model, note="n" * 1001)
    with pytest.raises(InputError, match="'furniture_id'.*string"):
        store.put(7, model)  # type: ignore[arg-type]
    bad_model = model.model_copy(update={"provenance": {"operator": "J\udce9r\u00f4me"}})
    with pytest.raises(InputError, match="'model'.*cannot be stored"):
        store.put("a", bad_model)
    assert len(store) == 0  # nothing half-written
    for fid in ("x" * MAX_ID_LENGTH, "küche/schublade 2", "kitchen/drawer-1"):
        assert store.put(fid, model, note="ok – ünïcode") == 1
        assert store.get(fid).kind == model.kind
    mfile = tmp_path / "model.json"
    mfile.write_text(model.model_dump_json())
    assert main(["store", "put", str(store.path), "k\udcff", str(mfile)]) == 2
    assert "furniture_id" in _one_line_error(capsys)
    assert main(["store", "put", str(store.path), "k", str(mfile), "--note", "\udcff"]) == 2
    assert "note" in _one_line_error(capsys)
    assert main(["store", "get", str(store.path), "k\udcff"]) == 2
    assert "furniture_id" in _one_line_error(capsys)


_APP_ID = int.from_bytes(b"IMFR", "big")


def _hand_made_store(path: Path, rows: list[tuple]) -> None:
    """A store whose table has no types nor constraints, to hold any tampered row."""
    con = sqlite3.connect(path)
    con.execute(f"PRAGMA application_id={_APP_ID}")
    con.execute("CREATE TABLE models (furniture_id, version, kind, created, note, model)")
    con.executemany("INSERT INTO models VALUES (?, ?, ?, ?, ?, ?)", rows)
    con.commit()
    con.close()


def test_tampered_rows_are_named_never_a_crash(tmp_path, model, capsys) -> None:
    good = model.model_dump_json()
    t = "2026-01-01T00:00:00.000+00:00"
    db = tmp_path / "tampered.db"
    _hand_made_store(
        db,
        [
            ("good", 1, "drawer", t, "", good),
            ("good", 2, "drawer", t, "latest", good),
            ("textver", "abc", "drawer", t, "", good),
            ("blobnote", 1, "drawer", t, b"\x00\xff", good),
            ("nullnote", 1, "drawer", t, None, good),
            ("nullmodel", 1, "drawer", t, "", None),
            ("notjson", 1, "drawer", t, "", "{not json"),
            ("notmodel", 1, "drawer", t, "", '{"kind": 3}'),
            ("kinddiff", 1, "door", t, "", good),
            (b"\xff\x00", 1, "drawer", t, "", good),
            ("zero", 0, "drawer", t, "", good),
            ("real", 2.5, "drawer", t, "", good),
        ],
    )
    con = sqlite3.connect(db)  # text that is not UTF-8
    con.execute(
        "INSERT INTO models VALUES ('badutf8', 1, 'drawer', ?, CAST(X'C328' AS TEXT), ?)", (t, good)
    )
    con.commit()
    con.close()
    store = ModelStore(db, readonly=True)
    with pytest.raises(StoreError, match=f"{db}: .*blobnote version 1 is damaged: note"):
        store.list()
    entries, damaged = store.scan()
    assert [(e.furniture_id, e.version) for e in entries] == [
        ("good", 2),
        ("kinddiff", 1),
        ("notjson", 1),
        ("notmodel", 1),
    ]
    text = "\n".join(damaged)
    for what in (
        "badutf8 version 1 is damaged: note is (text that is not UTF-8)",
        "blobnote version 1 is damaged: note is (a BLOB of 2 bytes)",
        "nullnote version 1 is damaged: note is NULL",
        "nullmodel version 1 is damaged: the model is NULL",
        "(a BLOB of 2 bytes) version 1 is damaged: furniture_id is",
        "zero version 0 is damaged: version is 0",
        "textver version 'abc' is damaged: version is 'abc'",
        "real version 2.5 is damaged",
    ):
        assert what in text, what
    # get: the store, the id and the version named
    for fid, what in (
        ("notjson", "notjson version 1 is invalid: .*not valid JSON"),
        ("notmodel", "notmodel version 1 is invalid: .*field 'kind'"),
        ("nullmodel", "nullmodel version 1 is damaged: the model column holds NULL"),
        ("kinddiff", "kinddiff version 1 is damaged: its row says kind 'door'"),
        ("zero", "zero version 0 is damaged"),
        ("textver", "textver has only damaged versions"),
        ("real", "real has only damaged versions"),
    ):
        with pytest.raises(StoreError, match=f"{db}: .*{what}"):
            store.get(fid)
    assert store.get("good").kind == model.kind and store.get("good", 1).kind == model.kind
    with pytest.raises(StoreError, match="textver version 'abc' is damaged"):
        store.history("textver")
    assert [e.version for e in store.history("good")] == [1, 2]
    # the command lists the good rows, names each bad one on stderr, exits 2
    capsys.readouterr()
    assert main(["store", "list", str(db)]) == 2
    out, err = capsys.readouterr()
    assert [line.split()[0] for line in out.splitlines()[1:]] == [
        "good",
        "kinddiff",
        "notjson",
        "notmodel",
    ]
    assert "Traceback" not in err and "blobnote version 1 is damaged" in err
    assert len(err.splitlines()) == len(damaged)
    assert main(["store", "history", str(db), "textver"]) == 2
    assert "textver version 'abc' is damaged" in capsys.readouterr().err
    assert main(["store", "get", str(db), "notjson"]) == 2
    assert "notjson version 1 is invalid" in _one_line_error(capsys)
    # a writer counts only whole-number versions; a damaged row does not block it
    rw = ModelStore(db)
    assert rw.put("textver", model) == 1 and rw.put("zero", model) == 1


def test_old_rows_with_control_characters_stay_readable(tmp_path, model, capsys) -> None:
    db = tmp_path / "old.db"
    t = "2025-01-01T00:00:00.000+00:00"
    _hand_made_store(db, [("tab\there", 1, "drawer", t, "two\nlines", model.model_dump_json())])
    store = ModelStore(db, readonly=True)
    assert store.get("tab\there").kind == model.kind and "tab\there" in store
    assert main(["store", "list", str(db)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 2 and out[1].startswith("tab\\there ") and out[1].endswith("two\\nlines")


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_reading_never_creates_nor_changes_a_store(tmp_path, model, capsys) -> None:
    missing = tmp_path / "no" / "such.db"
    with pytest.raises(StoreError, match="no model store here"):
        ModelStore(missing, readonly=True)
    for cmd in (
        ["list"],
        ["history", "x"],
        ["get", "x"],
        ["get", "x", "--out", str(tmp_path / "o.json")],
    ):
        assert main(["store", cmd[0], str(missing), *cmd[1:]]) == 2
        assert "no model store here" in _one_line_error(capsys)
    assert not missing.parent.exists() and not (tmp_path / "o.json").exists()
    db = tmp_path / "m.db"
    ModelStore(db).put("a", model)
    before = _digest(db)
    ro = ModelStore(db, readonly=True)
    assert [e.furniture_id for e in ro.list()] == ["a"] and len(ro) == 1
    ro.get("a")
    ro.history("a")
    for change in (lambda: ro.put("b", model), lambda: ro.delete("a")):
        with pytest.raises(StoreError, match="opened read-only"):
            change()
    for cmd in (["list"], ["history", "a"], ["get", "a"]):
        assert main(["store", cmd[0], str(db), *cmd[1:]]) == 0
    assert _digest(db) == before
    capsys.readouterr()


@contextlib.contextmanager
def _without_write_permission(path: Path):
    """Run the body as a user who cannot write ``path`` (a file or folder): as 'nobody' when
    the tests run as root (who may write anything), else with the write bits cleared."""
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        os.seteuid(65534)
        try:
            yield
        finally:
            os.seteuid(0)
        return
    mode = path.stat().st_mode
    path.chmod(mode & ~0o222)
    try:
        yield
    finally:
        path.chmod(mode)


@pytest.mark.skipif(not hasattr(os, "seteuid"), reason="POSIX permissions")
@pytest.mark.parametrize("locked", ["file", "folder"])
def test_a_read_only_store_can_be_read(model, capsys, locked) -> None:
    # a folder of its own in /tmp: 'nobody' may not enter pytest's temporary folders
    where = Path(tempfile.mkdtemp(prefix="imfurn-ro-"))
    try:
        where.chmod(0o755 if locked == "folder" else 0o777)
        db = where / "m.db"
        store = ModelStore(db)
        store.put("a", model)
        store.put("a", model, note="second")
        mfile = where / "model.json"
        mfile.write_text(model.model_dump_json())
        assert main(["store", "get", str(db), "a"]) == 0  # everything imported beforehand
        capsys.readouterr()
        store.delete("nothing")  # the last connection closed writes the log back, removes it
        assert not Path(f"{db}-wal").exists()
        db.chmod(0o444 if locked == "file" else 0o644)
        before = _digest(db)
        with _without_write_permission(db if locked == "file" else where):
            listed = main(["store", "list", str(db)])
            history = main(["store", "history", str(db), "a"])
            got = main(["store", "get", str(db), "a", "--version", "1"])
            out = capsys.readouterr().out
            reopened = [e.version for e in ModelStore(db).history("a")]
            put = main(["store", "put", str(db), "a", str(mfile)])
            put_err = capsys.readouterr().err
        assert (listed, history, got) == (0, 0, 0), capsys.readouterr().err
        assert out.splitlines()[1].split()[:2] == ["a", "2"] and '"kind"' in out
        assert reopened == [1, 2]
        assert put == 2 and "read-only" in put_err and "Traceback" not in put_err
        assert _digest(db) == before
    finally:
        shutil.rmtree(where)


def test_not_a_store(tmp_path, capsys) -> None:
    empty = tmp_path / "empty.db"
    empty.touch()
    with pytest.raises(StoreError, match="empty SQLite database, not a model store"):
        ModelStore(empty, readonly=True)
    wrong = tmp_path / "wrong.db"
    con = sqlite3.connect(wrong)
    con.execute("CREATE TABLE models (name TEXT)")  # a table of the right name only
    con.commit()
    con.close()
    text = tmp_path / "model.json"
    text.write_text('{"kind": "drawer"}')
    for path, what in (
        (wrong, "an SQLite database, but not a model store"),
        (text, "not a model store or corrupt"),
        (tmp_path, "is a folder"),
    ):
        for readonly in (True, False):
            with pytest.raises(StoreError, match=what):
                ModelStore(path, readonly=readonly)
        assert main(["store", "list", str(path)]) == 2
        assert what in _one_line_error(capsys)
    if hasattr(os, "mkfifo"):  # would block an SQLite open forever
        fifo = tmp_path / "fifo.db"
        os.mkfifo(fifo)
        with pytest.raises(StoreError, match="not a regular file"):
            ModelStore(fifo)
    under_file = text / "m.db"
    for readonly in (True, False):
        with pytest.raises(StoreError, match="model.json is a file, not a folder"):
            ModelStore(under_file / "deeper" if readonly else under_file, readonly=readonly)
    assert text.read_text() == '{"kind": "drawer"}'
    for bad in (-1, float("nan"), 1e12, "soon"):
        with pytest.raises(InputError, match="'timeout'"):
            ModelStore(tmp_path / "t.db", timeout=bad)  # type: ignore[arg-type]


def test_get_out_that_cannot_be_written(tmp_path, model, capsys) -> None:
    db = tmp_path / "m.db"
    ModelStore(db).put("a", model)
    before = _digest(db)
    (tmp_path / "file").write_text("keep")
    (tmp_path / "folder").mkdir()
    for out, what in (
        (tmp_path / "folder", "it is a folder"),
        (tmp_path / "file" / "m.json", "is a file, not a folder"),
        (db, "the model store itself"),
        (tmp_path / ("n" * 300 + ".json"), "longer than 255 bytes"),
    ):
        assert main(["store", "get", str(db), "a", "--out", str(out)]) == 2
        err = _one_line_error(capsys)
        assert "cannot write model" in err and what in err, err
    assert _digest(db) == before and (tmp_path / "file").read_text() == "keep"
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []
    assert list((tmp_path / "folder").iterdir()) == []
    with pytest.raises(OutputError):
        from imfurn._files import atomic_write_text

        atomic_write_text(tmp_path / "folder", "x")
