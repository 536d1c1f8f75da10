"""The base laser's level scans during teaching: simulated, stored in the bundle, matched to the
first and fused with the odometry (imfurn.sim.base_scans, imfurn.io.session_base_scans,
imfurn.model.scan_matching, imfurn.model.base_odometry)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from imfurn.errors import FormatError, InputError
from imfurn.io.session import TeachSession
from imfurn.model.base_odometry import base_scan_odometry
from imfurn.model.build import build_model
from imfurn.model.drift import condition_heading, correct_heading
from imfurn.model.registration import corrected_odometry
from imfurn.model.scan_matching import PlanarReference, match_scan, scan_points_2d
from imfurn.sim import simulate_session

from .helpers import edit_manifest


def _true_odometry(truth) -> np.ndarray:
    T_ow = np.linalg.inv(truth.teach.T_world_odom)
    poses = [T_ow @ T for T in truth.teach.T_world_base]
    return np.array([(T[0, 3], T[1, 3], math.atan2(T[1, 0], T[0, 0])) for T in poses])


@pytest.fixture(scope="module")
def door():
    return simulate_session("rotating_door", seed=20016, base_scans=True)


@pytest.fixture(scope="module")
def bundle(door, tmp_path_factory) -> Path:
    return door[0].save(tmp_path_factory.mktemp("bundles") / "door")


def _wall_scan(door) -> tuple[np.ndarray, np.ndarray]:
    """The first base scan's points (laser frame at sample 0 = teach frame's plane, 2D) in
    beam order, and the laser's position."""
    session, _ = door
    robot = session.manipulator()
    T = robot.laser_pose(session.configurations()[0])
    angles = session.base_scans.beam_angles(session.base_scan_ranges.shape[1])
    P = scan_points_2d(session.base_scan_ranges[0], angles)
    return P @ T[:2, :2].T + T[:2, 3], T[:2, 3]


# ------------------------------------------------------------------ simulation


def test_the_simulated_scans_are_seeded_and_see_the_board_move(door):
    session, truth = door
    again, _ = simulate_session("rotating_door", seed=20016, base_scans=True)
    R = session.base_scan_ranges
    assert R.shape[0] == session.n_samples and R.shape[1] > 600
    assert np.array_equal(R, again.base_scan_ranges, equal_nan=True)
    assert session.base_scans.times == [s.t for s in session.log.samples]
    # the robot moved and the door swung: the last scan is not the first
    changed = np.abs(np.nan_to_num(R[-1]) - np.nan_to_num(R[0])) > 0.05
    assert changed.sum() > 20
    # the other captures do not depend on whether the base scans were simulated
    plain, _ = simulate_session("rotating_door", seed=20016)
    assert plain.base_scans is None
    assert np.array_equal(plain.odometry(), session.odometry())
    assert np.array_equal(plain.scan_after_points, session.scan_after_points, equal_nan=True)


# ------------------------------------------------------------------ matching


def test_matching_recovers_a_known_turn_despite_points_that_moved(door):
    grid, pivot = _wall_scan(door)
    ref = PlanarReference.from_scan(grid)
    assert len(ref) > 200
    pts = grid[np.all(np.isfinite(grid), axis=1)]
    a = math.radians(0.6)
    R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    moved = (pts - pivot) @ R.T + pivot + np.array([0.003, -0.002])
    rng = np.random.default_rng(0)
    strays = moved[rng.choice(len(moved), 60, replace=False)] + np.array([0.25, 0.1])
    m = match_scan(ref, np.vstack((moved, strays)), pivot)
    assert m.converged
    assert math.degrees(m.dphi) == pytest.approx(-0.6, abs=0.01)
    assert 0.7 < m.matched < 0.95  # the strays found nothing
    assert np.sqrt(m.cov[2, 2]) < math.radians(0.05)
    back = m.apply(moved)
    assert np.median(np.abs(back - pts)) < 0.004


# ------------------------------------------------------------------ fusion


def test_many_fixes_reduce_to_the_single_fix():
    s = np.r_[np.zeros(10), np.linspace(0.0, -0.4, 30)]
    phi = np.r_[np.zeros(10), np.linspace(0.0, math.radians(20), 30)]
    odo = np.column_stack((s * np.cos(phi), s * np.sin(phi), phi))
    kw = {"holonomic": False, "footprint_radius": 0.3}
    err, var = math.radians(0.8), math.radians(0.02) ** 2
    one = correct_heading(odo, fix=(39, err, var), **kw)
    many = condition_heading(odo, np.array([[39.0, err, var]]), **kw)
    assert np.allclose(one.correction, many.correction)
    assert np.allclose(one.variance, many.variance)
    # a fix half-way (between two samples) pins the middle as well
    two = condition_heading(odo, np.array([[24.5, 0.0, var], [39.0, err, var]]), **kw)
    assert abs(two.correction[24]) < math.radians(0.05) < abs(one.correction[24])
    assert two.variance[24] < 0.1 * one.variance[24]


