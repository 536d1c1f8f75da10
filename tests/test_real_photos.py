"""Front boards in real photographs (issue 17): recall on DoorDetect, the RBO fronts, banks of
drawers, coordinates of resized images.  Real data is read from ``../shared/data/photos`` and
the tests that need it skip when it is absent."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from imfurn.errors import InputError
from imfurn.perception import detect_quadrangles, quad_iou, quadrangles

from .conftest import REPO, shared_data

LABELS = json.loads((REPO / "tests" / "data" / "photo_labels.json").read_text())
RBO = sorted(k for k in LABELS if not k.startswith("_"))
FRONT_CLASS = 2  # DoorDetect's cabinet door (drawer front or small door)
RECALL_FLOOR = 0.41  # reached: 0.432 at box IoU >= 0.6 (bench/bench_real_photos.py)


def _box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(N, M)`` IoU of boxes ``x0, y0, x1, y1``."""
    ix = np.clip(
        np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0]), 0, None
    )
    iy = np.clip(
        np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1]), 0, None
    )
    inter = ix * iy
    area = lambda x: (x[:, 2] - x[:, 0]) * (x[:, 3] - x[:, 1])  # noqa: E731
    return inter / (area(a)[:, None] + area(b)[None, :] - inter)


def _boxes(quads: np.ndarray) -> np.ndarray:
    q = np.asarray(quads, float).reshape(-1, 4, 2)
    return np.concatenate([q.min(axis=1), q.max(axis=1)], axis=1)


def test_box_iou_helper() -> None:
    a = np.array([[0.0, 0.0, 10.0, 10.0]])
    b = np.array([[0.0, 0.0, 10.0, 10.0], [5.0, 0.0, 15.0, 10.0], [20.0, 20.0, 30.0, 30.0]])
    assert np.allclose(_box_iou(a, b), [[1.0, 1.0 / 3.0, 0.0]])


@pytest.mark.slow
def test_doordetect_recall_floor() -> None:
    root = shared_data("photos", "doordetect")
    best = []
    for img_path in sorted((root / "images").glob("*.jpg")):
        img = cv2.imread(str(img_path))
        h, w = img.shape[:2]
        rows = np.loadtxt(root / "labels" / f"{img_path.stem}.txt", ndmin=2)
        rows = rows[rows[:, 0] == FRONT_CLASS]
        bw, bh = rows[:, 3] * w, rows[:, 4] * h
        rows = rows[np.minimum(bw, bh) >= 0.05 * min(h, w)]
        if len(rows) == 0:
            continue
        cx, cy, bw, bh = rows[:, 1] * w, rows[:, 2] * h, rows[:, 3] * w, rows[:, 4] * h
        labels = np.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], axis=1)
        cands = quadrangles(img)
        assert len(cands) <= 200
        iou = _box_iou(labels, _boxes(np.array(cands))) if cands else np.zeros((len(labels), 1))
        best.extend(iou.max(axis=1))
    assert len(best) == 643
    assert np.mean(np.asarray(best) >= 0.6) >= RECALL_FLOOR


@pytest.mark.parametrize("name", RBO)
def test_rbo_fronts_all_found(name: str) -> None:
    img = cv2.imread(str(shared_data("photos", name)))
    cands = np.array(quadrangles(img))
    for k, label in enumerate(LABELS[name]):
        iou = _box_iou(_boxes(np.array(label, float)), _boxes(cands))[0]
        assert iou.max() >= 0.6, f"{name}: front {k} best box IoU {iou.max():.3f}"


def test_rbo_bank_yields_each_drawer_and_the_bank() -> None:
    """The two stacked drawers of objects-ikea.jpg, separated by a thin seam: each drawer and
    the bank of both are candidates."""
    img = cv2.imread(str(shared_data("photos", "objects-ikea.jpg")))
    cands = quadrangles(img)
    upper, lower = (np.asarray(q, float) for q in LABELS["objects-ikea.jpg"][1:3])
    bank = np.array([upper[0], upper[1], lower[2], lower[3]])
    for q in (upper, lower, bank):
        assert max(quad_iou(q, c) for c in cands) >= 0.8


def _bank_image() -> tuple[np.ndarray, list[np.ndarray]]:
    """A cabinet of three drawers split by 2 px seams on a wall, with grain-like noise."""
    rng = np.random.default_rng(3)
    img = np.full((480, 640, 3), (60, 90, 120), np.uint8)
    cv2.rectangle(img, (150, 80), (490, 420), (170, 200, 215), -1)
    for y in (193, 306):
        cv2.line(img, (150, y), (490, y), (40, 50, 60), 2)
    grain = rng.normal(0, 4, (480, 1, 3)).repeat(640, axis=1)  # horizontal streaks
    img = np.clip(img + grain, 0, 255).astype(np.uint8)
    ys = (80, 193, 306, 420)
    fronts = [
        np.array([[150, a], [490, a], [490, b], [150, b]], float)
        for a, b in zip(ys[:-1], ys[1:], strict=True)
    ]
    return img, [*fronts, np.array([[150, 80], [490, 80], [490, 420], [150, 420]], float)]


def test_synthetic_bank_yields_each_drawer_and_the_bank() -> None:
    img, fronts = _bank_image()
    cands = quadrangles(img)
    for k, q in enumerate(fronts):
        assert max(quad_iou(q, c) for c in cands) >= 0.85, f"front {k}"


@pytest.mark.parametrize("size", [(1280, 960), (2000, 1500)])
def test_resized_image_returns_input_coordinates(size: tuple[int, int]) -> None:
    """An image larger than the working resolution gives its fronts in its own pixels."""
    img, fronts = _bank_image()
    sx, sy = size[0] / img.shape[1], size[1] / img.shape[0]
    big = cv2.resize(img, size, interpolation=cv2.INTER_LINEAR)
    cands = quadrangles(big)
    for q in fronts:
        qb = (q + 0.5) * [sx, sy] - 0.5
        assert max(quad_iou(qb, c) for c in cands) >= 0.85


def test_front_cut_by_the_border_has_the_border_as_side() -> None:
    """The lowest drawer of a bank runs out of the picture: with ``border`` (the default) it is a
    candidate whose bottom side is the image's last row; without, it is not."""
    img, fronts = _bank_image()
    cut = img[:360]  # the third drawer (y 306..420) loses its bottom edge
    drawer = fronts[2].copy()
    drawer[2:, 1] = cut.shape[0] - 1
    on = max(quad_iou(drawer, c) for c in quadrangles(cut))
    off = max(quad_iou(drawer, c) for c in quadrangles(cut, border=False))
    assert on >= 0.9 > off
    # the fronts that the border does not cut are found either way
    for q in fronts[:2]:
        assert max(quad_iou(q, c) for c in quadrangles(cut)) >= 0.85


@pytest.mark.parametrize("kw", [{"lsd_scale": 0.0}, {"lsd_scale": 1.5}, {"nms_tol": -0.1}])
def test_bad_search_options(kw: dict) -> None:
    img, _ = _bank_image()
    with pytest.raises(InputError) as err:
        detect_quadrangles(img, **kw)
    assert err.value.field == next(iter(kw))
