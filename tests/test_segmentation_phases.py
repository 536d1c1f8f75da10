"""Segmentation that knows the phases: the direction of the handling motion, negatives."""

from __future__ import annotations

import numpy as np
import pytest

import imfurn
from imfurn.errors import NoKindFits
from imfurn.plugin.scoring import into_furniture_angle
from imfurn.sim.negatives import NEGATIVE_MOTIONS, negative_track

INTO = np.array([1.0, 0.0, 0.0])


def _line(direction, n=20, length=0.3, seed=0):
    rng = np.random.default_rng(seed)
    P = np.array([0.8, 0.0, 0.7]) + np.outer(np.linspace(0.0, length, n), direction)
    return P + rng.normal(0.0, 0.003, P.shape)


def test_a_push_into_the_furniture_is_refused_for_every_kind():
    with pytest.raises(NoKindFits, match="into the furniture") as exc:
        imfurn.fit_track(_line(INTO), approach=INTO)
    assert {k for k, _ in exc.value.candidates} >= {"drawer"}


def test_a_pull_out_of_the_furniture_is_a_drawer():
    assert imfurn.fit_track(_line(-INTO), approach=INTO).kind == "drawer"


def test_the_direction_check_judges_the_motion_not_its_line():
    P = _line(INTO)
    inl = np.ones(len(P), dtype=bool)
    assert into_furniture_angle(P, inl, INTO) is not None
    assert into_furniture_angle(P[::-1], inl, INTO) is None  # the same line, pulled out
    assert into_furniture_angle(P, inl, np.array([0.0, 1.0, 0.0])) is None  # along the board
    assert into_furniture_angle(P, inl, None) is None


@pytest.mark.parametrize("motion", NEGATIVE_MOTIONS)
def test_negative_tracks_have_the_teaching_structure(motion):
    t = negative_track(motion, np.random.default_rng(3))
    s, e = t.phases.handle
    assert 0 < s < e < len(t.positions)
    assert t.positions.shape == (len(t.times), 3)
    again = negative_track(motion, np.random.default_rng(3))
    assert np.array_equal(t.positions, again.positions)  # seeded
