"""imfurn.fit_track: real tracks, synthetic ground truth, rejection, malformed input."""

from __future__ import annotations

import numpy as np
import pytest

import imfurn
from imfurn.cli import main
from imfurn.errors import InputError, NoKindFits
from imfurn.geometry import axis_angle_to
from imfurn.sim.synthetic import synthetic_track

from .conftest import shared_data

INTO_FURNITURE = (1.0, 0.0, 0.0)  # the real tracks' robot faces the furniture along +x


@pytest.mark.parametrize(
    ("folder", "kind"), [("drawer_one", "drawer"), ("cabinet_two", "rotating_door")]
)
def test_every_real_track_gets_the_right_kind(folder, kind):
    files = sorted(shared_data("tracks", folder).glob("*.log"))
    assert files, f"no tracks in {folder}"
    for f in files:
        art = imfurn.fit_track(np.loadtxt(f), approach=INTO_FURNITURE, source=str(f))
        assert art.kind == kind, f"{f.name}: {art.kind}"
        if kind == "drawer":  # pulled straight out toward the robot
            assert np.degrees(axis_angle_to(art.axis, INTO_FURNITURE)) < 10
            assert 0.3 < art.travel < 0.6
        else:
            assert 0.12 <= art.radius <= 1.5
            assert abs(art.axis[2]) == pytest.approx(1.0)


@pytest.mark.parametrize("kind", ["drawer", "sliding_door", "rotating_door"])
def test_synthetic_teaching_tracks(kind):
    rng = np.random.default_rng(42)
    hits = 0
    boundary_errors = []
    for _ in range(15):
        st = synthetic_track(kind, rng)
        an = imfurn.analyse_track(st.positions, times=st.times, orientations=st.orientations)
        hits += an.articulation.kind == kind
        if an.articulation.kind != kind:
            continue
        a, t = an.articulation, st.truth
        assert np.degrees(axis_angle_to(a.axis, t.axis)) < 5
        if t.joint_type == "revolute":
            d = a.origin - t.origin
            d -= (d @ t.axis) * t.axis
            assert np.linalg.norm(d) < 0.1
        # without a gripper signal the handling phase is found around the true one
        (s, e), (ts, te) = an.phases.handle, st.phases.handle
        boundary_errors += [abs(s - ts), abs(e - te)]
    assert hits >= 14
    assert np.median(boundary_errors) <= 3
    assert np.mean(np.asarray(boundary_errors) <= 6) >= 0.8


def test_gripper_signal_gives_the_handling_phase_exactly():
    st = synthetic_track("rotating_door", np.random.default_rng(5))
    an = imfurn.analyse_track(st.positions, gripper=st.gripper, orientations=st.orientations)
    s, e = an.phases.handle
    ts, te = st.phases.handle
    assert ts <= s <= ts + 1 and te - 1 <= e <= te
    assert an.articulation.params["hinge_side"] in ("left", "right")


def test_hinge_side_matches_the_truth():
    reg = imfurn.default_registry()
    for seed in range(6):
        st = synthetic_track(
            "rotating_door",
            np.random.default_rng(seed),
            free_motion=False,
            noise=0.002,
            outliers=0.0,
            registry=reg,
        )
        art = imfurn.fit_track(st.positions, approach=st.approach, kind="rotating_door")
        assert art.params["hinge_side"] == st.truth.params["hinge_side"]


def test_approach_from_orientations_and_from_the_insertion():
    st = synthetic_track("sliding_door", np.random.default_rng(9))
    an = imfurn.analyse_track(st.positions, orientations=st.orientations)
    assert an.approach_source == "orientations"
    assert np.degrees(axis_angle_to(an.track.approach, st.approach)) < 10
    an = imfurn.analyse_track(st.positions)
    assert an.approach_source == "insertion"  # into the grasp found by the teaching phases
    assert np.degrees(axis_angle_to(an.track.approach, st.approach)) < 10


# ----------------------------------------------------------------------------- rejection


