"""The fuzz suite: hostile versions of every file and argument the ``imfurn`` command reads.

Each test mutates a valid seed file (see ``conftest.py``) with Hypothesis in derandomised mode,
so CI repeats the same inputs, runs the command in-process under a time limit and an 8 GiB
address-space cap, and asserts the CLI's contract: exit code 0, 1 or 2 with a message — no
traceback, no hang, no unbounded allocation, no file written half-way.  The example counts add
up to more than a thousand inputs; ``IMFURN_FUZZ_SCALE`` multiplies them for a long campaign
(``bench/fuzz_campaign.sh``).
"""

from __future__ import annotations

import os
import shutil
import sqlite3
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from tests.fuzz._mutate import HOSTILE, mutated_bytes, mutated_json
from tests.fuzz.conftest import Seeds, assert_clean, run_cli

SCALE = float(os.environ.get("IMFURN_FUZZ_SCALE", "1"))


def fuzz(n: int) -> settings:
    return settings(
        max_examples=max(1, int(n * SCALE)),
        derandomize=True,
        database=None,
        deadline=None,
        suppress_health_check=[
            HealthCheck.function_scoped_fixture,
            HealthCheck.too_slow,
            HealthCheck.data_too_large,
            HealthCheck.large_base_example,
        ],
    )


def _fresh(base: Path, name: str) -> Path:
    d = base / name
    shutil.rmtree(d, ignore_errors=True)
    d.mkdir(parents=True)
    return d


def _no_temporaries(folder: Path) -> None:
    left = [p.name for p in folder.rglob(".*tmp*")]
    assert not left, f"temporary files left behind: {left}"


# -------------------------------------------------------------------------------- tracks


_CELL = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64).map(repr),
    st.sampled_from(["", "nan", "inf", "-", "1e999", "x", "1,2", "\ufeff0", "0x10", "1_0"]),
)


@st.composite
def track_text(draw: st.DrawFn, seed_text: str) -> str:
    lines = seed_text.splitlines()
    op = draw(st.sampled_from(["cells", "rows", "bom", "columns", "random"]))
    if op == "cells":
        for _ in range(draw(st.integers(1, 4))):
            i = draw(st.integers(0, len(lines) - 1))
            cells = lines[i].split(",")
            cells[draw(st.integers(0, len(cells) - 1))] = draw(_CELL)
            lines[i] = ",".join(cells)
    elif op == "rows":
        n = draw(st.sampled_from([0, 1, 2, 3, 4, 6, 10]))
        lines = lines[: n + 1]
    elif op == "bom":
        lines[0] = "\ufeff" + lines[0]
    elif op == "columns":
        k = draw(st.sampled_from([1, 2, 4, 6, 8, 9]))
        lines = [",".join((ln.split(",") * 3)[:k]) for ln in lines]
    else:
        return draw(st.text(max_size=400))
    return "\n".join(lines) + "\n"


@fuzz(500)
@given(data=st.data())
def test_fit_track_files(seeds: Seeds, tmp_path: Path, data: st.DataObject) -> None:
    text = data.draw(track_text(seeds.track.read_text()))
    f = tmp_path / "track.csv"
    f.write_text(text, encoding="utf-8", errors="surrogateescape")
    flags = data.draw(
        st.sampled_from([[], ["--json"], ["--kind", "drawer"], ["--approach", "-1,0,0"]])
    )
    assert_clean(run_cli(["fit-track", str(f), *flags]), f"fit-track of {text[:200]!r}")


@fuzz(200)
@given(
    approach=st.one_of(
        st.text(max_size=30),
        st.sampled_from(
            ["-1,0,0", "0,0,0", "nan,0,0", "1e308,1e308,1e308", "1,2", "1,2,3,4", ",,", "-0,-0,-1"]
        ),
    )
)
def test_fit_track_vector_flags(seeds: Seeds, approach: str) -> None:
    o = run_cli(["fit-track", str(seeds.track), "--approach", approach, "--up", "0,0,1"])
    assert_clean(o, f"--approach {approach!r}")


# -------------------------------------------------------------------------------- sessions


