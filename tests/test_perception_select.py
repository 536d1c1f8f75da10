"""Selection by predicted motion, against the simulator's truth (one session per kind)."""

from __future__ import annotations

import numpy as np
import pytest

from imfurn.errors import InputError
from imfurn.model.build import build_model
from imfurn.perception import edge_field, grasp_support, select_board
from imfurn.perception.select import KEEP_MATCH
from imfurn.sim import simulate_session

KINDS = ("drawer", "sliding_door", "rotating_door")


@pytest.fixture(scope="module")
def sessions() -> dict:
    out = {}
    for kind in KINDS:
        s, truth = simulate_session(kind, seed=11)
        m = build_model(s, board=False)
        T = np.linalg.inv(truth.teach.T_world_odom @ m.T_teach_furniture)
        C = truth.furniture.board_corners_world(0.0)
        out[kind] = (s, m, C @ T[:3, :3].T + T[:3, 3])
    return out


def _run(s, m, C, **kw):  # noqa: ANN001, ANN202
    return select_board(
        C,
        m.articulation,
        kw.pop("q", m.articulation.q_range[1]),
        s.after,
        s.camera.K,
        s.capture_pose("after"),
        m.T_teach_furniture,
        grasp=m.grasp.T_furniture_hand[:3, 3],
        **kw,
    )


def _distractors(true: np.ndarray) -> np.ndarray:
    """The true board and boards it must beat: enlarged, shifted sideways / up, a carcass."""
    c = true.mean(axis=0)
    h = (true[1] - true[0]) / np.linalg.norm(true[1] - true[0])
    v = (true[0] - true[3]) / np.linalg.norm(true[0] - true[3])
    sa = np.array([-1, 1, 1, -1])[:, None]
    sb = np.array([1, 1, -1, -1])[:, None]
    grown = c + (true - c) + 0.05 * (sa * h + sb * v)
    carcass = c + 1.6 * (true - c)
    side = true + 0.06 * h
    up = true + 0.04 * v
    return np.stack([true, grown, carcass, side, up])


@pytest.mark.parametrize("kind", KINDS)
def test_true_board_ranked_first_and_kept(sessions: dict, kind: str) -> None:
    s, m, true = sessions[kind]
    sel = _run(
        s, m, _distractors(true), before=s.before, T_ref_camera_before=s.capture_pose("before")
    )
    assert sel.order[0] == 0, f"scores {np.round(sel.score, 3)}"
    assert sel.kept[0]
    assert sel.match[0] >= KEEP_MATCH
    assert sel.match[0] > sel.match[2] + 0.1  # the (static) carcass does not move like the board
    assert sel.grasp[0] == pytest.approx(1.0)
    assert sel.facing[0] > 0.95
    assert np.all(np.isfinite(sel.predicted[0]))


@pytest.mark.parametrize("kind", KINDS)
def test_motion_matters(sessions: dict, kind: str) -> None:
    """Predicting no motion (q = 0) puts the contour where the board no longer is."""
    s, m, true = sessions[kind]
    moved = _run(s, m, true[None])
    still = _run(s, m, true[None], q=0.0)
    assert moved.match[0] > still.match[0] + 0.15


def test_predicted_contour_near_truth_in_after_image(sessions: dict) -> None:
    from imfurn.camera import project

    s, m, true = sessions["drawer"]
    sel = _run(s, m, true[None])
    # the simulator's true board at the taught opening, seen by the true after camera
    s2, truth = simulate_session("drawer", seed=11)
    C = truth.furniture.board_corners_world(truth.opening)
    Ti = np.linalg.inv(truth.T_world_camera["after"])
    uv = project(C @ Ti[:3, :3].T + Ti[:3, 3], s2.camera.K)
    assert np.abs(sel.predicted[0] - uv).max() < 8.0  # px, after the drift search


def test_grasp_support() -> None:
    C = np.array([[0, -0.3, 0.1], [0, 0.3, 0.1], [0, 0.3, -0.1], [0, -0.3, -0.1]], float)
    assert grasp_support(C, np.array([0.03, 0.0, 0.0])) == pytest.approx(1.0)
    assert grasp_support(C, np.array([0.03, 0.31, 0.0])) == pytest.approx(1.0)  # margin
    assert grasp_support(C, np.array([0.03, 0.5, 0.0])) < 0.01
    assert grasp_support(C, np.array([0.3, 0.0, 0.0])) < 0.01  # far in front
    assert grasp_support(C, np.array([-0.1, 0.0, 0.0])) < 0.01  # behind the board
    assert grasp_support(np.zeros((4, 3)), np.zeros(3)) == 0.0


