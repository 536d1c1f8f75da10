"""The whole-body planner (paper section IV): hand on the knob path, eq. (1) properties,
clearance, joint limits, C, initial pose, approach, store, the Plan record."""

from __future__ import annotations

import math

import numpy as np
import pytest

from imfurn.geometry import convex_signed_distance
from imfurn.planning import Plan, Planner, PlannerConfig, furniture_pose
from imfurn.planning.maps import Map2D
from imfurn.robot import MobileManipulator, bundled_robot_spec
from imfurn.sim.execute import PlanningScene, random_scene

KINDS = ("drawer", "sliding_door", "rotating_door")


@pytest.fixture(scope="module")
def robot() -> MobileManipulator:
    return MobileManipulator(bundled_robot_spec())


@pytest.fixture(scope="module")
def scenes(robot: MobileManipulator) -> dict[str, PlanningScene]:
    return {k: random_scene(k, np.random.default_rng([7, i]), robot) for i, k in enumerate(KINDS)}


@pytest.fixture(scope="module")
def plans(robot: MobileManipulator, scenes: dict[str, PlanningScene]) -> dict[str, Plan]:
    out = {}
    for k, sc in scenes.items():
        out[k] = Planner(robot, sc.world_map).plan(sc.model, sc.T_world_furniture, sc.q0)
    return out


@pytest.mark.parametrize("kind", KINDS)
def test_plan_succeeds_and_hand_stays_on_the_knob_path(
    kind: str, robot: MobileManipulator, scenes: dict, plans: dict
) -> None:
    sc, plan = scenes[kind], plans[kind]
    assert plan.success, plan.reason
    assert plan.stage == "done"
    assert len(plan.poses) == 51
    # independent check against the simulated furniture's TRUE knob path: the grasp frame of
    # the board at the plan's joint coordinate (the sim's own motion, not the planner's)
    F = sc.furniture
    G_Ff = sc.T_F_furniture @ sc.model.grasp.T_furniture_hand  # grasp in F at s = 0
    T_wF = F.T_world_furniture
    for q, s in zip(plan.q, plan.openings, strict=True):
        T_true = T_wF @ F.displacement(s) @ G_Ff
        T_h = robot.hand_pose(q)
        assert np.linalg.norm(T_h[:3, 3] - T_true[:3, 3]) < 2e-3
        assert T_h[:3, 2] @ T_true[:3, 2] > math.cos(math.radians(1.5))
    assert plan.max_hand_error <= 2e-3
    # the target opening is reached
    assert plan.openings[-1] == pytest.approx(sc.model.articulation.q_range[1])
    assert np.all(np.diff(plan.openings) > 0)


@pytest.mark.parametrize("kind", KINDS)
def test_clearance_and_limits_recomputed(
    kind: str, robot: MobileManipulator, scenes: dict, plans: dict
) -> None:
    """Recompute the platform clearance from the map (and the board at each opening, from the
    simulated furniture's footprint) and the joint-limit margins; compare with the record."""
    sc, plan = scenes[kind], plans[kind]
    Q = plan.q
    d_map = sc.world_map.signed_distance(Q[:, :2]) - robot.footprint_radius
    moving = (
        np.array(
            [
                convex_signed_distance(q[None, :2], sc.furniture.footprint_world(s)[1][None])[0][0]
                for q, s in zip(Q, plan.openings, strict=True)
            ]
        )
        - robot.footprint_radius
    )
    assert np.min(np.minimum(d_map, moving)) >= 0.03 - 1e-6
    assert np.min(plan.clearance) >= 0.03 - 1e-9
    assert plan.limits_held
    lo, hi = robot.lower, robot.upper
    margin = np.minimum(Q[:, 3:] - lo, hi - Q[:, 3:]).min(axis=1)
    np.testing.assert_allclose(margin, plan.limit_margin, atol=1e-12)
    for stream in (plan.approach, plan.store):
        for q in stream:
            assert robot.within_limits(np.asarray(q), 1e-9)


@pytest.mark.parametrize("kind", KINDS)
def test_base_motion_obeys_the_diff_drive_constraint(
    kind: str, robot: MobileManipulator, plans: dict
) -> None:
    """J = J_m S(phi): the base never slides sideways between consecutive handling poses."""
    Q = plans[kind].q
    for a, b in zip(Q[:-1], Q[1:], strict=True):
        d = b[:2] - a[:2]
        mid = 0.5 * (a[2] + b[2])
        lateral = -math.sin(mid) * d[0] + math.cos(mid) * d[1]
        assert abs(lateral) < 1e-3 * max(1.0, abs(b[2] - a[2]) * 50) + 1e-9


