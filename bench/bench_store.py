"""Benchmark of the model store on both back ends: put and get latency of one client, and the
throughput of 8 writer processes re-teaching the same furniture at once.

The model is a simulated drawer's (seed 4), board and appearance patch included (about 155 KB of
JSON); each put stores a new version of one of three furniture ids, each get reads one version
back and validates it.  SQLite: a file in a temporary folder (WAL, the default synchronous
mode).  PostgreSQL: ``--url`` (or ``IMFURN_TEST_POSTGRES``), else a throwaway local server
(the tests' helper, fsync on) reached over its Unix socket; the store in a schema of its own.

    python bench/bench_store.py [--n 200] [--writers 8] [--per-writer 50] [--url URL]

Columns
  back end      sqlite or postgresql
  op            put (one version, one transaction) or get (latest or a given version, the
                model validated)
  median, p95, worst   latency of one call, ms
  writers       8 processes, each ``--per-writer`` puts, started together on the same ids
  versions/s    the versions all writers stored, per second of wall time
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from imfurn.model.build import build_model
from imfurn.sim import simulate_session
from imfurn.store import ModelStore

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import postgres_fixture  # noqa: E402 - the tests' server helper

IDS = ("kitchen/drawer", "hall/door", "office/cabinet")


def _ms(samples: list[float]) -> tuple[float, float, float]:
    a = np.asarray(samples) * 1000
    return float(np.median(a)), float(np.percentile(a, 95)), float(a.max())


def latency(location: str, text: str, n: int) -> dict[str, tuple[float, float, float]]:
    from imfurn.models import IMModel

    model = IMModel.model_validate_json(text)
    store = ModelStore(location)
    puts, gets = [], []
    for i in range(n):
        t = time.perf_counter()
        store.put(IDS[i % 3], model, note=f"n{i}")
        puts.append(time.perf_counter() - t)
    rng = np.random.default_rng(0)
    for i in range(n):
        fid = IDS[i % 3]
        version = None if i % 2 else int(rng.integers(1, n // 3))
        t = time.perf_counter()
        store.get(fid, version)
        gets.append(time.perf_counter() - t)
    store.close()
    return {"put": _ms(puts), "get": _ms(gets)}


def _writer(location: str, text: str, n: int, go, out) -> None:
    from imfurn.models import IMModel

    model = IMModel.model_validate_json(text)
    store = ModelStore(location)
    store.list()  # connected before the start
    out.put("ready")
    go.wait()
    for i in range(n):
        store.put(IDS[i % 3], model)
    out.put("done")


def throughput(location: str, text: str, writers: int, per_writer: int) -> float:
    ModelStore(location).close()
    ctx = mp.get_context("fork")
    go, out = ctx.Event(), ctx.Queue()
    procs = [
        ctx.Process(target=_writer, args=(location, text, per_writer, go, out))
        for _ in range(writers)
    ]
    for p in procs:
        p.start()
    for _ in procs:
        assert out.get(timeout=120) == "ready"
    t = time.perf_counter()
    go.set()
    for _ in procs:
        assert out.get(timeout=600) == "done"
    wall = time.perf_counter() - t
    for p in procs:
        p.join()
    store = ModelStore(location, readonly=True)
    versions = [e.version for fid in IDS for e in store.history(fid)]
    assert len(versions) == writers * per_writer, "versions lost"
    return writers * per_writer / wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=200, help="puts, then gets, of one client")
    ap.add_argument("--writers", type=int, default=8)
    ap.add_argument("--per-writer", type=int, default=50)
    ap.add_argument("--url", default=os.environ.get(postgres_fixture.ENV))
    args = ap.parse_args()
    session, _ = simulate_session("drawer", seed=4)
    text = build_model(session).model_dump_json()
    server = None
    url = args.url
    if url is None:
        bin_dir = postgres_fixture.find_pg_bin()
        if bin_dir is None:
            sys.exit("no PostgreSQL server: give --url or install PostgreSQL")
        server = postgres_fixture.start_server(bin_dir, fsync=True)
        url = server.url
    base = postgres_fixture.PostgresServer(url=url)
    rows, rates = [], []
    try:
        with tempfile.TemporaryDirectory() as tmp:
            backends = {
                "sqlite": lambda name: str(Path(tmp) / f"{name}.db"),
                "postgresql": lambda name: base.fresh_url(name),
            }
            for name, where in backends.items():
                for op, stats in latency(where("lat"), text, args.n).items():
                    rows.append((name, op, *stats))
                rates.append((name, throughput(where("many"), text, args.writers, args.per_writer)))
    finally:
        if server is not None:
            server.stop()
    print(f"model JSON {len(text) / 1000:.0f} KB; {args.n} puts then {args.n} gets, one client")
    print("| back end | op | median ms | p95 ms | worst ms |")
    print("|---|---|---:|---:|---:|")
    for name, op, med, p95, worst in rows:
        print(f"| {name} | {op} | {med:.2f} | {p95:.2f} | {worst:.2f} |")
    print()
    print("| back end | writers x puts | versions/s |")
    print("|---|---|---:|")
    for name, rate in rates:
        print(f"| {name} | {args.writers} x {args.per_writer} | {rate:.0f} |")


if __name__ == "__main__":
    main()
