"""The model store on PostgreSQL when things go wrong: no server, wrong credentials, no such
database, no permission, a busy furniture, a server that drops the connection mid-write; and a
large SQLite store copied into the server and back."""

from __future__ import annotations

import secrets
import socket
import threading
import time

import pytest

from imfurn.cli import main
from imfurn.errors import InputError, StoreError
from imfurn.model.build import build_model
from imfurn.models import IMModel
from imfurn.sim import simulate_session
from imfurn.store import ModelStore, copy_store, schema

from .postgres_fixture import PASSWORD_ROLE, raw_sql

pytest.importorskip("psycopg", reason="psycopg is not installed (pip install 'imfurn[postgres]')")


@pytest.fixture(scope="module")
def model() -> IMModel:
    session, _ = simulate_session("drawer", seed=4)
    return build_model(session)


@pytest.fixture
def url(postgres) -> str:
    return postgres.fresh_url()


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])  # nothing listens there once closed


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1, err
    return err


def test_no_server_there(capsys) -> None:
    gone = f"postgresql://imfurn@127.0.0.1:{_closed_port()}/fleet"
    with pytest.raises(StoreError, match="cannot reach the server .*is PostgreSQL running"):
        ModelStore(gone, timeout=5)
    assert main(["store", "list", gone]) == 2
    assert "cannot reach the server" in _one_line_error(capsys)
    with pytest.raises(InputError, match="not a valid PostgreSQL URL"):
        ModelStore("postgresql://host/db?nonsense_option=1")


def test_wrong_credentials_and_no_database(postgres) -> None:
    base = postgres.url
    with pytest.raises(StoreError, match="refused the login .*check the user and password"):
        ModelStore(base.replace("postgresql://postgres@", "postgresql://no_such_robot@"))
    if postgres.password_url:
        wrong = postgres.password_url.replace(f"{PASSWORD_ROLE}:", f"{PASSWORD_ROLE}:x")
        with pytest.raises(StoreError, match="refused the login") as err:
            ModelStore(wrong)
        password = wrong.split(":")[2].split("@")[0]
        assert password not in str(err.value) and ":***@" in str(err.value)
    with pytest.raises(StoreError, match='"no_such_db" does not exist: create it'):
        ModelStore(base.replace("/postgres?", "/no_such_db?"))


def test_no_permission_to_create_the_store(postgres) -> None:
    if not postgres.password_url:
        pytest.skip("needs the password role of a server started by the tests")
    schema_url = postgres.fresh_url("owned")  # a schema the password role may not write
    name = schema_url.rsplit("%3D", 1)[1]
    other = f"{postgres.password_url}?options=-csearch_path%3D{name}"
    with pytest.raises(StoreError, match="no permission .*ask the database's owner"):
        ModelStore(other)


def test_no_schema_to_keep_the_store_in(postgres) -> None:
    sep = "&" if "?" in postgres.url else "?"
    with pytest.raises(StoreError, match="no schema to keep the store in"):
        ModelStore(f"{postgres.url}{sep}options=-csearch_path%3Dno_such_schema")


def _hold_furniture(url: str, furniture_id: str):
    """Another session holding ``furniture_id``'s write lock (as a writer mid-put does)."""
    import psycopg

    con = psycopg.connect(url, autocommit=True)
    con.execute(f"SELECT pg_advisory_lock({schema.APP_ID}, hashtext(%s))", (furniture_id,))
    return con


def test_a_busy_furniture_is_waited_for_then_named(url, model) -> None:
    store = ModelStore(url, timeout=0.2)
    store.put("a", model)
    holder = _hold_furniture(url, "a")
    try:
        with pytest.raises(StoreError, match="busy .* more than 0.2 s"):
            store.put("a", model)
        assert store.put("b", model) == 1  # other furniture is not held
        assert [e.version for e in store.history("a")] == [1]  # readers are not blocked
    finally:
        holder.close()
    assert store.put("a", model) == 2


def _named(url: str) -> tuple[str, str]:
    """``url`` with an application name of its own, to find its session by; and the name."""
    name = f"imfurn_{secrets.token_hex(4)}"
    return f"{url}&application_name={name}", name


def _backend_pid(url: str, name: str, waiting: bool) -> int:
    """The server process of the session named ``name``."""
    sql = "SELECT pid FROM pg_stat_activity WHERE application_name = ?"
    if waiting:
        sql += " AND wait_event_type = 'Lock'"
    for _ in range(600):
        rows = raw_sql(url, sql, (name,))
        if len(rows) == 1:
            return rows[0][0]
        time.sleep(0.05)
    raise AssertionError(f"no single imfurn session: {rows}")


def test_the_server_drops_the_connection_mid_write(url, model) -> None:
    named, name = _named(url)
    store = ModelStore(named)
    store.put("a", model)
    holder = _hold_furniture(url, "a")
    failed: list[BaseException] = []
    writer = threading.Thread(target=lambda: _catch(failed, lambda: store.put("a", model)))
    try:
        writer.start()
        pid = _backend_pid(url, name, waiting=True)  # the put is inside its transaction
        raw_sql(url, "SELECT pg_terminate_backend(?)", (pid,))
        writer.join(60)
    finally:
        holder.close()
    assert len(failed) == 1 and isinstance(failed[0], StoreError)
    assert "lost the connection to the server" in str(failed[0])
    assert "imfurn store history" in str(failed[0])
    assert [e.version for e in store.history("a")] == [1]  # nothing partial, a new session
    assert store.put("a", model) == 2


def test_a_read_after_the_server_dropped_the_session(url, model) -> None:
    named, name = _named(url)
    store = ModelStore(named)
    store.put("a", model)
    raw_sql(url, "SELECT pg_terminate_backend(?)", (_backend_pid(url, name, waiting=False),))
    assert [e.version for e in store.history("a")] == [1]  # read again on a new connection
    assert store.put("a", model) == 2


def _catch(box: list, work) -> None:
    try:
        work()
    except BaseException as exc:  # for the test to look at
        box.append(exc)


def _round_trip(tmp_path, url: str, model: IMModel, n: int) -> None:
    robot = ModelStore(tmp_path / "robot.db")
    ids = ("kitchen/drawer", "hall/door", "office/cabinet")
    for i in range(n):
        m = model.model_copy(update={"provenance": {**model.provenance, "teaching": i}})
        robot.put(ids[i % 3], m, note=f"n{i}", robot=f"tiago-{i % 4}")
    fleet = ModelStore(url)
    assert copy_store(robot, fleet).copied == n
    back = ModelStore(tmp_path / "back.db")
    assert copy_store(fleet, back).copied == n
    assert copy_store(robot, fleet).copied == 0 and copy_store(fleet, back).copied == 0
    for fid in ids:
        hist = robot.history(fid)
        assert fleet.history(fid) == hist == back.history(fid)
        assert len(hist) == len(range(ids.index(fid), n, 3))
        rows = robot.backend.records(fid, 0, n)
        assert back.backend.records(fid, 0, n) == rows  # model text byte for byte
        assert fleet.backend.records(fid, 0, n) == rows
        for e in (hist[0], hist[-1]):
            a, b = robot.get(fid, e.version), back.get(fid, e.version)
            assert a.model_dump_json() == b.model_dump_json()


def test_copy_round_trip_small(tmp_path, url, model) -> None:
    _round_trip(tmp_path, url, model, 30)


@pytest.mark.slow
def test_copy_round_trip_of_a_thousand_versions(tmp_path, url, model) -> None:
    _round_trip(tmp_path, url, model, 1000)
