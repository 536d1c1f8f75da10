"""Closed-loop opening: the contact model, the online estimate, and the loop in the simulated
world -- it opens what the stiff open-loop check tears, and it stops before the grip's limit
on a wrong model, a jammed mechanism or a handle that is not where the model says."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from imfurn.control import OnlineArticulation, PriorSpread
from imfurn.errors import InputError
from imfurn.geometry import invert, make_pose
from imfurn.planning import Planner
from imfurn.robot import Compliance, MobileManipulator
from imfurn.sim.closed_loop import run_opening, true_joint
from imfurn.sim.contact import GripContact, Resistance, bar_axis_board
from imfurn.sim.execute import PlanningScene, model_for_furniture, random_scene


def _plan(robot: MobileManipulator, sc: PlanningScene, model=None, T_wf=None):
    model = model if model is not None else sc.model
    T_wf = sc.T_world_furniture if T_wf is None else T_wf
    plan = Planner(robot, sc.world_map).plan(model, T_wf, sc.q0)
    assert plan.poses, plan.reason
    return model, plan


@pytest.fixture(scope="module")
def door(robot: MobileManipulator) -> PlanningScene:
    return random_scene("rotating_door", np.random.default_rng(21), robot)


@pytest.fixture(scope="module")
def drawer(robot: MobileManipulator) -> PlanningScene:
    return random_scene("drawer", np.random.default_rng(4), robot)


# -- the contact model --------------------------------------------------------------------------


def _grip(sc: PlanningScene, friction: float, comp: Compliance | None = None) -> GripContact:
    f = sc.furniture
    T_board_hand = make_pose(t=f.handle_point_board)
    return GripContact(
        f, T_board_hand, bar_axis_board(f), Resistance(friction), comp or Compliance()
    )


def test_a_pull_below_the_friction_does_not_move_the_drawer(drawer) -> None:
    g = _grip(drawer, friction=10.0)
    T = g.hand(0.0)
    T[:3, 3] += 0.004 * g.tangent(0.0)  # 8 N along the path, under 10 N of friction
    st = g.settle(T, 0.0)
    assert st.s == 0.0
    assert st.force_along == pytest.approx(8.0, rel=1e-3)
    assert st.held


def test_a_pull_above_the_friction_moves_it_until_the_spring_balances_it(drawer) -> None:
    g = _grip(drawer, friction=10.0)
    T = g.hand(0.0)
    T[:3, 3] += 0.02 * g.tangent(0.0)  # 40 N: it slides until 10 N are left
    st = g.settle(T, 0.0)
    assert st.s == pytest.approx(0.015, abs=1e-5)
    assert st.force_along == pytest.approx(10.0, abs=1e-3)


def test_force_across_the_path_slips_the_grip_beyond_its_limit(drawer) -> None:
    g = _grip(drawer, friction=10.0)
    T = g.hand(0.0)
    T[:3, 3] += np.array([0.0, 0.0, 0.011])  # across a drawer's path: 22 N
    st = g.settle(T, 0.0)
    assert st.force_across == pytest.approx(22.0, rel=1e-3)
    assert not st.held and "through the grip" in (st.why or "")


def test_the_fingers_turn_freely_about_a_bar_but_not_across_it(door) -> None:
    g = _grip(door, friction=1.0)
    bar = door.furniture.board_pose_world(0.0)[:3, :3] @ bar_axis_board(door.furniture)
    T = g.hand(0.0)
    R = T[:3, :3].copy()
    T[:3, :3] = _rot(bar, 0.2) @ R  # about the bar: no torque through the grip
    assert g.state(T, 0.0).grip_torque == pytest.approx(0.0, abs=1e-9)
    across = np.cross(bar, [1.0, 0.0, 0.0] if abs(bar[0]) < 0.9 else [0.0, 1.0, 0.0])
    T[:3, :3] = _rot(across / np.linalg.norm(across), 0.05) @ R
    st = g.state(T, 0.0)
    assert st.grip_torque == pytest.approx(100.0 * 0.05, rel=1e-6)
    assert not st.held


def _rot(u: np.ndarray, a: float) -> np.ndarray:
    import pinocchio as pin

    return pin.exp3(np.asarray(u, dtype=float) * a)


def test_a_jammed_mechanism_stops_at_its_jam(drawer) -> None:
    g = GripContact(
        drawer.furniture,
        make_pose(t=drawer.furniture.handle_point_board),
        None,
        Resistance(5.0, jam_at=0.02),
        Compliance(),
    )
    T = g.hand(0.0)
    T[:3, 3] += 0.1 * g.tangent(0.0)
    assert g.settle(T, 0.0).s == pytest.approx(0.02)


# -- the online estimate -------------------------------------------------------------------------


def test_the_estimate_recovers_a_tilted_straight_axis() -> None:
    rng = np.random.default_rng(0)
    a = np.array([math.cos(0.04), math.sin(0.04), 0.0])  # 2.3 deg off the prior
    p0 = np.array([1.0, 0.0, 0.8])
    est = OnlineArticulation("prismatic", [1.0, 0.0, 0.0], [0.0, 0.0, 0.0], p0)
    for s in np.linspace(0.0, 0.3, 300):
        est.add(p0 + s * a + rng.normal(0.0, 0.001, 3))
        est.refit()
    assert math.degrees(math.acos(est.axis @ a)) < 0.2
    assert est.opening(p0 + 0.25 * a) == pytest.approx(0.25, abs=2e-3)


def test_the_estimate_recovers_a_hinge_20_mm_off_and_keeps_the_prior_on_a_short_arc() -> None:
    rng = np.random.default_rng(1)
    o, u, p0 = np.array([1.0, 0.45, 0.0]), np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.8])
    prior = o + np.array([0.014, -0.014, 0.0])
    est = OnlineArticulation("revolute", u, prior, p0, PriorSpread())
    w = p0 - np.array([1.0, 0.45, 0.8])

    def at(s: float) -> np.ndarray:
        return np.array([1.0, 0.45, 0.8]) + w * math.cos(s) + np.cross(u, w) * math.sin(s)

    def hinge_error() -> float:
        d = est.origin - o
        return float(np.linalg.norm(d - (d @ u) * u))

    for s in np.linspace(0.0, 0.02, 5):  # 9 mm of arc: too short to move the hinge far
        est.add(at(s) + rng.normal(0.0, 0.001, 3))
        est.refit()
    assert hinge_error() < 0.03
    for s in np.linspace(0.02, 1.4, 400):
        est.add(at(s) + rng.normal(0.0, 0.001, 3))
        est.refit()
    # the sensing may bend the whole path by PriorSpread.bow (3 mm): the hinge is known to
    # a few millimetres, not better, however long the arc
    assert hinge_error() < 0.007
    assert est.opening(at(1.0)) == pytest.approx(1.0, abs=0.015)
    assert est.residual_rms < 0.002


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_bent_arc_does_not_pull_the_hinge_towards_the_hand(seed: int) -> None:
    # the sensed arc bulges 2.5 mm outwards in its middle (the odometry's heading wobbling):
    # a circle through it has its hinge ~40 mm nearer the hand and its angle runs 10-12 %
    # ahead of the door's, unless the estimate knows the whole path may bend that much (then
    # 8-16 mm and 2-4 %)
    rng = np.random.default_rng(seed)
    u, R, S = np.array([0.0, 0.0, 1.0]), 0.4, 0.65

    def at(s: float) -> np.ndarray:
        return np.array([R * math.cos(s), R * math.sin(s), 0.8])

    prior = np.array([0.006, -0.005, 0.0])  # the model's hinge, 8 mm off
    est = OnlineArticulation("revolute", u, prior, at(0.0), PriorSpread())
    for s in np.linspace(0.0, S, 300):
        bulge = 0.0025 * math.sin(math.pi * s / S) * np.array([math.cos(s), math.sin(s), 0.0])
        est.add(at(s) + bulge + rng.normal(0.0, 0.001, 3))
        est.refit()
    d = est.origin
    assert float(np.linalg.norm(d - (d @ u) * u)) < 0.025
    assert est.opening(at(S)) == pytest.approx(S, abs=0.035)
    assert est.residual_rms < 0.002  # the bend is no sign of another motion


def test_a_bad_prior_is_refused() -> None:
    with pytest.raises(InputError, match="axis"):
        OnlineArticulation("revolute", [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    with pytest.raises(InputError, match="joint type"):
        OnlineArticulation("helical", [0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0])


# -- the loop in the simulated world ------------------------------------------------------------


def _hinge_off(sc: PlanningScene, d: float):
    """The scene's model with its hinge moved ``d`` (m) towards the grasp."""
    art = sc.model.articulation
    o = np.asarray(art.origin, dtype=float)
    toward = -o.copy()
    toward -= (toward @ art.axis) * art.axis
    toward /= np.linalg.norm(toward)
    art2 = art.model_copy(update={"origin": o + d * toward, "radius": art.radius - d})
    return sc.model.model_copy(update={"articulation": art2})


