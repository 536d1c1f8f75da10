"""The model store under concurrent writers, and a writer killed in the middle of a put, on
both back ends (``store_url``: an SQLite file, a PostgreSQL server).

Each writer is a separate process, forked from the test so that it need not import imfurn
again; they start writing together (an event) to the same furniture ids and report each version
they were given through a pipe of their own.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import sqlite3
import sys
import time
import traceback
from multiprocessing.connection import Connection

import pytest

from imfurn.errors import StoreError
from imfurn.model.build import build_model
from imfurn.models import IMModel
from imfurn.sim import simulate_session
from imfurn.store import ModelStore

from .postgres_fixture import raw_sql

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="forked writers and SIGKILL"
)

IDS = ("kitchen/drawer", "hall/door")


@pytest.fixture(scope="module")
def model() -> IMModel:
    session, _ = simulate_session("drawer", seed=4)
    return build_model(session)


def _hang_at_commit(db: str, after: int, pipe: Connection) -> None:
    """Make the put after ``after`` ones say "holding" and block at its COMMIT (its row
    inserted, the write lock held) until the process is killed."""
    if db.startswith("postgresql://"):
        from imfurn.store import postgres

        real_insert = postgres._Writer.insert
        count = {"n": 0}

        def insert(self, record) -> None:
            real_insert(self, record)
            if count["n"] == after:
                pipe.send("holding")
                time.sleep(3600)
            count["n"] += 1

        postgres._Writer.insert = insert
        return
    real_connect = sqlite3.connect
    puts = {"n": 0}

    def connect(*args, **kwargs):
        con = real_connect(*args, **kwargs)

        def trace(sql: str) -> None:
            if sql.startswith("COMMIT"):
                if puts["n"] == after:
                    pipe.send("holding")
                    time.sleep(3600)
                puts["n"] += 1

        con.set_trace_callback(trace)
        return con

    sqlite3.connect = connect


def _writer(db: str, text: str, tag: str, n: int, hang: bool, go, pipe: Connection) -> None:
    try:
        model = IMModel.model_validate_json(text)
        store = ModelStore(db)
        if hang:
            _hang_at_commit(db, n - 1, pipe)
        pipe.send("ready")
        go.wait()
        for i in range(n):
            fid = IDS[i % 2]
            pipe.send((fid, store.put(fid, model, note=f"{tag}:{i}")))
        pipe.send("done")
    except BaseException:
        pipe.send(traceback.format_exc())
        raise


class Writer:
    """A writer process: ``n`` puts tagged ``tag``, started by :meth:`go`."""

    def __init__(self, db, model: IMModel, tag: str, n: int, hang: bool = False) -> None:
        ctx = mp.get_context("fork")  # nothing to import again; the test holds no connection
        self._go = ctx.Event()
        self.pipe, child = ctx.Pipe(duplex=False)
        self.proc = ctx.Process(
            target=_writer,
            args=(str(db), model.model_dump_json(), tag, n, hang, self._go, child),
            daemon=True,
        )
        self.proc.start()
        child.close()
        self.got: list[tuple[str, int]] = []

    def expect(self, word: str, timeout: float = 120) -> None:
        assert self.pipe.poll(timeout), f"no {word!r} from the writer"
        said = self.pipe.recv()
        assert said == word, said

    def go(self) -> None:
        self._go.set()

    def read(self, count: int, timeout: float = 120) -> None:
        """Wait for ``count`` more versions."""
        for _ in range(count):
            assert self.pipe.poll(timeout)
            said = self.pipe.recv()
            assert isinstance(said, tuple), said
            self.got.append(said)

    def read_ready(self, most: int) -> None:
        """Take up to ``most`` versions already reported, without waiting."""
        while len(self.got) < most and self.pipe.poll():
            said = self.pipe.recv()
            assert isinstance(said, tuple), said
            self.got.append(said)

    def finish(self, timeout: float = 300) -> list[tuple[str, int]]:
        """All the versions the writer was given, once it has ended well."""
        deadline = time.monotonic() + timeout
        while True:
            assert self.pipe.poll(max(0.0, deadline - time.monotonic())), "writer hangs"
            said = self.pipe.recv()
            if said == "done":
                break
            assert isinstance(said, tuple), said
            self.got.append(said)
        self.proc.join(timeout)
        assert self.proc.exitcode == 0
        return self.got

    def kill(self) -> list[tuple[str, int]]:
        """SIGKILL; the versions it reported before."""
        self.proc.kill()
        self.proc.join(30)
        assert self.proc.exitcode == -signal.SIGKILL
        while True:
            try:
                said = self.pipe.recv()
            except EOFError:
                return self.got
            if isinstance(said, tuple):
                self.got.append(said)

    def stop(self) -> None:
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join(30)


def _check_store(db, expected_notes: set[str]) -> None:
    """Every version 1..N of each id once, the notes as expected, nothing else."""
    db = str(db)
    if not db.startswith("postgresql://"):
        assert raw_sql(db, "PRAGMA integrity_check") == [("ok",)]
    total = raw_sql(db, "SELECT COUNT(*) FROM models")[0][0]
    store = ModelStore(db, readonly=True)
    notes = []
    for fid in IDS:
        hist = store.history(fid)
        assert [e.version for e in hist] == list(range(1, len(hist) + 1)), fid
        notes += [e.note for e in hist]
        store.get(fid)  # the latest model reads back
    assert total == len(notes) == len(expected_notes)
    assert set(notes) == expected_notes


def _write_at_once(db, model: IMModel, n_procs: int, n_puts: int) -> None:
    writers = [Writer(db, model, f"w{k}", n_puts) for k in range(n_procs)]
    try:
        for w in writers:
            w.expect("ready")
        for w in writers:
            w.go()
        assigned = [x for w in writers for x in w.finish()]
    finally:
        for w in writers:
            w.stop()
    assert len(assigned) == len(set(assigned)) == n_procs * n_puts  # no version given twice
    _check_store(db, {f"w{k}:{i}" for k in range(n_procs) for i in range(n_puts)})


def test_four_writers_at_once_on_a_new_store(tmp_path, store_url, model) -> None:
    # the store does not exist yet: the writers also create it at the same time
    new = store_url if store_url.startswith("postgresql") else tmp_path / "new" / "models.db"
    _write_at_once(new, model, 4, 25)


def test_eight_writers_times_one_hundred_versions(store_url, model) -> None:
    ModelStore(store_url)
    _write_at_once(store_url, model, 8, 100)


def test_a_writer_killed_holding_the_lock_leaves_nothing(store_url, model) -> None:
    db = store_url
    ModelStore(db)
    # SQLite's write lock holds the whole file; PostgreSQL's lock the victim's furniture only
    # (hall/door), so the others may store their first version (kitchen/drawer) meanwhile
    free = 1 if db.startswith("postgresql") else 0
    victim = Writer(db, model, "victim", 4, hang=True)
    others = [Writer(db, model, f"w{k}", 10) for k in range(2)]
    try:
        for w in [victim, *others]:
            w.expect("ready")
        victim.go()
        victim.read(3)
        victim.expect("holding")  # its 4th version inserted, not committed, the lock held
        for w in others:
            w.go()
        time.sleep(0.5)
        for w in others:  # they wait
            w.read_ready(free)
            assert w.proc.is_alive() and not w.pipe.poll() and len(w.got) <= free
        assert victim.kill() == [("kitchen/drawer", 1), ("hall/door", 1), ("kitchen/drawer", 2)]
        for w in others:
            assert len(w.finish(timeout=120)) == 10
    finally:
        for w in [victim, *others]:
            w.stop()
    _check_store(
        db, {f"victim:{i}" for i in range(3)} | {f"w{k}:{i}" for k in range(2) for i in range(10)}
    )


@pytest.mark.parametrize("delay", [0.0, 0.013, 0.031, 0.1])
def test_a_writer_killed_at_any_moment(store_url, model, delay) -> None:
    db = store_url
    ModelStore(db)
    victim = Writer(db, model, "victim", 100_000)
    other = Writer(db, model, "w", 20)
    try:
        for w in (victim, other):
            w.expect("ready")
        for w in (victim, other):
            w.go()
        victim.read(3)
        time.sleep(delay)  # somewhere in some put
        reported = len(victim.kill())
        assert len(other.finish(timeout=120)) == 20
    finally:
        for w in (victim, other):
            w.stop()
    store = ModelStore(db, readonly=True)
    stored = sum(1 for fid in IDS for e in store.history(fid) if e.note.startswith("victim"))
    # the put it was killed in committed (before it could say so) or left nothing at all
    assert stored in (reported, reported + 1)
    _check_store(db, {f"victim:{i}" for i in range(stored)} | {f"w:{i}" for i in range(20)})


def test_a_busy_store_is_waited_for_then_named(tmp_path, model) -> None:
    db = tmp_path / "models.db"
    store = ModelStore(db, timeout=0.2)
    store.put("a", model)
    con = sqlite3.connect(db, isolation_level=None)
    con.execute("BEGIN IMMEDIATE")  # another writer holds the lock
    try:
        t0 = time.monotonic()
        with pytest.raises(StoreError, match=f"{db}: .*busy .* more than 0.2 s"):
            store.put("a", model)
        assert time.monotonic() - t0 >= 0.15  # it waited before giving up
        assert [e.version for e in store.history("a")] == [1]  # readers are not blocked
    finally:
        con.execute("ROLLBACK")
        con.close()
    assert store.put("a", model) == 2
