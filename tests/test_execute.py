"""Execution check in the simulated world: a good plan passes; torn handles, collisions,
short openings and joint-limit violations are each caught."""

from __future__ import annotations

import numpy as np
import pytest

from imfurn.planning import Plan, Planner
from imfurn.planning.maps import Map2D
from imfurn.robot import MobileManipulator
from imfurn.sim.execute import (
    PlanningScene,
    execute,
    opening_required,
    random_scene,
)


@pytest.fixture(scope="module")
def case(robot: MobileManipulator) -> tuple[PlanningScene, Plan]:
    sc = random_scene("rotating_door", np.random.default_rng(21), robot)
    plan = Planner(robot, sc.world_map).plan(sc.model, sc.T_world_furniture, sc.q0)
    assert plan.success, plan.reason
    return sc, plan


def test_good_plan_passes(robot, col, case) -> None:
    sc, plan = case
    rep = execute(plan, sc.furniture, robot, sc.world_map, collision_model=col)
    assert rep.success, rep.reasons
    assert rep.max_handle_deviation < 2e-3
    assert rep.min_base_clearance >= 0.03 - 1e-6
    assert rep.min_link_distance > 0
    assert rep.collisions == 0  # the store stream is checked too, reported apart
    assert rep.opening_ok and rep.limits_held
    # the furniture followed the hand to the target
    assert rep.reached_opening == pytest.approx(plan.target_opening, abs=2e-3)
    assert np.all(np.diff(rep.openings) > -1e-4)


def test_hand_off_the_knob_path_tears_the_handle(robot, col, case) -> None:
    sc, plan = case
    bad = plan.model_copy(deep=True)
    k = len(bad.poses) // 2
    for j in range(k, len(bad.poses)):  # the base slips 1.5 cm sideways mid-way
        q = bad.poses[j]
        q[0] += 0.015 * -np.sin(q[2])
        q[1] += 0.015 * np.cos(q[2])
    rep = execute(bad, sc.furniture, robot, sc.world_map, collision_model=col, check_links=False)
    assert not rep.success
    assert rep.torn_at == k
    assert rep.max_handle_deviation > 5e-3
    assert any("torn" in r for r in rep.reasons)


def test_collision_with_an_obstacle_is_caught(robot, col, case) -> None:
    sc, plan = case
    q = np.asarray(plan.poses[len(plan.poses) // 2])
    x, y = q[0], q[1]
    post = [[x - 0.05, y - 0.05], [x + 0.05, y - 0.05], [x + 0.05, y + 0.05], [x - 0.05, y + 0.05]]
    m = sc.world_map.with_polygons([post], names=["post"], heights=[1.5])
    rep = execute(plan, sc.furniture, robot, m, collision_model=col, include_store=False)
    assert not rep.success
    assert rep.collisions > 0
    assert rep.min_base_clearance < 0


def test_arm_link_in_the_carcass_is_caught(robot, col, case) -> None:
    """Move the base into the carcass while the arm keeps its posture: the links (not only
    the base disc) collide, reported by coal distances."""
    sc, plan = case
    bad = plan.model_copy(deep=True)
    q = np.asarray(bad.poses[0])
    F = sc.furniture
    centre = F.T_world_furniture[:2, 3] - 0.1 * F.T_world_furniture[:2, 0]
    bad.poses = [[*centre, q[2], *q[3:]]]
    rep = execute(
        bad, F, robot, Map2D(), collision_model=col, include_approach=False, include_store=False
    )
    assert rep.collisions == 1
    assert rep.min_link_distance < 0
    assert rep.first_collision is not None


def test_short_opening_and_limits(robot, col, case) -> None:
    sc, plan = case
    short = plan.model_copy(deep=True)
    short.poses = short.poses[: len(short.poses) // 2]
    rep = execute(
        short,
        sc.furniture,
        robot,
        sc.world_map,
        check_links=False,
        include_approach=False,
        include_store=False,
    )
    assert not rep.opening_ok
    assert any("reached" in r for r in rep.reasons)
    beyond = plan.model_copy(deep=True)
    beyond.poses[3][3] = robot.upper[0] + 0.1
    rep = execute(
        beyond,
        sc.furniture,
        robot,
        sc.world_map,
        check_links=False,
        include_approach=False,
        include_store=False,
    )
    assert not rep.limits_held


def test_opening_required() -> None:
    assert opening_required("prismatic", 0.3) == pytest.approx(0.285)
    assert opening_required("revolute", np.radians(100)) == pytest.approx(np.radians(90))
    assert opening_required("revolute", np.radians(60)) == pytest.approx(np.radians(57))


def test_random_scene_is_seeded(robot) -> None:
    a = random_scene("sliding_door", np.random.default_rng(5), robot)
    b = random_scene("sliding_door", np.random.default_rng(5), robot)
    np.testing.assert_allclose(a.T_world_furniture, b.T_world_furniture)
    np.testing.assert_allclose(a.q0, b.q0)
    assert a.furniture.spec == b.furniture.spec


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["drawer", "sliding_door", "rotating_door"])
def test_full_pipeline_session_to_execution(robot, col, kind) -> None:
    """simulate_session -> build_model -> plan -> execute: the planner follows the model's
    grasp path within 2 mm; the execution check then measures the model's own error too."""
    from imfurn.model.build import build_model
    from imfurn.sim import simulate_session
    from imfurn.sim.execute import scene_from_session

    session, truth = simulate_session(kind, seed=2)
    model = build_model(session)
    sc = scene_from_session(truth, model, robot)
    plan = Planner(robot, sc.world_map).plan(model, sc.T_world_furniture, sc.q0)
    assert plan.poses, plan.reason
    assert plan.max_hand_error < 2e-3
    rep = execute(plan, sc.furniture, robot, sc.world_map, collision_model=col)
    assert rep.collisions == 0
    assert rep.max_handle_deviation < 0.02  # the model's articulation error, a few mm


def test_scene_generator_keeps_its_old_import_path() -> None:
    import imfurn.sim.execute as old
    import imfurn.sim.scenes as new

    for name in (
        "PlanningScene",
        "default_handle_heights",
        "furniture_map",
        "model_for_furniture",
        "random_scene",
        "scene_from_session",
    ):
        assert getattr(old, name) is getattr(new, name)
