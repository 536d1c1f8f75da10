"""The front-board model of whole simulated sessions: accuracy, the model fields, bad input, the
``imfurn show`` picture."""

from __future__ import annotations

import base64

import cv2
import numpy as np
import pytest

from imfurn.errors import InputError
from imfurn.model.build import build_model
from imfurn.models import FrontBoardModel, IMModel
from imfurn.perception import front_board
from imfurn.sim import simulate_session

KINDS = ("drawer", "sliding_door", "rotating_door")


@pytest.fixture(scope="module")
def built() -> dict:
    out = {}
    for kind in KINDS:
        s, truth = simulate_session(kind, seed=21)
        m = build_model(s, board=False)
        b = front_board(s, m)
        T = np.linalg.inv(truth.teach.T_world_odom @ m.T_teach_furniture)
        C = truth.furniture.board_corners_world(0.0)
        out[kind] = (s, truth, m, b, C @ T[:3, :3].T + T[:3, 3])
    return out


@pytest.mark.parametrize("kind", KINDS)
def test_board_matches_truth(built: dict, kind: str) -> None:
    s, truth, m, b, true = built[kind]
    assert b.reason is None
    assert b.corners is not None and b.corners.shape == (4, 3)
    # per session (the 1 cm / 2 cm floors are medians, see bench/bench_board.py)
    assert abs(b.width - truth.board.width) < 0.02
    assert abs(b.height - truth.board.height) < 0.02
    assert np.linalg.norm(b.center - true.mean(axis=0)) < 0.025
    assert np.abs(b.corners - true).max() < 0.04
    assert b.normal @ np.array([1.0, 0.0, 0.0]) > 0.97  # faces the robot: furniture x axis
    assert b.q == pytest.approx(m.articulation.q_range[1])


@pytest.mark.parametrize("kind", KINDS)
def test_candidate_bookkeeping(built: dict, kind: str) -> None:
    _, _, _, b, _ = built[kind]
    assert b.n_quadrangles >= b.n_candidates == len(b.candidates) >= b.n_kept >= 1
    assert sum(c.kept for c in b.candidates) == b.n_kept
    scores = [c.score for c in b.candidates]
    assert scores == sorted(scores, reverse=True)
    first_kept = next(c for c in b.candidates if c.kept)
    assert np.allclose(first_kept.corners, b.corners)
    for c in b.candidates:
        assert c.image_corners is not None and len(c.image_corners) == 4
        assert 0.0 <= c.match <= 1.0 and 0.0 <= c.grasp <= 1.0
    assert set(b.timings_ms) >= {"patches", "quadrangles", "lifting", "selection"}