def test_closed_loop_opens_a_door_whose_model_tears_the_stiff_open_loop(robot, col, door) -> None:
    model, plan = _plan(robot, door, _hinge_off(door, -0.02))
    stiff = run_opening(plan, model, door.furniture, robot, door.world_map, mode="position")
    assert not stiff.report.success and stiff.report.torn_at is not None
    run = run_opening(
        plan, model, door.furniture, robot, door.world_map, seed=3, collision_model=col
    )
    rep = run.report
    assert rep.success, rep.reasons
    assert rep.stop == "opened"
    assert rep.max_force < rep.grip_force and rep.max_torque < rep.grip_torque
    assert math.isfinite(rep.estimate_error) and rep.error_unit == "mm"
    assert rep.reached_opening >= 0.95 * min(plan.target_opening, math.pi / 2)
    assert len(run.trace.force) == rep.steps > 50


def test_the_loop_is_seeded(robot, drawer) -> None:
    model, plan = _plan(robot, drawer)
    a = run_opening(plan, model, drawer.furniture, robot, drawer.world_map, seed=5).report
    b = run_opening(plan, model, drawer.furniture, robot, drawer.world_map, seed=5).report
    assert a.max_force == b.max_force and a.reached_opening == b.reached_opening


def test_a_door_taught_as_a_drawer_stops_before_the_grip_limit(robot, door) -> None:
    f = door.furniture
    model, T_F_furniture = model_for_furniture("drawer", f, door.board, 0.3)
    model, plan = _plan(robot, door, model, f.T_world_furniture @ T_F_furniture)
    run = run_opening(plan, model, f, robot, door.world_map, seed=1)
    rep = run.report
    assert not rep.success
    assert rep.stop in ("model", "force", "torque", "stalled"), rep.stop_reason
    assert rep.max_force < rep.grip_force and rep.max_torque < rep.grip_torque
    assert rep.torn_at is None
    assert "stopped at opening" in (rep.stop_reason or "")