def test_the_base_scans_correct_the_heading_at_every_sample(door):
    session, truth = door
    drift, fix = base_scan_odometry(session)
    assert fix.applied and fix.used >= 8, fix
    true = _true_odometry(truth)[:, 2]
    before = np.abs(session.odometry()[:, 2] - true)
    after = np.abs(drift.odometry[:, 2] - true)
    assert math.degrees(before.max()) > 0.5
    assert after.max() < 0.35 * before.max()
    sd = np.sqrt(drift.variance)
    assert np.mean(after <= 2.5 * sd + 1e-9) > 0.9  # the variance left says how sure it is
    # the model takes them, and says so
    model = build_model(session, board=False)
    assert model.provenance["odometry_fix"]["source"] == "base_scans"
    assert model.provenance["odometry_fix"]["scans_used"] == fix.used


def test_scans_that_disagree_fall_back(door):
    session, _ = door
    R = session.base_scan_ranges.copy()
    R[1:] = np.roll(R[1:], 40, axis=1)  # every later scan turned by 14°
    turned = session.model_copy(update={"base_scan_ranges": R})
    drift, fix = base_scan_odometry(turned)
    assert fix.status == "kept_odometry" and fix.used == 0
    assert len(fix.rejected) == fix.tried > 0
    assert all(any(w in r for w in ("allows", "found", "converge")) for _, r in fix.rejected)
    assert np.array_equal(drift.odometry, session.odometry())
    # with a second scan in the bundle, the model falls back to it
    _, used = corrected_odometry(turned)
    assert used.provenance()["source"] == "scan_after"
    bare = turned.model_copy(update={"scan_after": None, "scan_after_points": None})
    model = build_model(bare, board=False)
    assert model.provenance["odometry_fix"]["status"] == "kept_odometry"


# ------------------------------------------------------------------ the bundle


def test_the_bundle_keeps_the_base_scans(bundle, door):
    s = TeachSession.load(bundle)
    assert s.version == "1.2" and s.base_scans is not None
    assert np.allclose(s.base_scan_ranges, door[0].base_scan_ranges, equal_nan=True, atol=1e-5)
    assert (bundle / "base_scans.npy").is_file()


def test_a_bundle_without_base_scans_still_loads(bundle, tmp_path):
    old = tmp_path / "old"
    import shutil

    shutil.copytree(bundle, old)
    (old / "base_scans.npy").unlink()

    def drop(d):
        d.pop("base_scans")
        d["version"] = "1.1"

    edit_manifest(old, drop)
    s = TeachSession.load(old)
    assert s.base_scans is None and s.base_scan_ranges is None
    _, fix = corrected_odometry(s)
    assert fix.provenance()["source"] == "scan_after"


def test_times_that_go_back_are_refused(copy):
    def back(d):
        d["base_scans"]["times"][7] = d["base_scans"]["times"][3]

    edit_manifest(copy, back)
    with pytest.raises(FormatError, match="scan 7") as exc:
        TeachSession.load(copy)
    assert exc.value.field == "base_scans.times"


def test_times_outside_the_log_are_refused(copy):
    edit_manifest(copy, lambda d: d["base_scans"]["times"].__setitem__(-1, 1e4))
    with pytest.raises(FormatError, match="outside the log") as exc:
        TeachSession.load(copy)
    assert exc.value.field == "base_scans.times"


def test_ranges_that_do_not_fit_are_refused(copy):
    R = np.load(copy / "base_scans.npy")
    np.save(copy / "base_scans.npy", R[:-1])
    with pytest.raises(FormatError, match="times") as exc:
        TeachSession.load(copy)
    assert exc.value.field == "base_scans.file" and "base_scans.npy" in str(exc.value)
    R[4, 11] = -1.0
    np.save(copy / "base_scans.npy", R)
    with pytest.raises(FormatError, match="scan 4, beam 11"):
        TeachSession.load(copy)
    (copy / "base_scans.npy").unlink()
    with pytest.raises(FormatError) as exc:
        TeachSession.load(copy)
    assert exc.value.field == "base_scans.file"


def test_ranges_without_a_reference_are_refused(door):
    session, _ = door
    with pytest.raises(FormatError, match="no base_scans reference"):
        TeachSession.create(
            log=session.log,
            camera=session.camera,
            before=session.before,
            after=session.after,
            scan_points=session.scan_points,
            base_scan_ranges=session.base_scan_ranges,
        )
    with pytest.raises((FormatError, InputError), match="scans in the ranges"):
        TeachSession.create(
            log=session.log,
            camera=session.camera,
            before=session.before,
            after=session.after,
            scan_points=session.scan_points,
            base_scans=session.base_scans,
            base_scan_ranges=session.base_scan_ranges[:3],
        )
