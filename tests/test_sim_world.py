"""Tests of the simulated world: generic furniture, room, tilting laser and camera."""

from __future__ import annotations

import time

import numpy as np
import pytest

from imfurn.errors import InputError
from imfurn.sim import (
    HAS_EMBREE,
    Camera,
    Furniture,
    FurnitureSpec,
    Lighting,
    TiltingLaser,
    look_at,
    project,
    room_meshes,
)

W, H = 0.40, 0.20  # board size used by the specs below
DIST = 1.0  # furniture F origin: 1 m in front of the sensors, board facing them


def drawer(q: float) -> np.ndarray:
    """Translation along +x of F (pull out)."""
    D = np.eye(4)
    D[0, 3] = q
    return D


def sliding(q: float) -> np.ndarray:
    """Translation along -y of F (slides to the person's left)."""
    D = np.eye(4)
    D[1, 3] = -q
    return D


def hinged(q: float, width: float = W) -> np.ndarray:
    """Rotation about a vertical axis through the board's left outer edge; opens outward."""
    c, s = np.cos(-q), np.sin(-q)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    p = np.array([0.0, -width / 2, 0.0])
    D = np.eye(4)
    D[:3, :3] = R
    D[:3, 3] = p - R @ p
    return D


def make(kind: str = "drawer", **kw) -> Furniture:
    base = dict(
        pose=(DIST, 0.0, np.pi),
        board_width=W,
        board_height=H,
        handle_position=(0.0, 0.06),
        joint_range=(0.0, 0.3),
    )
    motion = {"drawer": drawer, "sliding": sliding, "hinged": hinged}[kind]
    if kind != "drawer":
        base.update(moving_body="board", joint_range=(0.0, 1.5))
    if kind == "sliding":  # slides over the carcass front, not through its frame
        base.update(board_protrusion=0.018)
    base.update(kw)
    return Furniture(FurnitureSpec(**base), motion)


def to_h(p: np.ndarray) -> np.ndarray:
    return np.c_[p, np.ones(len(p))]


# ---- furniture geometry ------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["drawer", "sliding", "hinged"])
def test_board_corners_follow_motion(kind: str) -> None:
    f = make(kind)
    motion = {"drawer": drawer, "sliding": sliding, "hinged": hinged}[kind]
    c0 = f.board_corners_world(0.0)
    T_world_furniture = f.T_world_furniture
    for q in (0.0, 0.1, 0.25):
        T = T_world_furniture @ motion(q) @ np.linalg.inv(T_world_furniture)
        expect = (T @ to_h(c0).T).T[:, :3]
        np.testing.assert_allclose(f.board_corners_world(q), expect, atol=1e-12)
    # corner order: TL, TR, BR, BL seen from the front; F faces world -x here (yaw = pi),
    # so the person's right (+y_F) is world -y.
    assert c0[0, 2] > c0[3, 2] and c0[1, 2] > c0[2, 2]  # top above bottom
    assert c0[1, 1] < c0[0, 1]  # right of TL is world -y
    np.testing.assert_allclose(c0[:, 0], DIST)  # outer face at world x = 1 m


def test_drawer_sliding_hinged_displacements() -> None:
    q = 0.2
    d = make("drawer")
    np.testing.assert_allclose(
        d.board_corners_world(q) - d.board_corners_world(0.0), [[-q, 0, 0]] * 4, atol=1e-12
    )  # pulled out towards the sensors (world -x)
    s = make("sliding")
    np.testing.assert_allclose(
        s.board_corners_world(q) - s.board_corners_world(0.0), [[0, q, 0]] * 4, atol=1e-12
    )  # F's -y is world +y
    h = make("hinged")
    c0, c1 = h.board_corners_world(0.0), h.board_corners_world(1.0)
    np.testing.assert_allclose(c1[[0, 3]], c0[[0, 3]], atol=1e-12)  # hinge (left) edge fixed
    np.testing.assert_allclose(np.linalg.norm(c1[1] - c1[0]), W)  # rigid
    assert c1[1, 0] < c0[1, 0] - 0.3  # free edge swung towards the sensors


