"""Conformance kit for furniture-kind plugins: subclass :class:`KindPluginSuite` in your tests.

In: a kind's name and its plugin module (class attributes ``kind`` and ``plugin``).  Out: pytest
tests run against the plugin registered alone and beside the other installed kinds, through the
entry points the core uses.  The kit needs pytest.

Every test is seeded (the same tracks on every run and every machine) and fast: the whole kit
runs in a few seconds per kind.  The tracks a test fits are made by :func:`kit_track`, so a
failing case can be rebuilt and looked at outside the kit.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterator
from types import ModuleType
from typing import Any, ClassVar, cast

import numpy as np
import pytest

from imfurn.errors import NoKindFits
from imfurn.geometry import angle_between, axis_angle_to
from imfurn.model.analysis import TrackAnalysis, analyse_track
from imfurn.models import Articulation, BoardGeometry, KindInfo
from imfurn.plugin.registry import KindRegistry, get_plugin_manager
from imfurn.plugin.scoring import KindFit, Track
from imfurn.sim.synthetic import SyntheticTrack, synthetic_track

#: Tolerances of the round trip on clean synthetic tracks (1 mm noise, no outliers).
DIRECTION_TOL_DEG = 2.0
POSITION_TOL = 0.02  # m
RADIUS_TOL = 0.02  # m

#: Teaching tracks (the neighbourhood and whole-track tests): the hand's noise per axis (m) and
#: the fraction of gross outliers, as :func:`~imfurn.sim.synthetic.synthetic_track` imitates a
#: person's direct teaching.
TEACHING_NOISE = 0.005
TEACHING_OUTLIERS = 0.1
#: The neighbourhood: tracks of every *other* installed kind (cycling through its variants) …
NEIGHBOUR_CASES = 10
#: … of which the plugin's kind may take at most this many, per other kind.
MAX_TAKEN = 1
#: Whole teaching tracks of the plugin's own kind, per variant …
OWN_CASES = 10
#: … of which at least this many must be recognised as the kind (and, without the gripper
#: signal, with the joint range close to the truth).
MIN_RECOGNISED = 9
#: The taught joint range is found within this fraction of the true one, plus
#: :data:`RANGE_ABS_TOL` (m for prismatic kinds, rad for revolute ones).
RANGE_REL_TOL = 0.15
RANGE_ABS_TOL = {"prismatic": 0.02, "revolute": float(np.radians(3.0))}

#: Seed streams of the kit's tracks, one per purpose (see :func:`kit_track`).
_PURPOSES = {
    "round_trip": 1,
    "selected": 2,
    "kind_fit": 3,
    "json": 4,
    "neighbour": 5,
    "own": 6,
    "whole": 7,
}


class CaseFailures(AssertionError):
    """A kit test failed in too many of its cases.  ``causes`` names what went wrong in them:
    ``"kind"`` (another kind won), ``"none"`` (no kind fits), ``"range"`` (the kind was
    recognised but its joint range is off the truth).  A subclass can tell a known weakness
    from a new fault by it — and mark the case ``pytest.xfail`` with the weakness named."""

    def __init__(self, message: str, causes: set[str]) -> None:
        super().__init__(message)
        self.causes = frozenset(causes)


class _OneVariant:
    """A registry that offers only ``variant`` of ``kind`` (so that synthetic boards of that
    kind are of that variant); everything else is the wrapped registry's."""

    def __init__(self, reg: KindRegistry, kind: str, variant: str) -> None:
        self._reg, self._kind, self._variant = reg, kind, variant

    def kinds(self) -> dict[str, KindInfo]:
        kinds = self._reg.kinds()
        kinds[self._kind] = kinds[self._kind].model_copy(update={"variants": [self._variant]})
        return kinds

    def __getattr__(self, name: str) -> Any:
        return getattr(self._reg, name)


