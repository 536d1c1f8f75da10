"""Hand tracks with positions alone: the handling phase found by its place among the phases,
the right kind, and motions no kind explains refused (only the built-in kinds installed)."""

from __future__ import annotations

import numpy as np
import pytest

import imfurn
from imfurn.errors import NoKindFits
from imfurn.geometry import rotation_about
from imfurn.model.segmentation import grasp_index, release_candidates
from imfurn.plugin.registry import get_plugin_manager
from imfurn.sim.negatives import NEGATIVE_MOTIONS, negative_track
from imfurn.sim.synthetic import synthetic_track

from .conftest import shared_data

BUILT_IN = ("drawer", "sliding_door", "rotating_door")
UP = np.array([0.0, 0.0, 1.0])


@pytest.fixture(scope="module")
def built_ins():
    """A registry of the built-in kinds only (a third-party flap may be installed)."""
    return get_plugin_manager(only=list(BUILT_IN))


def _off_by_up_to_5_degrees(approach, rng):
    return rotation_about(UP, np.radians(rng.uniform(-5.0, 5.0))) @ approach


@pytest.mark.parametrize("kind", BUILT_IN)
@pytest.mark.parametrize("given", [True, False])
def test_the_grasp_is_found_where_the_insertion_ends(kind, given, built_ins):
    """Not at the pause in front of the handle, nor in the opening: within the grasp pause
    (the truth's handling phase starts at its end)."""
    rng = np.random.default_rng([21, BUILT_IN.index(kind)])
    errors = []
    for _ in range(20):
        st = synthetic_track(kind, rng, registry=built_ins)
        a = _off_by_up_to_5_degrees(st.approach, rng) if given else None
        g = grasp_index(st.positions, UP, a)
        assert g is not None
        errors.append(g - st.phases.handle[0])
    errors = np.asarray(errors)
    assert np.all((-9 <= errors) & (errors <= 1)), errors  # never in the opening
    assert np.mean((-4 <= errors) & (errors <= 1)) >= 0.9, errors
    assert np.median(np.abs(errors)) <= 3


def test_release_candidates_hold_the_release_and_not_the_rest():
    st = synthetic_track("drawer", np.random.default_rng(4))
    g = grasp_index(st.positions, UP, st.approach)
    ends = release_candidates(st.positions, g)
    te = st.phases.handle[1]
    assert any(abs(e - te) <= 2 for e in ends), (ends, te)
    assert max(ends) < len(st.positions) - 3  # the rest at the end is no release


@pytest.mark.parametrize("kind", BUILT_IN)
@pytest.mark.parametrize("given", [True, False])
def test_positions_alone_give_the_kind(kind, given, built_ins):
    rng = np.random.default_rng([22, BUILT_IN.index(kind)])
    right, bounds = 0, []
    for _ in range(12):
        st = synthetic_track(kind, rng, registry=built_ins)
        kw = {"approach": _off_by_up_to_5_degrees(st.approach, rng)} if given else {}
        an = imfurn.analyse_track(st.positions, times=st.times, registry=built_ins, **kw)
        right += an.articulation.kind == kind
        (s, e), (ts, te) = an.phases.handle, st.phases.handle
        bounds.append(max(abs(s - ts), abs(e - te)))
    assert right >= 11
    assert np.median(bounds) <= 3


@pytest.mark.parametrize("motion", NEGATIVE_MOTIONS)
@pytest.mark.parametrize("given", [True, False])
def test_motions_no_kind_explains_are_refused(motion, given, built_ins):
    rng = np.random.default_rng([23, NEGATIVE_MOTIONS.index(motion)])
    for case in range(6):
        t = negative_track(motion, rng)
        kw = {"approach": _off_by_up_to_5_degrees(t.approach, rng)} if given else {}
        with pytest.raises(NoKindFits) as exc:
            art = imfurn.fit_track(t.positions, times=t.times, registry=built_ins, **kw)
            pytest.fail(f"{motion} case {case} was taken for a {art.kind}")
        # every kind says why
        assert {k for k, _ in exc.value.candidates} == set(BUILT_IN)


def test_a_three_metre_pull_is_refused_by_its_length_not_cut_into_a_drawer(built_ins):
    """Any metre of it is a perfect drawer; the stretch from the grasp to the release is not."""
    t = negative_track("long_pull", np.random.default_rng(3))
    with pytest.raises(NoKindFits, match="no drawer runs further than 1 m"):
        imfurn.fit_track(t.positions, approach=t.approach, registry=built_ins)


