"""`imfurn plan`: plan file, picture, exit codes and error messages."""

from __future__ import annotations

import json

import numpy as np
import pytest

from imfurn.cli import main
from imfurn.planning import Plan
from imfurn.planning.maps import Map2D
from imfurn.robot import MobileManipulator, bundled_robot_spec
from imfurn.sim.execute import random_scene


@pytest.fixture(scope="module")
def model_file(tmp_path_factory) -> tuple:
    robot = MobileManipulator(bundled_robot_spec())
    sc = random_scene("drawer", np.random.default_rng(4), robot)
    d = tmp_path_factory.mktemp("cli")
    path = d / "model.json"
    path.write_text(sc.model.model_dump_json(indent=1))
    return path, sc


def test_plan_command_writes_plan_and_picture(model_file, tmp_path, capsys) -> None:
    path, sc = model_file
    out = tmp_path / "plan.json"
    rc = main(
        [
            "plan",
            str(path),
            "--furniture-pose",
            "1.0,-0.5,0.4",
            "--out",
            str(out),
            "--start",
            "2.6,-0.2,3.0",
        ]
    )
    text = capsys.readouterr().out
    assert rc == 0, text
    plan = Plan.load(out)
    assert plan.success
    T = np.asarray(plan.T_world_furniture)
    np.testing.assert_allclose(T[:2, 3], [1.0, -0.5])
    assert np.arctan2(T[1, 0], T[0, 0]) == pytest.approx(0.4)
    np.testing.assert_allclose(plan.q_start[:3], [2.6, -0.2, 3.0])
    png = out.with_suffix(".png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "wrote" in text and "max hand error" in text


def test_plan_command_with_map_failing_plan_exits_1(model_file, tmp_path, capsys) -> None:
    path, _ = model_file
    # a wall right where the robot would stand in front of the furniture
    m = Map2D([[[1.2, -3.0], [1.35, -3.0], [1.35, 3.0], [1.2, 3.0]]])
    mp = tmp_path / "map.json"
    m.save(mp)
    out = tmp_path / "plan.json"
    rc = main(
        [
            "plan",
            str(path),
            "--furniture-pose",
            "1.0,0.0,0.0",
            "--map",
            str(mp),
            "--out",
            str(out),
            "--start",
            "3.0,0.0,0.0",
            "--figure",
            "none",
        ]
    )
    text = capsys.readouterr().out
    assert rc == 1
    assert "FAILED" in text and "board would run into an obstacle" in text
    assert not Plan.load(out).success
    assert not out.with_suffix(".png").exists()


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--furniture-pose", "1,2"], "X,Y,YAW"),
        (["--furniture-pose", "1,2,nan"], "X,Y,YAW"),
    ],
)
def test_bad_pose_is_a_usage_error(model_file, tmp_path, capsys, args, words) -> None:
    path, _ = model_file
    rc = main(["plan", str(path), *args, "--out", str(tmp_path / "p.json")])
    assert rc == 2
    assert words in capsys.readouterr().err


def test_bad_model_file(tmp_path, capsys) -> None:
    bad = tmp_path / "model.json"
    bad.write_text(json.dumps({"kind": "drawer"}))
    rc = main(["plan", str(bad), "--furniture-pose", "0,0,0", "--out", str(tmp_path / "p.json")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "model.json" in err
    rc = main(
        [
            "plan",
            str(tmp_path / "missing.json"),
            "--furniture-pose",
            "0,0,0",
            "--out",
            str(tmp_path / "p.json"),
        ]
    )
    assert rc == 2


def test_unknown_kind_model(model_file, tmp_path, capsys) -> None:
    path, sc = model_file
    other = tmp_path / "flap.json"
    other.write_text(sc.model.model_copy(update={"kind": "flap_door"}).model_dump_json())
    rc = main(["plan", str(other), "--furniture-pose", "0,0,0", "--out", str(tmp_path / "p.json")])
    assert rc == 2
    assert "flap_door" in capsys.readouterr().err


def test_the_cli_step_bound_is_the_planner_s() -> None:
    from imfurn.cli import plan as cli_plan
    from imfurn.planning import planner

    assert cli_plan.MAX_STEPS == planner.MAX_STEPS
