"""Failure modes of the planner: a failed Plan with a reason or a clear ImfurnError, never a
hang or an uncaught exception."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from imfurn.errors import ImfurnError, InputError, UnknownKind
from imfurn.planning import Plan, Planner, PlannerConfig
from imfurn.robot import MobileManipulator, bundled_robot_spec
from imfurn.sim.execute import PlanningScene, random_scene


@pytest.fixture(scope="module")
def robot() -> MobileManipulator:
    return MobileManipulator(bundled_robot_spec())


@pytest.fixture(scope="module")
def scene(robot: MobileManipulator) -> PlanningScene:
    return random_scene("drawer", np.random.default_rng(3), robot)


def _box_around(x: float, y: float, a: float = 0.45, w: float = 0.1) -> list[list[list[float]]]:
    return [
        [[x - a - w, y - a - w], [x + a + w, y - a - w], [x + a + w, y - a], [x - a - w, y - a]],
        [[x - a - w, y + a], [x + a + w, y + a], [x + a + w, y + a + w], [x - a - w, y + a + w]],
        [[x - a - w, y - a], [x - a, y - a], [x - a, y + a], [x - a - w, y + a]],
        [[x + a, y - a], [x + a + w, y - a], [x + a + w, y + a], [x + a, y + a]],
    ]


def _check_failed(plan: Plan, stage: str, words: str) -> None:
    assert isinstance(plan, Plan)
    assert not plan.success
    assert plan.stage == stage
    assert plan.reason and words in plan.reason
    Plan.model_validate_json(plan.model_dump_json())  # still a valid, serialisable record


def test_unreachable_furniture_pose(robot: MobileManipulator, scene: PlanningScene) -> None:
    T = scene.T_world_furniture.copy()
    T[2, 3] = 2.4  # a handle 2.4 m above the floor
    t = time.perf_counter()
    plan = Planner(robot, scene.world_map).plan(scene.model, T, scene.q0)
    assert time.perf_counter() - t < 30  # no hang (generous: shared machines)
    _check_failed(plan, "initial_pose", "unreachable")


def test_furniture_pose_inside_a_wall(robot: MobileManipulator, scene: PlanningScene) -> None:
    """The grasp is walled in: no base pose reaches it with clearance."""
    g = (scene.T_world_furniture @ scene.model.grasp.T_furniture_hand)[:2, 3]
    walled = scene.world_map.with_polygons(_box_around(float(g[0]), float(g[1]), a=0.2, w=0.7))
    plan = Planner(robot, walled).plan(scene.model, scene.T_world_furniture, scene.q0)
    assert not plan.success and plan.stage in ("initial_pose", "opening")
    assert "no collision-free base pose" in plan.reason or "board would run into" in plan.reason


def test_boxed_in_robot(robot: MobileManipulator, scene: PlanningScene) -> None:
    x, y = (float(v) for v in scene.q0[:2])
    boxed = scene.world_map.with_polygons(_box_around(x, y))
    plan = Planner(robot, boxed).plan(scene.model, scene.T_world_furniture, scene.q0)
    _check_failed(plan, "approach", "boxed in")
    assert plan.poses  # the opening itself was planned; the robot just cannot get there


def test_start_pose_in_collision(robot: MobileManipulator, scene: PlanningScene) -> None:
    q0 = scene.q0.copy()
    q0[:2] = scene.world_map.polygons[0].mean(axis=0)  # inside the carcass
    plan = Planner(robot, scene.world_map).plan(scene.model, scene.T_world_furniture, q0)
    _check_failed(plan, "input", "in collision")


def test_unknown_kind(robot: MobileManipulator, scene: PlanningScene) -> None:
    model = scene.model.model_copy(update={"kind": "flap_door"})
    with pytest.raises(UnknownKind) as exc:
        Planner(robot, scene.world_map).plan(model, scene.T_world_furniture, scene.q0)
    assert isinstance(exc.value, ImfurnError)
    assert "flap_door" in str(exc.value)


def test_robot_without_a_base(scene: PlanningScene) -> None:
    spec = bundled_robot_spec()
    fixed = spec.model_copy(update={"base": "none"})
    fixed._base_dir, fixed._source = spec._base_dir, spec._source
    arm = MobileManipulator(fixed)
    q0 = arm.configuration(*scene.q0[:3])  # 1.3 m or more from the handle: out of reach
    plan = Planner(arm, scene.world_map).plan(scene.model, scene.T_world_furniture, q0)
    _check_failed(plan, "initial_pose", "no mobile base")


def test_robot_without_a_base_within_reach(robot: MobileManipulator, scene: PlanningScene) -> None:
    """A fixed-base arm standing where the mobile robot would start handling can open it only
    as far as its arm reaches: success or a failed Plan at the opening, never a crash."""
    full = Planner(robot, scene.world_map, PlannerConfig(store=False, approach=False)).plan(
        scene.model, scene.T_world_furniture, scene.q0
    )
    spec = bundled_robot_spec()
    fixed = spec.model_copy(update={"base": "none"})
    fixed._base_dir, fixed._source = spec._base_dir, spec._source
    arm = MobileManipulator(fixed)
    plan = Planner(arm, scene.world_map, PlannerConfig(store=False)).plan(
        scene.model, scene.T_world_furniture, np.asarray(full.q_init)
    )
    assert plan.poses
    if not plan.success:
        assert plan.stage == "opening" and "cannot follow" in plan.reason
    for q in plan.poses:
        assert np.allclose(q[:3], full.q_init[:3])  # the base never moves


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"q0": np.zeros(3)}, "q0"),
        ({"q0": np.full(9, np.nan)}, "q0"),
        ({"target": -0.1}, "target"),
        ({"furniture": np.zeros(5)}, "furniture_pose"),
    ],
)
def test_bad_inputs_raise_input_error(
    robot: MobileManipulator, scene: PlanningScene, kwargs: dict, field: str
) -> None:
    args = {"furniture": scene.T_world_furniture, "q0": scene.q0, "target": None}
    args.update(kwargs)
    with pytest.raises(InputError) as exc:
        Planner(robot, scene.world_map).plan(
            scene.model, args["furniture"], args["q0"], args["target"]
        )
    assert field in str(exc.value)


def test_not_a_model_or_robot(robot: MobileManipulator, scene: PlanningScene) -> None:
    with pytest.raises(InputError):
        Planner("tiago")  # type: ignore[arg-type]
    with pytest.raises(InputError):
        Planner(robot).plan({"kind": "drawer"}, np.eye(4), scene.q0)  # type: ignore[arg-type]


def test_joint_limits_block_the_opening(robot: MobileManipulator, scene: PlanningScene) -> None:
    """A forced initial pose whose arm cannot follow (base far back, arm stretched) fails at
    the opening with the step and the error in the reason."""
    full = Planner(robot, scene.world_map, PlannerConfig(store=False, approach=False)).plan(
        scene.model, scene.T_world_furniture, scene.q0
    )
    cfg = PlannerConfig(store=False, approach=False, null_space=False, max_step=(0.0, 0.0, 0.25))
    plan = Planner(robot, scene.world_map, cfg).plan(
        scene.model, scene.T_world_furniture, scene.q0, q_init=full.q_init
    )  # the base may not move at all: the arm alone runs out of reach
    _check_failed(plan, "opening", "cannot follow the handle")
    assert math.isfinite(plan.max_hand_error)
