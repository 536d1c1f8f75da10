"""Segments and quadrangles: real photographs (labelled by eye), synthetic images, bad input."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from imfurn.errors import InputError
from imfurn.perception import detect_quadrangles, quad_iou, quadrangles, segments

from .conftest import REPO, shared_data

LABELS = json.loads((REPO / "tests" / "data" / "photo_labels.json").read_text())
PHOTOS = sorted(k for k in LABELS if not k.startswith("_"))


def _rng_image(seed: int, h: int = 480, w: int = 640) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = np.full((h, w, 3), 170, np.uint8)
    noise = rng.normal(0, 6, (h, w, 3))
    return np.clip(img + noise, 0, 255).astype(np.uint8)


def _draw_quad(img: np.ndarray, q: np.ndarray, color: tuple[int, int, int]) -> np.ndarray:
    out = img.copy()
    # sub-pixel accurate fill: shift=4 gives 1/16 px
    cv2.fillConvexPoly(out, np.rint(q * 16).astype(np.int32), color, cv2.LINE_AA, 4)
    return out


# ----------------------------------------------------------------------------- labels


def test_labels_are_well_formed() -> None:
    assert len(PHOTOS) == 6
    for name in PHOTOS:
        for q in LABELS[name]:
            q = np.asarray(q, dtype=float)
            assert q.shape == (4, 2)
            e = np.roll(q, -1, axis=0) - q
            cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
            assert np.all(cross > 0), f"{name}: corners must be convex, clockwise on screen"
            assert q[0, 1] < q[3, 1] and q[1, 1] < q[2, 1], f"{name}: top above bottom"
            assert q[0, 0] < q[1, 0] and q[3, 0] < q[2, 0], f"{name}: left left of right"


# ----------------------------------------------------------------------------- real photos


@pytest.mark.parametrize("name", PHOTOS)
def test_real_photo_fronts_among_candidates(name: str) -> None:
    img = cv2.imread(str(shared_data("photos", name)))
    assert img is not None
    cands = quadrangles(img)
    assert 0 < len(cands) <= 200
    for k, label in enumerate(LABELS[name]):
        best = max(quad_iou(np.asarray(label, float), c) for c in cands)
        assert best >= 0.8, f"{name}: front {k} best IoU {best:.3f}"


def test_real_photo_grey_and_scaled() -> None:
    """The same photo as grey, and downscaled, still gives its fronts (any size, grey)."""
    name = "interactions-ikea01.jpg"
    img = cv2.imread(str(shared_data("photos", name)))
    grey = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    small = cv2.resize(img, None, fx=0.75, fy=0.75, interpolation=cv2.INTER_AREA)
    # the 480 px copy's fronts are 25 % smaller than the working resolution's: looser fit
    for im, s, min_iou in ((grey, 1.0, 0.75), (small, 0.75, 0.7)):
        cands = quadrangles(im)
        assert len(cands) <= 200
        for label in LABELS[name]:
            q = (np.asarray(label, float) + 0.5) * s - 0.5
            assert max(quad_iou(q, c) for c in cands) >= min_iou


# ----------------------------------------------------------------------------- synthetic


@pytest.mark.parametrize("seed", range(4))
def test_perspective_quad_found_first_rank(seed: int) -> None:
    rng = np.random.default_rng(seed)
    cx, cy = rng.uniform(250, 390), rng.uniform(190, 290)
    w, h = rng.uniform(150, 260), rng.uniform(90, 180)
    skew = rng.uniform(-25, 25)  # perspective: the right side shorter / longer
    q = np.array(
        [
            [cx - w / 2, cy - h / 2],
            [cx + w / 2, cy - h / 2 + skew],
            [cx + w / 2, cy + h / 2 - skew],
            [cx - w / 2, cy + h / 2],
        ]
    )
    img = _draw_quad(_rng_image(seed), q, (60, 110, 170))
    cands = quadrangles(img)
    assert cands, "no candidate"
    ious = [quad_iou(q, c) for c in cands]
    assert max(ious) >= 0.97
    assert int(np.argmax(ious)) < 3
    best = cands[int(np.argmax(ious))]
    assert np.abs(best - q).max() < 2.5  # pixel accuracy of the corners


def test_output_format_and_order() -> None:
    q = np.array([[200.0, 150.0], [440.0, 160.0], [430.0, 330.0], [210.0, 320.0]])
    img = _draw_quad(_rng_image(7), q, (40, 40, 40))
    res = detect_quadrangles(img)
    assert res.corners.shape[1:] == (4, 2) and res.corners.dtype == np.float64
    assert np.all(np.diff(res.scores) <= 1e-12), "best first"
    for c in res.corners:  # TL, TR, BR, BL: clockwise on screen
        assert c[0, 0] < c[1, 0] and c[0, 1] < c[3, 1]
    assert len(quadrangles(img, max_candidates=1)) == 1
    assert quadrangles(img, max_candidates=0) == []


def test_segments_frame_and_length() -> None:
    img = np.full((200, 300), 200, np.uint8)
    img[:, 150:] = 60  # one vertical step edge at x = 149.5
    segs = segments(img, min_length=20)
    assert len(segs) >= 1
    x1, y1, x2, y2 = segs[0]
    assert abs(x1 - 149.5) < 1.0 and abs(x2 - 149.5) < 1.0
    assert abs(y2 - y1) > 150


# ----------------------------------------------------------------------------- bad input


def test_blank_and_tiny_images_give_nothing() -> None:
    assert quadrangles(np.zeros((480, 640, 3), np.uint8)) == []
    assert quadrangles(np.full((480, 640), 255, np.uint8)) == []
    assert quadrangles(np.zeros((5, 5, 3), np.uint8)) == []
    assert quadrangles(np.zeros((0, 0), np.uint8)) == []


def test_no_furniture_few_candidates() -> None:
    """Smooth noise and a single circle: nothing quadrangular."""
    img = _rng_image(3)
    cv2.circle(img, (320, 240), 120, (30, 30, 30), -1, cv2.LINE_AA)
    assert len(quadrangles(img)) <= 2


def test_other_dtypes_accepted() -> None:
    q = np.array([[200.0, 150.0], [440.0, 160.0], [430.0, 330.0], [210.0, 320.0]])
    img = _draw_quad(_rng_image(8), q, (40, 40, 40))
    as_float = img.astype(np.float64) / 255.0
    as_u16 = img.astype(np.uint16) * 257
    bgra = cv2.cvtColor(img, cv2.COLOR_BGR2BGRA)
    for im in (as_float, as_u16, bgra):
        assert max(quad_iou(q, c) for c in quadrangles(im)) > 0.95


@pytest.mark.parametrize(
    "bad",
    [
        None,
        np.zeros((4, 4, 4, 4), np.uint8),
        np.zeros((10, 10, 2), np.uint8),
        np.full((20, 20), 2.0),
        np.full((20, 20), np.nan),
        np.zeros((20, 20), np.complex64),
        "not an image",
    ],
)
def test_bad_input_raises_input_error(bad: object) -> None:
    with pytest.raises(InputError):
        quadrangles(bad)  # type: ignore[arg-type]


def test_bad_parameters() -> None:
    img = _rng_image(0)
    with pytest.raises(InputError):
        quadrangles(img, max_candidates=-1)
    with pytest.raises(InputError):
        quadrangles(img, canny=(50.0, 10.0))


def test_quad_iou() -> None:
    a = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    assert quad_iou(a, a) == pytest.approx(1.0)
    assert quad_iou(a, a + [5, 0]) == pytest.approx(50 / 150)
    assert quad_iou(a, a + [20, 0]) == 0.0
    assert quad_iou(a, np.zeros((4, 2))) == 0.0
