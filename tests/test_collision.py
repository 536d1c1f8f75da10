"""The robot's collision shapes against boxes (the furniture the planner knows)."""

from __future__ import annotations

import numpy as np


def _box_at(p: np.ndarray, half: float) -> tuple[str, np.ndarray, np.ndarray]:
    T_world_box = np.eye(4)
    T_world_box[:3, 3] = p
    return ("cube", T_world_box, np.full(3, half))


def test_box_distance_far_near_and_inside(robot, col) -> None:
    q = robot.configuration(0.3, -0.2, 0.4, robot.neutral_arm())
    p_hand = robot.hand_pose(q)[:3, 3]
    far = _box_at(p_hand + np.array([0.0, 0.0, 2.0]), 0.05)
    assert col.box_distance(q, [far]) == (0.05, None)  # beyond the reach: reported as reach
    # a 10 cm cube round the hand point (between the open fingers): the fingers are in it
    d, what = col.box_distance(q, [_box_at(p_hand, 0.05)])
    assert d < 0 and what is not None and what.endswith("vs cube")
    # the hand's own shapes left out: what is left is farther
    d2, what2 = col.box_distance(q, [_box_at(p_hand, 0.05)], skip_hand=True)
    assert d2 > d
    assert what2 is None or not what2.startswith(("finger", "gripper"))


def test_box_distance_follows_the_base(robot, col) -> None:
    q = robot.configuration(0.0, 0.0, 0.0, robot.neutral_arm())
    p_hand = robot.hand_pose(q)[:3, 3]
    box = _box_at(p_hand + np.array([0.0, 0.0, 0.2]), 0.01)
    q2 = q.copy()
    q2[0] += 1.0  # the whole robot moved 1 m: the same box is now far
    d1 = col.box_distance(q, [box], reach=0.5)[0]
    d2 = col.box_distance(q2, [box], reach=0.5)[0]
    assert d1 < 0.25 and d2 == 0.5
