"""Continuous joints (pinocchio's ``nq = 2, nv = 1``) through the robot's kinematics: one angle
per joint in ``theta``, the same poses and Jacobians as pinocchio's own model, IK that turns
the short way through +-pi; and every joint imfurn cannot move named at once."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from imfurn.errors import RobotError
from imfurn.planning.collision import RobotCollisionModel
from imfurn.robot import MobileManipulator, RobotSpec, example_robot_data_dir
from imfurn.robot.build import CONTINUOUS_RANGE

REPO = Path(__file__).resolve().parents[1]
BUNDLED = REPO / "imfurn" / "robots"
CONTINUOUS = ("arm_joint_4", "arm_joint_6")  # turned into continuous joints below


def _urdf_with(tmp: Path, types: dict[str, str]) -> Path:
    """The bundled URDF with the named joints' types changed (limits dropped for non-revolute
    ones, as a continuous joint's URDF has none)."""
    text = (BUNDLED / "imfurn_katana.urdf").read_text()
    for name, kind in types.items():
        pat = re.compile(rf'(<joint name="{name}" type=")revolute(">.*?)(<limit [^>]*/>)', re.S)
        text, n = pat.subn(lambda m, k=kind: m.group(1) + k + m.group(2), text)
        assert n == 1, name
    path = tmp / "robot.urdf"
    path.write_text(text)
    return path


def _spec(tmp: Path, urdf: Path, **changes) -> RobotSpec:
    data = json.loads((BUNDLED / "imfurn_katana.json").read_text())
    data["urdf"] = str(urdf)
    data.update(changes)
    path = tmp / "spec.json"
    path.write_text(json.dumps(data))
    return RobotSpec.load(path)


@pytest.fixture(scope="module")
def pair(tmp_path_factory) -> tuple[MobileManipulator, MobileManipulator]:
    """(the bundled robot, the same robot with two continuous arm joints)."""
    tmp = tmp_path_factory.mktemp("cont")
    urdf = _urdf_with(tmp, dict.fromkeys(CONTINUOUS, "continuous"))
    return MobileManipulator.bundled(), MobileManipulator(_spec(tmp, urdf))


def _thetas(r: MobileManipulator, n: int = 12) -> list[np.ndarray]:
    rng = np.random.default_rng(3)
    lo, hi = np.maximum(r.lower, -3.0), np.minimum(r.upper, 3.0)  # the revolute twin's range
    return [rng.uniform(lo, hi) for _ in range(n)]


def test_continuous_joints_are_one_angle_with_no_urdf_limits(pair) -> None:
    _, cont = pair
    assert cont.model.nq == cont.n_arm + 2 and cont.model.nv == cont.n_arm
    assert cont.continuous.tolist() == [n in CONTINUOUS for n in cont.arm_joint_names]
    k = [cont.arm_joint_names.index(n) for n in CONTINUOUS]
    assert np.all(cont.lower[k] == -CONTINUOUS_RANGE) and np.all(cont.upper[k] == CONTINUOUS_RANGE)
    assert cont.configuration().shape == (3 + cont.n_arm,)


def test_poses_and_jacobians_match_the_revolute_twin(pair) -> None:
    rev, cont = pair
    for th in _thetas(rev):
        q = rev.configuration(0.4, -0.3, 0.7, th)
        np.testing.assert_allclose(cont.hand_pose(q), rev.hand_pose(q), atol=1e-12)
        np.testing.assert_allclose(cont.camera_pose(q), rev.camera_pose(q), atol=1e-12)
        np.testing.assert_allclose(
            cont.whole_body_jacobian(q), rev.whole_body_jacobian(q), atol=1e-12
        )
        np.testing.assert_allclose(cont.arm_jacobian(th), rev.arm_jacobian(th), atol=1e-12)


def test_pinocchio_coordinates_are_cos_sin(pair) -> None:
    _, cont = pair
    th = _thetas(cont)[0]
    qm = cont.model_configuration(th)
    for name, a in zip(cont.arm_joint_names, th, strict=True):
        j = cont.model.joints[cont.model.getJointId(name)]
        want = [math.cos(a), math.sin(a)] if name in CONTINUOUS else [a]
        np.testing.assert_allclose(qm[j.idx_q : j.idx_q + j.nq], want, atol=1e-15)
    np.testing.assert_allclose(cont.theta_from_model(qm), th, atol=1e-12)
    # the full model too: pinocchio's own frame placement agrees with the robot's
    full = cont.full_model
    data = full.createData()
    pin.framesForwardKinematics(full, data, cont.full_configuration(th))
    np.testing.assert_allclose(
        data.oMf[full.getFrameId("gripper_link")].homogeneous,
        cont.frame_pose_base(th, "gripper_link"),
        atol=1e-12,
    )