def _arc(radius, axis_horizontal, n=60, swing=1.4, seed=0):
    rng = np.random.default_rng(seed)
    a = np.linspace(0, swing, n)
    if axis_horizontal:  # a hinge about the y axis: the hand moves in the x-z plane
        P = np.column_stack([radius * np.sin(a), np.zeros(n), radius * np.cos(a)])
    else:
        P = np.column_stack([radius * np.sin(a), radius * np.cos(a), np.zeros(n)])
    return P + [0.6, 0.0, 0.7] + rng.normal(0, 0.002, P.shape)


def test_horizontal_hinge_is_no_kind():
    with pytest.raises(NoKindFits) as exc:
        imfurn.fit_track(_arc(0.4, axis_horizontal=True), approach=INTO_FURNITURE)
    assert "rejected" in str(exc.value) and exc.value.candidates


def test_random_walk_is_no_kind():
    rng = np.random.default_rng(1)
    P = np.cumsum(rng.normal(0, 0.02, (80, 3)), axis=0) + [0.6, 0, 0.8]
    with pytest.raises(NoKindFits, match="best candidate"):
        imfurn.fit_track(P)


def test_tiny_circle_is_no_kind():
    a = np.linspace(0, 2 * np.pi, 50)
    P = np.column_stack([0.02 * np.cos(a), 0.02 * np.sin(a), np.zeros(50)]) + [0.6, 0, 0.8]
    with pytest.raises(NoKindFits):
        imfurn.fit_track(P, approach=INTO_FURNITURE)


def test_three_metre_motion_is_no_kind():
    s = np.linspace(0, 3.0, 60)
    P = np.column_stack([0.6 - s, np.zeros(60), np.full(60, 0.8)])
    with pytest.raises(NoKindFits, match="no drawer runs further|no sliding door"):
        imfurn.fit_track(P, approach=INTO_FURNITURE)


def test_no_kind_message_names_the_best_candidate_and_the_reason():
    with pytest.raises(NoKindFits) as exc:
        imfurn.fit_track(_arc(0.02, axis_horizontal=False, swing=np.radians(300)))
    msg = str(exc.value)
    assert "best candidate" in msg and ":" in msg
    kinds = [k for k, _ in exc.value.candidates]
    assert set(kinds) == set(imfurn.default_registry().kinds())  # every installed kind says why
    assert set(kinds) >= {"drawer", "sliding_door", "rotating_door"}


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("positions", "kwargs", "match"),
    [
        (np.zeros((10, 2)), {}, "positions.*shape"),
        ([[0, 0, 0], [1, 1, 1], [np.nan, 0, 0], [2, 2, 2]], {}, "sample 2.*NaN"),
        ([[0, 0, 0], [0, 0, 0], [1, 0, 0]], {}, "at least 3 distinct"),
        ("not numbers", {}, "not numeric"),
        (np.eye(3).tolist() * 2, {"times": [0, 1, 2, 2, 3, 4]}, "field 't'.*sample 3"),
        (np.eye(3).tolist() * 2, {"times": [0, 1]}, "expected 6 values"),
        (np.eye(3).tolist() * 2, {"up": (0, 0, 0)}, "up"),
        (np.eye(3).tolist() * 2, {"approach": (0, 0, 2)}, "parallel"),
        (np.eye(3).tolist() * 2, {"orientations": np.zeros((6, 4))}, "zero quaternion"),
        (np.eye(3).tolist() * 2, {"orientations": np.ones((5, 4))}, r"\(6, 4\)"),
    ],
)
def test_malformed_input_is_a_clear_error(positions, kwargs, match):
    with pytest.raises(InputError, match=match):
        imfurn.fit_track(positions, source="my.csv", **kwargs)


def test_errors_name_the_source():
    with pytest.raises(InputError, match=r"^my\.csv"):
        imfurn.fit_track(np.zeros((2, 3)), source="my.csv")


def test_articulation_json_round_trip_after_a_fit():
    st = synthetic_track("drawer", np.random.default_rng(0))
    art = imfurn.fit_track(st.positions, orientations=st.orientations)
    back = imfurn.Articulation.model_validate_json(art.model_dump_json())
    assert np.allclose(back.axis, art.axis) and back.kind == art.kind
    assert back.q_range == pytest.approx(art.q_range)