def test_null_space_terms_lower_c_and_keep_clearance(
    robot: MobileManipulator, scenes: dict
) -> None:
    """m never raises C; m and the carried-pose pull together lower it compared with the
    same loop without either; r keeps the clearance the plain pseudo-inverse loses (same
    initial pose for all)."""
    C_full, C_no_m, C_neither, clear_pinv = [], [], [], []
    for sc in scenes.values():
        base = Planner(robot, sc.world_map, PlannerConfig(approach=False, store=False))
        full = base.plan(sc.model, sc.T_world_furniture, sc.q0)
        assert full.success, full.reason
        no_m = Planner(robot, sc.world_map, PlannerConfig(approach=False, store=False, use_m=False))
        p2 = no_m.plan(sc.model, sc.T_world_furniture, sc.q0, q_init=full.q_init)
        neither = Planner(
            robot,
            sc.world_map,
            PlannerConfig(approach=False, store=False, use_m=False, carry_gain=0.0),
        )
        p4 = neither.plan(sc.model, sc.T_world_furniture, sc.q0, q_init=full.q_init)
        C_neither.append(p4.mean_manipulability)
        pinv = Planner(
            robot, sc.world_map, PlannerConfig(approach=False, store=False, null_space=False)
        )
        p3 = pinv.plan(sc.model, sc.T_world_furniture, sc.q0, q_init=full.q_init)
        C_full.append(full.mean_manipulability)
        C_no_m.append(p2.mean_manipulability)
        clear_pinv.append(min(p3.clearance))
        assert min(full.clearance) >= 0.03
        assert p3.max_hand_error < 2e-3  # the plain pseudo-inverse tracks the hand too
    # m never makes C worse; with the carried-pose pull it lowers C on average
    assert np.all(np.asarray(C_full) <= np.asarray(C_no_m) + 2e-3), (C_full, C_no_m)
    assert np.mean(C_full) < 0.97 * np.mean(C_neither), (C_full, C_neither)
    assert min(clear_pinv) < 0.03  # without r the moving board reaches the platform


def test_initial_pose_is_chosen_by_c(robot: MobileManipulator, scenes: dict) -> None:
    sc = scenes["drawer"]
    pl = Planner(robot, sc.world_map)
    task = pl.task(sc.model, sc.T_world_furniture)
    T0 = task.hand_targets([0.0])[0]
    quad0 = task.board_quads([0.0])[0]
    cands = pl.initial_candidates(task, sc.q0, T0, pl._obstacles(task), quad0)
    assert len(cands) >= 3
    Cs = [c.C for c in cands]
    scores = [c.score for c in cands]
    assert scores == sorted(scores)
    assert cands[0].C <= np.median(Cs)
    for c in cands:  # every candidate reaches the grasp, in limits, with clearance
        assert np.linalg.norm(robot.hand_pose(c.q)[:3, 3] - T0[:3, 3]) < 1e-4
        assert robot.within_limits(c.q)
        assert c.clearance >= 0.03


def test_approach_and_store(robot: MobileManipulator, scenes: dict, plans: dict) -> None:
    for kind, plan in plans.items():
        sc = scenes[kind]
        A = np.asarray(plan.approach)
        np.testing.assert_allclose(A[0], sc.q0)
        np.testing.assert_allclose(A[-1], plan.q_init)
        # the approach stream is continuous (small steps) and keeps the platform clear
        assert np.max(np.abs(np.diff(A, axis=0))) <= 0.1 + 1e-9
        assert plan.approach_clearance is not None and plan.approach_clearance >= 0.03 - 1e-6
        # store: ends with the hand at the place pose, inside the opening
        S = np.asarray(plan.store)
        np.testing.assert_allclose(S[0], plan.poses[-1])
        assert np.max(np.abs(np.diff(S, axis=0))) <= 0.1 + 1e-9  # continuous, heading included
        T_place = np.asarray(plan.T_world_place)
        T_end = robot.hand_pose(S[-1])
        assert np.linalg.norm(T_end[:3, 3] - T_place[:3, 3]) < 1e-3
        # the place point lies within the furniture's outline (in the furniture frame: behind
        # the closed board's face or over the pulled-out drawer, within the board's width)
        p_f = np.linalg.solve(sc.T_world_furniture, np.append(plan.place_point, 1.0))[:3]
        corners = sc.model.board.corners
        assert corners[:, 1].min() - 1e-6 <= p_f[1] <= corners[:, 1].max() + 1e-6
        assert p_f[0] <= plan.openings[-1] + 0.05 if kind == "drawer" else p_f[0] < 0