def _teaching(handling: np.ndarray, rng: np.random.Generator, into: np.ndarray) -> np.ndarray:
    """A teaching track round ``handling``: approach from a rest pose, a straight insertion
    along ``into``, pauses to grasp and to let go, a short retreat, the return."""
    grasp, last = handling[0], handling[-1]
    rest = np.array([0.25, 0.0, 0.6])
    pre = grasp - 0.08 * into
    s = np.linspace(0.0, 1.0, 10)[:, None]
    approach = rest + (pre - rest) * (10 * s**3 - 15 * s**4 + 6 * s**5)
    insert = pre + np.linspace(0.0, 1.0, 4)[1:, None] * (grasp - pre)
    post = last - 0.08 * into
    retreat = last + np.linspace(0.0, 1.0, 4)[1:, None] * (post - last)
    back = post + (rest - post) * (10 * s**3 - 15 * s**4 + 6 * s**5)
    P = np.vstack([approach, insert, [grasp] * 2, handling, [last] * 2, retreat, back[1:]]).astype(
        float
    )
    return P + rng.normal(0.0, 0.003, P.shape)


def test_a_push_into_the_furniture_is_no_handling(built_ins):
    """A push further in after the insertion continues the insertion (the board was closed:
    the grasp is where the hand went deepest); nothing after it is a handling phase."""
    rng = np.random.default_rng(5)
    into = np.array([1.0, 0.0, 0.0])
    grasp = np.array([0.7, 0.0, 0.8])
    push = grasp + np.outer(np.linspace(0.0, 0.25, 15), into)
    P = _teaching(push, rng, into)
    assert grasp_index(P, UP, into) >= 25  # at the end of the push
    for approach in (into, None):
        with pytest.raises(NoKindFits):
            imfurn.fit_track(P, approach=approach, registry=built_ins)


def test_the_direction_checks_of_the_kinds_judge_the_motion_not_its_line():
    """The drawer's and the door's own checks: out of the furniture, never into it."""
    from imfurn_drawer import Drawer
    from imfurn_rotating_door import RotatingDoor

    from imfurn.plugin.scoring import Track

    into = np.array([1.0, 0.0, 0.0])
    line = np.array([0.8, 0.0, 0.8]) + np.outer(np.linspace(0.0, 0.3, 20), into)
    hinge = np.array([0.8, -0.4, 0.8])
    a = np.radians(np.linspace(0.0, 60.0, 20))
    out = hinge + 0.4 * np.column_stack([-np.sin(a), np.cos(a), 0 * a])
    inn = hinge + 0.4 * np.column_stack([np.sin(a), np.cos(a), 0 * a])

    def reason(kind, P, confidence=1.0):
        t = Track(P, UP, 0.01, 0.002, np.random.default_rng(0), approach=into)
        t = Track(**{**t.__dict__, "approach_confidence": confidence})
        return kind().fit(t).reason

    assert reason(Drawer, line[::-1]) is None
    assert "pulled out" in reason(Drawer, line)
    assert reason(Drawer, line, confidence=0.4) is None  # an approach not trusted that far
    assert reason(RotatingDoor, out) is None
    assert "into the furniture" in reason(RotatingDoor, inn)


def test_a_pull_between_the_pauses_is_a_drawer(built_ins):
    rng = np.random.default_rng(5)
    into = np.array([1.0, 0.0, 0.0])
    grasp = np.array([0.7, 0.0, 0.8])
    pull = grasp - np.outer(np.linspace(0.0, 0.3, 15), into)
    P = _teaching(pull, rng, into)
    for approach in (into, None):
        an = imfurn.analyse_track(P, approach=approach, registry=built_ins)
        assert an.articulation.kind == "drawer"
        s, e = an.phases.handle
        assert 12 <= s <= 15 and 28 <= e <= 32  # the truth: [15, 30)