# ------------------------------------------------------------------ the cues added for kinds


def _door_arc(n: int = 30, radius: float = 0.5, sweep: float = 1.2) -> np.ndarray:
    q = np.linspace(0.0, sweep, n)
    return np.column_stack([radius * np.cos(q), radius * np.sin(q), np.full(n, 0.8)]), q


def test_the_hands_turning_separates_a_door_from_a_drawer():
    """A barely curved swing (a wide door, opened a little) is ambiguous from positions; the
    hand's orientation turning with it (or not) decides."""
    from imfurn.geometry import matrix_to_quat, rotation_about

    rng = np.random.default_rng(3)
    P, q = _door_arc(40, radius=1.2, sweep=0.35)
    P = P - P[0] + [0.8, 0.0, 0.0]
    P += rng.normal(0.0, 0.004, P.shape)
    z = np.array([0.0, 0.0, 1.0])
    turning = matrix_to_quat(np.array([rotation_about(z, qi) for qi in q]))
    still = matrix_to_quat(np.repeat(np.eye(3)[None], len(q), axis=0))
    approach = (0.0, -1.0, 0.0)  # the first motion (+y) is out of the board
    turned = imfurn.analyse_track(P, orientations=turning, approach=approach)
    held = imfurn.analyse_track(P, orientations=still, approach=approach)
    score = {c.kind: c.score for c in turned.candidates}
    score_still = {c.kind: c.score for c in held.candidates}
    # turning with the arc favours the door, a hand that does not turn favours the drawer
    assert (
        score["rotating_door"] - score["drawer"]
        < score_still["rotating_door"] - score_still["drawer"] - 10
    )


def test_hinge_from_noisy_turning_beats_the_hinge_from_positions_alone():
    """Positions with 5 mm noise and a yaw with 2° noise: fitting both together (errors in both)
    finds the hinge better than either the arc or the turning alone."""
    from imfurn.geometry import matrix_to_quat, rotation_about

    z = np.array([0.0, 0.0, 1.0])
    errs_both, errs_pos = [], []
    for seed in range(20):
        rng = np.random.default_rng(seed)
        P, q = _door_arc(30, radius=0.45, sweep=1.0)
        P += rng.normal(0.0, 0.005, P.shape)
        yaw = q + rng.normal(0.0, np.radians(2.0), len(q))
        R = matrix_to_quat(np.array([rotation_about(z, a) for a in yaw]))
        both = imfurn.fit_track(P, orientations=R, approach=(0.0, -1.0, 0.0), kind="rotating_door")
        pos = imfurn.fit_track(P, approach=(0.0, -1.0, 0.0), kind="rotating_door")
        errs_both.append(np.hypot(*both.origin[:2]))
        errs_pos.append(np.hypot(*pos.origin[:2]))
    assert np.median(errs_both) < 0.8 * np.median(errs_pos)
    # 2 x the position noise: the median over 100 seeds is 7.4 mm (a bound of 6 mm held only
    # for these 20 seeds, and moved with the per-kind random generators)
    assert np.median(errs_both) < 0.010


def test_insertion_direction_ignores_the_curved_approach_and_outliers():
    from imfurn.model.segmentation import insertion_direction

    rng = np.random.default_rng(0)
    grasp = np.array([0.8, 0.1, 0.7])
    into = np.array([np.cos(0.3), np.sin(0.3), 0.0])
    # a curved free approach ending 8 cm in front of the handle, then a straight push in
    t = np.linspace(0.0, 1.0, 8)[:, None]
    pre = grasp - 0.08 * into
    start = np.array([0.25, -0.3, 0.6])
    mid = 0.5 * (start + pre) + [0.0, 0.3, 0.2]
    curve = (1 - t) ** 2 * start + 2 * (1 - t) * t * mid + t**2 * pre
    push = pre + np.linspace(0.0, 1.0, 5)[:, None] * (grasp - pre)
    pause = np.repeat(grasp[None], 3, axis=0)
    P = np.vstack([curve, push, pause, grasp + [0.0, 0.0, 0.001]])
    P = P + rng.normal(0.0, 0.002, P.shape)
    P[len(curve) + 1] += [0.0, 0.06, 0.0]  # an outlier in the insertion
    v = insertion_direction(P, len(P) - 1, np.array([0.0, 0.0, 1.0]))
    assert v is not None
    assert np.degrees(np.arccos(np.clip(v @ into, -1, 1))) < 4


