"""Edge evidence of the segment and quadrangle search: the fast paths against plain numpy."""

from __future__ import annotations

import cv2
import numpy as np

from imfurn.perception.edges import _sobel
from imfurn.perception.segments import N_BINS, canny_image, edge_bins, work_image


def _image(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = np.full((120, 160, 3), 90, np.uint8)
    img[20:90, 30:110] = (60, 140, 200)  # a board of another hue but similar grey
    img[40:60, 120:150] = (200, 60, 60)
    noise = rng.normal(0.0, 4.0, img.shape)
    return np.clip(img + noise, 0, 255).astype(np.uint8)


def test_strongest_channel_gradient() -> None:
    img = cv2.GaussianBlur(_image(), (5, 5), 1.0)
    sx = cv2.Sobel(img, cv2.CV_16S, 1, 0, ksize=3)
    sy = cv2.Sobel(img, cv2.CV_16S, 0, 1, ksize=3)
    k = (np.abs(sx) + np.abs(sy)).argmax(axis=2)[..., None]  # first of equals
    gx, gy = _sobel(img)
    assert np.array_equal(gx, np.take_along_axis(sx, k, 2)[..., 0])
    assert np.array_equal(gy, np.take_along_axis(sy, k, 2)[..., 0])


def test_edge_bins_only_on_edges_and_as_the_gradient_says() -> None:
    wi = work_image(_image())
    b = edge_bins(wi, (20.0, 50.0))
    on = b != 255
    assert 0.01 < on.mean() < 0.2
    assert b[on].max() < N_BINS
    assert np.array_equal(canny_image(b) == 255, on)
    # the board's top edge is horizontal: bin 0 (edge direction = gradient + 90 deg)
    assert np.all(np.isin(b[19:22, 50:90][on[19:22, 50:90]], [0, 1, N_BINS - 1]))
