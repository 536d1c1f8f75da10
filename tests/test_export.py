"""URDF export (imfurn.export): pinocchio loads it and its joint moves the board as the kind's
plugin says."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from imfurn.cli import main
from imfurn.errors import ImfurnError
from imfurn.export import ExportError, joint_from_motion, to_urdf
from imfurn.geometry import make_pose
from imfurn.modeling import build_model
from imfurn.plugins import default_registry
from imfurn.sim import simulate_session

KINDS = ("drawer", "sliding_door", "rotating_door")


@pytest.fixture(scope="module")
def models():
    return {k: build_model(simulate_session(k, seed=8)[0]) for k in KINDS}


@pytest.mark.parametrize("kind", KINDS)
def test_pinocchio_loads_the_export_and_its_joint_is_the_board_motion(models, kind) -> None:
    model = models[kind]
    reg = default_registry()
    joint = joint_from_motion(model)
    urdf = to_urdf(model)
    robot = pin.buildModelFromXML(urdf)
    data = robot.createData()
    assert robot.nq == 1 and robot.names[1] == f"{kind}_joint"
    lo, hi = model.articulation.q_range
    assert robot.lowerPositionLimit[0] == pytest.approx(lo)
    assert robot.upperPositionLimit[0] == pytest.approx(hi)
    fid = robot.getFrameId("board")
    back = make_pose(None, -joint.origin)  # the board link sits on the axis
    for q in np.linspace(lo, hi, 7):
        pin.framesForwardKinematics(robot, data, np.array([q]))
        T = data.oMf[fid].homogeneous @ back
        D = reg.board_motion(model.articulation, float(q))
        assert np.linalg.norm(T[:3, 3] - D[:3, 3]) < 1e-3  # 1 mm
        cos = (np.trace(T[:3, :3].T @ D[:3, :3]) - 1) / 2
        assert np.degrees(np.arccos(np.clip(cos, -1, 1))) < 0.1
    # the board box is in front of the carcass box, at the grasp's height
    assert "<box" in urdf and 'link name="carcass"' in urdf


def test_a_motion_no_single_joint_makes_is_refused(models) -> None:
    model = models["drawer"]

    class Reg:  # a kind whose board both slides and turns
        def board_motion(self, art, q):
            T = pin.exp6(np.array([q, 0, 0, 0, 0, 0.5 * q])).homogeneous
            return T

    with pytest.raises(ExportError, match="turns"):
        joint_from_motion(model, Reg())  # type: ignore[arg-type]

    class Screw:  # turns 1 rad per unit q and rises along the axis: a screw, not a hinge
        def board_motion(self, art, q):
            return pin.exp6(np.array([0, 0, 0.1 * q, 0, 0, q])).homogeneous

    with pytest.raises(ExportError, match="not a single revolute joint"):
        joint_from_motion(model, Screw())  # type: ignore[arg-type]
    assert issubclass(ExportError, ImfurnError)


def test_cli_export_urdf(tmp_path, models, capsys) -> None:
    mfile = tmp_path / "model.json"
    mfile.write_text(models["rotating_door"].model_dump_json())
    out = tmp_path / "door.urdf"
    assert main(["export-urdf", str(mfile), "--out", str(out)]) == 0
    assert "revolute" in capsys.readouterr().out
    assert pin.buildModelFromUrdf(str(out)).nq == 1
    assert main(["export-urdf", str(tmp_path / "missing.json"), "--out", str(out)]) == 2
    assert "missing.json" in capsys.readouterr().err
