"""From a teaching session to an IM-model (imfurn.model.build) and the session commands."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from imfurn.cli import main
from imfurn.geometry import axis_angle_to
from imfurn.io.session import TeachSession
from imfurn.model.build import build_model, hand_trajectory
from imfurn.models import IMModel
from imfurn.robot import example_robot_data_dir
from imfurn.sim import simulate_session

REPO = Path(__file__).resolve().parents[1]
KINDS = ("drawer", "sliding_door", "rotating_door")


def check_model(
    model: IMModel, truth, *, dir_deg: float, hinge_mm: float, grasp_mm: float = 20.0
) -> None:
    """The model's articulation, taken to the world through the start odometry, is the truth's."""
    assert model.kind == truth.kind
    T_wf = truth.teach.T_world_odom @ model.T_teach_furniture
    art = model.articulation.transformed(T_wf, "world")
    true = truth.articulation_world
    assert np.degrees(axis_angle_to(art.axis, true.axis)) < dir_deg
    if art.joint_type == "revolute":
        grasp = T_wf[:3, 3]

        def foot(o, a):
            return o + ((grasp - o) @ a) * a

        err = np.linalg.norm(foot(art.origin, art.axis) - foot(true.origin, true.axis))
        assert err < hinge_mm / 1000
    # the taught range (from the closed furniture), in the articulation's own units
    assert art.q_range[1] - art.q_range[0] == pytest.approx(true.q_range[1], rel=0.1, abs=0.01)
    # the grasp is where the hand held the handle when the furniture was closed
    handle0 = truth.teach.T_world_handle[truth.teach.phases.handle[0]]
    assert np.linalg.norm(T_wf[:3, 3] - handle0[:3, 3]) < grasp_mm / 1000
    # furniture frame: z up, x horizontal and pointing out of the board (towards the robot)
    assert np.allclose(T_wf[:3, 2], [0, 0, 1], atol=1e-9)
    board_out = -handle0[:3, 2]  # the grasp frame's approach axis points into the board
    assert T_wf[:3, 0] @ board_out > np.cos(np.radians(10))


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("seed", [11, 12])
def test_model_from_a_simulated_session(kind, seed) -> None:
    session, truth = simulate_session(kind, seed=seed)
    model = build_model(session)
    check_model(model, truth, dir_deg=3.0, hinge_mm=30.0)
    # the phases are the teaching's, within a sample
    found, true = model.provenance["phases"], truth.teach.phases.as_dict()
    for name in ("insert", "handle", "release", "return"):
        assert abs(found[name][0] - true[name][0]) <= 1, name
    # the instructed trajectory covers insert..release, in the furniture frame
    a, b = true["insert"][0], true["release"][1]
    assert abs(len(model.trajectory.times) - (b - a)) <= 2
    assert model.trajectory.frame == "furniture"
    # JSON round trip
    again = IMModel.model_validate_json(model.model_dump_json())
    assert np.allclose(again.T_teach_furniture, model.T_teach_furniture)


def test_hand_trajectory_is_forward_kinematics_on_the_odometry() -> None:
    session, truth = simulate_session("drawer", seed=5)
    traj = hand_trajectory(session)
    robot = session.manipulator()
    q = session.configurations()
    assert traj.frame == "odom" and len(traj.poses) == session.n_samples
    i = session.n_samples // 2
    assert np.allclose(traj.poses[i], robot.hand_pose(q[i]))
    # and close to the true hand (the odometry drifts a little)
    P_w = traj.positions @ truth.teach.T_world_odom[:3, :3].T + truth.teach.T_world_odom[:3, 3]
    assert np.max(np.linalg.norm(P_w - truth.teach.T_world_hand[:, :3, 3], axis=1)) < 0.05


@pytest.mark.skipif(example_robot_data_dir() is None, reason="example-robot-data not installed")
@pytest.mark.parametrize("kind", KINDS)
def test_tiago_sessions_through_a_robot_spec_file(kind, tmp_path) -> None:
    # seed 22: the simulated teacher swings the door 48° (with seed 21 it stops at 19°, too
    # short an arc for a hinge within 3 cm; docs/benchmarks.md has the statistics)
    session, truth = simulate_session(kind, seed=22, robot=REPO / "robots" / "tiago.json")
    assert set(session.log.samples[0].joints) == set(session.manipulator().spec.arm_joints)
    loaded = TeachSession.load(session.save(tmp_path / "tiago"))
    assert loaded.manipulator().name == session.manipulator().name
    # TIAGo drives further while teaching: more odometry drift between the world and the model
    check_model(build_model(loaded), truth, dir_deg=5.0, hinge_mm=30.0, grasp_mm=40.0)


def test_cli_simulate_with_base_scans_then_model(tmp_path, capsys) -> None:
    """The base laser's scans recorded by `imfurn simulate --base-scans` correct the heading,
    and `imfurn model` says by how much and from how many scans."""
    out = tmp_path / "s"
    assert main(["simulate", "drawer", "--seed", "4", "--base-scans", "--out", str(out)]) == 0
    assert (out / "base_scans.npy").exists()
    capsys.readouterr()
    assert main(["model", str(out)]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("odometry"))
    assert "by the base laser" in line and "scans matched" in line


def test_cli_simulate_then_model(tmp_path, capsys) -> None:
    out = tmp_path / "s"
    assert main(["simulate", "sliding_door", "--seed", "2", "--out", str(out)]) == 0
    assert {"session.json", "before.png", "after.png", "scan.npy", "teaching.png"} <= {
        p.name for p in out.iterdir()
    }
    assert main(["simulate", "sliding_door", "--out", str(out)]) == 2  # exists: refused
    capsys.readouterr()
    assert main(["model", str(out), "--json"]) == 0
    model = json.loads(capsys.readouterr().out)
    assert model["kind"] == "sliding_door" and (out / "model.json").exists()
    # forcing a kind the motion is not gives exit code 1 and the reason
    assert main(["model", str(out), "--kind", "drawer", "--out", str(tmp_path / "m.json")]) == 1
    assert "drawer" in capsys.readouterr().err
    assert not (tmp_path / "m.json").exists()


def test_cli_model_bad_bundle(tmp_path, capsys) -> None:
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "session.json").write_text('{"format": "imfurn.session", "vers')
    assert main(["model", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert "session.json" in err and len(err.strip().splitlines()) == 1
    assert main(["simulate", "wardrobe_of_narnia", "--out", str(tmp_path / "x")]) == 2
    assert "wardrobe_of_narnia" in capsys.readouterr().err
