"""The second scan corrects the teaching odometry's heading (imfurn.model.drift, .registration)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from imfurn.errors import InputError
from imfurn.geometry import invert
from imfurn.io.session import TeachSession
from imfurn.model.build import build_model
from imfurn.model.drift import body_increments, correct_heading, integrate
from imfurn.model.registration import corrected_odometry
from imfurn.sim import simulate_session


def _true_heading_error(session: TeachSession, truth, k: int) -> float:
    T = invert(truth.teach.T_world_odom) @ truth.teach.T_world_base[k]
    return math.atan2(T[1, 0], T[0, 0]) - session.odometry()[k, 2]


@pytest.fixture(scope="module")
def drawer():
    return simulate_session("drawer", seed=10012)


def _backing_odometry(n: int = 40) -> np.ndarray:
    """A base that stands still for 10 samples, then backs up 0.4 m while turning 20°."""
    s = np.r_[np.zeros(10), np.linspace(0.0, -0.4, n - 10)]
    phi = np.r_[np.zeros(10), np.linspace(0.0, math.radians(20), n - 10)]
    return np.column_stack((s * np.cos(phi), s * np.sin(phi), phi))


def test_increments_integrate_back_to_the_odometry():
    odo = _backing_odometry()
    again = integrate(odo[0], body_increments(odo), odo[:, 2])
    assert np.allclose(again, odo, atol=1e-4)


def test_a_fix_at_the_end_spreads_over_the_travel_only():
    odo = _backing_odometry()
    kw = {"holonomic": False, "footprint_radius": 0.3}
    prior = correct_heading(odo, **kw)
    assert np.all(prior.correction == 0) and prior.variance[0] == 0
    assert np.all(np.diff(prior.variance) >= -1e-15)  # drift only grows with travel
    err = math.radians(1.0)
    fixed = correct_heading(odo, fix=(len(odo) - 1, err, math.radians(0.01) ** 2), **kw)
    assert fixed.correction[-1] == pytest.approx(err, rel=1e-3)
    assert np.all(fixed.correction[:10] == 0)  # no travel, no drift: the start stays exact
    assert np.all(np.diff(fixed.correction) >= -1e-12)
    assert fixed.variance[-1] < 1e-3 * prior.variance[-1]
    assert np.allclose(fixed.odometry[:, 2], odo[:, 2] + fixed.correction)


def test_the_second_scan_measures_the_heading(drawer):
    session, truth = drawer
    drift, fix = corrected_odometry(session)
    assert fix.applied, fix.reason
    k = len(session.odometry()) - 1
    assert fix.sample == k
    assert abs(math.degrees(fix.error - _true_heading_error(session, truth, k))) < 0.05
    before = abs(_true_heading_error(session, truth, k))
    after = abs(_true_heading_error(session.with_odometry(drift.odometry), truth, k))
    assert after < 0.2 * before + math.radians(0.02)


def test_a_scan_that_disagrees_is_not_used(drawer):
    session, _ = drawer
    c, s = math.cos(math.radians(6)), math.sin(math.radians(6))
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    turned = session.model_copy(update={"scan_after_points": session.scan_after_points @ R.T})
    drift, fix = corrected_odometry(turned)
    assert fix.status == "kept_odometry"
    assert "more than the odometry allows" in fix.reason or "overlap" in fix.reason
    assert np.array_equal(drift.odometry, session.odometry())


def test_the_model_says_what_it_did(drawer):
    session, _ = drawer
    model = build_model(session)
    assert model.provenance["odometry_fix"]["status"] == "applied"
    bare = session.model_copy(update={"scan_after": None, "scan_after_points": None})
    model = build_model(bare)
    assert model.provenance["odometry_fix"]["status"] == "no_second_scan"


def test_the_second_scan_round_trips_and_old_bundles_load(drawer, tmp_path):
    session, _ = drawer
    session.save(tmp_path / "with")
    again = TeachSession.load(tmp_path / "with")
    assert again.scan_after is not None and again.scan_after.file == "scan_after.npy"
    assert np.allclose(
        again.scan_after_points, session.scan_after_points, atol=1e-5, equal_nan=True
    )
    bare = session.model_copy(update={"scan_after": None, "scan_after_points": None})
    bare.save(tmp_path / "without")
    assert not (tmp_path / "without" / "scan_after.npy").exists()
    assert TeachSession.load(tmp_path / "without").scan_after is None


def test_with_odometry_refuses_a_wrong_shape(drawer):
    session, _ = drawer
    with pytest.raises(InputError, match="odometry"):
        session.with_odometry(np.zeros((3, 3)))
