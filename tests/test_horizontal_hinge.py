"""A board hinged on a horizontal axis (the example flap kind) through the simulator, the
teacher, the planner's task geometry and the execution check: nothing in the core guesses a
vertical hinge.  The example kind is registered from the repository (it need not be
installed)."""

from __future__ import annotations

import importlib
import importlib.util
import math

import numpy as np
import pytest

from imfurn.geometry import revolute_motion
from imfurn.models import BoardGeometry
from imfurn.plugin.registry import KindRegistry, get_plugin_manager
from imfurn.robot import MobileManipulator
from imfurn.sim.execute import opening_required
from imfurn.sim.furniture import Furniture, FurnitureSpec
from imfurn.sim.scenes import model_for_furniture, random_scene
from imfurn.sim.synthetic import synthetic_track
from imfurn.sim.teacher.clearance import Clearance

from .plugin_fixtures import FLAP_PACKAGE


@pytest.fixture(scope="module")
def registry() -> KindRegistry:
    """The installed kinds and the example flap kind (registered here when not installed,
    loaded from its file: nothing is added to ``sys.path``)."""
    reg = get_plugin_manager()
    if "flap" not in reg.kinds():
        if importlib.util.find_spec("imfurn_flap") is not None:
            module = importlib.import_module("imfurn_flap")
        else:
            spec = importlib.util.spec_from_file_location(
                "imfurn_flap_under_test", FLAP_PACKAGE / "__init__.py"
            )
            assert spec is not None and spec.loader is not None
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
        assert reg.register(module, "flap-test")
    return reg


def _flap(registry: KindRegistry, variant: str, q_open: float):
    """A 0.5 m wide, 0.6 m high flap (``variant``) whose board faces -x of the world from
    x = 1, its handle 4 cm from the free edge, and its exact IM-model taught to ``q_open``."""
    h = 0.6
    hz = (-1.0 if variant == "top" else 1.0) * (h / 2 - 0.04)
    spec = FurnitureSpec(
        pose=(1.0, 0.0, math.pi),
        board_width=0.5,
        board_height=h,
        board_thickness=0.02,
        board_height_above_floor=0.8,
        board_protrusion=0.02,
        carcass_width=0.6,
        carcass_height=1.2,
        carcass_depth=0.45,
        handle_orientation="horizontal",
        handle_position=(0.0, hz),
        moving_body="board",
        joint_range=(0.0, math.radians(85.0)),
    )
    board = BoardGeometry(width=0.5, height=h, thickness=0.02, handle=(0.0, hz), variant=variant)
    art = registry.articulation_for_board("flap", board)
    furniture = Furniture(spec, lambda q: revolute_motion(art.axis, art.origin, q))
    model, _ = model_for_furniture(
        "flap", furniture, board, q_open, registry=registry, rng=np.random.default_rng(0)
    )
    return furniture, model


def _task(registry: KindRegistry, furniture: Furniture, model):
    from imfurn.planning.task import TaskGeometry

    T_world_furniture = furniture.T_world_furniture @ _T_F_grasp(furniture)
    return TaskGeometry(model, T_world_furniture, registry)


def _T_F_grasp(furniture: Furniture) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = furniture.handle_point_board
    return T


def _area(quad: np.ndarray) -> float:
    x, y = quad[:, 0], quad[:, 1]
    return 0.5 * abs(float(x @ np.roll(y, -1) - y @ np.roll(x, -1)))


def test_the_kind_declares_a_horizontal_bar_on_a_swinging_board(registry) -> None:
    info = registry.kinds()["flap"]
    assert (info.moves, info.pulls_out_cavity, info.handle) == ("swings", False, "horizontal_bar")


@pytest.mark.parametrize("variant", ["bottom", "top"])
def test_a_flap_swung_level_covers_its_whole_face_from_above(registry, variant) -> None:
    """The planner's board footprint is what the board covers seen from above: a flap at 85
    degrees lies nearly over the floor (about its whole 0.5 x 0.6 m face), closed it is a
    strip as thin as the board."""
    furniture, model = _flap(registry, variant, math.radians(85.0))
    task = _task(registry, furniture, model)
    shut, level = task.board_quads([0.0, math.radians(85.0)])
    assert _area(shut) < 0.5 * 0.03
    assert 0.5 * 0.6 * 0.95 < _area(level) < 0.5 * 0.65
    # the handle (held at the free edge) lies over the footprint, the hinge edge at the carcass
    hand = task.hand_targets([math.radians(85.0)])[0][:3, 3]
    from imfurn.geometry import convex_signed_distance

    assert convex_signed_distance(hand[None, :2], level[None])[0][0] < 0.0