def kit_track(
    kind: str,
    variant: str,
    case: int,
    *,
    registry: KindRegistry,
    purpose: str = "whole",
    clean: bool = False,
) -> SyntheticTrack:
    """The synthetic track the kit fits for case ``case`` of ``kind``'s ``variant``.

    ``purpose`` is the kit's seed stream (the name of a test's tracks, e.g. ``"neighbour"`` or
    ``"whole"``, quoted in its failure messages).  ``clean`` makes the handling phase alone
    with 1-2 mm noise and no outliers (the round trips); otherwise a whole teaching track
    (approach, insertion, handling, release, return) with :data:`TEACHING_NOISE` and
    :data:`TEACHING_OUTLIERS`.  To look at a failing case::

        st = kit_track("drawer", "default", 3, registry=get_plugin_manager(), purpose="neighbour")
    """
    seed = (_PURPOSES[purpose], zlib.crc32(kind.encode()), zlib.crc32(variant.encode()), case)
    reg = cast(KindRegistry, _OneVariant(registry, kind, variant))
    if clean:
        noise = 0.001 if purpose == "round_trip" else 0.002
        return synthetic_track(
            kind,
            np.random.default_rng(seed),
            noise=noise,
            outliers=0.0,
            free_motion=False,
            registry=reg,
        )
    return synthetic_track(
        kind,
        np.random.default_rng(seed),
        noise=TEACHING_NOISE,
        outliers=TEACHING_OUTLIERS,
        free_motion=True,
        registry=reg,
    )


def _cycle(variants: list[str], n: int) -> Iterator[tuple[int, str]]:
    """``(case, variant)`` for ``n`` cases, cycling through the variants."""
    for case in range(n):
        yield case, variants[case % len(variants)]


def _fit_as_taught(
    st: SyntheticTrack, reg: KindRegistry, *, gripper: bool
) -> tuple[TrackAnalysis | None, str]:
    """Every installed kind fitted to ``st`` as a teaching session records it (positions, times,
    hand orientations and, if ``gripper``, the finger opening): the analysis, or None and why
    no kind explains it."""
    try:
        an = analyse_track(
            st.positions,
            times=st.times,
            orientations=st.orientations,
            gripper=st.gripper if gripper else None,
            registry=reg,
        )
    except NoKindFits as exc:
        return None, f"no kind fits ({exc})"
    return an, ""


def _scores(an: TrackAnalysis, *kinds: str) -> str:
    """The named kinds' scores (lower wins) and rejections in one analysis, for messages."""
    out = []
    for k in kinds:
        c = next((c for c in an.candidates if c.kind == k), None)
        if c is None:
            out.append(f"{k!r}: no fit ({an.failed.get(k, 'not fitted')})")
        else:
            out.append(
                f"{k!r} scored {c.score:.1f}" + (f" (rejected: {c.reason})" if c.reason else "")
            )
    return ", ".join(out)


def _range_error(art: Articulation, truth: Articulation) -> tuple[bool, str]:
    """Whether ``art``'s joint range is close to ``truth``'s, and both in words."""
    span, true_span = art.q_range[1] - art.q_range[0], truth.q_range[1] - truth.q_range[0]
    tol = RANGE_REL_TOL * true_span + RANGE_ABS_TOL[truth.joint_type]
    unit = "rad" if truth.joint_type == "revolute" else "m"
    return abs(span - true_span) <= tol, f"range {span:.3f} {unit}, true {true_span:.3f} {unit}"