@pytest.mark.parametrize("kind", ["drawer", "sliding", "hinged"])
@pytest.mark.parametrize(
    "handle", [("bar", "horizontal"), ("bar", "vertical"), ("knob", "vertical")]
)
def test_handle_stays_on_board(kind: str, handle: tuple[str, str]) -> None:
    f = make(kind, handle_type=handle[0], handle_orientation=handle[1], handle_position=(0.1, 0.03))
    hp_b = f.handle_point_board
    assert hp_b[0] == pytest.approx(f.spec.handle_standoff)
    for q in (0.0, 0.15, 0.3):
        T_world_board = f.board_pose_world(q)
        T_board_world = np.linalg.inv(T_world_board)
        np.testing.assert_allclose(
            T_board_world[:3, :3] @ f.handle_point_world(q) + T_board_world[:3, 3], hp_b, atol=1e-12
        )
        v = (T_board_world @ to_h(np.asarray(f.meshes(q)["handle"].vertices)).T).T[:, :3]
        assert v[:, 0].min() >= -1e-9  # in front of the board's outer face
        assert np.all(np.abs(v[:, 1]) <= W / 2 + 1e-9) and np.all(np.abs(v[:, 2]) <= H / 2 + 1e-9)
        # grasp pose: origin at the handle point, z into the board, proper rotation
        G = f.grasp_pose_world(q)
        np.testing.assert_allclose(G[:3, 3], f.handle_point_world(q), atol=1e-12)
        np.testing.assert_allclose(G[:3, 2], -T_world_board[:3, 0], atol=1e-12)
        np.testing.assert_allclose(G[:3, :3].T @ G[:3, :3], np.eye(3), atol=1e-12)
        assert np.linalg.det(G[:3, :3]) == pytest.approx(1.0)
        along = G[:3, 0] @ T_world_board[:3, 1 if handle == ("bar", "horizontal") else 2]
        assert along == pytest.approx(1.0)


@pytest.mark.parametrize("kind", ["drawer", "hinged"])
def test_meshes_watertight_and_volumes(kind: str) -> None:
    f = make(kind)
    meshes = f.meshes(0.1)
    expected = {"carcass", "board", "handle"} | ({"drawer_box"} if kind == "drawer" else {"shelf"})
    assert set(meshes) == expected
    for name, m in meshes.items():
        assert m.is_watertight, name
        assert m.volume > 0, name
    s = f.spec
    lo, hi = s.carcass_bounds
    y0, y1, z0, z1 = s.opening
    cavity = (-s.board_protrusion - s.cavity_back_x) * (y1 - y0) * (z1 - z0)
    assert meshes["carcass"].volume == pytest.approx(np.prod(hi - lo) - cavity, rel=1e-9)
    assert meshes["carcass"].bounds[0, 2] == pytest.approx(0.0, abs=1e-12)  # on the floor
    for m in room_meshes(f).values():
        assert m.is_watertight
    # moving parts never intersect the carcass walls when closed: board inside the opening
    b = (np.linalg.inv(f.T_world_furniture) @ to_h(meshes["board"].vertices).T).T
    assert b[:, 1].min() > y0 and b[:, 1].max() < y1


def test_footprints() -> None:
    f = make("drawer")
    carcass0, moving0 = f.footprint_world(0.0)
    carcass1, moving1 = f.footprint_world(0.3)
    np.testing.assert_allclose(carcass0, carcass1)
    assert carcass0.shape == (4, 2)
    # the drawer (board + handle + box) pulled 0.3 m towards world -x
    assert moving1[:, 0].min() == pytest.approx(moving0[:, 0].min() - 0.3)
    parts = f.footprint_parts_world(0.3)
    assert set(parts) == set(f.meshes(0.3))
    # counter-clockwise (positive shoelace area)
    x, y = moving1[:, 0], moving1[:, 1]
    assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0


