"""The model store (imfurn.store): versions, lookup, concurrent writers, corrupt files."""

from __future__ import annotations

import multiprocessing as mp
import sqlite3

import numpy as np
import pytest

from imfurn.errors import InputError, StoreError
from imfurn.modeling import build_model
from imfurn.models import IMModel
from imfurn.sim import simulate_session
from imfurn.store import ModelStore, store_path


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
    assert main(["store", "get", db, "hall/wardrobe", "--version", "1", "--out",
                 str(tmp_path / "back.json")]) == 0
    back = IMModel.model_validate_json((tmp_path / "back.json").read_text())
    assert np.allclose(back.T_teach_furniture, model.T_teach_furniture)
    assert main(["store", "get", db, "nowhere"]) == 2
    assert "no model of nowhere" in capsys.readouterr().err
    (tmp_path / "bad.json").write_text('{"kind": "drawer"}')
    assert main(["store", "put", db, "x", str(tmp_path / "bad.json")]) == 2
    assert "bad.json" in capsys.readouterr().err
