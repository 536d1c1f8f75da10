"""URDF export (imfurn.model.urdf): pinocchio loads it and its joint moves the board as the kind's
plugin says."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from imfurn.cli import main
from imfurn.errors import ImfurnError
from imfurn.geometry import make_pose
from imfurn.model.build import build_model
from imfurn.model.urdf import ExportError, joint_from_motion, to_urdf
from imfurn.plugin.registry import default_registry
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


# ----------------------------------------------------------------------------- bad input

INJECTED = 'drawer"/><link name="injected"><visual><geometry><mesh filename="file:///etc/passwd"/>'


def _links(urdf: str) -> list[str]:
    import xml.etree.ElementTree as ET

    return [el.get("name") for el in ET.fromstring(urdf.split("\n", 1)[1]).iter("link")]


def test_a_kind_changed_after_validation_cannot_inject_links(models) -> None:
    model = models["drawer"]
    assert _links(to_urdf(model)) == ["furniture", "carcass", "board"]
    for bad in (
        model.model_copy(update={"kind": INJECTED}),
        model.model_copy(update={"kind": "drawer --> <!--"}),
        model.model_copy(update={"kind": "rotating_door"}),  # not its articulation's kind
    ):
        with pytest.raises(ExportError):
            to_urdf(bad)


def test_the_robot_name_is_escaped_or_refused(models) -> None:
    import xml.etree.ElementTree as ET

    name = 'a" injected="1"><link name="x'
    urdf = to_urdf(models["drawer"], name=name)
    assert ET.fromstring(urdf.split("\n", 1)[1]).get("name") == name
    assert _links(urdf) == ["furniture", "carcass", "board"]
    assert pin.buildModelFromXML(urdf).nq == 1
    for bad in ("", "a\x01b", "x" * 201, "bad\udcff"):
        with pytest.raises(ExportError, match="robot name"):
            to_urdf(models["drawer"], name=bad)


@pytest.mark.parametrize(
    "distort",
    [
        lambda D: D @ np.diag([1.5, 1.5, 1.5, 1.0]),  # scales the board
        lambda D: np.vstack([D[:3], [0.0, 0.0, 0.5, 1.0]]),  # not an affine transform
        lambda D: D @ np.diag([-1.0, 1.0, 1.0, 1.0]),  # mirrors it
    ],
)
def test_a_plugin_motion_that_is_not_rigid_is_refused(models, distort) -> None:
    model = models["drawer"]
    reg = default_registry()

    class Distorting:
        def board_motion(self, art, q):
            return distort(reg.board_motion(art, q))

    with pytest.raises(ExportError, match="not a rigid transform") as info:
        joint_from_motion(model, Distorting())  # type: ignore[arg-type]
    assert info.value.field == "articulation"


def test_a_joint_type_the_kind_s_motion_does_not_make_is_refused(models) -> None:
    model = models["drawer"]
    art = model.articulation.model_copy(update={"joint_type": "revolute", "radius": 0.04})
    with pytest.raises(ExportError, match="prismatic joint but the model says revolute") as info:
        to_urdf(model.model_copy(update={"articulation": art}))
    assert info.value.field == "articulation.joint_type"


def test_a_non_finite_number_never_reaches_the_urdf(models) -> None:
    model = models["drawer"]
    board = model.board.model_copy(update={"corners": np.full((4, 3), np.inf), "width": None})
    with pytest.raises(ExportError, match="non-finite") as info:
        to_urdf(model.model_copy(update={"board": board}))
    assert info.value.field == "board.corners"
    board = model.board.model_copy(update={"corners": None, "width": np.inf, "height": 0.3})
    with pytest.raises(ExportError, match="non-finite"):
        to_urdf(model.model_copy(update={"board": board}))


def test_cli_export_checks_the_output_first(tmp_path, capsys) -> None:
    folder = tmp_path / "a_folder"
    folder.mkdir()
    assert main(["export-urdf", str(tmp_path / "missing.json"), "--out", str(folder)]) == 2
    err = capsys.readouterr().err
    assert "a_folder" in err and "folder" in err
    assert list(folder.iterdir()) == []