def test_an_outlier_along_the_motion_does_not_split_the_handling_phase():
    from imfurn.model.segmentation import _monotone_pieces

    q = np.r_[np.linspace(0.0, 0.3, 30)]
    q[12] = 0.2  # displaced along the line: an inlier of the line fit, far ahead
    pieces = _monotone_pieces(q, 0, len(q), np.ones(len(q), dtype=bool))
    assert pieces == [(0, len(q))]


def test_returns_to_start_is_not_fooled_by_an_outlier_at_the_end():
    from imfurn.model.segmentation import returns_to_start

    t = np.linspace(0.0, 2 * np.pi, 40)
    loop = np.column_stack([0.3 * np.sin(t), 0.2 * (1 - np.cos(t)), np.zeros_like(t)])
    assert returns_to_start(loop)
    loop[-1] += [0.15, 0.1, 0.0]
    assert returns_to_start(loop)


def test_densely_sampled_handling_alone_is_fitted():
    """300 samples of one drawer pull with 5 mm noise: the steps are smaller than the noise,
    which must not read as going back and forth."""
    rng = np.random.default_rng(5)
    s = np.linspace(0.0, 0.35, 300)
    P = np.column_stack([0.8 - s, np.zeros_like(s), np.full_like(s, 0.6)])
    P += rng.normal(0.0, 0.005, P.shape)
    art = imfurn.fit_track(P, approach=(1.0, 0.0, 0.0))
    assert art.kind == "drawer"
    assert np.degrees(axis_angle_to(art.axis, (-1.0, 0.0, 0.0))) < 1.0


def _short_pull(direction_deg: float, n: int = 12, noise: float = 0.004, seed: int = 0):
    rng = np.random.default_rng(seed)
    d = np.array([np.cos(np.radians(direction_deg)), np.sin(np.radians(direction_deg)), 0.0])
    P = np.array([0.8, 0.0, 0.6]) + np.outer(np.linspace(0.0, 0.2, n), d)
    return P + rng.normal(0.0, noise, P.shape), d


def test_a_drawer_line_is_drawn_toward_the_boards_normal_by_its_uncertainty():
    """MAP heading: a short, noisy pull leans toward the approach; never past it, and not at
    all when the approach is unknown or disagrees beyond the prior."""
    from imfurn.plugin.primitives import horizontal_line, square_to_board
    from imfurn.plugin.scoring import Track

    up = np.array([0.0, 0.0, 1.0])
    normal = np.array([-1.0, 0.0, 0.0])  # the approach: into the board
    P, _ = _short_pull(178.0, n=10, noise=0.006)
    base = dict(positions=P, up=up, threshold=0.02, noise=0.006, rng=np.random.default_rng(0))
    plain = horizontal_line(Track(**base))
    plain_err = np.degrees(axis_angle_to(plain.axis, normal))
    lean = square_to_board(
        Track(**base, approach=normal, approach_confidence=1.0, approach_sigma_deg=1.0),
        plain,
        across=False,
        kind_sigma_deg=0.5,
    )
    lean_err = np.degrees(axis_angle_to(lean.axis, normal))
    assert 0.0 <= lean_err < plain_err
    assert lean.axis @ plain.axis > 0  # same sense of motion
    assert abs(lean.q[:2].mean()) < 0.005 and lean.q[-1] > 0.15  # q from 0, opening
    unknown = square_to_board(
        Track(**base, approach=normal), plain, across=False, kind_sigma_deg=0.5
    )
    assert unknown is plain
    # an approach 20° away from a well-determined line: the prior does not hold there
    P2, _ = _short_pull(160.0, n=60, noise=0.002)
    base2 = dict(base, positions=P2, noise=0.002)
    fit2 = horizontal_line(Track(**base2))
    far = square_to_board(
        Track(**base2, approach=normal, approach_confidence=1.0, approach_sigma_deg=1.0),
        fit2,
        across=False,
        kind_sigma_deg=0.5,
    )
    assert far is fit2