def test_a_rising_arc_is_no_door():
    """A door's arc is level: one rising 20° (a hinge tilted off the vertical, a flap's arc)
    is refused by the door's own check."""
    from imfurn_rotating_door import RotatingDoor

    from imfurn.plugin.scoring import Track

    a = np.radians(np.linspace(0.0, 70.0, 25))
    P = np.array([0.8, -0.4, 0.8]) + 0.4 * np.column_stack([-np.sin(a), np.cos(a), 0 * a])
    level = Track(P, UP, 0.03, 0.002, np.random.default_rng(0))
    assert RotatingDoor().fit(level).reason is None
    P[:, 2] += np.tan(np.radians(20.0)) * np.linalg.norm(P - P[0], axis=1)
    rising = Track(P, UP, 0.03, 0.002, np.random.default_rng(0))
    assert "swings level" in (RotatingDoor().fit(rising).reason or "")


def test_real_drawer_tracks_without_the_approach_stay_drawers():
    """The real tracks hold the handling alone (no teaching phases around it, so none of the
    segmentation by phases): positions only, no approach given.  (Half the real door swings
    are too short and straight to tell from a slide by positions alone, before as after.)"""
    for f in sorted(shared_data("tracks", "drawer_one").glob("*.log")):
        assert imfurn.fit_track(np.loadtxt(f), source=str(f)).kind == "drawer", f.name


def _bench_track(kind_or_motion: str, seed: int, index: int, given: bool):
    """Track ``index`` of ``bench/bench_fit.py --positions-only --seed SEED`` (the same draws),
    and the approach it is fitted with there (None without)."""
    negative = kind_or_motion in NEGATIVE_MOTIONS
    key = 100 + NEGATIVE_MOTIONS.index(kind_or_motion) if negative else None
    rng = np.random.default_rng(
        [seed, key] if negative else [seed, BUILT_IN.index(kind_or_motion), 7]
    )
    for _ in range(index + 1):
        t = (
            negative_track(kind_or_motion, rng)
            if negative
            else synthetic_track(kind_or_motion, rng)
        )
        a = _off_by_up_to_5_degrees(t.approach, rng) if given else None
    return t, a


@pytest.mark.parametrize(("seed", "index", "given"), [(0, 39, True), (7, 182, True)])
def test_a_wobble_about_the_handle_then_the_retreat_is_no_pull(seed, index, given, built_ins):
    """A 2 cm circle, then the straight retreat: the stretch that ends past the last pause
    owes its travel to the retreat, and the final fit says so rather than taking a drawer."""
    t, a = _bench_track("tiny_circle", seed, index, given)
    with pytest.raises(NoKindFits):
        art = imfurn.fit_track(t.positions, times=t.times, approach=a, registry=built_ins)
        pytest.fail(f"taken for a {art.kind}")


def test_two_outliers_at_the_start_do_not_tilt_a_drawer(built_ins):
    """The chord of a drawer's pull is taken over the samples near a free line: two outliers
    among the first three no longer make a level pull "rise 26°"."""
    t, _ = _bench_track("drawer", 0, 36, False)
    assert imfurn.fit_track(t.positions, times=t.times, registry=built_ins).kind == "drawer"


def test_a_door_swings_one_way_from_the_grasp():
    """A point on the hinge's circle but behind where the door was grasped lies on no swing:
    it is an outlier of the door's fit, as far off as from the start of the arc."""
    from imfurn.plugin.primitives import vertical_hinge
    from imfurn.plugin.scoring import Track

    r = 0.4
    ang = np.r_[np.linspace(0.0, 1.0, 15), [-0.5]]
    P = np.c_[r * np.cos(ang), r * np.sin(ang), np.zeros(len(ang))]
    P[:, :2] += np.random.default_rng(0).normal(0.0, 0.002, (len(P), 2))
    fit = vertical_hinge(
        Track(P, UP, 0.02, 0.005, np.random.default_rng(0)), min_radius=0.12, max_radius=1.5
    )
    assert fit.residuals[:-1].max() < 0.02
    assert fit.residuals[-1] == pytest.approx(2 * r * np.sin(0.25), abs=0.01)


def test_a_door_that_pauses_in_its_swing_is_not_a_drawer_released_at_the_pause(built_ins):
    """Track 31 of ``bench/bench_fit.py``'s door tracks: the hand pauses 11 cm before the end
    of the swing, then goes on along the arc.  Cut back to that pause the stretch is a drawer;
    it is cut back only when the same kind explains it there."""
    rng = np.random.default_rng([0, 2])
    for _ in range(32):
        st = synthetic_track("rotating_door", rng)
    an = imfurn.analyse_track(st.positions, times=st.times, registry=built_ins)
    assert an.articulation.kind == "rotating_door"
    assert abs(an.phases.handle[1] - st.phases.handle[1]) <= 2
