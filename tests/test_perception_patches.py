"""Scan -> triangle patches: grid triangulation, depth discontinuities, frames, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from imfurn.errors import InputError
from imfurn.perception import scan_mesh


def _fan(depth: np.ndarray, az: np.ndarray, el: np.ndarray) -> np.ndarray:
    """Organised scan (lines, beams, 3) of a surface at x = depth[line, beam] in front of the
    laser (x forward), beams along azimuth, lines along elevation."""
    A, E = np.meshgrid(az, el)
    d = np.stack([np.ones_like(A), np.tan(A), np.tan(E) / np.cos(A)], axis=-1)
    return d * depth[..., None]


AZ = np.radians(np.linspace(-20, 20, 81))
EL = np.radians(np.linspace(-15, 15, 31))


def test_plane_is_fully_triangulated() -> None:
    P = _fan(np.full((31, 81), 1.0), AZ, EL)
    m = scan_mesh(P)
    assert len(m.faces) == 2 * 30 * 80
    assert np.allclose(m.vertices[:, 0], 1.0)


def test_depth_step_is_not_bridged() -> None:
    depth = np.full((31, 81), 1.0)
    depth[:, 40:] = 1.3  # a board 30 cm in front of the wall behind it
    m = scan_mesh(_fan(depth, AZ, EL))
    x = m.vertices[m.faces][..., 0]  # (F, 3)
    assert np.all(np.ptp(x, axis=1) < 0.05), "a triangle spans the step"
    assert len(m.faces) == 2 * 30 * 79  # only the column of cells across the step is gone


def test_oblique_floor_is_kept() -> None:
    """A surface seen at a grazing angle has long but legitimate triangles."""
    el = np.radians(np.linspace(-40, -20, 21))
    A, E = np.meshgrid(AZ, el)
    rng = 0.5 / np.sin(-E)  # floor 0.5 m below the laser
    P = (
        np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], axis=-1)
        * rng[..., None]
    )
    m = scan_mesh(P)
    assert len(m.faces) >= 0.95 * 2 * 20 * 80


def test_missing_returns_and_frame() -> None:
    P = _fan(np.full((31, 81), 2.0), AZ, EL)
    P[10:12, 30:35] = np.nan
    T = np.eye(4)
    T[:3, 3] = [1.0, 2.0, 0.5]
    m = scan_mesh(P, T)
    assert np.all(np.isfinite(m.vertices))
    assert np.allclose(m.vertices[:, 0], 3.0)
    assert len(m.faces) < 2 * 30 * 80


def test_unorganised_points() -> None:
    P = _fan(np.full((31, 81), 1.0), AZ, EL).reshape(-1, 3)
    rng = np.random.default_rng(0)
    m = scan_mesh(P[rng.permutation(len(P))])
    assert len(m.faces) > 4000
    assert np.allclose(m.vertices[:, 0], 1.0)


def test_view_culls_what_the_camera_cannot_see() -> None:
    from imfurn.camera import CameraIntrinsics, look_at

    P = _fan(np.full((31, 81), 1.0), AZ, EL)
    k = CameraIntrinsics(width=64, height=48, fx=50, fy=50, cx=31.5, cy=23.5)
    T_cam = look_at([0, 0, 0], [1.0, 0.3, 0.0])  # looks to the side: sees part of the plane
    full = scan_mesh(P)
    part = scan_mesh(P, np.eye(4), view=(k.K, T_cam, k.width, k.height))
    assert 0 < len(part.faces) < len(full.faces)
    away = look_at([0, 0, 0], [-1.0, 0.0, 0.0])
    assert len(scan_mesh(P, np.eye(4), view=(k.K, away, k.width, k.height)).faces) == 0


@pytest.mark.parametrize(
    "pts", [np.zeros((0, 3)), np.full((5, 7, 3), np.nan), np.zeros((10, 3)), np.zeros((1, 9, 3))]
)
def test_empty_scans_give_an_empty_mesh(pts: np.ndarray) -> None:
    m = scan_mesh(pts)
    assert len(m.faces) == 0


@pytest.mark.parametrize("pts", [np.zeros((5, 2)), np.zeros((2, 3, 4)), np.zeros(3)])
def test_bad_shapes(pts: np.ndarray) -> None:
    with pytest.raises(InputError):
        scan_mesh(pts)


def test_bad_transform() -> None:
    with pytest.raises(InputError):
        scan_mesh(np.ones((4, 4, 3)), np.eye(3))


def test_grid_discontinuities_as_for_any_triangles() -> None:
    """The organised scan's discontinuity test, done on the grid, keeps the same triangles as
    the test on a list of triangles."""
    from imfurn.perception.patches import _grid_faces, _grid_keep, _keep_triangles

    rng = np.random.default_rng(2)
    depth = np.full((31, 81), 1.0) + rng.normal(0.0, 0.002, (31, 81))
    depth[:, 40:] += 0.3
    depth[12:15, 5:9] = 2.5
    P = _fan(depth, AZ, EL)
    valid = rng.uniform(size=(31, 81)) > 0.05
    V = np.where(valid[..., None], P, 0.0)
    F = _grid_faces(valid)
    keep = _grid_keep(V, valid, 4.0)
    assert np.array_equal(keep, _keep_triangles(V.reshape(-1, 3), F, 4.0))
    assert 0 < keep.sum() < len(F)