# ---- validation ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        (dict(handle_position=(0.19, 0.0)), "handle_position"),  # bar sticks out on the right
        (dict(board_width=-0.1), "board_width"),
        (dict(board_width=0.6), "board_width"),  # wider than the carcass
        (dict(board_height_above_floor=0.05), "board_height_above_floor"),
        (dict(joint_range=(0.1, 0.3)), "joint_range"),
        (dict(drawer_depth=2.0), "drawer_depth"),
        (dict(board_color=(0, 0, 300)), "board_color.2"),
        (dict(colour="red"), "colour"),
    ],
)
def test_invalid_spec_names_field(kw: dict, field: str) -> None:
    with pytest.raises(InputError) as ei:
        FurnitureSpec(**kw)
    assert ei.value.field == field
    assert field in str(ei.value)
    with pytest.raises(InputError) as ei:
        FurnitureSpec.model_validate(kw)
    assert ei.value.field == field


def test_invalid_motion_and_q() -> None:
    spec = FurnitureSpec()
    with pytest.raises(InputError) as ei:
        Furniture(spec, lambda q: drawer(q + 0.1))  # D(0) != I
    assert ei.value.field == "motion"
    with pytest.raises(InputError) as ei:
        Furniture(spec, lambda q: 2.0 * np.eye(4) - np.eye(4) * (q == 0)).board_pose_world(0.1)
    assert ei.value.field == "motion"
    with pytest.raises(InputError) as ei:
        Furniture(spec, drawer).meshes(0.5)  # outside joint_range (0, 0.3)
    assert ei.value.field == "q"


# ---- laser -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def drawer_scene():
    f = make("drawer")
    return f, f.scene(0.0)


def laser_pose(f: Furniture) -> np.ndarray:
    T = np.eye(4)
    T[2, 3] = f.spec.board_height_above_floor  # level with the board's centre, facing +x
    return T


def board_mask(f: Furniture, pts_world: np.ndarray, q: float, margin: float = 0.02) -> np.ndarray:
    T_board_world = np.linalg.inv(f.board_pose_world(q))
    p = pts_world @ T_board_world[:3, :3].T + T_board_world[:3, 3]
    hy, hz = f.spec.handle_position
    off_handle = (np.abs(p[:, 1] - hy) > 0.08) | (np.abs(p[:, 2] - hz) > 0.03)
    return (
        (np.abs(p[:, 1]) < W / 2 - margin)
        & (np.abs(p[:, 2]) < H / 2 - margin)
        & (np.abs(p[:, 0]) < 0.05)
        & off_handle
    )


def test_laser_shape_and_ordering(drawer_scene) -> None:
    f, scene = drawer_scene
    laser = TiltingLaser()
    s = laser.scan(scene, laser_pose(f), np.random.default_rng(0))
    assert s.ranges.shape == (61, 667) == (len(s.tilt_angles), len(s.beam_angles))
    assert len(s.beam_angles) * len(s.tilt_angles) > 40_000
    np.testing.assert_allclose(np.diff(s.beam_angles), np.deg2rad(0.36))
    assert s.beam_angles[333] == 0.0 and s.tilt_angles[30] == pytest.approx(0.0)
    valid = s.valid
    assert s.points.shape == (valid.sum(), 3)
    np.testing.assert_array_equal(s.point_index, np.argwhere(valid))  # row-major (line, beam)
    np.testing.assert_allclose(s.points, s.points_grid[valid])
    np.testing.assert_allclose(np.linalg.norm(s.points, axis=1), s.ranges[valid])
    np.testing.assert_allclose(s.directions[30, 333], [1.0, 0.0, 0.0], atol=1e-12)
    # positive tilt pitches the beams down (laser frame z < 0 ahead)
    down = s.points_grid[-1, 333]
    assert down[2] < 0 and down[0] > 0
    finite = s.ranges[valid]
    assert finite.min() >= laser.min_range and finite.max() <= laser.max_range


