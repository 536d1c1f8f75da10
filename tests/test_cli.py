"""The imfurn command: plugins and fit-track, exit codes and messages."""

from __future__ import annotations

import json

import numpy as np
import pytest

from imfurn.cli import main
from imfurn.io.tracks import parse_track, read_track, write_track
from imfurn.sim.synthetic import synthetic_track

from .conftest import REPO


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_plugins_lists_the_built_in_kinds(capsys):
    code, out, _ = run(capsys, "plugins")
    assert code == 0
    for kind in ("drawer", "sliding_door", "rotating_door"):
        assert any(
            line.startswith(kind) and line.rstrip().endswith("ok") for line in out.splitlines()
        )
    code, out, _ = run(capsys, "plugins", "--json")
    assert {p["name"] for p in json.loads(out)} >= {"drawer", "rotating_door"}


@pytest.mark.parametrize("kind", ["drawer", "sliding_door", "rotating_door"])
def test_fit_track_on_the_shipped_examples(capsys, kind):
    code, out, _ = run(
        capsys, "fit-track", str(REPO / "examples" / "tracks" / f"{kind}.csv"), "--json"
    )
    assert code == 0
    assert json.loads(out)["kind"] == kind


def test_fit_track_text_output(capsys):
    code, out, _ = run(capsys, "fit-track", str(REPO / "examples/tracks/rotating_door.csv"))
    assert code == 0
    assert out.startswith("kind        rotating_door (revolute)")
    assert "radius" in out and "hinge_side" in out


def test_fit_track_whitespace_file_with_options(tmp_path, capsys):
    st = synthetic_track("drawer", np.random.default_rng(2), free_motion=False)
    f = tmp_path / "t.txt"
    np.savetxt(f, st.positions)
    a = ",".join(str(v) for v in st.approach)
    code, out, _ = run(capsys, "fit-track", str(f), "--approach", a, "--json")
    assert code == 0 and json.loads(out)["kind"] == "drawer"
    code, out, _ = run(capsys, "fit-track", str(f), "--kind", "sliding_door", "--approach", a)
    assert code == 1  # a pull along the approach is no sliding door


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", "no samples"),
        ("x,y,z\n", "header but no samples"),
        ("1 2\n3 4\n", "expected 3"),
        ("1,2,3\n1,2\n", "line 2 has 2 columns"),
        ("x,y,z\n1,2,3\n1,b,3\n", "line 3: 'b' is not a number"),
        ("1 2 3\n1 nan 3\n4 5 6\n", "not finite"),
        ("a,b,c\n1,2,3\n", "does not name the columns"),
        ("t,x,y,z\n0,0,0,0\n1,1,0,0\n1,2,0,0\n3,3,0,0\n", "time does not increase"),
        ("1 1 1\n1 1 1\n1 1 1\n", "at least 3 distinct"),
    ],
)
def test_bad_files_exit_2_with_one_line(tmp_path, capsys, text, match):
    f = tmp_path / "bad.csv"
    f.write_text(text)
    code, out, err = run(capsys, "fit-track", str(f))
    assert code == 2
    assert out == ""
    assert len(err.strip().splitlines()) == 1
    assert "bad.csv" in err
    import re

    assert re.search(match, err), err


def test_missing_file_and_bad_option(tmp_path, capsys):
    code, _, err = run(capsys, "fit-track", str(tmp_path / "nope.csv"))
    assert code == 2 and "cannot read" in err
    code, _, err = run(capsys, "fit-track", "x.csv", "--up", "1,2")
    assert code == 2 and "X,Y,Z" in err


def test_no_kind_exits_1(tmp_path, capsys):
    s = np.linspace(0, 3, 60)
    f = tmp_path / "long.csv"
    write_track(f, np.column_stack([s, np.zeros(60), np.full(60, 0.8)]))
    code, _, err = run(capsys, "fit-track", str(f))
    assert code == 1 and "no furniture kind explains" in err


def test_track_file_round_trip(tmp_path):
    st = synthetic_track("drawer", np.random.default_rng(0))
    f = tmp_path / "a.csv"
    write_track(f, st.positions, times=st.times, orientations=st.orientations)
    tf = read_track(f)
    assert np.allclose(tf.positions, st.positions, atol=1e-6)
    assert np.allclose(tf.times, st.times) and tf.orientations.shape == (len(st.times), 4)
    assert parse_track("# c\n1;2;3\n4;5;6\n").positions.shape == (2, 3)
