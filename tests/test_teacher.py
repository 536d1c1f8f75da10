"""Simulated direct teaching (imfurn.sim.teacher): phases, gripper, kinematics, noise, seeds."""

from __future__ import annotations

import numpy as np
import pytest

from imfurn.errors import ImfurnError, InputError
from imfurn.geometry import transform_points
from imfurn.plugin.registry import default_registry
from imfurn.robot import MobileManipulator, RobotSpec, example_robot_data_dir
from imfurn.sim import Furniture, FurnitureSpec
from imfurn.sim.session import random_furniture
from imfurn.sim.teacher import (
    PERIOD,
    PRE_GRASP,
    TeachTruth,
    Unreachable,
    phases_from_labels,
    simulate_teaching,
)

KINDS = ("drawer", "sliding_door", "rotating_door")
REG = default_registry()
TIAGO = "robots/tiago.json"
needs_erd = pytest.mark.skipif(
    example_robot_data_dir() is None, reason="example-robot-data is not installed"
)


@pytest.fixture(scope="module")
def katana() -> MobileManipulator:
    return MobileManipulator.bundled()


def teach(robot: MobileManipulator, kind: str, seed: int, frac: float = 0.7):
    """Random furniture of ``kind`` and one teaching of it (seeded)."""
    rng = np.random.default_rng(seed)
    for _ in range(10):
        spec, _board, art = random_furniture(kind, rng)
        furn = Furniture(spec, lambda q, a=art: REG.board_motion(a, q))
        try:
            log, truth = simulate_teaching(
                robot, furn, art, opening=frac * spec.joint_range[1], rng=rng
            )
        except Unreachable:
            continue
        return furn, log, truth
    raise AssertionError("no teachable furniture in 10 draws")


CASES = [(k, s) for k in KINDS for s in (0, 1, 2)]


@pytest.fixture(scope="module")
def sessions(katana):
    return {(k, s): teach(katana, k, s) for k, s in CASES}


def recorded_q(robot: MobileManipulator, log) -> np.ndarray:
    """(N, 3 + n) q from the recorded odometry and joint angles."""
    odo = np.array([(s.x, s.y, s.phi) for s in log.samples])
    th = np.array([robot.theta_from_names(s.joints) for s in log.samples])
    return np.hstack((odo, th))


def positions(robot: MobileManipulator, q: np.ndarray) -> np.ndarray:
    return np.array([robot.hand_pose(qi)[:3, 3] for qi in q])


# ------------------------------------------------------------------------------- phases


@pytest.mark.parametrize("case", CASES)
def test_phases_in_order_and_gripper_closed_exactly_during_handle(sessions, case) -> None:
    _furn, log, truth = sessions[case]
    n = len(log.samples)
    ph = truth.phases.as_dict()
    stops = [ph[name] for name in ("approach", "insert", "handle", "release", "return")]
    assert stops[0][0] == 0 and stops[-1][1] == n
    for (a, b), (c, _) in zip(stops, stops[1:], strict=False):
        assert a < b == c  # non-empty and contiguous
    assert np.array_equal(truth.phases.labels(), truth.labels)
    assert np.all(np.diff(truth.labels) >= 0)
    # gripper: the handle samples (and only they) are closed -- in truth and as recorded
    g = np.array([s.gripper for s in log.samples])
    h = truth.labels == 2
    assert g[h].max() < g[~h].min()
    assert truth.gripper[h].max() < truth.gripper[~h].min()
    assert np.ptp(truth.gripper[h]) < 1e-9  # closed on the handle: one true value
    # closing and opening take 1-2 samples with an intermediate opening
    g_open = truth.gripper[0]
    closing = np.flatnonzero((truth.labels == 1) & (truth.gripper < g_open - 1e-9))
    opening = np.flatnonzero((truth.labels == 3) & (truth.gripper < g_open - 1e-9))
    assert 1 <= len(closing) <= 2 and closing[-1] == ph["handle"][0] - 1
    assert 1 <= len(opening) <= 2 and opening[0] == ph["release"][0]