def test_store_keeps_clear_of_the_known_furniture(
    robot: MobileManipulator, scenes: dict, plans: dict
) -> None:
    from imfurn.sim.execute import execute

    for kind, plan in plans.items():
        sc = scenes[kind]
        pl = Planner(robot, sc.world_map)
        task = pl.task(sc.model, sc.T_world_furniture)
        boxes = task.known_boxes(plan.openings[-1])
        # the recorded clearance is what the robot's shapes keep from those boxes once the
        # hand has let go of the handle (the first 10 cm back)
        T_end = robot.hand_pose(np.asarray(plan.poses[-1]))
        d = min(
            pl.collision_model.box_distance(np.asarray(q), boxes)[0]
            for q in plan.store
            if np.linalg.norm(robot.hand_pose(np.asarray(q))[:3, 3] - T_end[:3, 3]) > 0.1
        )
        assert plan.store_clearance <= d + 1e-9
        assert plan.store_clearance >= PlannerConfig().store_link_clearance
        # and the simulated furniture agrees: no link touches it while storing
        rep = execute(plan, sc.furniture, robot, sc.world_map)
        assert rep.store_collisions == 0, kind


def test_known_boxes_of_a_drawer_and_a_door(scenes: dict) -> None:
    names = {}
    for kind in ("drawer", "rotating_door"):
        sc = scenes[kind]
        task = Planner(MobileManipulator(bundled_robot_spec())).task(sc.model, sc.T_world_furniture)
        lo, hi = sc.model.articulation.q_range
        boxes = task.known_boxes(hi)
        names[kind] = {b[0] for b in boxes}
        board = next(b for b in boxes if b[0] == "board")
        # the board box's centre is the board's centre carried along the board motion,
        # thickness / 2 behind its face
        c = task.corners_f.mean(axis=0) - np.array([0.5 * task.thickness, 0.0, 0.0])
        want = sc.T_world_furniture @ task.D(hi) @ np.append(c, 1.0)
        np.testing.assert_allclose(board[1][:3, 3], want[:3], atol=1e-9)
        assert board[2][0] == pytest.approx(0.5 * task.thickness)
    assert {"drawer_left", "drawer_right", "drawer_floor"} <= names["drawer"]
    assert not any(n.startswith("drawer_") for n in names["rotating_door"])
    assert {"carcass_top", "carcass_bottom", "carcass_left", "carcass_right"} <= names["drawer"]


def test_unfold_orders_reach_the_target_one_joint_at_a_time() -> None:
    from imfurn.planning.planner import _unfold

    qa = np.array([0.0, 0.0, 0.0, 0.0, 1.0, -1.0])
    qb = np.array([0.0, 0.0, 0.0, 0.5, -0.2, 0.3])
    for order in ("together", "proximal", "distal"):
        path = np.array(_unfold(qa, qb, 0.05, order))
        np.testing.assert_allclose(path[0], qa)
        np.testing.assert_allclose(path[-1], qb)
        steps = np.abs(np.diff(path, axis=0))
        assert steps.max() <= 0.05 + 1e-12
        moving = (steps > 1e-12).sum(axis=1)
        if order == "together":
            assert moving.max() == 3
        else:
            assert moving.max() == 1
            first = np.flatnonzero(steps[0] > 1e-12)[0]
            assert first == (3 if order == "proximal" else 5)


def test_plan_json_round_trip(tmp_path, plans: dict) -> None:
    plan = plans["rotating_door"]
    path = tmp_path / "plan.json"
    plan.save(path)
    back = Plan.load(path)
    assert back == plan
    assert back.timings["opening"] > 0 and back.timings["total"] >= back.timings["opening"]
    for key in ("hand_error", "clearance", "manipulability", "limit_margin"):
        assert len(getattr(back, key)) == len(back.poses)


def test_furniture_pose_from_xyyaw(scenes: dict) -> None:
    model = scenes["drawer"].model
    T = furniture_pose(model, (1.0, 2.0, math.pi / 2))
    np.testing.assert_allclose(T[:3, 3], [1.0, 2.0, model.T_teach_furniture[2, 3]])
    np.testing.assert_allclose(T[:3, 0], [0.0, 1.0, 0.0], atol=1e-12)


def test_target_opening_below_the_taught_range(robot: MobileManipulator, scenes: dict) -> None:
    sc = scenes["sliding_door"]
    target = 0.5 * sc.model.articulation.q_range[1]
    plan = Planner(robot, sc.world_map, PlannerConfig(store=False, approach=False)).plan(
        sc.model, sc.T_world_furniture, sc.q0, target
    )
    assert plan.success
    assert plan.reached_opening == pytest.approx(target)