@fuzz(400)
@given(data=st.data())
def test_session_manifest(seeds: Seeds, tmp_path: Path, data: st.DataObject) -> None:
    manifest = seeds.json(seeds.bundle / "session.json")
    text = data.draw(mutated_json(manifest))
    b = tmp_path / "bundle"
    shutil.rmtree(b, ignore_errors=True)
    shutil.copytree(seeds.bundle, b)
    (b / "session.json").write_text(text, encoding="utf-8", errors="surrogateescape")
    out = _fresh(tmp_path, "out")
    assert_clean(run_cli(["model", str(b), "--out", str(out / "m.json")]), text[:300])
    _no_temporaries(out)


@fuzz(180)
@given(data=st.data())
def test_session_binary_files(seeds: Seeds, tmp_path: Path, data: st.DataObject) -> None:
    name = data.draw(st.sampled_from(["before.png", "after.png", "scan.npy"]))
    b = tmp_path / "bundle"
    shutil.rmtree(b, ignore_errors=True)
    shutil.copytree(seeds.bundle, b)
    (b / name).write_bytes(data.draw(mutated_bytes((seeds.bundle / name).read_bytes())))
    assert_clean(run_cli(["model", str(b), "--out", str(tmp_path / "m.json")]), name)


# -------------------------------------------------------------------------------- models


@fuzz(400)
@given(data=st.data())
def test_model_export_urdf(seeds: Seeds, tmp_path: Path, data: st.DataObject) -> None:
    text = data.draw(mutated_json(seeds.json(seeds.model)))
    m = tmp_path / "model.json"
    m.write_text(text, encoding="utf-8", errors="surrogateescape")
    out = _fresh(tmp_path, "out")
    o = run_cli(["export-urdf", str(m), "--out", str(out / "f.urdf")])
    assert_clean(o, text[:300])
    if o.rc == 0:
        root = ET.parse(out / "f.urdf").getroot()  # well-formed XML
        assert root.tag == "robot"
        assert not root.findall(".//link[@name='injected']")
        assert "inf" not in (out / "f.urdf").read_text().lower().replace("info", "")
    _no_temporaries(out)


@fuzz(80)
@given(data=st.data())
def test_model_show(seeds: Seeds, tmp_path: Path, data: st.DataObject) -> None:
    text = data.draw(mutated_json(seeds.json(seeds.model)))
    m = tmp_path / "model.json"
    m.write_text(text, encoding="utf-8", errors="surrogateescape")
    out = _fresh(tmp_path, "out")
    assert_clean(run_cli(["show", str(m), "--out", str(out / "b.png")], timeout=60), text[:300])
    _no_temporaries(out)


_PLAN = ["--furniture-pose", "1.6,0,3.14159", "--steps", "5", "--figure", "none"]


@fuzz(40)
@given(data=st.data())
def test_model_plan(seeds: Seeds, tmp_path: Path, data: st.DataObject) -> None:
    text = data.draw(mutated_json(seeds.json(seeds.model), max_edits=1))
    m = tmp_path / "model.json"
    m.write_text(text, encoding="utf-8", errors="surrogateescape")
    out = _fresh(tmp_path, "out")
    o = run_cli(["plan", str(m), *_PLAN, "--out", str(out / "p.json")], timeout=120)
    assert_clean(o, text[:300])
    _no_temporaries(out)


@fuzz(50)
@given(data=st.data())
def test_map_plan(seeds: Seeds, tmp_path: Path, data: st.DataObject) -> None:
    text = data.draw(mutated_json(seeds.json(seeds.map)))
    mp = tmp_path / "map.json"
    mp.write_text(text, encoding="utf-8", errors="surrogateescape")
    out = _fresh(tmp_path, "out")
    argv = ["plan", str(seeds.model), *_PLAN, "--map", str(mp), "--out", str(out / "p.json")]
    assert_clean(run_cli(argv, timeout=120), text[:300])
    _no_temporaries(out)