def test_jacobian_of_a_continuous_joint_is_its_angle_derivative(pair) -> None:
    _, cont = pair
    th = _thetas(cont)[1]
    q = cont.configuration(0.0, 0.0, 0.0, th)
    J = cont.whole_body_jacobian_full(q)
    eps = 1e-6
    for name in CONTINUOUS:
        i = 3 + cont.arm_joint_names.index(name)
        dq = np.zeros_like(q)
        dq[i] = eps
        dp = (cont.hand_pose(q + dq)[:3, 3] - cont.hand_pose(q - dq)[:3, 3]) / (2 * eps)
        np.testing.assert_allclose(dp, J[:3, i], atol=1e-7)


def test_ik_turns_a_continuous_joint_the_short_way_through_pi(pair) -> None:
    _, cont = pair
    k = cont.arm_joint_names.index("arm_joint_6")  # the hand's roll
    th = cont.neutral_arm()
    th[k] = 3.0
    q0 = cont.configuration(0.0, 0.0, 0.0, th)
    goal = th.copy()
    goal[k] = -3.0  # the same as 3.283: 0.283 rad on through +pi
    target = cont.hand_pose(cont.configuration(0.0, 0.0, 0.0, goal))
    q, ok, err = cont.ik(target, q0)
    assert ok and err < 1e-4
    # the angle went on towards +pi (the short way, 0.28 rad), not back round through 0
    # (6 rad), and is not wrapped into [-pi, pi] on the way
    assert 3.0 <= q[3 + k] <= 3.0 + 0.5
    assert np.all(np.abs(q[3:] - q0[3:])[cont.continuous] < math.pi)
    np.testing.assert_allclose(cont.hand_pose(q), target, atol=1e-4)


def test_collision_model_places_shapes_with_continuous_joints(pair) -> None:
    rev, cont = pair
    a, b = RobotCollisionModel(rev), RobotCollisionModel(cont)
    for th in _thetas(rev, 4):
        q = rev.configuration(0.2, 0.1, -0.5, th)
        np.testing.assert_allclose(b.placement_array(q), a.placement_array(q), atol=1e-12)


def test_joint_limits_override_a_continuous_joints_range(tmp_path: Path) -> None:
    urdf = _urdf_with(tmp_path, {"arm_joint_6": "continuous"})
    spec = _spec(tmp_path, urdf, joint_limits={"arm_joint_6": [-4.0, 4.0]})
    r = MobileManipulator(spec)
    assert (r.lower[5], r.upper[5]) == (-4.0, 4.0)


def test_every_unsupported_arm_joint_is_named_at_once(tmp_path: Path) -> None:
    urdf = _urdf_with(tmp_path, {"arm_joint_2": "floating", "arm_joint_5": "planar"})
    spec = _spec(tmp_path, urdf)
    with pytest.raises(RobotError) as info:
        MobileManipulator(spec)
    msg = str(info.value)
    assert "spec.json" in msg and "'arm_joints'" in msg
    assert "'arm_joint_2' is a floating joint" in msg
    assert "'arm_joint_5' is a planar joint" in msg
    assert "JointModel" not in msg  # the URDF's words, not pinocchio's
    assert "take these out of 'arm_joints'" in msg


@pytest.mark.skipif(example_robot_data_dir() is None, reason="example-robot-data not installed")
def test_pr2_loads_and_its_arm_reaches_a_handle() -> None:
    r = MobileManipulator.from_file(REPO / "robots" / "pr2.json")
    assert r.n_arm == 7 and r.drive.holonomic
    assert [n for n, c in zip(r.arm_joint_names, r.continuous, strict=True) if c] == [
        "r_forearm_roll_joint",
        "r_wrist_roll_joint",
    ]
    # a handle 0.75 m high, 1.2 m ahead of the base: approach forward, fingers closing
    # horizontally; the base may move (to where the planner would put it)
    T = np.eye(4)
    T[:3, :3] = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    T[:3, 3] = (1.2, 0.0, 0.75)
    q, ok, err = r.ik(T, r.configuration(), move_base=True)
    assert ok, err
    assert r.within_limits(q)
    np.testing.assert_allclose(r.hand_pose(q), T, atol=1e-3)