def test_a_flap_swung_up_over_the_base_leaves_it_the_hinge_edge_only(registry) -> None:
    """Of a top flap lifted high above the base's links (0.5 m), the base can hit nothing: its
    footprint below that height is the hinge's edge, at the carcass."""
    furniture, model = _flap(registry, "top", math.radians(80.0))
    task = _task(registry, furniture, model)
    (low,) = task.board_quads([math.radians(80.0)], below=0.5)
    assert _area(low) < 1e-6
    hinge_edge = furniture.board_corners_world(0.0)[:2, :2]  # top-left, top-right
    for p in low:
        assert np.min(np.linalg.norm(hinge_edge - p, axis=1)) < 0.03


def test_place_points_behind_a_flap_swung_down_come_over_it(registry) -> None:
    """A bottom flap open 40 degrees still covers most of the opening seen straight on: the
    hand must come in over it, so no place pose approaches level, and every one keeps its last
    25 cm clear of the open board."""
    from imfurn.planning.task import _segment_rect_distance

    q = math.radians(40.0)
    furniture, model = _flap(registry, "bottom", q)
    task = _task(registry, furniture, model)
    places = task.place_targets(q, 0.06)
    assert places
    T_fw = np.linalg.inv(task.T_world_furniture)
    open_board = task.corners_f @ task.D(q)[:3, :3].T + task.D(q)[:3, 3]
    for p_w, T in places:
        z_f = T_fw[:3, :3] @ T[:3, 2]
        p_f = (T_fw @ np.append(p_w, 1.0))[:3]
        assert z_f[2] < -0.3  # pointing down, over the flap
        assert _segment_rect_distance(p_f, p_f - 0.25 * z_f, open_board) > 0.03


def test_the_board_is_blocked_where_its_free_edge_swings(registry) -> None:
    """A top flap's free edge is its lower one: a low box in front of the carcass that only the
    lifted lower edge reaches blocks the opening (its upper edge, the hinge, never moves)."""
    from imfurn.planning import Planner
    from imfurn.planning.maps import Map2D

    q = math.radians(80.0)
    furniture, model = _flap(registry, "top", q)
    T_world_furniture = furniture.T_world_furniture @ _T_F_grasp(furniture)
    # the furniture faces -x of the world from x = 1: the lifted edge reaches x = 1 - 0.55
    box = np.array([[0.35, -0.1], [0.55, -0.1], [0.55, 0.1], [0.35, 0.1]])
    robot = MobileManipulator.bundled()
    planner = Planner(robot, Map2D([box], names=["box"]), registry=registry)
    task = planner.task(model, T_world_furniture)
    assert "obstacle" in (planner._board_blocked(task, np.linspace(0.0, q, 20)) or "")
    clear = Planner(robot, Map2D([box + [-0.5, 0.0]], names=["box"]), registry=registry)
    assert clear._board_blocked(clear.task(model, T_world_furniture), np.linspace(0, q, 20)) is None


def test_the_teacher_keeps_the_base_off_a_flap_swung_down(registry) -> None:
    """The simulated teacher's clearance is from the board seen from above: a base under a
    bottom flap swung level has none, though both of the board's long edges are far from it."""
    furniture, _ = _flap(registry, "bottom", math.radians(85.0))
    robot = MobileManipulator.bundled()
    clearance = Clearance(robot, furniture)
    corners = furniture.board_corners_world(math.radians(85.0))
    under = corners.mean(axis=0)[:2]
    base = np.array([*under, 0.0])  # 30 cm in front of the closed board
    assert clearance(base, math.radians(85.0)) < -robot.footprint_radius + 0.01
    assert clearance(base, 0.0) > clearance(base, math.radians(85.0)) + 0.25


def test_synthetic_hands_close_across_the_declared_handle(registry) -> None:
    """The fingers (hand x) close across the handle the kind declares: vertically round a
    flap's horizontal bar, horizontally round a door's vertical bar."""
    from imfurn.geometry import quat_to_matrix

    flap = synthetic_track("flap", np.random.default_rng(0), registry=registry, outliers=0.0)
    door = synthetic_track("rotating_door", np.random.default_rng(0), registry=registry)
    R_flap = quat_to_matrix(flap.orientations[flap.phases.handle[0]])
    R_door = quat_to_matrix(door.orientations[door.phases.handle[0]])
    assert abs(R_flap[2, 0]) > 0.95  # x vertical
    assert abs(R_door[2, 0]) < 0.1  # x horizontal


def test_a_swinging_board_need_not_pass_90_degrees_whatever_its_hinge() -> None:
    assert opening_required("revolute", math.radians(100.0)) == pytest.approx(math.radians(90.0))
    assert opening_required("swings", math.radians(100.0)) == pytest.approx(math.radians(90.0))
    assert opening_required("revolute", 1.0) == pytest.approx(0.95)
    assert opening_required("prismatic", 0.4) == pytest.approx(0.38)