def test_empty_and_bad_input(sessions: dict) -> None:
    s, m, true = sessions["drawer"]
    sel = _run(s, m, np.zeros((0, 4, 3)))
    assert len(sel.order) == 0 and len(sel.kept) == 0
    with pytest.raises(InputError):
        _run(s, m, np.zeros((2, 3, 3)))
    with pytest.raises(InputError):
        _run(s, m, true[None], prior=np.zeros(3))
    with pytest.raises(InputError):
        edge_field(np.zeros((4, 4), np.uint8))


def test_candidate_behind_camera_is_not_kept(sessions: dict) -> None:
    s, m, true = sessions["sliding_door"]
    behind = true + np.array([3.0, 0.0, 0.0])  # 3 m towards (and past) the robot
    sel = _run(s, m, np.stack([true, behind]))
    assert sel.kept[0] and not sel.kept[1]


def test_distance_maps_over_a_box_as_over_the_whole_image() -> None:
    """Within the box asked for, the distance maps truncated at TRUNCATE equal those of the
    whole image (the box is grown, never recomputed smaller)."""
    from imfurn.perception.select import TRUNCATE, EdgeField

    rng = np.random.default_rng(5)
    bins = rng.integers(0, 8, (120, 160)).astype(np.uint8)
    bins[rng.uniform(size=bins.shape) > 0.03] = 255
    whole = EdgeField(bins, 1.0)
    part = EdgeField(bins, 1.0)
    for box in ([30, 20, 90, 70], [0, 0, 40, 30], [100, 60, 160, 120]):
        d = part.ensure(np.array([2]), np.array([box]))[2]
        x0, y0, x1, y1 = box
        ref = np.minimum(whole.distance(2), TRUNCATE)[y0:y1, x0:x1]
        assert np.array_equal(np.minimum(d[y0:y1, x0:x1], TRUNCATE), ref)


def test_an_obliquely_seen_board_needs_less_of_the_after_image():
    """The keep threshold falls where the after camera sees the moved board nearly edge-on
    (its sides crowd together) and stays whole where it sees it face-on."""
    from imfurn.perception.select import OBLIQUE_MIN, _view_factor

    # a 40 x 60 cm board in the furniture frame's y-z plane (normal +x), closed
    C = np.array([[[0.0, 0.2, 0.3], [0.0, -0.2, 0.3], [0.0, -0.2, -0.3], [0.0, 0.2, -0.3]]])
    nrm = np.array([[1.0, 0.0, 0.0]])
    I4 = np.eye(4)
    camera = np.eye(4)
    camera[:3, 3] = [2.0, 0.0, 0.0]  # in front of the board, looking at it
    assert _view_factor(C, nrm, I4, camera, I4)[0] == pytest.approx(1.0)
    side = np.eye(4)
    side[:3, 3] = [0.0, 2.0, 0.0]  # level with the board's plane: edge-on
    assert _view_factor(C, nrm, I4, side, I4)[0] == pytest.approx(OBLIQUE_MIN)
    # the board turned 70 degrees about a vertical axis, seen from the front: in between
    D = np.eye(4)
    a = np.radians(70.0)
    D[:3, :3] = [[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]]
    assert _view_factor(C, nrm, D, camera, I4)[0] == pytest.approx(np.cos(a) / 0.5)


def test_a_board_opened_out_of_the_after_view_is_kept_by_the_before_image(sessions: dict) -> None:
    """When the after camera does not see where any board holding the grasp went, the unmoved
    contour in the before image and the grasp decide; without the before image nothing is."""
    s, m, C = sessions["rotating_door"]
    turn = np.eye(4)
    c, sn = np.cos(np.radians(80.0)), np.sin(np.radians(80.0))
    turn[:3, :3] = [[c, 0.0, sn], [0.0, 1.0, 0.0], [-sn, 0.0, c]]  # about the optical y axis
    away = s.capture_pose("after") @ turn
    T_before = s.capture_pose("before")
    args = (C[None], m.articulation, m.articulation.q_range[1], s.after, s.camera.K, away)
    grasp = m.grasp.T_furniture_hand[:3, 3]
    sel = select_board(
        *args, m.T_teach_furniture, grasp=grasp, before=s.before, T_ref_camera_before=T_before
    )
    assert sel.visible[0] < 0.5 and sel.match_before[0] > 0.6
    assert sel.kept[0]
    assert not select_board(*args, m.T_teach_furniture, grasp=grasp).kept[0]
