"""2D quadrangles -> 3D rectangles on scan patches, against a known synthetic geometry."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from imfurn.camera import CameraIntrinsics, look_at, project
from imfurn.errors import InputError
from imfurn.perception import lift_quadrangles

K = CameraIntrinsics().K


def _grid_plane(center: np.ndarray, normal: np.ndarray, size: float, step: float = 0.01):
    """A vertical (or any) planar grid mesh around ``center`` (world frame)."""
    n = normal / np.linalg.norm(normal)
    a = np.cross([0.0, 0.0, 1.0], n)
    if np.linalg.norm(a) < 1e-6:
        a = np.array([1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    s = np.arange(-size / 2, size / 2 + 1e-9, step)
    U, V = np.meshgrid(s, s)
    P = center + U[..., None] * a + V[..., None] * b
    m = len(s)
    idx = np.arange(m * m).reshape(m, m)
    f1 = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[:-1, 1:]], -1).reshape(-1, 3)
    f2 = np.stack([idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]], -1).reshape(-1, 3)
    return trimesh.Trimesh(P.reshape(-1, 3), np.concatenate([f1, f2]), process=False)


def _board(yaw: float = 0.3):
    """A 0.5 x 0.3 m board 1 m ahead, facing the camera turned by ``yaw``; its corners."""
    c = np.array([1.0, 0.0, 0.8])
    n = np.array([-np.cos(yaw), -np.sin(yaw), 0.0])
    h = np.cross(np.array([0.0, 0.0, 1.0]), n)  # left-to-right as seen from the front
    v = np.array([0.0, 0.0, 1.0])
    corners = np.array(
        [c - 0.25 * h + 0.15 * v, c + 0.25 * h + 0.15 * v, c + 0.25 * h - 0.15 * v,
         c - 0.25 * h - 0.15 * v]
    )  # fmt: skip
    return c, n, corners


def _quad(T_cam: np.ndarray, X: np.ndarray) -> np.ndarray:
    Ti = np.linalg.inv(T_cam)
    return project(X @ Ti[:3, :3].T + Ti[:3, 3], K)


@pytest.mark.parametrize("yaw", [0.0, 0.3, -0.4])
def test_rectangle_recovered(yaw: float) -> None:
    c, n, corners = _board(yaw)
    mesh = _grid_plane(c, n, 1.2)
    T_cam = look_at([0.0, 0.05, 1.0], c)
    q = _quad(T_cam, corners)
    out = lift_quadrangles(q[None], mesh, K, T_cam)
    assert len(out) == 1
    lf = out[0]
    assert lf.width == pytest.approx(0.5, abs=1e-3)
    assert lf.height == pytest.approx(0.3, abs=1e-3)
    assert np.allclose(lf.corners, corners, atol=2e-3)
    assert lf.normal @ n > 0.999
    assert lf.edge_inliers == pytest.approx(1.0)
    assert lf.plane_rms < 1e-3


def test_pixel_noise_gives_mm_errors() -> None:
    rng = np.random.default_rng(1)
    c, n, corners = _board(0.2)
    mesh = _grid_plane(c, n, 1.2)
    T_cam = look_at([0.0, 0.0, 1.0], c)
    q = _quad(T_cam, corners) + rng.normal(0, 0.5, (4, 2))
    lf = lift_quadrangles(q[None], mesh, K, T_cam)[0]
    assert abs(lf.width - 0.5) < 0.004 and abs(lf.height - 0.3) < 0.004


def test_floor_and_missing_surface_rejected() -> None:
    c, n, corners = _board(0.0)
    T_cam = look_at([0.0, 0.0, 1.0], c)
    q = _quad(T_cam, corners)
    floor = _grid_plane(c, np.array([0.0, 0.0, 1.0]), 3.0)  # horizontal: not a front board
    assert lift_quadrangles(q[None], floor, K, T_cam) == []
    far = _grid_plane(c + [0, 3.0, 0], n, 0.5)  # the scan sees nothing where the quad is
    assert lift_quadrangles(q[None], far, K, T_cam) == []
    empty = trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), int), process=False)
    assert lift_quadrangles(q[None], empty, K, T_cam) == []
    assert lift_quadrangles(np.zeros((0, 4, 2)), floor, K, T_cam) == []


def test_strip_at_another_depth_lowers_rim() -> None:
    """A quadrangle taking in a strip of a surface 3 cm behind (carcass beside a door)."""
    c, n, corners = _board(0.0)
    board = _grid_plane(c, n, 0.5, 0.005)
    behind = _grid_plane(c - 0.03 * n, n, 1.4)
    mesh = trimesh.util.concatenate([board, behind])
    T_cam = look_at([0.0, 0.0, 1.0], c)
    h = corners[1] - corners[0]
    h /= np.linalg.norm(h)
    exact = _quad(T_cam, corners)
    wide = corners.copy()
    wide[[1, 2]] += 0.04 * h  # 4 cm beyond the board's right edge (board ends at 0.25 m)
    lifted = lift_quadrangles(np.stack([exact, _quad(T_cam, wide)]), mesh, K, T_cam)
    assert [lf.index for lf in lifted] == [0, 1]
    assert lifted[0].edge_inliers > lifted[1].edge_inliers + 0.15


def test_bad_quads() -> None:
    c, n, _ = _board()
    mesh = _grid_plane(c, n, 1.0)
    with pytest.raises(InputError):
        lift_quadrangles(np.zeros((2, 3, 2)), mesh, K, np.eye(4))
    with pytest.raises(InputError):
        lift_quadrangles(np.full((1, 4, 2), np.nan), mesh, K, np.eye(4))


def test_rays_cast_on_the_faces_under_the_pixels_hit_as_on_the_whole_mesh() -> None:
    """The ray casting only builds its structure for the faces whose image may hold a ray's
    pixel; the first hits are those on the whole mesh."""
    from imfurn.perception.lifting import _cast, pixel_rays

    c, n, _ = _board(0.3)
    mesh = trimesh.util.concatenate(
        [_grid_plane(c, n, 0.5, 0.013), _grid_plane(c - 0.2 * n, n, 1.5, 0.021)]
    )
    T_cam = look_at([0.0, 0.05, 1.0], c)
    rng = np.random.default_rng(3)
    px = rng.uniform([150, 100], [500, 380], (400, 2))
    hits, eye = _cast(mesh, px, K, T_cam)
    dirs, _ = pixel_rays(px, K, T_cam)
    loc, idx, _ = mesh.ray.intersects_location(
        np.broadcast_to(eye, dirs.shape), dirs, multiple_hits=False
    )
    ref = np.full_like(hits, np.nan)
    ref[idx] = loc
    assert np.isfinite(ref[:, 0]).sum() > 300
    assert np.array_equal(np.isfinite(hits[:, 0]), np.isfinite(ref[:, 0]))
    assert np.allclose(hits[np.isfinite(hits[:, 0])], ref[np.isfinite(ref[:, 0])], atol=1e-9)


def test_batched_plane_fits_match_one_by_one() -> None:
    from imfurn.perception.lifting import _planes, _quantile_rows

    rng = np.random.default_rng(4)
    P = rng.normal(size=(30, 25, 3)) * [0.3, 0.2, 0.004]
    W = rng.uniform(size=(30, 25)) < 0.8
    c, nrm, rms = _planes(np.where(W[..., None], P, np.nan), W)
    for i in range(30):
        Q = P[i][W[i]]
        _, s, vt = np.linalg.svd(Q - Q.mean(axis=0), full_matrices=False)
        assert np.allclose(c[i], Q.mean(axis=0))
        assert abs(nrm[i] @ vt[-1]) == pytest.approx(1.0)
        assert rms[i] == pytest.approx(s[-1] / np.sqrt(len(Q)))
    r = rng.uniform(size=(30, 25))
    q = _quantile_rows(r, W, 0.6)
    assert np.allclose(q, [np.quantile(r[i][W[i]], 0.6) for i in range(30)])


def test_quadrangles_far_outside_the_image() -> None:
    """Pixel coordinates far outside any image neither blow up the face culling nor land."""
    c, n, corners = _board(0.0)
    mesh = _grid_plane(c, n, 1.2)
    T_cam = look_at([0.0, 0.0, 1.0], c)
    q = _quad(T_cam, corners)
    far = q + np.array([5e7, -3e7])
    assert lift_quadrangles(far[None], mesh, K, T_cam) == []
    assert [lf.index for lf in lift_quadrangles(np.stack([q, far]), mesh, K, T_cam)] == [0]