def test_a_jammed_drawer_stops_before_the_grip_limit(robot, drawer) -> None:
    model, plan = _plan(robot, drawer)
    run = run_opening(
        plan,
        model,
        drawer.furniture,
        robot,
        drawer.world_map,
        resistance=Resistance(8.0, jam_at=0.03),
        seed=2,
    )
    rep = run.report
    assert not rep.success and rep.stop in ("stalled", "force")
    assert rep.max_force < rep.grip_force
    assert rep.reached_opening == pytest.approx(0.03, abs=1e-6)
    assert any("required" in r for r in rep.reasons)


def test_a_handle_that_is_not_where_the_model_says_is_not_pulled(robot, drawer) -> None:
    T_wf = drawer.T_world_furniture.copy()
    T_wf[:3, 3] += T_wf[:3, :3] @ np.array([0.0, 0.0, 0.03])  # 3 cm above the handle
    model, plan = _plan(robot, replace(drawer, T_world_furniture=T_wf))
    rep = run_opening(plan, model, drawer.furniture, robot, drawer.world_map, resense=False).report
    assert not rep.success and rep.stop == "grasp"
    assert rep.max_force == 0.0 and rep.reached_opening == 0.0
    assert "not pulling" in (rep.stop_reason or "")


@pytest.fixture(scope="module")
def taught_door(robot: MobileManipulator) -> PlanningScene:
    """A door taught in the simulator, modelled with its front board's appearance patch."""
    from imfurn.model.build import build_model
    from imfurn.sim import simulate_session
    from imfurn.sim.execute import scene_from_session

    session, truth = simulate_session("rotating_door", seed=2, robot=robot)
    model = build_model(session)
    assert model.kind == "rotating_door" and model.board.appearance_png
    return scene_from_session(truth, model, robot)