def test_omni_base(scenes: dict) -> None:
    spec = bundled_robot_spec()
    omni = spec.model_copy(update={"base": "omni"})
    omni._base_dir, omni._source = spec._base_dir, spec._source
    robot = MobileManipulator(omni)
    sc = scenes["drawer"]
    plan = Planner(robot, sc.world_map, PlannerConfig(store=False)).plan(
        sc.model, sc.T_world_furniture, robot.configuration(*sc.q0[:3])
    )
    assert plan.success, plan.reason
    assert plan.max_hand_error < 2e-3


def test_empty_map_default(robot: MobileManipulator, scenes: dict) -> None:
    sc = scenes["rotating_door"]
    plan = Planner(robot, Map2D(), PlannerConfig(store=False)).plan(
        sc.model, sc.T_world_furniture, sc.q0
    )
    assert plan.success, plan.reason


def test_footprints_match_convex_signed_distance() -> None:
    """The loop's precomputed footprint query gives the nearest footprint's signed distance
    and gradient of :func:`convex_signed_distance`."""
    from imfurn.planning.planner import _Footprints

    rng = np.random.default_rng(3)
    rect = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.2], [0.0, 0.2]])
    for _ in range(50):
        L = int(rng.integers(1, 8))
        th = rng.uniform(-math.pi, math.pi, L)
        R = np.stack(
            [np.stack([np.cos(th), -np.sin(th)], -1), np.stack([np.sin(th), np.cos(th)], -1)], -2
        )
        Q = np.einsum("lij,kj->lki", R, rect) * rng.uniform(0.2, 1.0, (L, 1, 1))
        Q += rng.normal(size=(L, 1, 2))
        if rng.uniform() < 0.5:
            Q = Q[:, ::-1]  # either orientation
        p = rng.normal(size=2)
        d, g = convex_signed_distance(np.broadcast_to(p, (L, 2)), Q)
        i = int(np.argmin(d))
        d2, g2 = _Footprints(Q).nearest(p)
        assert d2 == pytest.approx(d[i], abs=1e-12)
        np.testing.assert_allclose(g2, g[i], atol=1e-12)


def test_carry_prediction_slip_and_clearance(robot: MobileManipulator, scenes: dict) -> None:
    """A base facing a drawer drives straight back with it (no sideways slip); one turned
    across the pull would have to slip by the whole travel; the carried base keeps its
    clearance to the pulled-out drawer."""
    sc = scenes["drawer"]
    pl = Planner(robot, sc.world_map)
    task = pl.task(sc.model, sc.T_world_furniture)
    s_end = sc.model.articulation.q_range[1]
    op = np.linspace(0.0, s_end, 21)
    path, quads = task.hand_targets(op), task.board_quads(op)
    n = task.T_world_furniture[:2, 0]
    g = path[0][:2, 3]
    p = g + 0.6 * n
    facing = math.atan2(-n[1], -n[0])
    bases = np.array([[*p, facing], [*p, facing + math.pi / 2]])
    clear, slip = pl.carry_prediction(bases, path, pl._obstacles(task), quads)
    travel = float(np.linalg.norm(path[-1][:2, 3] - path[0][:2, 3]))
    assert slip[0] < 1e-6
    assert slip[1] == pytest.approx(travel, rel=1e-3)
    c0 = float(
        pl.clearance(pl._obstacles(task), np.r_[bases[0], robot.neutral_arm()][None], quads[:1])[0]
    )
    assert clear[0] <= c0 + 1e-9 and clear[0] > 0.0


def test_carried_pose_term_holds_the_door_posture(robot: MobileManipulator, scenes: dict) -> None:
    """g pulls the base along with the door: the arm's posture (and so C) drifts less than
    without it, from the same initial pose."""
    sc = scenes["rotating_door"]
    cfg = PlannerConfig(approach=False, store=False)
    full = Planner(robot, sc.world_map, cfg).plan(sc.model, sc.T_world_furniture, sc.q0)
    assert full.success, full.reason
    off = Planner(robot, sc.world_map, cfg.model_copy(update={"carry_gain": 0.0})).plan(
        sc.model, sc.T_world_furniture, sc.q0, q_init=full.q_init
    )
    drift = [
        float(np.max(np.linalg.norm(np.asarray(p.poses)[:, 3:] - np.asarray(p.q_init)[3:], axis=1)))
        for p in (full, off)
    ]
    assert drift[0] < drift[1], drift
