"""A robot's head gaze: the spec's head joints, the camera over the head's postures, the
posture a session looks with (recorded in the spec it embeds) and the pre-grasp look."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from imfurn.camera import CameraIntrinsics
from imfurn.errors import FormatError, RobotError
from imfurn.io.session import TeachSession
from imfurn.report.demo import demo_seed
from imfurn.robot import MobileManipulator, RobotSpec, example_robot_data_dir
from imfurn.robot.gaze import HeadGaze, image_margin
from imfurn.sim import simulate_session

REPO = Path(__file__).resolve().parents[1]
TIAGO_SPEC = REPO / "robots" / "tiago.json"

needs_erd = pytest.mark.skipif(
    example_robot_data_dir() is None, reason="example-robot-data is not installed"
)


def _tiago_data() -> dict:
    return json.loads(TIAGO_SPEC.read_text())


def _spec(data: dict) -> RobotSpec:
    return RobotSpec.from_mapping(data, base_dir=TIAGO_SPEC.parent)


# -- the spec -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"head_1_joint": [0.5, -0.5]}, "lower < upper"),
        ({"head_2_joint": [-0.3, 0.3]}, "outside its range"),  # locked at -0.55
        ({"arm_1_joint": [-1.0, 1.0]}, "arm joints"),
    ],
)
def test_bad_head_joints_are_format_errors(change: dict, message: str) -> None:
    data = _tiago_data()
    data["head_joints"] = {**data["head_joints"], **change}
    with pytest.raises(FormatError, match=message) as exc:
        _spec(data)
    assert exc.value.field == "head_joints"


def test_a_spec_without_head_joints_has_one_posture_and_with_head_checks_its_input() -> None:
    data = _tiago_data()
    spec = _spec(data)
    assert spec.head_posture() == {"head_1_joint": 0.0, "head_2_joint": -0.55}
    turned = spec.with_head({"head_2_joint": -0.8})
    assert turned.locked_joints["head_2_joint"] == -0.8
    assert turned.locked_joints["torso_lift_joint"] == spec.locked_joints["torso_lift_joint"]
    assert spec.locked_joints["head_2_joint"] == -0.55  # a copy
    with pytest.raises(RobotError, match="outside its range"):
        spec.with_head({"head_2_joint": -1.2})
    with pytest.raises(RobotError, match="not one of the head joints"):
        spec.with_head({"torso_lift_joint": 0.2})
    del data["head_joints"]
    plain = _spec(data)
    assert plain.head_posture() == {}
    with pytest.raises(RobotError, match="not one of the head joints"):
        plain.with_head({"head_2_joint": -0.8})


def test_the_bundled_robot_looks_as_its_spec_says(robot: MobileManipulator) -> None:
    gaze = HeadGaze(robot)
    assert not gaze.movable and gaze.postures == [{}]
    q = robot.configuration(0.2, -0.1, 0.3)
    np.testing.assert_allclose(gaze.camera_pose(q, {}), robot.camera_pose(q))
    assert gaze.robot({}) is robot


# -- TIAGo's head ---------------------------------------------------------------------------------


@needs_erd
def test_a_head_range_outside_the_urdf_is_a_robot_error() -> None:
    data = _tiago_data()
    data["head_joints"]["head_2_joint"] = [-2.0, 0.3]
    with pytest.raises(RobotError, match="URDF's limits"):
        MobileManipulator(_spec(data))


@needs_erd
def test_the_camera_over_the_head_postures(tiago: MobileManipulator) -> None:
    gaze = HeadGaze(tiago)
    assert gaze.movable and gaze.postures[0] == gaze.default
    # nearest the default first, every posture inside the ranges
    d0 = np.array(list(gaze.default.values()))
    dist = [np.linalg.norm(np.array(list(p.values())) - d0) for p in gaze.postures]
    assert np.all(np.diff(dist) >= -1e-12)
    for p in gaze.postures:
        for name, (lo, hi) in tiago.spec.head_joints.items():
            assert lo - 1e-9 <= p[name] <= hi + 1e-9
    q = tiago.configuration(0.3, 0.1, 0.4)
    np.testing.assert_allclose(gaze.camera_pose(q, gaze.default), tiago.camera_pose(q))
    posture = {"head_1_joint": 0.4, "head_2_joint": -0.2}
    turned = gaze.robot(posture)
    assert gaze.robot(posture) is turned  # built once
    np.testing.assert_allclose(gaze.camera_pose(q, posture), turned.camera_pose(q), atol=1e-12)
    # the head turned left: the camera looks further left (world +y with phi = 0)
    q0 = tiago.configuration()
    assert gaze.camera_pose(q0, posture)[1, 2] > tiago.camera_pose(q0)[1, 2] + 0.2


@needs_erd
def test_aim_at_keeps_the_default_when_it_sees_and_turns_the_least_otherwise(
    tiago: MobileManipulator,
) -> None:
    gaze, k = HeadGaze(tiago), CameraIntrinsics()
    q = tiago.configuration()
    T = tiago.camera_pose(q)
    ahead = T[:3, 3] + 1.0 * T[:3, 2]  # on the optical axis
    assert gaze.aim_at(q, ahead[None], k, 10.0) == gaze.default
    high = np.array([[1.0, 0.0, 1.6], [1.0, 0.2, 1.6]])  # above the tilted-down view
    assert image_margin(k, T, high) < 10.0
    up = gaze.aim_at(q, high, k, 10.0)
    assert up is not None and up["head_2_joint"] > gaze.default["head_2_joint"]
    assert image_margin(k, gaze.camera_pose(q, up), high) >= 10.0
    # one step less and it would not see them: the least turn that does
    less = dict(up, head_2_joint=up["head_2_joint"] - 0.05)
    assert image_margin(k, gaze.camera_pose(q, less), high) < 10.0
    behind = np.array([[-2.0, 0.0, 0.8]])
    assert gaze.aim_at(q, behind, k, 10.0) is None


@needs_erd
def test_a_session_records_the_head_posture_it_looked_with(tiago, tmp_path) -> None:
    # this door's first furniture is out of the default view (docs/benchmarks.md: the door
    # was never taught with the head locked)
    session, truth = simulate_session(
        "rotating_door", seed=demo_seed(16, "rotating_door"), robot=tiago
    )
    head = session.metadata["head"]
    assert head != tiago.spec.head_posture()
    loaded = TeachSession.load(session.save(tmp_path / "s"))
    spec = loaded.resolved_robot_spec()
    assert {n: spec.locked_joints[n] for n in head} == head
    # modelling from the bundle sees the camera where the simulation put it
    np.testing.assert_allclose(
        loaded.capture_pose("before"), truth.T_world_camera["before"], atol=1e-9
    )
    corners = truth.furniture.board_corners_world(0.0)
    assert image_margin(CameraIntrinsics(), truth.T_world_camera["before"], corners) >= 10.0