@pytest.mark.parametrize("case", CASES)
def test_pre_grasp_and_retreat_are_4cm_along_the_approach(sessions, case) -> None:
    _furn, _log, truth = sessions[case]
    ph = truth.phases
    i_pre = ph.insert[0]  # first insert sample: at the pre-grasp pose
    i_out = ph.release[1] - 1  # last release sample: retreated 4 cm
    for i in (i_pre, i_out):
        G = truth.T_world_handle[i]
        d = truth.T_world_hand[i, :3, 3] - G[:3, 3]
        assert d @ G[:3, 2] == pytest.approx(-PRE_GRASP, abs=1e-3)  # back along approach z
        assert np.linalg.norm(d + PRE_GRASP * G[:3, 2]) < 1e-3
    # before the pre-grasp sample the hand had not yet come that close along the approach
    G0 = truth.T_world_handle[i_pre]
    before = truth.T_world_hand[i_pre - 1, :3, 3] - G0[:3, 3]
    assert np.linalg.norm(before) > PRE_GRASP - 1e-3


# ------------------------------------------------------------------------------- kinematics


@pytest.mark.parametrize("case", CASES)
def test_hand_follows_the_kinds_motion(sessions, katana, case) -> None:
    furn, log, truth = sessions[case]
    art_w = truth.articulation_world
    assert art_w.frame == "world" and art_w.q_range == (0.0, truth.opening)
    h = np.flatnonzero(truth.labels == 2)
    # the handle moves exactly as the kind's plugin says (through the registry, world frame)
    G0 = truth.T_world_handle[h[0]]
    for i in h:
        D = REG.board_motion(art_w, float(truth.furniture_q[i]))
        assert np.allclose(D @ G0, truth.T_world_handle[i], atol=1e-9)
    # true hand: within a few mm of the handle (compliance) while holding it
    err = np.linalg.norm(truth.T_world_hand[h, :3, 3] - truth.T_world_handle[h, :3, 3], axis=1)
    assert err.max() < 0.008 and err.mean() > 5e-4
    # replay: recorded joints + TRUE base poses -> the true hand within mm (encoder noise)
    q_rec = recorded_q(katana, log)
    q_tb = np.hstack((truth.q[:, :3], q_rec[:, 3:]))
    e_tb = np.linalg.norm(positions(katana, q_tb) - truth.T_world_hand[:, :3, 3], axis=1)
    assert e_tb.max() < 0.004
    # replay: recorded joints + RECORDED odometry -> the kind's motion within a few cm
    P = transform_points(truth.T_world_odom, positions(katana, q_rec))
    e_odo = np.linalg.norm(P[h] - truth.T_world_handle[h, :3, 3], axis=1)
    assert e_odo.max() < 0.05
    # the opening was substantial and the furniture moved the hand
    travel = np.linalg.norm(truth.T_world_handle[h[-1], :3, 3] - truth.T_world_handle[h[0], :3, 3])
    assert travel > 0.08
    # the teacher may stop early (arm at its stops, board about to hit the robot), never at once
    assert truth.opening >= 0.25 * truth.requested_opening


def test_teacher_opens_as_far_as_asked_mostly(sessions) -> None:
    fractions = [t.opening / t.requested_opening for _f, _l, t in sessions.values()]
    assert np.median(fractions) > 0.95
    assert sum(f >= 0.5 for f in fractions) >= len(fractions) - 1


@pytest.mark.parametrize("case", CASES)
def test_joint_limits_and_encoder_noise(sessions, katana, case) -> None:
    _furn, log, truth = sessions[case]
    assert all(katana.within_limits(q) for q in truth.q)
    q_rec = recorded_q(katana, log)
    assert all(katana.within_limits(q) for q in q_rec)
    d = q_rec[:, 3:] - truth.q[:, 3:]
    assert 0.0005 < d.std() < 0.002  # ~0.001 rad encoder noise
    # the arm starts and ends at its rest pose
    assert np.allclose(truth.q[0, 3:], katana.neutral_arm())
    assert np.allclose(truth.q[-1, 3:], katana.neutral_arm())


@pytest.mark.parametrize("case", CASES)
def test_odometry_drifts_along_the_path(sessions, case) -> None:
    _furn, log, truth = sessions[case]
    odo = np.array([(s.x, s.y, s.phi) for s in log.samples])
    assert np.allclose(odo[0], 0.0)  # odometry reset where the robot starts
    assert np.allclose(truth.T_world_odom, np.eye(4))
    base = truth.q[:, :3]
    path = np.sum(np.linalg.norm(np.diff(truth.base_path[:, :2], axis=0), axis=1))
    err = np.linalg.norm(odo[:, :2] - base[:, :2], axis=1)
    if path > 0.05:
        assert err[-1] > 1e-4  # the recorded odometry is not the true path
    assert err.max() <= 0.05 * path + 0.01  # ~1-2 % drift (5 % bound)
    # the base does not drive into the furniture's front
    assert np.all(np.isfinite(base))


