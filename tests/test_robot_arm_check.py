"""The plan's own arm check (:mod:`imfurn.planning.arm_check`): a link inside the furniture the
model knows fails the plan; a stream clear of it does not."""

from __future__ import annotations

import numpy as np
import pytest

from imfurn.planning import Planner
from imfurn.planning.arm_check import arm_collision
from imfurn.planning.collision import RobotCollisionModel
from imfurn.planning.task import TaskGeometry
from imfurn.plugin.registry import default_registry
from imfurn.robot import MobileManipulator
from imfurn.sim.execute import random_scene


@pytest.fixture(scope="module")
def scene(robot: MobileManipulator):
    return random_scene("rotating_door", np.random.default_rng(4), robot, obstacle=False)


def _task(scene) -> TaskGeometry:
    return TaskGeometry(scene.model, scene.T_world_furniture, default_registry())


def _hand_at(robot: MobileManipulator, task: TaskGeometry, depth: float, side: float):
    """A configuration with the hand ``depth`` m behind the closed board's face and ``side`` m
    along it from the grasp, reached from 0.5 m in front of the board."""
    T = task.hand_targets([0.0])[0].copy()
    T[:3, 3] += depth * T[:3, 2] + side * T[:3, 0]
    T_wf = task.T_world_furniture
    p = T_wf[:3, 3] + 0.55 * T_wf[:3, 0]
    phi = float(np.arctan2(-T_wf[1, 0], -T_wf[0, 0]))
    q0 = robot.configuration(p[0], p[1], phi)
    q, ok, err = robot.ik(T, q0, move_base=True)
    assert ok, err
    return q


def test_a_hand_through_the_board_is_found(robot, col: RobotCollisionModel, scene) -> None:
    task = _task(scene)
    q_in = _hand_at(robot, task, depth=0.15, side=0.0)  # 15 cm into the board, past the grasp
    q_out = _hand_at(robot, task, depth=-0.20, side=0.0)  # 20 cm in front of it
    hit = arm_collision(col, task, [q_out, q_in], [0.0, 0.0], label="approach")
    assert hit is not None and hit.startswith("approach pose 1:") and "board" in hit
    assert "cm inside" in hit
    assert arm_collision(col, task, [q_out], [0.0], label="approach") is None


def test_the_hand_at_the_grasp_may_touch_the_board(robot, col, scene) -> None:
    task = _task(scene)
    # 8 cm past the grasp (the handle stands 3-4.5 cm off the board): the fingertips are in
    # the board, but the hand is within the contact zone of the handle it holds
    q = _hand_at(robot, task, depth=0.08, side=0.0)
    assert arm_collision(col, task, [q], [0.0], label="opening") is None
    hit = arm_collision(col, task, [q], [0.0], label="opening", contact_zone=0.0)
    assert hit is not None and "vs board" in hit  # not excused: the fingers are in it


def test_the_planner_fails_a_plan_whose_arm_enters_the_furniture(robot, scene, monkeypatch) -> None:
    import imfurn.planning.planner as planner

    calls: list[str] = []

    def hit(col, task, stream, openings, *, label, **kw):
        calls.append(label)
        return f"{label} pose 3: arm_link_4 vs board (2.0 cm inside)"

    monkeypatch.setattr(planner, "arm_collision", hit)
    plan = Planner(robot, scene.world_map).plan(scene.model, scene.T_world_furniture, scene.q0)
    assert not plan.success and plan.stage == "opening"
    assert "the arm runs into the furniture: opening pose 3: arm_link_4 vs board" in plan.reason
    assert calls and set(calls) == {"opening"}


def test_a_plan_that_says_ok_has_no_link_in_the_known_furniture(robot, col, scene) -> None:
    plan = Planner(robot, scene.world_map).plan(scene.model, scene.T_world_furniture, scene.q0)
    assert plan.success, plan.reason
    task = _task(scene)
    assert arm_collision(col, task, plan.poses, plan.openings, label="opening") is None
    assert (
        arm_collision(col, task, plan.approach, [0.0] * len(plan.approach), label="approach")
        is None
    )
