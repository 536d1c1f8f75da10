"""Re-sensing the board before the grasp: a known error of the prior is recovered from a
rendered image (with and without depth), a wrong image is refused with a reason, and bad input
raises an imfurn error."""

from __future__ import annotations

import math

import numpy as np
import pytest

from imfurn.camera import CameraIntrinsics, look_at, project
from imfurn.errors import ImfurnError, InputError
from imfurn.geometry import invert, make_pose, transform_points
from imfurn.perception import Relocation, relocate_board
from imfurn.perception.appearance import appearance_patch
from imfurn.robot import MobileManipulator
from imfurn.sim import Camera, Furniture
from imfurn.sim.execute import PlanningScene, _close_on_handle, random_scene
from imfurn.sim.look import camera_view

K = CameraIntrinsics()


def _view(furniture: Furniture, eye_F: np.ndarray, target_F: np.ndarray, seed: int):  # noqa: ANN202
    """Image and depth of ``furniture`` (closed) from an eye at ``eye_F`` looking at
    ``target_F`` (both in the simulated furniture frame F), and the camera pose."""
    T = furniture.T_world_furniture
    eye, tgt = transform_points(T, np.array([eye_F, target_F]))
    T_wc = look_at(eye, tgt)
    r = Camera(K).render_full(furniture.scene(0.0), T_wc, np.random.default_rng(seed))
    return r.image, r.depth, T_wc


@pytest.fixture(scope="module")
def case(robot: MobileManipulator) -> tuple[PlanningScene, object, np.ndarray, np.ndarray]:
    """A drawer scene whose perfect model carries the appearance patch of a teaching-like
    view, and the pre-grasp image (with depth) of the true furniture."""
    sc = random_scene("drawer", np.random.default_rng(3), robot)
    furn = sc.furniture
    before, _, T_wc0 = _view(furn, np.array([0.9, 0.05, 0.25]), np.zeros(3), 1)
    uv = project(transform_points(invert(T_wc0), furn.board_corners_world(0.0)), K.K)
    png = appearance_patch(before, uv, furn.spec.board_width, furn.spec.board_height)
    board = sc.model.board.model_copy(update={"appearance_png": png})
    model = sc.model.model_copy(update={"board": board})
    g = sc.T_F_furniture[:3, 3]
    image, depth, T_wc = _view(furn, g + np.array([0.5, -0.06, 0.22]), g, 2)
    return sc, model, image, (depth, T_wc)


def _error(sc: PlanningScene, model, T_world_furniture: np.ndarray) -> float:  # noqa: ANN001
    """Distance (m) of the model's grasp placed by ``T_world_furniture`` from the true
    handle's grasp line, as the execution check measures it (along a bar is free)."""
    T_world_hand = T_world_furniture @ np.asarray(model.grasp.T_furniture_hand)
    return _close_on_handle(sc.furniture, T_world_hand, None).offset


def _shifted(sc: PlanningScene, dy: float, dz: float, yaw_deg: float) -> np.ndarray:
    """The true T_world_furniture moved in the board's plane and turned about the vertical."""
    a = math.radians(yaw_deg)
    R = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    return sc.T_world_furniture @ make_pose(R, [0.0, dy, dz])


@pytest.mark.parametrize("use_depth", [False, True], ids=["image", "rgb-d"])
def test_a_known_shift_and_turn_are_recovered(case, use_depth: bool) -> None:
    """With depth the prior's shift and turn are recovered; from the image alone the shift
    (it keeps the prior's rotation)."""
    sc, model, image, (depth, T_wc) = case
    prior = _shifted(sc, 0.006, -0.016, 1.5 if use_depth else 0.0)
    assert _error(sc, model, prior) > 0.015
    r = relocate_board(model, image, K, T_wc, prior, depth if use_depth else None)
    assert isinstance(r, Relocation)
    assert r.ok, r.reason
    assert r.reason is None and r.score > 0.3 and r.edge_match > 0.45
    assert _error(sc, model, r.T_world_furniture) < (0.002 if use_depth else 0.003)
    turn = invert(sc.T_world_furniture)[:3, :3] @ r.T_world_furniture[:3, :3]
    assert math.degrees(math.acos(np.clip((np.trace(turn) - 1) / 2, -1, 1))) < 0.5
    assert 0.01 < r.translation < 0.025
    assert r.used_depth is use_depth and (r.handle == "bar") is use_depth
    assert r.corners_px is not None and r.corners_px.shape == (4, 2)


