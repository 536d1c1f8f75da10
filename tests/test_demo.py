"""``imfurn demo``: the whole pipeline per kind, its report, and a third-party kind through it."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from imfurn.models import IMModel
from imfurn.planning import Plan
from imfurn.report.demo import run_demo

from .plugin_fixtures import install_fake


def test_demo_of_one_kind_writes_the_report(tmp_path) -> None:
    messages: list[str] = []
    (r,) = run_demo(["drawer"], seed=0, out=tmp_path, progress=messages.append)
    assert r.kind == r.fitted_kind == "drawer"
    assert r.fit_error is not None and r.fit_error < 3.0  # degrees
    assert r.planning_s is not None and r.opened is not None
    assert any("planning" in m for m in messages)
    d = tmp_path / "drawer"
    model = IMModel.model_validate_json((d / "model.json").read_text())
    assert model.kind == "drawer"
    plan = Plan.load(d / "plan.json")
    assert plan.kind == "drawer" and len(plan.poses) > 5
    # the plan starts elsewhere than the teaching did
    taught = json.loads((d / "session" / "session.json").read_text())["log"]["samples"][0]
    assert abs(plan.q_start[0] - taught["x"]) + abs(plan.q_start[1] - taught["y"]) > 0.2
    html = (tmp_path / "index.html").read_text()
    for fig in ("drawer/teaching.png", "drawer/plan.png"):
        assert fig in html and (tmp_path / fig).stat().st_size > 10_000
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary[0]["kind"] == "drawer" and summary[0]["ok"] == r.ok
    assert (tmp_path / "models.db").exists() and (d / "furniture.urdf").exists()


def test_a_third_party_kind_runs_through_the_demo(tmp_path) -> None:
    """The tutorial's flap kind, installed outside the repo, with no change to the core."""
    site = tmp_path / "site"
    install_fake(site, "imfurn-flap", "flap", "imfurn_flap", None)
    env = {**os.environ, "PYTHONPATH": str(site)}
    env.pop("IMFURN_PLUGINS", None)
    out = tmp_path / "report"
    proc = subprocess.run(
        [sys.executable, "-m", "imfurn.cli", "demo", "--kind", "flap", "--out", str(out)],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert proc.returncode in (0, 1), proc.stderr
    assert "| flap |" in proc.stdout
    (row,) = json.loads((out / "summary.json").read_text())
    assert row["fitted_kind"] == "flap", row["reason"]
    assert row["planning_s"] is not None
    model = IMModel.model_validate_json((out / "flap" / "model.json").read_text())
    assert model.articulation.joint_type == "revolute" and abs(model.articulation.axis[2]) < 0.1
    assert (out / "flap" / "plan.png").exists()


def test_demo_of_an_unknown_kind(tmp_path, capsys) -> None:
    from imfurn.cli import main

    assert main(["demo", "--kind", "hovercraft", "--out", str(tmp_path)]) == 2
    assert "hovercraft" in capsys.readouterr().err


def test_the_report_escapes_what_comes_from_plugins_and_files(tmp_path) -> None:
    import re

    from imfurn.report.demo import _COLUMNS, DemoResult, _html, summary_table

    hostile = "<script>alert('x')</script> | a | b\n| c | d | e | f | g | h |"
    r = DemoResult(kind="drawer", stage="<b>plan</b>", reason=hostile)
    r.files = {
        "teaching": str(tmp_path / "drawer" / "it's <img>.png"),
        "model": str(tmp_path / "drawer" / 'm"odel.json'),
    }
    page = _html([r], tmp_path, robot="<i>robot</i>", seed=0)
    assert "<script>" not in page and "<b>plan</b>" not in page and "<i>robot" not in page
    assert "&lt;script&gt;" in page and "&lt;i&gt;robot&lt;/i&gt;" in page
    rows = re.findall(r"<tr>(.*?)</tr>", page, re.S)
    assert len(rows) == 2 and rows[1].count("<td>") == len(_COLUMNS)  # the reason: one cell
    for src in re.findall(r"(?:src|href)='([^']*)'", page):
        assert "<" not in src and '"' not in src and " " not in src
    table = [line for line in summary_table([r]).splitlines() if line.startswith("|")]
    assert len(table) == 3 and table[2].count(" | ") == len(_COLUMNS) - 1


def test_the_teaching_figure_is_written_atomically(tmp_path) -> None:
    import pytest

    from imfurn.errors import OutputError
    from imfurn.report.teaching import teaching_figure
    from imfurn.sim import simulate_session

    session, truth = simulate_session("drawer", seed=1)
    folder = tmp_path / "figures"
    folder.mkdir()
    with pytest.raises(OutputError, match="is a folder"):
        teaching_figure(session, truth.teach.phases, folder)
    assert list(folder.iterdir()) == []
    out = teaching_figure(session, None, tmp_path / "teaching")  # no suffix: still a PNG
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["figures", "teaching"]


def test_demo_refuses_a_bad_seed_or_report_folder(tmp_path, capsys) -> None:
    import pytest

    from imfurn.cli import main
    from imfurn.errors import InputError, OutputError

    plain = tmp_path / "plain"
    plain.write_text("x")
    with pytest.raises(OutputError, match="report folder"):
        run_demo(["drawer"], out=plain / "report")
    with pytest.raises(InputError, match="seed"):
        run_demo(["drawer"], seed=-1, out=tmp_path / "r")
    code = main(["demo", "--kind", "drawer", "--seed", "-3", "--out", str(tmp_path / "r")])
    assert code == 2 and "must be between 0 and" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plain"]