def test_fits_of_the_same_points_are_shared_only_within_one_analysis():
    from imfurn.plugin.primitives import horizontal_line, shared_fits
    from imfurn.plugin.scoring import Track

    P, _ = _short_pull(180.0, n=30)
    up = np.array([0.0, 0.0, 1.0])

    def track() -> Track:
        return Track(P.copy(), up, 0.02, 0.004, np.random.default_rng(0))

    with shared_fits():
        a, b = horizontal_line(track()), horizontal_line(track())
        assert a.residuals is b.residuals  # one fit for two tracks of the same points
    c = horizontal_line(track())
    assert c.residuals is not a.residuals
    np.testing.assert_allclose(c.residuals, a.residuals)


def test_a_track_of_the_handling_alone_keeps_its_slow_end():
    """A pull recorded alone (no release, no return) slows to a stop on the curve: nothing
    after it to cut off as a release."""
    rng = np.random.default_rng(2)
    u = np.linspace(0.0, 1.0, 120)
    s = 0.35 * (10 * u**3 - 15 * u**4 + 6 * u**5)  # minimum jerk: slow at both ends
    P = np.column_stack([0.8 - s, np.zeros_like(s), np.full_like(s, 0.6)])
    P += rng.normal(0.0, 0.003, P.shape)
    an = imfurn.analyse_track(P, approach=(1.0, 0.0, 0.0))
    assert an.articulation.kind == "drawer"
    assert an.phases.handle[1] >= len(P) - 2


def test_the_approach_comes_from_the_grip_over_the_whole_handling_phase():
    """With noisy hand orientations, the approach (the furniture frame's normal) is the hand's
    z axis averaged over the grip on the whole handling phase, not over its first samples."""
    from imfurn.geometry import matrix_to_quat, quat_to_matrix
    from imfurn.sim.synthetic import _hand_rotation

    into = np.array([1.0, 0.0, 0.0])
    err_grip, err_first = [], []
    for seed in range(20):
        rng = np.random.default_rng(seed)
        P, _ = _short_pull(180.0, n=40, noise=0.003, seed=seed)
        noise = rng.normal(0.0, np.radians(1.5), (40, 3)) @ np.eye(3, 4) + [0.0, 0.0, 0.0, 1.0]
        R = quat_to_matrix(noise) @ _hand_rotation(into)
        an = imfurn.analyse_track(P, orientations=matrix_to_quat(R))
        assert an.approach_source == "orientations"
        err_grip.append(np.degrees(axis_angle_to(an.track.approach, into)))
        first = R[:3, :, 2].mean(axis=0)
        err_first.append(np.degrees(axis_angle_to(first - first[2] * np.array([0, 0, 1.0]), into)))
    assert np.median(err_grip) < 0.6 * np.median(err_first)


# ------------------------------------------------------------------ absurd input, bounds

_PULL = np.column_stack([np.linspace(0.8, 0.5, 30), np.zeros(30), np.full(30, 0.6)])


def _with(row: int, value: list) -> list:
    P = _PULL.tolist()
    P[row] = value
    return P


