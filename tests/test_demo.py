"""``imfurn demo``: the whole pipeline per kind, its report, and a third-party kind through it."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from imfurn.demo import run_demo
from imfurn.models import IMModel
from imfurn.planning import Plan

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
        capture_output=True, text=True, env=env, timeout=300,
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
