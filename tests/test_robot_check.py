"""``imfurn robot check``: each usual mistake named on a deliberately broken spec, none on the
shipped specs, the exit codes, and the figure."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from imfurn.cli import main
from imfurn.robot import MobileManipulator, RobotSpec, example_robot_data_dir
from imfurn.robot.check import check_robot

REPO = Path(__file__).resolve().parents[1]
BUNDLED = REPO / "imfurn" / "robots" / "imfurn_katana.json"
ERD = pytest.mark.skipif(example_robot_data_dir() is None, reason="example-robot-data missing")


def _spec_file(tmp: Path, base: Path = BUNDLED, **changes) -> Path:
    data = json.loads(base.read_text())
    if not data["urdf"].startswith("example-robot-data://"):
        data["urdf"] = str(base.parent / data["urdf"])
    for key, value in changes.items():
        if value and isinstance(value, dict) and isinstance(data.get(key), dict):
            data[key] = {**data[key], **value}
        else:
            data[key] = value
    path = tmp / "robot.json"
    path.write_text(json.dumps(data))
    return path


def _codes(path: Path) -> list[str]:
    return check_robot(MobileManipulator(RobotSpec.load(path))).codes


@pytest.mark.parametrize(
    "spec",
    [
        BUNDLED,
        pytest.param(REPO / "robots" / "tiago.json", marks=ERD),
        pytest.param(REPO / "robots" / "pr2.json", marks=ERD),
    ],
    ids=["bundled", "tiago", "pr2"],
)
def test_the_shipped_specs_are_clean(spec: Path, capsys) -> None:
    assert _codes(spec) == []
    assert main(["robot", "check", str(spec)]) == 0
    out = capsys.readouterr().out
    assert "arm chain" in out and "ok: no mistakes found" in out


def test_a_hand_frame_with_z_across_the_wrist_is_named(tmp_path: Path) -> None:
    path = _spec_file(
        tmp_path, ee_frame="tool", extra_frames={"tool": {"parent": "hand", "rpy": [0, 1.5708, 0]}}
    )
    assert "hand_z" in _codes(path)


def test_a_hand_frame_with_the_fingers_along_y_is_named(tmp_path: Path) -> None:
    path = _spec_file(
        tmp_path, ee_frame="tool", extra_frames={"tool": {"parent": "hand", "rpy": [0, 0, 1.5708]}}
    )
    assert _codes(path) == ["hand_x"]


def test_a_missing_home_and_a_stretched_arm_are_named(tmp_path: Path) -> None:
    codes = _codes(_spec_file(tmp_path, home={}))
    assert codes[0] == "no_home" and "home_reach" in codes  # all zeros: the arm straight up


def test_a_home_in_self_collision_is_named(tmp_path: Path, capsys) -> None:
    home = dict(
        zip(
            [f"arm_joint_{i}" for i in range(1, 7)],
            [-0.08, 1.91, 2.17, -0.85, 0.29, -1.07],
            strict=True,
        )
    )
    path = _spec_file(tmp_path, home=home)
    assert "self_collision" in _codes(path)
    assert main(["robot", "check", str(path)]) == 1
    assert "pedestal_link" in capsys.readouterr().out


@ERD
def test_a_level_head_is_named_with_the_joint_to_tilt(tmp_path: Path, capsys) -> None:
    path = _spec_file(tmp_path, REPO / "robots" / "tiago.json", locked_joints={"head_2_joint": 0.0})
    assert _codes(path) == ["camera_view"]
    assert main(["robot", "check", str(path)]) == 1
    out = capsys.readouterr().out
    assert "warning [camera_view]" in out and "head_2_joint" in out


def test_bad_input_exits_2(tmp_path: Path, capsys) -> None:
    path = _spec_file(tmp_path, arm_joints=["arm_joint_1", "elbow"], home={})
    assert main(["robot", "check", str(path)]) == 2
    assert "elbow" in capsys.readouterr().err
    assert main(["robot", "check", str(tmp_path / "none.json")]) == 2


def test_the_figure_is_written(tmp_path: Path) -> None:
    out = tmp_path / "robot.png"
    assert main(["robot", "check", str(BUNDLED), "--out", str(out)]) == 0
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and 10_000 < len(data) < 200_000


@ERD
def test_a_head_joint_the_camera_does_not_hang_from_is_named(tmp_path: Path) -> None:
    path = _spec_file(
        tmp_path, REPO / "robots" / "tiago.json", head_joints={"hand_thumb_joint": [0.0, 0.5]}
    )
    assert _codes(path) == ["head_joints"]
    finding = check_robot(MobileManipulator(RobotSpec.load(path))).findings[0]
    assert "hand_thumb_joint" in finding.message and "head_1_joint" not in finding.message