@pytest.mark.parametrize(
    ("positions", "kwargs", "match"),
    [
        (_with(4, [10**400, 0, 0]), {}, r"'positions', sample 4: .*floating-point range"),
        (_with(7, [1e300, 0.0, 0.0]), {}, r"'positions', sample 7: value beyond ±10000 m"),
        (_with(2, [0.0, -2e4, 0.0]), {}, r"'positions', sample 2: value beyond"),
        (_PULL, {"times": np.r_[np.arange(29.0), 1e300]}, r"'t', sample 29: value beyond"),
        (_PULL, {"gripper": np.r_[np.zeros(29), 1e300]}, r"'gripper', sample 29: value beyond"),
        (
            _PULL,
            {"orientations": np.r_[np.tile([0.0, 0, 0, 1], (29, 1)), [[1e300, 0, 0, 1]]]},
            r"'orientations', sample 29: value beyond",
        ),
        (_PULL[:3], {}, "'positions': needs at least 8 samples"),
        (_PULL[:7], {}, "'positions': needs at least 8 samples"),
        (np.zeros((100_001, 3)), {}, "100001 samples, more than the 100000 allowed"),
        (_PULL + 0j, {}, "'positions': not numeric: complex"),
        (_PULL, {"seed": -1}, "'seed'"),
        (_PULL, {"seed": 1.5}, "'seed'"),
        (_PULL, {"kind": ["drawer"]}, "'kind'"),
    ],
)
def test_absurd_input_is_refused_naming_the_field_and_sample(positions, kwargs, match):
    with pytest.raises(InputError, match=match):
        imfurn.fit_track(positions, source="my.csv", **kwargs)


def test_a_huge_direction_is_normalised_without_overflow():
    from imfurn.model.inputs import _direction

    v = _direction((1e308, 1e308, 0.0), "my.csv", "up")
    np.testing.assert_allclose(v, [np.sqrt(0.5), np.sqrt(0.5), 0.0])


def test_a_handling_phase_of_too_few_samples_is_no_kind():
    """The gripper closed for five samples only: too few to tell a drawer from a door."""
    st = synthetic_track("drawer", np.random.default_rng(1))
    s, _ = st.phases.handle
    g = np.full(len(st.positions), 0.08)
    g[s : s + 5] = 0.0
    with pytest.raises(NoKindFits, match="holds only 5 samples; at least 8") as exc:
        imfurn.fit_track(st.positions, gripper=g)
    assert {k for k, _ in exc.value.candidates} == set(imfurn.default_registry().kinds())


def test_a_forced_kind_whose_fit_sits_at_its_priors_bound_is_no_fit():
    """A drawer's straight pull fitted as a door needs the widest door allowed: not a fit."""
    st = synthetic_track("drawer", np.random.default_rng(1))
    for orientations in (None, st.orientations):
        with pytest.raises(NoKindFits, match=r"does not explain.*radius 1\.50 m at the bound"):
            imfurn.fit_track(st.positions, orientations=orientations, kind="rotating_door")
    # among all kinds the drawer is chosen, as before; and a real door forced still fits
    assert imfurn.fit_track(st.positions, orientations=st.orientations).kind == "drawer"
    door = synthetic_track("rotating_door", np.random.default_rng(5))
    art = imfurn.fit_track(door.positions, orientations=door.orientations, kind="rotating_door")
    assert art.radius < 1.4


def test_the_hinge_fit_of_a_long_track_is_fast():
    """10 000 samples of a door swing with the hand's turning: the joint fit of positions and
    yaw eliminates each sample's angle (a dense Jacobian would take gigabytes and minutes)."""
    import time

    from imfurn.geometry import matrix_to_quat, rotation_about

    n = 10_000
    q = np.linspace(0.0, 1.2, n)
    P = np.column_stack([0.5 * np.cos(q), 0.5 * np.sin(q), np.full(n, 0.8)])
    P += np.random.default_rng(0).normal(0.0, 0.003, P.shape)
    R = matrix_to_quat(np.array([rotation_about(np.array([0.0, 0, 1]), a) for a in q]))
    t0 = time.process_time()
    art = imfurn.fit_track(P, orientations=R, approach=(0.0, -1.0, 0.0))
    assert time.process_time() - t0 < 20
    assert art.kind == "rotating_door" and abs(art.radius - 0.5) < 0.005


# ----------------------------------------------------------------------------- track files


def _rows(n: int = 30) -> str:
    return "".join(f"{x:.4f},0.0,0.6\n" for x in np.linspace(0.8, 0.5, n))


