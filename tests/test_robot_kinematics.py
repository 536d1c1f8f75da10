"""The planner's kinematics (:mod:`imfurn.robot.kinematics`) against the robot's own forward
kinematics and Jacobian and against finite differences, for each base type."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from imfurn.robot import MobileManipulator, bundled_robot_spec
from imfurn.robot.kinematics import HandKinematics, arm_reach

BASES = ("diff_drive", "omni", "none")


@pytest.fixture(scope="module", params=BASES)
def robot(request: pytest.FixtureRequest) -> MobileManipulator:
    spec = bundled_robot_spec()
    copy = spec.model_copy(update={"base": request.param})
    copy._base_dir, copy._source = spec._base_dir, spec._source
    return MobileManipulator(copy)


def _configurations(robot: MobileManipulator, n: int = 10) -> list[np.ndarray]:
    rng = np.random.default_rng(5)
    return [
        robot.configuration(
            *rng.uniform([-2.0, -2.0, -np.pi], [2.0, 2.0, np.pi]),
            theta=rng.uniform(robot.lower, robot.upper),
        )
        for _ in range(n)
    ]


def test_pose_and_jacobian_match_the_robot(robot: MobileManipulator) -> None:
    kin = HandKinematics(robot)
    for q in _configurations(robot):
        R, p, J = kin.pose_jacobian(q)
        T = robot.hand_pose(q)
        np.testing.assert_allclose(R, T[:3, :3], atol=1e-12)
        np.testing.assert_allclose(p, T[:3, 3], atol=1e-12)
        assert J.shape == (6, robot.nu)
        np.testing.assert_allclose(J, robot.whole_body_jacobian(q), atol=1e-12)


def test_jacobian_matches_finite_differences(robot: MobileManipulator) -> None:
    """Column i of J is the hand's twist (world axes: linear velocity of the hand point,
    angular velocity) for the input ``u = e_i``, ``q_dot = S(phi) u``."""
    kin = HandKinematics(robot)
    h = 1e-6
    for q in _configurations(robot, 5):
        R, p, J = kin.pose_jacobian(q)
        S = robot.S(q[2])
        for i in range(robot.nu):
            dq = S[:, i]
            Rp, pp, _ = kin.pose_jacobian(q + h * dq)
            Rm, pm, _ = kin.pose_jacobian(q - h * dq)
            v = (pp - pm) / (2 * h)
            w = pin.log3(Rp @ Rm.T) / (2 * h)
            np.testing.assert_allclose(J[:3, i], v, atol=1e-6)
            np.testing.assert_allclose(J[3:, i], w, atol=1e-6)


def test_arm_reach_covers_every_posture(robot: MobileManipulator) -> None:
    shoulder, reach = arm_reach(robot)
    assert shoulder.shape == (3,) and reach > 0.1
    for q in _configurations(robot):
        hand = robot.hand_pose_base(q[3:])[:3, 3]
        assert np.linalg.norm(hand - shoulder) <= reach + 1e-9