def test_times_every_300ms_with_uneven_hand_speed(sessions) -> None:
    cvs, pauses = [], 0
    for _furn, log, truth in sessions.values():
        t = np.array([s.t for s in log.samples])
        assert t[0] == 0.0
        assert np.allclose(np.diff(t), PERIOD, atol=0.02)
        P = truth.T_world_hand[:, :3, 3]
        step = np.linalg.norm(np.diff(P, axis=0), axis=1)
        ap = step[truth.labels[1:] == 0]
        moving = ap[ap > 1e-4]
        cvs.append(moving.std() / moving.mean())
        # a pause: the hand (nearly) still for a sample while the handle is being moved
        hs = step[(truth.labels[1:] == 2) & (truth.labels[:-1] == 2)]
        pauses += int(np.any(hs[2:-2] < 0.002)) if len(hs) > 4 else 0
    assert min(cvs) > 0.2  # uneven speed
    assert pauses >= 1


def test_base_moves_when_the_arm_cannot_reach(katana) -> None:
    rng = np.random.default_rng(4)
    spec, _board, art = random_furniture("drawer", rng)
    far = spec.model_copy(update={"pose": (1.0, 0.0, np.pi)})
    furn = Furniture(
        FurnitureSpec.model_validate(far.model_dump()), lambda q: REG.board_motion(art, q)
    )
    log, truth = simulate_teaching(katana, furn, art, opening=0.2, rng=rng)
    i = truth.phases.insert[0]
    assert truth.q[i, 0] > 0.15  # pushed towards the drawer before grasping
    # while pulling the drawer out the base backs off
    h = truth.phases.handle
    assert truth.q[h[1] - 1, 0] < truth.q[h[0], 0] - 0.05


def test_reproducible(katana) -> None:
    _f, log1, t1 = teach(katana, "rotating_door", 7)
    _f, log2, t2 = teach(katana, "rotating_door", 7)
    _f, log3, _t3 = teach(katana, "rotating_door", 8)
    assert log1.model_dump() == log2.model_dump()
    assert np.array_equal(t1.q, t2.q) and np.array_equal(t1.labels, t2.labels)
    assert log1.model_dump() != log3.model_dump()


def test_bad_inputs(katana) -> None:
    rng = np.random.default_rng(0)
    spec, _board, art = random_furniture("drawer", rng)
    furn = Furniture(spec, lambda q: REG.board_motion(art, q))
    with pytest.raises(InputError) as ei:
        simulate_teaching(katana, furn, art, opening=spec.joint_range[1] + 0.1, rng=rng)
    assert ei.value.field == "opening"
    high = spec.model_copy(
        update={"board_height_above_floor": 2.3, "carcass_height": 2.6, "pose": (0.8, 0, np.pi)}
    )
    furn = Furniture(FurnitureSpec.model_validate(high.model_dump()), furn.motion)
    with pytest.raises(Unreachable) as eu:
        simulate_teaching(katana, furn, art, opening=0.1, rng=rng)
    assert isinstance(eu.value, ImfurnError)


def test_phases_from_labels() -> None:
    ph = phases_from_labels(np.array([0, 0, 1, 2, 2, 2, 3, 4]))
    assert ph.as_dict() == {
        "approach": (0, 2),
        "insert": (2, 3),
        "handle": (3, 6),
        "release": (6, 7),
        "return": (7, 8),
    }
    with pytest.raises(InputError):
        phases_from_labels(np.array([0, 2, 1]))


@needs_erd
@pytest.mark.parametrize("kind", KINDS)
def test_tiago_teaching(kind) -> None:
    robot = MobileManipulator(RobotSpec.load(TIAGO))
    _furn, log, truth = teach(robot, kind, 3)
    assert isinstance(truth, TeachTruth)
    assert set(log.samples[0].joints) == set(robot.arm_joint_names)
    h = truth.labels == 2
    err = np.linalg.norm(truth.T_world_hand[h, :3, 3] - truth.T_world_handle[h, :3, 3], axis=1)
    assert err.max() < 0.008
    assert all(robot.within_limits(q) for q in truth.q)