def test_laser_hits_board_at_expected_range(drawer_scene) -> None:
    f, scene = drawer_scene
    s = TiltingLaser().scan(scene, laser_pose(f), np.random.default_rng(1))
    on_board = board_mask(f, s.points_world(), 0.0)
    x = s.points[on_board, 0]
    assert on_board.sum() > 300
    assert np.median(x) == pytest.approx(DIST, abs=0.003)
    # radial noise ~1 cm
    r_true = DIST / (s.points[on_board] / np.linalg.norm(s.points[on_board], axis=1)[:, None])[:, 0]
    assert np.std(np.linalg.norm(s.points[on_board], axis=1) - r_true) == pytest.approx(
        0.01, rel=0.2
    )
    # open the drawer by 0.2 m: the board comes 0.2 m closer
    q = 0.2
    s2 = TiltingLaser().scan(f.scene(q), laser_pose(f), np.random.default_rng(1))
    x2 = s2.points[board_mask(f, s2.points_world(), q), 0]
    assert np.median(x2) == pytest.approx(DIST - q, abs=0.003)


def test_laser_ideal_and_dropouts(drawer_scene) -> None:
    f, scene = drawer_scene
    T = laser_pose(f)
    ideal = TiltingLaser().scan(scene, T, None)
    on = board_mask(f, ideal.points_world(), 0.0)
    np.testing.assert_allclose(ideal.points[on, 0], DIST, atol=1e-9)  # exact without noise
    lines, beams = ideal.point_index[on].T
    # random dropouts: ~30 % of the board's beams become NaN
    lossy = TiltingLaser(dropout_prob=0.3).scan(scene, T, np.random.default_rng(2))
    frac = np.isnan(lossy.ranges[lines, beams]).mean()
    assert 0.25 < frac < 0.35
    # grazing incidence: the floor seen almost edge-on drops out, seen steeply it does not
    floor = {"floor": room_meshes(f)["floor"]}
    Tg = np.eye(4)
    Tg[2, 3] = 0.05
    laser = TiltingLaser(dropout_prob=0.0, tilt_min_deg=1.0, tilt_max_deg=3.0, n_lines=3)
    graze = laser.scan(floor, Tg, np.random.default_rng(3))
    graze_ideal = laser.scan(floor, Tg, None)
    assert graze_ideal.valid[:, 300:367].all()  # the rays do reach the floor ...
    assert np.isnan(graze.ranges[:, 300:367]).mean() > 0.9  # ... but return nothing
    Ts = np.eye(4)
    Ts[2, 3] = 1.0
    steep = TiltingLaser(dropout_prob=0.0, tilt_min_deg=60.0, tilt_max_deg=70.0, n_lines=3)
    assert steep.scan(floor, Ts, np.random.default_rng(3)).valid[:, 300:367].all()


def test_laser_reproducible_and_fast(drawer_scene) -> None:
    f, scene = drawer_scene
    laser = TiltingLaser()
    a = laser.scan(scene, laser_pose(f), np.random.default_rng(7))
    t0 = time.perf_counter()
    b = laser.scan(scene, laser_pose(f), np.random.default_rng(7))
    elapsed = time.perf_counter() - t0
    c = laser.scan(scene, laser_pose(f), np.random.default_rng(8))
    np.testing.assert_array_equal(a.ranges, b.ranges)  # NaN == NaN for array_equal here
    np.testing.assert_array_equal(a.points, b.points)
    assert not np.array_equal(a.ranges, c.ranges, equal_nan=True)
    if HAS_EMBREE:
        assert elapsed < 1.0


# ---- camera ----------------------------------------------------------------------------------


def camera_pose(f: Furniture) -> np.ndarray:
    c = f.board_center_world(0.0)
    return look_at(c + [-0.9, 0.15, 0.35], c)


