"""The appearance match's parts: the handle masked where the new view shows it, the board's
rim and the shading left out of the correlation, the first accepted alignment kept."""

from __future__ import annotations

import numpy as np

from imfurn.camera import CameraIntrinsics, look_at
from imfurn.geometry import transform_points
from imfurn.perception.appearance import appearance_patch
from imfurn.perception.relocate_image import _flattened, _off_rim
from imfurn.perception.relocate_inputs import handle_mask, prior
from imfurn.robot import MobileManipulator
from imfurn.sim.execute import random_scene

K = CameraIntrinsics()


def test_flattened_removes_the_shading_and_leaves_out_a_shadow() -> None:
    rng = np.random.default_rng(0)
    h, w = 60, 100
    yy, xx = np.mgrid[0:h, 0:w]
    grain = 4.0 * np.sin(yy / 2.0) + rng.normal(0.0, 1.0, (h, w))
    img = (100.0 + 0.6 * xx + grain).astype(np.float32)  # shaded across, 60 levels
    img[30:45, 10:30] -= 40.0  # a cast shadow
    valid = np.full((h, w), 255, np.uint8)
    flat, typical = _flattened(img, valid)
    assert not typical[30:45, 10:30].any()
    assert (typical > 0).mean() > 0.9
    kept = typical > 0
    # what is kept is the grain, not the shading: it correlates with the grain
    c = np.corrcoef(flat[kept], grain[kept])[0, 1]
    assert c > 0.95
    assert abs(float(np.polyfit(xx[kept], flat[kept], 1)[0])) < 0.05


def test_flattened_keeps_a_textured_board() -> None:
    rng = np.random.default_rng(1)
    img = rng.uniform(50.0, 200.0, (40, 40)).astype(np.float32)
    _, typical = _flattened(img, np.full((40, 40), 255, np.uint8))
    assert (typical > 0).mean() > 0.95


def test_off_rim_leaves_out_the_board_rim() -> None:
    w, h = 100, 50
    # the patch seen 3x smaller along x (oblique): 4 image px of rim are 12 patch px there
    H = np.array([[1.0 / 3.0, 0.0, 200.0], [0.0, 1.0, 100.0], [0.0, 0.0, 1.0]])
    m = _off_rim(H, (480, 640), (w, h))
    assert m.shape == (h, w)
    assert not m[:, :10].any() and not m[:, -10:].any()
    assert not m[:3].any() and not m[-3:].any()
    assert m[10:40, 20:80].all()


def test_the_handle_is_masked_where_an_oblique_view_shows_it(robot: MobileManipulator) -> None:
    """Seen from the side, the handle standing off the board covers board pixels beside its
    footprint: the prior's view masks them, the footprint alone does not."""
    sc = random_scene("drawer", np.random.default_rng(3), robot)
    C = np.asarray(sc.model.board.corners)
    W, Hh = np.linalg.norm(C[1] - C[0]), np.linalg.norm(C[3] - C[0])
    patch = np.zeros((max(8, round(160 * Hh / W)), 160), np.uint8)
    corners_px = np.array([[0, 0], [159, 0], [159, patch.shape[0] - 1], [0, patch.shape[0] - 1]])
    png = appearance_patch(np.full((200, 200, 3), 128, np.uint8), corners_px, W, Hh)
    model = sc.model.model_copy(
        update={"board": sc.model.board.model_copy(update={"appearance_png": png})}
    )
    g = np.asarray(model.grasp.T_furniture_hand)[:3, 3]
    T_wf = sc.T_world_furniture
    for side in (-0.25, 0.25):
        eye, tgt = transform_points(T_wf, np.array([g + [0.3, side, 0.1], g]))
        T_wc = look_at(eye, tgt)
        p = prior(model, np.zeros((K.height, K.width, 3), np.uint8), K, T_wc, T_wf, None)
        alone, seen = handle_mask(model, patch), handle_mask(model, patch, p)
        assert np.all(seen <= alone)  # everything the footprint masks stays masked
        assert (seen == 0).sum() > 1.12 * (alone == 0).sum()
    # a frontal view adds little to the footprint
    eye, tgt = transform_points(T_wf, np.array([g + [0.6, 0.0, 0.0], g]))
    p = prior(model, np.zeros((K.height, K.width, 3), np.uint8), K, look_at(eye, tgt), T_wf, None)
    assert (handle_mask(model, patch, p) == 0).sum() < 1.08 * (handle_mask(model, patch) == 0).sum()
