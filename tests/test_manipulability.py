"""Error-recovery manipulability C (paper eq. 3, 4, Fig. 7): fast vs exact, trials, term m."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import spearmanr

from imfurn.errors import InputError
from imfurn.planning.manipulability import ErrorModel, Manipulability, error_poses, error_twists
from imfurn.robot import MobileManipulator, bundled_robot_spec


@pytest.fixture(scope="module")
def robot() -> MobileManipulator:
    return MobileManipulator(bundled_robot_spec())


def _postures(robot: MobileManipulator, n: int, seed: int) -> np.ndarray:
    """Random arm postures inside the limits, away from them by 0.15 rad."""
    rng = np.random.default_rng(seed)
    lo, hi = robot.lower + 0.15, robot.upper - 0.15
    return rng.uniform(lo, hi, (n, robot.n_arm))


def test_error_poses_match_first_order_twists(robot: MobileManipulator) -> None:
    """The finite error poses (exact mode) and the linearised twists (fast mode) describe the
    same error to first order."""
    import pinocchio as pin

    T_base_hand = robot.hand_pose_base(robot.neutral_arm())
    e = ErrorModel().samples()[:6] * 0.01  # tiny errors: first order holds
    T_base_targets = error_poses(T_base_hand, e)
    tw = error_twists(T_base_hand[:3, 3], e)
    for T_base_target, t in zip(T_base_targets, tw, strict=True):
        dp = T_base_target[:3, 3] - T_base_hand[:3, 3]
        dr = pin.log3(T_base_target[:3, :3] @ T_base_hand[:3, :3].T)
        np.testing.assert_allclose(np.r_[dp, dr], t, atol=1e-6)


def test_fast_and_exact_rank_postures_alike(robot: MobileManipulator) -> None:
    th = _postures(robot, 14, seed=3)
    fast = Manipulability(robot, mode="fast")
    exact = Manipulability(robot, ErrorModel(n_samples=12), mode="exact")
    cf = fast.costs(th)
    ce = exact.costs(th)
    assert np.all(cf > 0) and np.all(ce > 0)
    rho = spearmanr(cf, ce).statistic
    assert rho > 0.8, (rho, cf, ce)
    # the same scale: expected joint motion of a few-centimetre error, in radians
    assert 0.2 < float(np.median(ce / cf)) < 5.0


def test_stretched_arm_is_worse_than_a_bent_one(robot: MobileManipulator) -> None:
    """Near the stretched-out singularity recovering a hand error costs more joint motion."""
    m = Manipulability(robot, mode="fast")
    bent = robot.neutral_arm()
    stretched = bent.copy()
    stretched[1:3] = np.clip([0.3, 0.05], robot.lower[1:3], robot.upper[1:3])
    c_bent, c_str = m.cost(bent), m.cost(stretched)
    assert c_str > 1.5 * c_bent, (c_bent, c_str)


def test_bigger_errors_cost_more(robot: MobileManipulator) -> None:
    th = robot.neutral_arm()
    small = Manipulability(robot, ErrorModel(base_xy=0.005, sensing_xyz=0.003))
    big = Manipulability(robot, ErrorModel(base_xy=0.03, sensing_xyz=0.02))
    assert big.cost(th) > 2 * small.cost(th)


def test_trials_keep_the_hand_in_place(robot: MobileManipulator) -> None:
    """Fig. 7: after each trial platform motion the arm re-solves so the hand stays put."""
    # a well-conditioned posture (the linearised step of the fast mode is first order)
    th = next(
        t
        for t in _postures(robot, 50, seed=5)
        if np.linalg.svd(robot.arm_jacobian(t), compute_uv=False)[-1] > 0.05
    )
    for mode in ("fast", "exact"):
        m = Manipulability(robot, ErrorModel(n_samples=6), mode=mode)
        res = m.trials(th)
        assert res.motions.shape == (5, 2)  # none, forward, back, left, right
        q0 = robot.configuration(0.0, 0.0, 0.0, th)
        T_world_hand0 = robot.hand_pose(q0)
        for mot, thk in zip(res.motions[1:], res.thetas[1:], strict=True):
            T_base_newbase = m._motion_pose(mot)
            x, y = T_base_newbase[0, 3], T_base_newbase[1, 3]
            phi = math.atan2(T_base_newbase[1, 0], T_base_newbase[0, 0])
            T_world_hand = robot.hand_pose(robot.configuration(x, y, phi, thk))
            tol = 6e-3 if mode == "fast" else 1e-4  # fast: one linearised step of 3 cm
            assert np.linalg.norm(T_world_hand[:3, 3] - T_world_hand0[:3, 3]) < tol
        assert res.best == int(np.argmin(res.costs))


def test_platform_term_points_downhill(robot: MobileManipulator) -> None:
    """m (eq. 4) moves the platform towards the cheaper trial: moving along it lowers C."""
    m = Manipulability(robot, mode="fast")
    th = _postures(robot, 12, seed=11)
    improved = 0
    tested = 0
    for t in th:
        mvec, res = m.platform_term(t, (1.0, 1.0))
        if np.linalg.norm(mvec) < 1e-9:
            continue
        tested += 1
        # re-solve the arm after the platform motion m and compare C
        sub = Manipulability(
            robot, mode="fast", trial_step=(abs(mvec[0]) + 1e-9, abs(mvec[1]) + 1e-9)
        )
        T_base_newbase = sub._motion_pose(mvec)
        T_base_hand = robot.hand_pose_base(t)
        q, ok, _ = robot.ik(
            np.linalg.inv(T_base_newbase) @ T_base_hand, robot.configuration(0, 0, 0, t), tol=1e-6
        )
        improved += m.cost(q[3:]) < res.costs[0]
    assert tested >= 6
    assert improved >= 0.8 * tested


def test_bad_inputs(robot: MobileManipulator) -> None:
    with pytest.raises(InputError):
        Manipulability(robot, mode="slow")  # type: ignore[arg-type]
    with pytest.raises(InputError):
        Manipulability(robot).costs(np.zeros((2, robot.n_arm + 1)))