@pytest.mark.parametrize("header", ["x,y,z\n", ""])
def test_a_track_file_with_a_byte_order_mark_is_read(tmp_path, header):
    from imfurn.io.tracks import read_track

    plain, bom = tmp_path / "plain.csv", tmp_path / "bom.csv"
    plain.write_text(header + _rows(), encoding="utf-8")
    bom.write_bytes(b"\xef\xbb\xbf" + (header + _rows()).encode("utf-8"))
    np.testing.assert_array_equal(read_track(bom).positions, read_track(plain).positions)
    assert main(["fit-track", str(bom)]) == 0


def test_a_track_file_with_a_byte_that_is_not_utf8_is_refused(tmp_path):
    from imfurn.errors import FormatError
    from imfurn.io.tracks import read_track

    f = tmp_path / "latin1.csv"
    f.write_bytes(b"x,y,z\n0.8,0,0.6\n0.7,\xb0,0.6\n")
    with pytest.raises(FormatError, match=r"latin1\.csv: line 3: byte 0xb0 is not UTF-8"):
        read_track(f)


def test_a_huge_track_file_is_refused_before_reading(tmp_path, monkeypatch):
    from pathlib import Path

    from imfurn.errors import FormatError
    from imfurn.io import tracks

    f = tmp_path / "huge.csv"
    with open(f, "wb") as fh:  # sparse: no disk space used
        fh.truncate(tracks.MAX_TRACK_BYTES + 1)

    def no_reading(self, *args, **kwargs):
        raise AssertionError("the file was read")

    monkeypatch.setattr(Path, "read_bytes", no_reading)
    monkeypatch.setattr(Path, "read_text", no_reading)
    with pytest.raises(FormatError, match=r"huge\.csv: track is \d+ bytes, more than the"):
        tracks.read_track(f)


def test_a_fifo_or_a_folder_is_no_track_file(tmp_path):
    import os
    import threading

    from imfurn.errors import FormatError
    from imfurn.io.tracks import read_track

    fifo = tmp_path / "track.fifo"
    os.mkfifo(fifo)
    result: list[BaseException | None] = []

    def read() -> None:
        try:
            read_track(fifo)
            result.append(None)
        except BaseException as exc:
            result.append(exc)

    t = threading.Thread(target=read, daemon=True)  # reading a FIFO without a writer blocks
    t.start()
    t.join(20)
    assert result and isinstance(result[0], FormatError), "a FIFO was opened for reading"
    assert "must be a regular file" in str(result[0])
    with pytest.raises(FormatError, match="this is a folder"):
        read_track(tmp_path)
    assert main(["fit-track", str(tmp_path / "missing.csv")]) == 2


def test_a_track_file_of_too_many_rows_or_too_long_a_line_is_refused(tmp_path, monkeypatch):
    from imfurn.errors import FormatError
    from imfurn.io import tracks

    monkeypatch.setattr(tracks, "MAX_TRACK_ROWS", 10)
    assert len(tracks.parse_track("x,y,z\n" + _rows(10)).positions) == 10
    assert len(tracks.parse_track(_rows(10)).positions) == 10
    for text in ("x,y,z\n" + _rows(11), _rows(11), _rows(10_000)):
        with pytest.raises(FormatError, match="field 'rows': more than the 10 samples allowed"):
            tracks.parse_track(text)
    with pytest.raises(FormatError, match="line 2 is 200008 characters long"):
        tracks.parse_track("x,y,z\n0.5," + "1" * 200_000 + ",0.6\n")


def test_fit_track_output_into_a_closed_pipe_is_no_error(tmp_path):
    """``imfurn fit-track --json track.csv | head -c 10``: the reader goes away early."""
    import subprocess
    import sys

    st = synthetic_track("drawer", np.random.default_rng(0))
    f = tmp_path / "drawer.csv"
    from imfurn.io.tracks import write_track

    write_track(f, st.positions)
    for extra in (["--json"], []):
        proc = subprocess.Popen(
            [sys.executable, "-m", "imfurn.cli", "fit-track", *extra, str(f)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        proc.stdout.close()  # closes before anything is written
        err = proc.stderr.read().decode()
        assert proc.wait(timeout=120) == 0, err
        assert "Traceback" not in err and "BrokenPipe" not in err, err