@pytest.mark.parametrize("use_depth", [False, True], ids=["image", "rgb-d"])
def test_an_oblique_close_view_is_found(case, use_depth: bool) -> None:
    """From 30 cm beside the handle (as from a pre-grasp pose) the handle covers the board
    far from its footprint, the headlight shades the board across and the seam beside it
    enters the rectified rim: the plain board is still found (each of these once brought
    its ECC under 0.3) and, with depth, the grasp put back on the handle."""
    sc, model, _, _ = case
    g = sc.T_F_furniture[:3, 3]
    image, depth, T_wc = _view(sc.furniture, g + np.array([0.3, -0.25, 0.1]), g, 2)
    prior = _shifted(sc, 0.006, -0.016, 0.0)
    r = relocate_board(model, image, K, T_wc, prior, depth if use_depth else None)
    assert r.ok, r.reason
    assert r.score > 0.5
    assert _error(sc, model, r.T_world_furniture) < (0.002 if use_depth else 0.004)


def test_the_grasp_moves_onto_the_handle_seen_in_depth(case) -> None:
    """A model whose grasp is 8 mm off the handle on the board: depth puts it back."""
    sc, model, image, (depth, T_wc) = case
    T_off = make_pose(t=[0.004, 0.0, 0.008])  # the model's grasp, off the real handle
    g = model.grasp.model_copy(update={"T_furniture_hand": T_off @ model.grasp.T_furniture_hand})
    off = model.model_copy(update={"grasp": g})
    r = relocate_board(off, image, K, T_wc, sc.T_world_furniture, depth)
    assert r.ok, r.reason
    placed = r.T_world_furniture @ np.asarray(off.grasp.T_furniture_hand)
    true = sc.T_world_furniture @ np.asarray(model.grasp.T_furniture_hand)
    assert np.linalg.norm(placed[:3, 3] - true[:3, 3]) < 0.002


def test_a_different_board_is_refused(robot: MobileManipulator, case) -> None:
    sc, model, _, _ = case
    spec = sc.furniture.spec.model_copy(
        update={"board_color": (60, 160, 90), "texture_seed": 5, "carcass_color": (200, 200, 200)}
    )
    other = Furniture(spec, sc.furniture.motion)
    g = sc.T_F_furniture[:3, 3]
    image, depth, T_wc = _view(other, g + np.array([0.5, -0.06, 0.22]), g, 4)
    for d in (None, depth):
        r = relocate_board(model, image, K, T_wc, sc.T_world_furniture, d)
        assert not r.ok and r.reason
        assert np.array_equal(r.T_world_furniture, sc.T_world_furniture)


def test_no_board_in_the_image_is_refused(case) -> None:
    sc, model, image, (depth, T_wc) = case
    blank = np.full_like(image, 128)
    r = relocate_board(model, blank, K, T_wc, sc.T_world_furniture)
    assert not r.ok and r.reason
    # the camera turned away: the board is not where the prior puts it in the image
    away = T_wc @ make_pose(np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]], float))
    r = relocate_board(model, image, K, away, sc.T_world_furniture, depth)
    assert not r.ok and r.reason and ("image" in r.reason or "camera" in r.reason)


def test_an_implausible_correction_is_refused(case) -> None:
    """A prior 10 cm off: the board found is too far from it to be trusted."""
    sc, model, image, (depth, T_wc) = case
    prior = _shifted(sc, 0.0, 0.0, 0.0)
    prior[:3, 3] += np.array([0.0, 0.0, 0.1])
    r = relocate_board(model, image, K, T_wc, prior, depth)
    assert not r.ok and r.reason
    assert np.array_equal(r.T_world_furniture, prior)


def test_bad_input_raises(case) -> None:
    sc, model, image, (depth, T_wc) = case
    T = sc.T_world_furniture
    with pytest.raises(InputError, match="front board"):
        relocate_board(model.model_copy(update={"board": type(model.board)()}), image, K, T_wc, T)
    with pytest.raises(InputError, match="IMModel"):
        relocate_board("model", image, K, T_wc, T)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="pixels"):
        relocate_board(model, image[:100], K, T_wc, T)
    with pytest.raises(InputError, match="rigid"):
        relocate_board(model, image, K, 2 * T_wc, T)
    with pytest.raises(InputError, match="4x4"):
        relocate_board(model, image, K, T_wc, T[:3])
    with pytest.raises(InputError, match="depth"):
        relocate_board(model, image, K, T_wc, T, depth[:, :10])
    with pytest.raises(ImfurnError, match="camera"):
        relocate_board(model, image, K.K, T_wc, T)  # type: ignore[arg-type]
    broken = model.board.model_copy(update={"appearance_png": "aGVsbG8="})  # not a PNG
    with pytest.raises(InputError, match="patch"):
        relocate_board(model.model_copy(update={"board": broken}), image, K, T_wc, T)


def test_camera_view_renders_what_the_robot_sees(robot: MobileManipulator, case) -> None:
    sc, *_ = case
    view = camera_view(robot, sc.q0, sc.furniture, rng=None)
    assert view.image.shape == (K.height, K.width, 3)
    assert view.depth.shape == (K.height, K.width)
    assert np.allclose(view.T_world_camera, robot.camera_pose(sc.q0))
    with pytest.raises(InputError, match="configuration"):
        camera_view(robot, sc.q0[:3], sc.furniture)