def test_sensing_the_board_again_moves_the_grasp_onto_the_handle(robot, col, taught_door) -> None:
    sc = taught_door
    from imfurn.sim.knob_path import handle_axis

    _, bar, _ = handle_axis(sc.furniture)
    across = np.cross([1.0, 0.0, 0.0], bar)  # in the board's plane, across the handle
    R_wF = sc.furniture.T_world_furniture[:3, :3]
    T_wf = sc.T_world_furniture.copy()
    T_wf[:3, 3] += R_wF @ (0.015 * across)  # the model 15 mm beside the handle
    model, plan = _plan(robot, replace(sc, T_world_furniture=T_wf))
    blind = run_opening(plan, model, sc.furniture, robot, sc.world_map, resense=False).report
    assert blind.grasp_offset > 0.012
    rep = run_opening(plan, model, sc.furniture, robot, sc.world_map, collision_model=col).report
    assert rep.resensed, rep.resense_reason
    assert rep.resense_shift > 0.008
    assert rep.grasp_offset < 0.006
    assert rep.success, rep.reasons


def test_impedance_open_loop_runs_the_plan_on_the_same_contact(robot, drawer) -> None:
    model, plan = _plan(robot, drawer)
    rep = run_opening(plan, model, drawer.furniture, robot, drawer.world_map, mode="impedance")
    assert rep.report.mode == "impedance" and rep.report.stop in ("played", "torn")
    assert rep.report.max_force >= rep.report.friction * 0.99  # it had to pull the runners


def test_true_joint_reads_the_truth_off_the_motion(door, drawer) -> None:
    jt, axis, origin = true_joint(door.furniture)
    assert jt == "revolute" and abs(abs(axis[2]) - 1.0) < 1e-9
    T = door.furniture.board_pose_world(0.5) @ invert(door.furniture.board_pose_world(0.0))
    assert np.allclose(T[:3, :3] @ origin + T[:3, 3], origin, atol=1e-9)  # on the axis
    assert true_joint(drawer.furniture)[0] == "prismatic"


def test_an_unknown_mode_is_refused(robot, drawer) -> None:
    model, plan = _plan(robot, drawer)
    with pytest.raises(InputError, match="mode"):
        run_opening(plan, model, drawer.furniture, robot, mode="gentle")  # type: ignore[arg-type]


# -- the report ----------------------------------------------------------------------------------


def test_the_execution_figure_is_drawn(robot, drawer, tmp_path) -> None:
    from imfurn.report.execution import execution_figure

    model, plan = _plan(robot, drawer)
    run = run_opening(plan, model, drawer.furniture, robot, drawer.world_map, seed=1)
    path = execution_figure(run, tmp_path / "execution.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert set(run.report.joints) == {"truth", "model", "estimate"}


def test_a_failed_kind_reads_failed_in_the_demo_table() -> None:
    from imfurn.report.demo import COLUMN_NOTES, DemoResult, summary_table

    bad = DemoResult(kind="drawer", ok=False, stage="execute", reason="the handle slipped")
    good = DemoResult(kind="sliding_door", ok=True, stage="done", max_force=6.0, grip_force=20.0)
    table = summary_table([bad, good])
    rows = [
        line
        for line in table.splitlines()
        if line.startswith("| drawer") or line.startswith("| sliding")
    ]
    assert rows[0].rstrip(" |").endswith("failed: execute: the handle slipped")
    assert rows[1].rstrip(" |").endswith("ok") and "6.0 of 20 N" in rows[1]
    for column in COLUMN_NOTES:  # every column says what it measures
        assert f"- {column}: " in table