@fuzz(120)
@given(
    pose=st.lists(
        st.sampled_from(["0", "-1.2", "1e6", "nan", "inf", "1e300", "3.14", "", "-0", "1e-300"]),
        min_size=1,
        max_size=4,
    ),
    flag=st.sampled_from(["--furniture-pose", "--start", "--opening", "--steps"]),
)
def test_plan_flags(seeds: Seeds, tmp_path: Path, pose: list[str], flag: str) -> None:
    value = ",".join(pose) if flag in ("--furniture-pose", "--start") else pose[0]
    argv = [
        "plan",
        str(seeds.model),
        "--furniture-pose",
        "1.6,0,3.14159",
        "--steps",
        "5",
        "--figure",
        "none",
        "--out",
        str(tmp_path / "p.json"),
        flag,
        value,
    ]
    assert_clean(run_cli(argv, timeout=120), f"{flag} {value}")


# -------------------------------------------------------------------------------- robots


@fuzz(240)
@given(data=st.data())
def test_robot_spec(seeds: Seeds, tmp_path: Path, data: st.DataObject) -> None:
    from imfurn.errors import ImfurnError
    from imfurn.robot import MobileManipulator, RobotSpec

    text = data.draw(mutated_json(seeds.json(seeds.spec)))
    spec_path = seeds.spec.parent / f"fuzz-{os.getpid()}.json"
    spec_path.write_text(text, encoding="utf-8", errors="surrogateescape")
    try:
        MobileManipulator(RobotSpec.load(spec_path))
    except ImfurnError:
        pass
    finally:
        spec_path.unlink()


# -------------------------------------------------------------------------------- store


@fuzz(160)
@given(
    furniture_id=st.one_of(st.text(max_size=40), st.sampled_from(HOSTILE[18:26])),
    version=st.one_of(st.integers(-(2**70), 2**70).map(str), st.text(max_size=10)),
)
def test_store_ids_and_versions(
    seeds: Seeds, tmp_path: Path, furniture_id: str, version: str
) -> None:
    db = tmp_path / "store.db"
    assert_clean(
        run_cli(["store", "put", str(db), furniture_id, str(seeds.model)]), f"put {furniture_id!r}"
    )
    assert_clean(run_cli(["store", "history", str(db), furniture_id]), "history")
    o = run_cli(
        [
            "store",
            "get",
            str(db),
            furniture_id,
            "--version",
            version,
            "--out",
            str(tmp_path / "got.json"),
        ]
    )
    assert_clean(o, f"get {furniture_id!r} --version {version!r}")


@pytest.fixture(scope="module")
def store_bytes(seeds: Seeds, tmp_path_factory: pytest.TempPathFactory) -> bytes:
    db = tmp_path_factory.mktemp("store") / "store.db"
    for i in range(3):
        assert run_cli(["store", "put", str(db), f"drawer-{i}", str(seeds.model)]).rc == 0
    return db.read_bytes()


@fuzz(120)
@given(data=st.data())
def test_store_file(store_bytes: bytes, tmp_path: Path, data: st.DataObject) -> None:
    db = tmp_path / "store.db"
    db.unlink(missing_ok=True)
    if data.draw(st.booleans()):
        db.write_bytes(data.draw(mutated_bytes(store_bytes)))
    else:  # a tampered row: one column of one version replaced
        db.write_bytes(store_bytes)
        con = sqlite3.connect(db, isolation_level=None)
        table, cols = next(
            (t, [c[1] for c in con.execute(f"PRAGMA table_info({t})")])
            for (t,) in con.execute("SELECT name FROM sqlite_master WHERE type='table'")
            if t != "sqlite_sequence"
        )
        col = data.draw(st.sampled_from(cols))
        val = data.draw(st.sampled_from([None, "abc", b"\xff\xfe", -1, 2**62, "{", 1.5]))
        try:
            con.execute(f'UPDATE "{table}" SET "{col}" = ?', (val,))
        except sqlite3.Error:  # the schema refuses this tampering itself: nothing to test
            assume(False)
        finally:
            con.close()
    for argv in (
        ["store", "list", str(db)],
        ["store", "history", str(db), "drawer-1"],
        ["store", "get", str(db), "drawer-1", "--out", str(tmp_path / "g.json")],
    ):
        assert_clean(run_cli(argv), " ".join(argv[:2]))