def test_planning_scenes_teach_a_flap_near_its_stop(registry) -> None:
    """A flap stops at 85 degrees: a random planning scene teaches 80-100 % of that range,
    with a horizontal bar near the free edge and the board moving alone."""
    robot = MobileManipulator.bundled()
    for seed in range(3):
        scene = random_scene("flap", np.random.default_rng(seed), robot, registry=registry)
        hi = scene.model.articulation.q_range[1]
        assert 0.8 * math.radians(85.0) - 1e-9 <= hi <= math.radians(85.0) + 1e-9
        spec = scene.furniture.spec
        assert (spec.handle_orientation, spec.moving_body) == ("horizontal", "board")
        assert abs(spec.handle_position[1]) > 0.2 * spec.board_height  # near the top or bottom


def test_a_base_follows_a_pitching_hand_over_the_floor(registry) -> None:
    """``planar_hand``: the hand of a flap swung down pitches with it, and a base that kept its
    pose to the hand itself would be swung into the furniture; over the floor the hand only
    comes toward the robot, heading unchanged.  A door's hand only yaws: unchanged."""
    from imfurn.planning.task import planar_hand

    q = np.linspace(0.0, math.radians(80.0), 9)
    furniture, model = _flap(registry, "bottom", q[-1])
    task = _task(registry, furniture, model)
    hands = task.hand_targets(q)
    flat = planar_hand(hands)
    assert np.allclose(flat[:, :3, 3], hands[:, :3, 3])
    assert np.allclose(flat[:, 2, :3], [0.0, 0.0, 1.0])  # no tilt
    assert np.allclose(flat[:, :3, :3], flat[0, :3, :3], atol=1e-9)  # no turn either
    out = furniture.T_world_furniture[:3, 0]  # the board's outward normal (toward the robot)
    base = np.append(hands[0, :3, 3] + 0.5 * out, 1.0)
    base[2] = 0.0  # on the floor, 0.5 m in front of the grasp
    rigid = [(T @ np.linalg.inv(hands[0]) @ base)[:3] for T in hands]
    over = [(T @ np.linalg.inv(flat[0]) @ base)[:3] for T in flat]
    assert (rigid[-1] - rigid[0]) @ out < 0.0 < (over[-1] - over[0]) @ out
    yaw = np.array([revolute_motion(np.array([0, 0, 1.0]), np.zeros(3), a) for a in q])
    door = yaw @ hands[0]
    turned = np.einsum("nij,kj->nik", planar_hand(door)[:, :3, :3], planar_hand(door)[0, :3, :3])
    assert np.allclose(turned, yaw[:, :3, :3], atol=1e-9)  # as the door turns it


@pytest.mark.parametrize("variant", ["bottom", "top"])
def test_the_teacher_opens_a_flap_turning_the_hand_with_it(registry, variant) -> None:
    """A simulated teaching of a flap: the handle is a horizontal bar near the edge away from
    the hinge (``handle_place``), the person opens it, and the hand turns with the board about
    the level hinge (its rotation since the grasp is about the true axis), staying on the
    handle; the base never stands under the board."""
    from imfurn.sim import simulate_session
    from imfurn.sim.teacher.clearance import Clearance

    robot = MobileManipulator.bundled()
    _, truth = simulate_session("flap", seed=4, robot=robot, variant=variant, registry=registry)
    spec, teach = truth.furniture.spec, truth.teach
    assert spec.handle_orientation == "horizontal" and spec.handle_position[0] == 0.0
    hinge_z = truth.articulation_board.origin[2]
    assert np.sign(spec.handle_position[1]) == -np.sign(hinge_z)  # the free edge
    assert truth.opening > math.radians(20.0)
    a, b = teach.phases.handle
    R0 = teach.T_world_hand[a, :3, :3]
    axis = truth.articulation_world.axis
    assert abs(axis[2]) < 1e-9
    from scipy.spatial.transform import Rotation

    for k in range(a, b):
        turn = Rotation.from_matrix(teach.T_world_hand[k, :3, :3] @ R0.T).as_rotvec()
        assert np.linalg.norm(turn - (turn @ axis) * axis) < math.radians(3.0)
        assert abs(turn @ axis - (teach.furniture_q[k] - teach.furniture_q[a])) < 0.05
        gap = teach.T_world_hand[k, :3, 3] - teach.T_world_handle[k, :3, 3]
        assert np.linalg.norm(gap) < 0.012  # m: the hand's compliance on the handle
    clearance = Clearance(robot, truth.furniture)
    poses = zip(teach.q[:, :3], teach.furniture_q, strict=True)
    assert min(clearance(base, q) for base, q in poses) > -0.011