class KindPluginSuite:
    """Tests every kind plugin must pass.  Set ``kind`` and ``plugin`` in the subclass.

    Variant-dependent tests run for every variant the kind declares (``KindInfo.variants``).
    The neighbourhood tests (:meth:`test_leaves_the_other_kinds_tracks_alone`,
    :meth:`test_own_tracks_are_recognised_among_the_installed_kinds`) and
    :meth:`test_whole_tracks_without_gripper` fit whole teaching tracks with every installed
    kind: their thresholds are the module's constants (:data:`MAX_TAKEN` of
    :data:`NEIGHBOUR_CASES`, :data:`MIN_RECOGNISED` of :data:`OWN_CASES`).
    """

    kind: ClassVar[str] = ""
    plugin: ClassVar[ModuleType | Any] = None
    #: random cases per round-trip test and variant
    cases: ClassVar[int] = 5

    # ------------------------------------------------------------------ fixtures

    @pytest.fixture
    def registry(self) -> KindRegistry:
        """The plugin registered alone, strict: any fault fails the test."""
        reg = get_plugin_manager(strict=True, entrypoints=False)
        assert reg.register(self.plugin, f"conformance-{self.kind}")
        return reg

    @pytest.fixture
    def boards(self, registry: KindRegistry) -> list[BoardGeometry]:
        """A closed board of each variant of the kind."""
        return [
            BoardGeometry(width=0.5, height=0.4, handle=(0.15, 0.0), variant=v)
            for v in registry.kinds()[self.kind].variants
        ]

    @pytest.fixture
    def board(self, boards: list[BoardGeometry]) -> BoardGeometry:
        """The board of the default (first) variant."""
        return boards[0]

    def installed_registry(self) -> KindRegistry:
        """Every installed kind (entry points, restricted by ``IMFURN_PLUGINS``) with the
        plugin's kind among them: registered here when it is not installed."""
        reg = get_plugin_manager()
        if self.kind not in reg.kinds():
            assert reg.register(self.plugin, f"conformance-{self.kind}"), (
                f"the plugin under test could not be registered beside the installed kinds: "
                f"{[(s.name, s.reason) for s in reg.statuses() if s.status != 'ok']}"
            )
        return reg

    def _variants(self, reg: KindRegistry) -> list[str]:
        return reg.kinds()[self.kind].variants

    def _assert_no_fault(self, reg: KindRegistry, what: str) -> None:
        name = reg.owner(self.kind)
        status = {s.name: s for s in reg.statuses()}.get(name)
        assert status is None or status.status == "ok", (
            f"plugin {name!r} of kind {self.kind!r} failed while fitting {what}: "
            f"{status.reason}.  Every hook must answer (None for kinds that are not yours) "
            "without raising, for any track."
        )

    # ------------------------------------------------------------------ description

    def test_declares_the_kind(self, registry: KindRegistry) -> None:
        kinds = registry.kinds()
        assert self.kind in kinds
        info = kinds[self.kind]
        assert isinstance(info, KindInfo)
        assert info.description and info.motion
        assert info.variants, "at least one variant"

    def test_kind_info_json_round_trip(self, registry: KindRegistry) -> None:
        info = registry.kinds()[self.kind]
        assert KindInfo.model_validate_json(info.model_dump_json()) == info

    # ------------------------------------------------------------------ foreign kinds

    def test_answers_none_for_foreign_kinds(self, boards: list[BoardGeometry]) -> None:
        foreign = "not_" + self.kind
        track = Track(
            np.zeros((5, 3)), np.array([0.0, 0.0, 1.0]), 0.01, 0.001, np.random.default_rng(0)
        )
        assert self.plugin.imfurn_fit(kind=foreign, track=track) is None
        for board in boards:
            assert self.plugin.imfurn_articulation_for_board(kind=foreign, board=board) is None
            art = self.plugin.imfurn_articulation_for_board(kind=self.kind, board=board)
            other = Articulation.model_validate(art).model_copy(update={"kind": foreign})
            assert self.plugin.imfurn_board_motion(articulation=other, q=0.1) is None

    # ------------------------------------------------------------------ board motion

    def test_board_motion_at_zero_is_identity(
        self, registry: KindRegistry, boards: list[BoardGeometry]
    ) -> None:
        for board in boards:
            art = registry.articulation_for_board(self.kind, board)
            assert np.allclose(registry.board_motion(art, 0.0), np.eye(4), atol=1e-12), (
                f"variant {board.variant!r}: D(0) is not the identity"
            )

    def test_board_motion_is_rigid_and_continuous(
        self, registry: KindRegistry, boards: list[BoardGeometry]
    ) -> None:
        for board in boards:
            v = f"variant {board.variant!r}"
            art = registry.articulation_for_board(self.kind, board)
            lo, hi = art.q_range
            qs = np.linspace(lo, hi, 101)
            Ds = np.array([registry.board_motion(art, float(q)) for q in qs])
            R = Ds[:, :3, :3]
            assert np.allclose(R @ R.transpose(0, 2, 1), np.eye(3), atol=1e-9), v
            assert np.allclose(np.linalg.det(R), 1.0, atol=1e-9), v
            assert np.allclose(Ds[:, 3], [0, 0, 0, 1]), v
            # a corner of the board moves by a bounded amount per step: no jumps
            corner = np.array([0.0, board.width / 2, board.height / 2, 1.0])
            path = Ds @ corner
            steps = np.linalg.norm(np.diff(path[:, :3], axis=0), axis=1)
            assert steps.max() < 5 * max(np.median(steps), 1e-6), f"{v}: the board jumps"

    def test_board_opens_outward(self, registry: KindRegistry, boards: list[BoardGeometry]) -> None:
        """At a positive opening the grasp moves away from the closed board (x ≥ 0 side) or
        along it; it never enters the carcass (x < 0) by more than a few millimetres —
        for every variant."""
        for board in boards:
            art = registry.articulation_for_board(self.kind, board)
            grasp = np.array([0.03, *board.handle, 1.0])
            for q in np.linspace(*art.q_range, 11)[1:]:
                p = registry.board_motion(art, float(q)) @ grasp
                assert p[0] > -0.005, (
                    f"variant {board.variant!r}: at q={q:.3f} the grasp is {-p[0]:.3f} m "
                    "inside the carcass"
                )

    # ------------------------------------------------------------------ fitting

    def _round_trip(
        self, registry: KindRegistry, variant: str, case: int
    ) -> tuple[SyntheticTrack, Articulation]:
        st = kit_track(
            self.kind, variant, case, registry=registry, purpose="round_trip", clean=True
        )
        art = analyse_track(
            st.positions, approach=st.approach, kind=self.kind, registry=registry
        ).articulation
        return st, art

    def test_fit_recovers_ground_truth(self, registry: KindRegistry) -> None:
        """Clean handling phases of every variant, fitted as the kind alone: the joint, its
        axis, hinge and radius (revolute) and range are the truth's."""
        for variant in self._variants(registry):
            for case in range(self.cases):
                st, art = self._round_trip(registry, variant, case)
                truth = st.truth
                where = f"variant {variant!r}, kit_track case {case} (purpose 'round_trip')"
                assert art.kind == self.kind, where
                assert art.joint_type == truth.joint_type, where
                err = np.degrees(angle_between(art.axis, truth.axis))
                assert np.degrees(axis_angle_to(art.axis, truth.axis)) < DIRECTION_TOL_DEG, (
                    f"{where}: the axis is {err:.1f}° off the truth"
                )
                if truth.joint_type == "revolute":
                    assert err < DIRECTION_TOL_DEG, f"{where}: the axis is {err:.1f}° off"
                    d = art.origin - truth.origin
                    d -= (d @ truth.axis) * truth.axis
                    assert np.linalg.norm(d) < POSITION_TOL, (
                        f"{where}: the hinge is {np.linalg.norm(d):.3f} m off the truth"
                    )
                    assert abs(float(art.radius) - float(st.radius)) < RADIUS_TOL, (
                        f"{where}: radius {art.radius:.3f} m, true {st.radius:.3f} m"
                    )
                else:
                    # the taught motion's direction, sign included
                    assert err < DIRECTION_TOL_DEG, (
                        f"{where}: the motion is {err:.1f}° off the truth (sign included)"
                    )
                assert art.q_range[1] > 0.5 * truth.q_range[1], (
                    f"{where}: range {art.q_range[1]:.3f}, true {truth.q_range[1]:.3f}"
                )

    def test_fit_is_selected_among_all_installed_kinds(self) -> None:
        """Clean handling phases of every variant, fitted with every installed kind: the
        kind is selected."""
        reg = self.installed_registry()
        for variant in self._variants(reg):
            for case in range(self.cases):
                st = kit_track(
                    self.kind, variant, case, registry=reg, purpose="selected", clean=True
                )
                an = analyse_track(st.positions, approach=st.approach, registry=reg)
                assert an.articulation.kind == self.kind, (
                    f"variant {variant!r}, kit_track case {case} (purpose 'selected'): "
                    f"{an.articulation.kind!r} was selected; "
                    f"{_scores(an, self.kind, an.articulation.kind)}"
                )

    def test_fit_returns_a_kind_fit_with_every_sample(self, registry: KindRegistry) -> None:
        for variant in self._variants(registry):
            st = kit_track(self.kind, variant, 0, registry=registry, purpose="kind_fit", clean=True)
            track = Track(
                st.positions,
                np.array([0.0, 0.0, 1.0]),
                0.01,
                0.002,
                np.random.default_rng(0),
                approach=st.approach,
                approach_confidence=1.0,
            )
            fit = self.plugin.imfurn_fit(kind=self.kind, track=track)
            assert isinstance(fit, KindFit), f"variant {variant!r}: {type(fit).__name__}"
            assert np.shape(fit.residuals) == (track.n,)
            assert np.shape(fit.q) == (track.n,)
            assert np.all(np.isfinite(fit.residuals)) and np.all(np.isfinite(fit.q))
            assert fit.reason is None, f"variant {variant!r}: {fit.reason}"

    def test_articulation_json_round_trip(self, registry: KindRegistry) -> None:
        for variant in self._variants(registry):
            st = kit_track(self.kind, variant, 0, registry=registry, purpose="json", clean=True)
            art = analyse_track(
                st.positions, approach=st.approach, kind=self.kind, registry=registry
            ).articulation
            back = Articulation.model_validate_json(art.model_dump_json())
            assert back.kind == art.kind
            assert np.allclose(back.axis, art.axis) and np.allclose(back.origin, art.origin)
            assert back.q_range == pytest.approx(art.q_range)

    # ------------------------------------------------------------------ the neighbourhood

    def test_leaves_the_other_kinds_tracks_alone(self) -> None:
        """With the plugin installed beside the other installed kinds, whole teaching tracks of
        each *other* kind (:data:`NEIGHBOUR_CASES` per kind, cycling through its variants;
        positions, times and hand orientations as a session records them) are fitted with
        every kind, once with the gripper signal (the handling phase known: the selection
        alone is tested) and once without (the handling phase found from the motion, where
        a greedy fit can also pull the segmentation its way).  The plugin's kind may take at
        most :data:`MAX_TAKEN` of each kind's tracks (a track counts once, taken either
        way).  Skipped when no other kind is installed."""
        reg = self.installed_registry()
        others = {k: i for k, i in reg.kinds().items() if k != self.kind}
        if not others:
            pytest.skip(
                "no other kind is installed: install the built-in kinds (imfurn-drawer, "
                "imfurn-sliding-door, imfurn-rotating-door) to test the neighbourhood"
            )
        taken: dict[str, list[str]] = {}
        for other, info in others.items():
            for case, variant in _cycle(info.variants, NEIGHBOUR_CASES):
                st = kit_track(other, variant, case, registry=reg, purpose="neighbour")
                for gripper in (True, False):
                    an, _ = _fit_as_taught(st, reg, gripper=gripper)
                    if an is not None and an.articulation.kind == self.kind:
                        taken.setdefault(other, []).append(
                            f"kit_track({other!r}, {variant!r}, {case}, purpose='neighbour') "
                            f"{'with' if gripper else 'without'} the gripper signal: "
                            + _scores(an, self.kind, other)
                        )
                        break  # a track is taken once
        self._assert_no_fault(reg, "the other kinds' tracks")
        too_many = {k: v for k, v in taken.items() if len(v) > MAX_TAKEN}
        assert not too_many, (
            f"kind {self.kind!r} takes the other kinds' furniture: "
            + "; ".join(f"{len(v)} of {NEIGHBOUR_CASES} {k!r} tracks" for k, v in too_many.items())
            + f" were selected as {self.kind!r} (at most {MAX_TAKEN} of {NEIGHBOUR_CASES} "
            f"allowed).  With your plugin installed, users' furniture of those kinds would be "
            f"modelled as {self.kind!r}.  First taken (rebuild with imfurn.testing.kit_track): "
            + " | ".join(v[0] for v in too_many.values())
            + ".  Lower scores win: reject in imfurn_fit the motions your kind cannot make "
            "(set KindFit.reason), report your fit's real number of free parameters "
            "(KindFit.n_params) and keep KindFit.log_prior a modest log-probability (a few "
            "units, never a bonus that outweighs the evidence)."
        )

    def test_own_tracks_are_recognised_among_the_installed_kinds(self) -> None:
        """The other way round: whole teaching tracks of the plugin's kind (:data:`OWN_CASES`
        per variant, with the gripper signal), fitted with every installed kind, are
        recognised as the kind in at least :data:`MIN_RECOGNISED` cases per variant."""
        reg = self.installed_registry()
        for variant in self._variants(reg):
            misses = []
            for case in range(OWN_CASES):
                st = kit_track(self.kind, variant, case, registry=reg, purpose="own")
                an, why = _fit_as_taught(st, reg, gripper=True)
                if an is None:
                    misses.append(f"case {case}: {why}")
                elif an.articulation.kind != self.kind:
                    got = an.articulation.kind
                    misses.append(f"case {case}: {got!r} won; {_scores(an, self.kind, got)}")
            self._assert_no_fault(reg, f"its own {variant!r} tracks")
            assert OWN_CASES - len(misses) >= MIN_RECOGNISED, (
                f"only {OWN_CASES - len(misses)} of {OWN_CASES} whole {self.kind!r} teaching "
                f"tracks of variant {variant!r} (with the gripper signal) were recognised as "
                f"{self.kind!r} among the installed kinds {sorted(reg.kinds())} "
                f"(at least {MIN_RECOGNISED} needed; kit_track(..., purpose='own')): "
                + " | ".join(misses)
                + ".  When another kind wins, its fit explains your kind's motion as well as "
                "yours at fewer parameters or a higher prior: check your residuals, n_params "
                "and log_prior; when no kind fits, your fit rejected its own kind's motion "
                "(see the reason)."
            )

    # ------------------------------------------------------------------ whole tracks

    def test_whole_tracks_without_gripper(self) -> None:
        """Whole teaching tracks of the plugin's kind — approach, insertion, handling, release
        and return — with positions, times and hand orientations but no gripper signal, so
        that the handling phase must be found from the motion (:data:`OWN_CASES` per
        variant, fitted with every installed kind): in at least :data:`MIN_RECOGNISED` cases
        per variant the kind is selected and the joint range is within
        :data:`RANGE_REL_TOL` (plus :data:`RANGE_ABS_TOL`) of the truth."""
        reg = self.installed_registry()
        failures: list[str] = []
        all_causes: set[str] = set()
        for variant in self._variants(reg):
            misses = []
            causes = set()
            for case in range(OWN_CASES):
                st = kit_track(self.kind, variant, case, registry=reg, purpose="whole")
                an, why = _fit_as_taught(st, reg, gripper=False)
                if an is None:
                    misses.append(f"case {case}: {why}")
                    causes.add("none")
                    continue
                art = an.articulation
                ok, words = _range_error(art, st.truth)
                causes.add("kind" if art.kind != self.kind else "range" if not ok else "")
                if art.kind != self.kind:
                    misses.append(
                        f"case {case}: {art.kind!r} won; {_scores(an, self.kind, art.kind)}"
                    )
                elif not ok:
                    misses.append(
                        f"case {case}: {words} (handling phase found at samples "
                        f"{an.phases.handle}, true {st.phases.handle})"
                    )
            self._assert_no_fault(reg, f"whole {variant!r} tracks")
            if OWN_CASES - len(misses) >= MIN_RECOGNISED:
                continue
            all_causes |= causes - {""}
            failures.append(
                f"only {OWN_CASES - len(misses)} of {OWN_CASES} whole {self.kind!r} teaching "
                f"tracks of variant {variant!r} without a gripper signal were recognised as "
                f"{self.kind!r} with the joint range within {RANGE_REL_TOL:.0%} of the truth "
                f"(at least {MIN_RECOGNISED} needed; kit_track(..., purpose='whole')): "
                + " | ".join(misses)
            )
        if failures:
            raise CaseFailures(
                ".  ".join(failures)
                + ".  Without the gripper the core finds the handling phase as the longest "
                "stretch some kind's fit explains: your imfurn_fit must also answer for tracks "
                "that include free motion (residuals large off the constraint, q growing "
                "with the opening) and reject, not bend, what your kind cannot do.",
                all_causes,
            )