def test_camera_projection_matches_rendering(drawer_scene) -> None:
    f, scene = drawer_scene
    cam = Camera()
    T_wc = camera_pose(f)
    r = cam.render_full(scene, T_wc, np.random.default_rng(0))
    assert r.image.shape == (480, 640, 3) and r.image.dtype == np.uint8
    T_cw = np.linalg.inv(T_wc)

    def pix(p_world: np.ndarray) -> np.ndarray:
        return project(p_world @ T_cw[:3, :3].T + T_cw[:3, 3], cam.K)

    board = r.mask("board")
    centre = pix(f.board_center_world(0.0)[None])[0]
    u, v = np.round(centre).astype(int)
    assert board[v, u]
    corners = pix(f.board_corners_world(0.0))
    for c in corners:
        inward = (centre - c) / np.linalg.norm(centre - c)
        ui, vi = np.round(c + 4 * inward).astype(int)
        uo, vo = np.round(c - 4 * inward).astype(int)
        assert board[vi, ui] and not board[vo, uo]
    # the board's colour differs from the wall's
    wall_pt = f.board_center_world(0.0) + [0.5, 0.45, 0.0]  # behind, beside the carcass
    uw, vw = np.round(pix(wall_pt[None])[0]).astype(int)
    assert 2 <= uw < 638 and 2 <= vw < 478
    assert r.mask("wall")[vw, uw]
    patch = r.image[v - 2 : v + 3, u - 2 : u + 3].reshape(-1, 3).mean(0)
    wall = r.image[vw - 2 : vw + 3, uw - 2 : uw + 3].reshape(-1, 3).mean(0)
    assert np.abs(patch - wall).max() > 30
    # depth ground truth agrees with the geometry
    z_centre = (T_cw[:3, :3] @ f.board_center_world(0.0) + T_cw[:3, 3])[2]
    assert r.depth[v, u] == pytest.approx(z_centre, abs=0.005)


def test_camera_sees_board_edges(drawer_scene) -> None:
    cv2 = pytest.importorskip("cv2")
    f, scene = drawer_scene
    cam = Camera()
    T_wc = camera_pose(f)
    img = cam.render(scene, T_wc, np.random.default_rng(0))
    edges = cv2.Canny(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), 50, 150) > 0
    T_cw = np.linalg.inv(T_wc)
    corners = f.board_corners_world(0.0)
    hits = []
    for a, b in zip(corners, np.roll(corners, -1, axis=0), strict=True):
        pts = a + np.linspace(0.1, 0.9, 40)[:, None] * (b - a)
        uv = np.round(project(pts @ T_cw[:3, :3].T + T_cw[:3, 3], cam.K)).astype(int)
        near = [edges[v - 2 : v + 3, u - 2 : u + 3].any() for u, v in uv]
        hits.append(np.mean(near))
    assert min(hits) > 0.8, hits


def test_camera_reproducible_and_lighting(drawer_scene) -> None:
    f, scene = drawer_scene
    cam = Camera()
    T_wc = camera_pose(f)
    a = cam.render(scene, T_wc, np.random.default_rng(5))
    b = cam.render(scene, T_wc, np.random.default_rng(5))
    c = cam.render(scene, T_wc, np.random.default_rng(6))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.abs(a.astype(int) - c.astype(int)).mean() < 5  # only noise differs
    dim = cam.render(scene, T_wc, np.random.default_rng(5), Lighting(exposure=0.5))
    assert dim.mean() < a.mean() - 20
    varied = Lighting().varied(np.random.default_rng(1))
    assert varied != Lighting()


def test_project_behind_camera_is_nan() -> None:
    K = Camera().K
    uv = project(np.array([[0.0, 0.0, 1.0], [0.1, -0.2, 2.0], [0.0, 0.0, -1.0]]), K)
    np.testing.assert_allclose(uv[0], [319.5, 239.5])
    np.testing.assert_allclose(uv[1], [319.5 + 525 * 0.05, 239.5 - 525 * 0.1])
    assert np.isnan(uv[2]).all()
    assert project(np.array([0.0, 0.0, 1.0]), K).shape == (2,)


def test_sensor_names_keep_their_old_import_path() -> None:
    import imfurn.sim.laser as laser
    import imfurn.sim.raycast as raycast
    import imfurn.sim.render as render
    import imfurn.sim.sensors as sensors

    assert sensors.TiltingLaser is laser.TiltingLaser and sensors.LaserScan is laser.LaserScan
    assert sensors.Scene is raycast.Scene and sensors.Material is raycast.Material
    assert sensors.Camera is render.Camera and sensors.Rendering is render.Rendering
