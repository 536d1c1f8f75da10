"""Robust fits and frame helpers of imfurn.geometry."""

from __future__ import annotations

import numpy as np
import pytest

from imfurn import geometry as g


def _arc(centre, radius, a0, a1, n, z=0.8):
    a = np.linspace(a0, a1, n)
    return np.column_stack(
        [centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a), np.full(n, z)]
    )


def test_rotation_about_and_revolute_motion():
    R = g.rotation_about(np.array([0, 0, 1.0]), np.pi / 2)
    assert np.allclose(R @ [1, 0, 0], [0, 1, 0])
    D = g.revolute_motion(np.array([0, 0, 1.0]), np.array([1.0, 0, 0]), np.pi)
    assert np.allclose(g.transform_points(D, np.array([2.0, 0, 0])), [0, 0, 0])
    assert np.allclose(g.invert(D) @ D, np.eye(4))


def test_prismatic_motion_moves_along_the_axis():
    D = g.prismatic_motion(np.array([0, 2.0, 0]), 0.3)
    assert np.allclose(D[:3, 3], [0, 0.3, 0])
    assert np.allclose(D[:3, :3], np.eye(3))


def test_quaternion_round_trip():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(20, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    R = g.quat_to_matrix(q)
    assert np.allclose(R @ R.transpose(0, 2, 1), np.eye(3), atol=1e-12)
    back = g.matrix_to_quat(R)
    assert np.allclose(np.abs(np.sum(back * q, axis=1)), 1.0)


def test_line_fit_ignores_outliers_and_stays_horizontal():
    rng = np.random.default_rng(1)
    t = np.linspace(0, 0.4, 60)
    d = g.unit(np.array([1.0, 0.3, 0.0]))
    P = np.array([0.5, 0.1, 0.7]) + np.outer(t, d) + rng.normal(0, 0.003, (60, 3))
    P[::7] += rng.uniform(0.05, 0.2, (len(P[::7]), 3))
    fit = g.fit_line(P, threshold=0.01, up=np.array([0, 0, 1.0]), seed=0)
    assert np.degrees(g.axis_angle_to(fit.direction, d)) < 1.0
    assert abs(fit.direction[2]) < 1e-12  # constrained horizontal
    assert not fit.inliers[::7].any()
    assert fit.inliers.sum() >= 45


def test_line_consensus_skips_steeper_lines_than_allowed():
    """A long steep free motion beside a short level pull: the horizontal consensus must take
    the pull, not tilt the steep line flat and keep no inliers."""
    rng = np.random.default_rng(4)
    steep = np.outer(np.linspace(0, 0.6, 40), g.unit(np.array([0.3, 0.0, 1.0])))
    level = np.array([0.8, 0.0, 0.5]) + np.outer(np.linspace(0, 0.25, 15), [0.0, 1.0, 0.0])
    P = np.vstack([steep, level]) + rng.normal(0, 0.002, (55, 3))
    up = np.array([0, 0, 1.0])
    fit = g.fit_line(P, threshold=0.01, up=up, seed=0, max_elevation_deg=30.0)
    assert fit.inliers[40:].all()
    assert np.degrees(g.axis_angle_to(fit.direction, [0.0, 1.0, 0.0])) < 2.0
    unconstrained = g.fit_line(P, threshold=0.01, up=up, seed=0)
    assert unconstrained.inliers.sum() < 15


def test_circle_fit_recovers_centre_and_radius_despite_outliers():
    rng = np.random.default_rng(2)
    P = _arc((0.3, -0.4), 0.55, 0.1, 1.4, 50) + rng.normal(0, 0.003, (50, 3))
    P[5] += [0.3, 0, 0]
    fit = g.fit_circle(P, axis=np.array([0, 0, 1.0]), threshold=0.01, seed=0)
    assert np.linalg.norm(fit.centre[:2] - [0.3, -0.4]) < 0.01
    assert abs(fit.radius - 0.55) < 0.01
    assert abs(fit.centre[2] - 0.8) < 0.003
    assert not fit.inliers[5]


def test_circle_fit_respects_radius_bounds():
    P = np.column_stack([np.linspace(0, 0.4, 30), np.zeros(30), np.zeros(30)])  # a line
    fit = g.fit_circle(
        P, axis=np.array([0, 0, 1.0]), threshold=0.01, seed=0, radius_bounds=(0.1, 1.5)
    )
    assert fit.radius == pytest.approx(1.5)
    # the bounded circle hugs the line: small residual for a 40 cm chord
    assert fit.residuals.max() < 0.02


def test_plane_fit():
    rng = np.random.default_rng(3)
    xy = rng.uniform(-0.5, 0.5, (100, 2))
    P = np.column_stack([xy, 0.2 * xy[:, 0]]) + rng.normal(0, 0.001, (100, 3))
    fit = g.fit_plane(P, threshold=0.005, seed=0)
    n = g.unit(np.array([-0.2, 0, 1.0]))
    assert np.degrees(g.axis_angle_to(fit.normal, n)) < 0.5


@pytest.mark.parametrize("sigma", [0.001, 0.005])
def test_local_noise_estimates_white_noise_on_a_curved_track(sigma):
    rng = np.random.default_rng(4)
    P = _arc((0, 0), 0.6, 0, 1.5, 200) + rng.normal(0, sigma, (200, 3))
    assert g.local_noise(P) == pytest.approx(sigma, rel=0.3)