def test_appearance_patch(built: dict) -> None:
    _, truth, _, b, _ = built["drawer"]
    png = base64.b64decode(b.appearance_png)
    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    assert img is not None and img.ndim == 3
    h, w = img.shape[:2]
    assert w / h == pytest.approx(truth.board.width / truth.board.height, rel=0.1)
    # the board's own colour fills it (the simulator's board colour, lit)
    body = img[h // 4 : 3 * h // 4, w // 8 : 3 * w // 8].reshape(-1, 3).mean(axis=0)
    bc = np.array(truth.furniture.spec.board_color, float)
    cc = np.array(truth.furniture.spec.carcass_color, float)
    cos = lambda a, c: a @ c / np.linalg.norm(a) / np.linalg.norm(c)  # noqa: E731
    assert cos(body, bc) >= cos(body, cc) - 0.01


def test_model_json_round_trip(built: dict) -> None:
    _, _, m, b, _ = built["sliding_door"]
    full = m.model_copy(update={"board": b})
    back = IMModel.model_validate_json(full.model_dump_json())
    assert np.allclose(back.board.corners, b.corners)
    assert back.board.n_kept == b.n_kept and len(back.board.candidates) == len(b.candidates)
    assert back.board.appearance_png == b.appearance_png


# ----------------------------------------------------------------------------- bad input


def _variant(s, **update):  # noqa: ANN001, ANN003, ANN202
    return s.model_copy(update=update)


def test_blank_images(built: dict) -> None:
    s, _, m, _, _ = built["drawer"]
    blank = np.zeros_like(s.before)
    b = front_board(_variant(s, images={"before": blank, "after": blank}), m)
    assert b.candidates == [] and b.corners is None
    assert "no quadrangle" in b.reason


def test_no_furniture_in_images(built: dict) -> None:
    s, _, m, _, _ = built["drawer"]
    rng = np.random.default_rng(0)
    wall = np.clip(rng.normal(200, 4, s.before.shape), 0, 255).astype(np.uint8)
    b = front_board(_variant(s, images={"before": wall, "after": wall}), m)
    assert b.corners is None and b.n_kept == 0 and b.reason


def test_after_image_without_the_board(built: dict) -> None:
    s, _, m, _, _ = built["rotating_door"]
    other, _ = simulate_session("drawer", seed=3)
    b = front_board(_variant(s, images={"before": s.before, "after": other.after}), m)
    assert b.n_kept <= 1  # an unrelated picture barely matches a predicted contour
    blank = np.full_like(s.after, 128)
    b = front_board(_variant(s, images={"before": s.before, "after": blank}), m)
    assert b.n_candidates > 0 and b.n_kept == 0 and b.corners is None


def test_scan_without_points(built: dict) -> None:
    s, _, m, _, _ = built["drawer"]
    for pts in (None, np.zeros((0, 3)), np.full_like(s.scan_points, np.nan)):
        b = front_board(_variant(s, scan_points=pts), m)
        assert b.candidates == [] and b.corners is None and b.reason


def test_camera_not_seeing_the_scan(built: dict) -> None:
    s, _, m, _, _ = built["drawer"]
    behind = s.scan_points * np.array([-1.0, 1.0, 1.0])  # everything behind the robot
    b = front_board(_variant(s, scan_points=behind), m)
    assert b.candidates == [] and "view" in b.reason


def test_wrong_images(built: dict) -> None:
    s, _, m, _, _ = built["drawer"]
    small = np.zeros((240, 320, 3), np.uint8)
    with pytest.raises(InputError, match="320x240"):
        front_board(_variant(s, images={"before": s.before, "after": small}), m)
    with pytest.raises(InputError, match="'after'"):
        front_board(_variant(s, images={"before": s.before}), m)
    with pytest.raises(InputError):
        front_board(_variant(s, images={"before": s.before.astype(float), "after": s.after}), m)
    with pytest.raises(InputError):
        front_board(_variant(s, scan_points=np.zeros((5, 2))), m)


def test_empty_model_validates() -> None:
    b = FrontBoardModel()
    assert b.candidates == [] and b.n_kept == 0


# ----------------------------------------------------------------------------- imfurn show


def test_show_command(built: dict, tmp_path) -> None:  # noqa: ANN001
    from imfurn.cli import main

    s, _, m, b, _ = built["drawer"]
    model_file = tmp_path / "model.json"
    model_file.write_text(m.model_copy(update={"board": b}).model_dump_json())
    out = tmp_path / "fig.png"
    assert main(["show", str(model_file), "--out", str(out)]) == 0
    img = cv2.imread(str(out))
    assert img is not None and img.shape[:2] == (800, 800)
    bundle = s.save(tmp_path / "session")
    out2 = tmp_path / "fig10.png"
    assert main(["show", str(model_file), "--session", str(bundle), "--out", str(out2)]) == 0
    img2 = cv2.imread(str(out2))
    assert img2.shape[:2] == (2 * s.camera.height, 2 * s.camera.width)
    assert main(["show", str(tmp_path / "missing.json"), "--out", str(out)]) == 2
    (tmp_path / "bad.json").write_text("{}")
    assert main(["show", str(tmp_path / "bad.json"), "--out", str(out)]) == 2


# ----------------------------------------------------------------------------- statistics (slow)


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_many_sessions(kind: str) -> None:
    """12 random sessions: the true board (centre and width within 3 cm) is selected in at least
    8, sizes within 1 cm and centre within 2 cm (median).  (The bench measures the rates over
    100 sessions per kind; wide doors are sometimes taken with a strip of carcass.)"""
    first, dw, dh, dc = 0, [], [], []
    for seed in range(100, 112):
        s, truth = simulate_session(kind, seed=seed)
        m = build_model(s, board=False)
        b = front_board(s, m)
        if b.corners is None:
            continue
        T = np.linalg.inv(truth.teach.T_world_odom @ m.T_teach_furniture)
        C = truth.furniture.board_corners_world(0.0)
        true = C @ T[:3, :3].T + T[:3, 3]
        err = float(np.linalg.norm(b.center - true.mean(axis=0)))
        first += bool(err < 0.03 and abs(b.width - truth.board.width) < 0.03)
        dw.append(abs(b.width - truth.board.width))
        dh.append(abs(b.height - truth.board.height))
        dc.append(err)
    assert first >= 8, (
        f"first {first}/12; centre errors {np.round(dc, 3)}, widths {np.round(dw, 3)}"
    )
    assert np.median(dw) < 0.01 and np.median(dh) < 0.01 and np.median(dc) < 0.02
