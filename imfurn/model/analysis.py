"""From a hand track to an articulation: validation, segmentation, every kind's fit, selection.

In: hand positions ``(N, 3)`` in metres in one frame of the caller's choice (the track frame),
optionally times, hand orientations and the gripper opening, and ``up`` in that frame.  Out: the
selected :class:`~imfurn.models.Articulation` in the track frame (:func:`fit_track`), or the
whole :class:`TrackAnalysis` (:func:`analyse_track`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from imfurn._types import Vec3
from imfurn.errors import NoKindFits
from imfurn.geometry import horizontal_unit, local_noise
from imfurn.model.inputs import MAX_SAMPLES, TrackInput, check_track_input, read_only
from imfurn.model.segmentation import (
    PHASE_TRIM_FRACTION,
    grasp_index,
    grasp_start,
    handle_from_constraint,
    handle_from_gripper,
    handle_from_phases,
    insertion_direction,
    lightly_smoothed,
    moved_along,
    phases_from_handle,
    returns_to_start,
    robust_smoothed,
    trim_ends,
)
from imfurn.model.turning import TURN_SAMPLES, grip_approach, turn_log_likelihoods
from imfurn.models import Articulation, Phases
from imfurn.plugin.primitives import shared_fits
from imfurn.plugin.registry import KindRegistry, default_registry, kind_rng
from imfurn.plugin.scoring import (
    MIN_HANDLE_SAMPLES,
    KindFit,
    ScoredFit,
    Track,
    checked_fit,
    effective_fraction,
    inlier_threshold,
    score_fit,
    select,
    shared_sigma,
)

__all__ = [
    "APPROACH_CONFIDENCE",
    "APPROACH_SIGMA_DEG",
    "MAX_SAMPLES",
    "MAX_SEGMENTATION_NOISE",
    "TURN_SAMPLES",
    "TrackAnalysis",
    "analyse_track",
    "fit_track",
]

#: Cap (m) on the noise behind the inlier threshold: a hand on a handle stays this close to the
#: constraint, however much free motion or outliers inflate the local estimate.
MAX_SEGMENTATION_NOISE = 0.008
#: How far each source of the approach direction is trusted (1 = given by the caller).
#: Hard limits on directions apply from 0.5 up; below, priors are soft.
APPROACH_CONFIDENCE = {
    "given": 1.0,
    "orientations": 0.8,
    "insertion": 0.45,
    "approach phase": 0.4,
}
#: How far (degrees, 1 σ) each source of the approach may be off the board's normal: a caller
#: knows the furniture's pose; a gripper closed on a handle sits square to the board within a
#: degree or two; the direction of the insertion is a person's.
APPROACH_SIGMA_DEG = {"given": 1.0, "orientations": 1.5, "insertion": 5.0, "approach phase": 5.0}


@dataclass(frozen=True)
class TrackAnalysis:
    """Everything :func:`analyse_track` found: the selected articulation, every kind's scored
    fit (best first), the phases, where the approach direction came from, and the kinds whose
    plugin gave no usable answer (kind → why)."""

    articulation: Articulation
    candidates: list[ScoredFit]
    phases: Phases
    approach_source: str
    track: Track
    failed: dict[str, str] = field(default_factory=dict)


def fit_track(
    positions: object,
    *,
    times: object | None = None,
    orientations: object | None = None,
    up: Sequence[float] = (0.0, 0.0, 1.0),
    approach: Sequence[float] | None = None,
    kind: str | None = None,
    gripper: object | None = None,
    seed: int = 0,
    registry: KindRegistry | None = None,
    source: str = "track",
) -> Articulation:
    """Fit a hand track and return the articulation of the furniture it opened.

    ``positions`` (N, 3) in metres, finite and within :data:`MAX_COORDINATE` of the origin,
    :data:`~imfurn.plugin.scoring.MIN_HANDLE_SAMPLES` to :data:`MAX_SAMPLES` of them; ``times`` (N,)
    seconds, increasing; ``orientations`` (N, 4)
    quaternions ``x, y, z, w`` of the hand (its z axis the approach direction); ``up`` the
    gravity-up direction of the track's frame; ``approach`` the direction in which the hand
    approached the furniture (into it) — inferred when not given; ``kind`` restricts the fit to one
    kind; ``gripper`` (N,) finger opening in metres, used to find the handling phase.  When the
    track holds more than the handling phase it is segmented first.  ``source`` names the input in
    error messages.

    Raises :class:`~imfurn.errors.InputError` for malformed input and
    :class:`~imfurn.errors.NoKindFits` when no kind explains the motion (a kind whose plugin
    fails is one of its candidates, with the plugin's fault as the reason).
    """
    return analyse_track(
        positions,
        times=times,
        orientations=orientations,
        up=up,
        approach=approach,
        kind=kind,
        gripper=gripper,
        seed=seed,
        registry=registry,
        source=source,
    ).articulation


@shared_fits()
def analyse_track(
    positions: object,
    *,
    times: object | None = None,
    orientations: object | None = None,
    up: Sequence[float] = (0.0, 0.0, 1.0),
    approach: Sequence[float] | None = None,
    kind: str | None = None,
    gripper: object | None = None,
    seed: int = 0,
    registry: KindRegistry | None = None,
    source: str = "track",
) -> TrackAnalysis:
    """Like :func:`fit_track`, returning the full :class:`TrackAnalysis`."""
    reg = registry or default_registry()
    track_input = check_track_input(
        positions,
        times=times,
        orientations=orientations,
        gripper=gripper,
        up=up,
        approach=approach,
        seed=seed,
        kind=kind,
        source=source,
    )
    fitter = _TrackFitter(reg, _kinds_to_fit(reg, kind), track_input, seed, forced=kind is not None)
    span = fitter.handling_span()
    found = fitter.attempt(*span)
    if fitter.whole:
        found = fitter.guarded(found, released=span[1] < track_input.n)
    phases = phases_from_handle(track_input.positions, found.start, found.stop)
    final = fitter.withgrip_approach(found)
    best = select(final.scored, final.failed)
    return TrackAnalysis(
        best.articulation, final.scored, phases, final.approach_source, final.track, final.failed
    )


def _kinds_to_fit(reg: KindRegistry, kind: str | None) -> list[str]:
    """``[kind]``, or every registered kind; UnknownKind (listing the known ones) for a kind no
    plugin declares, NoKindFits when none is registered."""
    kinds = [kind] if kind is not None else list(reg.kinds())
    for k in kinds:
        reg.owner(k)  # UnknownKind with the known ones listed
    if not kinds:
        raise NoKindFits("no furniture kind is registered: install a kind plugin")
    return kinds


@dataclass(frozen=True)
class _Attempt:
    """The fits of one candidate handling phase ``[start, stop)``, best first."""

    scored: list[ScoredFit]
    track: Track
    start: int
    stop: int
    approach_source: str
    failed: dict[str, str]


class _TrackFitter:
    """Every kind's fit to candidate handling phases of one validated track, each phase fitted
    once (the segmentation asks about the same phase more than once)."""

    def __init__(
        self,
        reg: KindRegistry,
        kinds: list[str],
        track_input: TrackInput,
        seed: int,
        *,
        forced: bool,
    ) -> None:
        self.reg = reg
        self.kinds = kinds
        self.input = track_input
        self.seed = seed
        self.forced = forced
        self.trim_fraction = 0.2 if returns_to_start(track_input.positions) else 0.1
        self._attempts: dict[tuple[int, int], _Attempt] = {}
        self._smoothed = robust_smoothed(track_input.positions)
        self._light = lightly_smoothed(track_input.positions)
        #: the spans fitted run from the grasp to the release (teaching-track phases), and the
        #: first sample after the grasp (where the insertion, and so the approach, ends)
        self.whole = False
        self.grasp: int | None = None

    def fit_span(
        self, start: int, stop: int, approach: Vec3 | None, approach_source: str
    ) -> _Attempt:
        """Every kind fitted to the samples ``[start, stop)`` with the given approach: all the
        scored fits, plausible ones first and each group best first, the :class:`Track` they
        were fitted to, and the kinds whose plugin failed (kind → why; they are left out of the
        scores, so they change no other kind's)."""
        track = _span_track(self.input, start, stop, approach, approach_source, self.seed)
        fits: dict[str, KindFit] = {}
        failed: dict[str, str] = {}
        for k in self.kinds:
            f, why = _fit(self.reg, k, track)
            if f is not None:
                fits[k] = f
            else:
                failed[k] = why or "no fit"
        scored = _score_fits(self.reg, fits, failed, track, self.forced, self.whole)
        return _Attempt(scored, track, start, stop, approach_source, failed)

    def _fit(self, start: int, stop: int) -> _Attempt:
        """:meth:`fit_span` with the approach as found for the phase starting at ``start``."""
        # the insertion ends at the grasp found by the phases, wherever the span was trimmed
        at = start if self.grasp is None else self.grasp
        approach, approach_source = _approach(self.input, at)
        if approach_source == "approach phase" and self.grasp is not None:
            approach_source = "insertion"  # into the grasp the phases found: a real insertion
        return self.fit_span(start, stop, approach, approach_source)

    def attempt(self, s0: int, e0: int) -> _Attempt:
        """The final fit of a handling phase ``[s0, e0)``: every kind with the approach as found
        for it and the hand's turning; then stray samples at its ends (the last of the
        insertion, the first of the release) that the best fit calls outliers are dropped and
        it is fitted once more."""
        if (s0, e0) in self._attempts:
            return self._attempts[(s0, e0)]
        s, e = (s0, e0) if e0 - s0 >= 3 else (0, self.input.n)
        found = self._fit(s, e)
        a0, b0 = trim_ends(found.scored[0].inliers, self.trim_fraction)
        # trimming must not leave too short a handling phase to be judged
        if (a0, b0) != (0, e - s) and b0 - a0 >= max(4, MIN_HANDLE_SAMPLES):
            found = self._fit(s + a0, s + b0)
        self._attempts[(s0, e0)] = found
        return found

    def handling_span(self) -> tuple[int, int]:
        """The handling phase ``[start, stop)``: the gripper's closed run when recorded, else
        the longest stretch some kind's constraint explains
        (:func:`~imfurn.model.segmentation.handle_from_constraint`)."""
        inp = self.input
        span = handle_from_gripper(inp.gripper) if inp.gripper is not None else None
        if span is not None:
            return span
        # free motion inflates the local noise estimate; a hand on a handle stays closer
        seg_noise = min(local_noise(inp.positions), MAX_SEGMENTATION_NOISE)
        whole = Track(
            inp.positions,
            inp.up,
            inlier_threshold(seg_noise),
            seg_noise,
            np.random.default_rng(self.seed),
        )

        def candidates(_: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
            out = []
            for k in self.kinds:
                f = _fit(self.reg, k, whole)[0]
                if f is not None:
                    out.append((f.residuals < whole.threshold, f.q * f.scale))
            return out

        def plausible(a0: int, b0: int) -> bool:
            return any(sf.reason is None for sf in self.attempt(a0, b0).scored)

        if returns_to_start(inp.positions):
            grasp = grasp_index(inp.positions, inp.up, inp.approach)
            trim, self.trim_fraction = self.trim_fraction, PHASE_TRIM_FRACTION
            self.whole = True
            self.grasp = None if grasp is None else grasp_start(inp.positions, grasp)
            span = handle_from_phases(
                inp.positions, inp.up, self.accepted, inp.approach, grasp=grasp
            )
            if span is not None:
                return span
            self.trim_fraction, self.whole, self.grasp = trim, False, None
            self._attempts.clear()
        return handle_from_constraint(inp.positions, candidates, plausible, noise=seg_noise)

    def accepted(self, a0: int, b0: int) -> tuple[int, int, np.ndarray, str] | None:
        """The final fit of the handling phase ``[a0, b0)`` (:meth:`attempt`): the span it was
        fitted to (trimmed at its ends) and the joint coordinate of its best plausible kind in
        metres of hand travel (interpolated between inliers at outliers), and that kind.  None
        when no kind is plausible, when the hand goes on along the kind's motion after the span
        (:meth:`_continues`), or when the kind's travel is less than
        :data:`~imfurn.model.segmentation.MIN_EFFICIENCY` of the hand's path
        (:func:`~imfurn.model.segmentation.moved_along`)."""
        found = self.attempt(a0, b0)
        best = next((sf for sf in found.scored if sf.reason is None), None)
        if best is None or best.q is None or self._guard(found, best) is not None:
            return None
        q, inl = _travel(best)
        idx = np.arange(len(q))
        bridged = np.interp(idx, idx[inl], q[inl])  # outliers bridged
        return found.start, found.stop, bridged, best.kind

    def _guard(self, found: _Attempt, sf: ScoredFit, *, final: bool = False) -> str | None:
        """Why the plausible fit ``sf`` of a stretch from grasp to release is still no handling
        phase, or None: the hand goes on along the kind's motion after it (:meth:`_continues`),
        or the kind's net travel is less than
        :data:`~imfurn.model.segmentation.MIN_EFFICIENCY` of the hand's path
        (:func:`~imfurn.model.segmentation.moved_along`)."""
        if sf.q is None:
            return None
        if not final and self._continues(found, sf.kind):
            return "the hand goes on along this motion after the release: a piece of a longer one"
        q, inl = _travel(sf)
        if not moved_along(q[inl], self._light[found.start : found.stop][inl], net=True):
            return "the hand went about the handle more than along this motion"
        return None

    def guarded(self, found: _Attempt, *, released: bool = True) -> _Attempt:
        """``found`` with every plausible fit that fails :meth:`_guard` rejected for its reason:
        the final fit of a teaching track whose phases no kind explained whole (the
        segmentation then returns the stretch so that every kind says why).  ``released``:
        False when the hand never let go after the grasp (the stretch runs to the track's end,
        return included), which no kind explains."""
        never = "the hand never lets go after the grasp: no release before the return"
        scored = [
            sf
            if sf.reason is not None
            else replace(sf, reason=self._guard(found, sf, final=True) if released else never)
            for sf in found.scored
        ]
        scored.sort(key=lambda sf: (sf.reason is not None, sf.score))
        return replace(found, scored=scored)

    def _continues(self, found: _Attempt, kind: str) -> bool:
        """Whether the hand goes on along ``kind``'s motion after the end of ``found``, by
        more than a retreat: then the stretch is a piece of a longer motion, not a handling
        phase ending at the release.  The samples until the hand is :data:`CONTINUE_PATH` m
        from where the stretch ends are fitted with the stretch: they go on along it when at
        least :data:`CONTINUE_INLIERS` of them are inliers and they carry the joint on by more
        than :data:`CONTINUE_TRAVEL` m."""
        S = self._smoothed
        s, e = found.start, found.stop
        away = np.flatnonzero(np.linalg.norm(S[e:] - S[e - 1], axis=1) >= CONTINUE_PATH)
        stop = e + int(away[0]) + 1 if len(away) else self.input.n
        if stop - e < 3:
            return False
        track = _span_track(
            self.input, s, stop, found.track.approach, found.approach_source, self.seed
        )
        fit = _fit(self.reg, kind, track)[0]
        if fit is None:
            return False
        tail = slice(e - s, stop - s)
        inl = fit.residuals[tail] < track.threshold
        if inl.mean() < CONTINUE_INLIERS:
            return False
        q = fit.q * fit.scale
        head = q[: e - s][fit.residuals[: e - s] < track.threshold]
        reach = float(np.max(head)) if len(head) else float(q[e - s - 1])
        return float(np.median(q[tail][inl][-3:])) - reach > CONTINUE_TRAVEL

    def withgrip_approach(self, found: _Attempt) -> _Attempt:
        """``found`` refitted with the approach from the grip over the whole handling phase
        (the hand's rotations carried back to the closed board by the selected kind's motion)
        when the approach came from the orientations: a better normal for the kinds' priors and
        the furniture frame than the first samples alone."""
        if found.approach_source != "orientations":
            return found
        best = select(found.scored, found.failed)
        v = grip_approach(self.reg, best, found.track)
        track_approach = found.track.approach
        if v is None or track_approach is None or v @ track_approach >= 1.0 - 1e-10:
            return found
        return self.fit_span(found.start, found.stop, read_only(v), found.approach_source)


def _travel(sf: ScoredFit) -> tuple[np.ndarray, np.ndarray]:
    """The joint coordinate of a scored fit in metres of hand travel, and its inliers (all
    samples when it has fewer than two)."""
    assert sf.q is not None
    art = sf.articulation
    scale = art.radius if art.joint_type == "revolute" else 1.0
    q = sf.q * float(scale or 1.0)
    inl = sf.inliers if sf.inliers.sum() >= 2 else np.ones(len(q), dtype=bool)
    return q, inl


def _span_track(
    track_input: TrackInput,
    s: int,
    e: int,
    approach: Vec3 | None,
    approach_source: str,
    seed: int,
) -> Track:
    """The :class:`Track` of the samples ``[s, e)`` that the plugins fit."""
    positions = track_input.positions[s:e]
    noise = min(local_noise(positions), MAX_SEGMENTATION_NOISE)
    times, orientations = track_input.times, track_input.orientations
    return Track(
        positions=positions,
        up=track_input.up,
        threshold=inlier_threshold(noise),
        noise=noise,
        rng=np.random.default_rng(seed),
        times=None if times is None else times[s:e],
        orientations=None if orientations is None else orientations[s:e],
        approach=approach,
        approach_confidence=APPROACH_CONFIDENCE.get(approach_source, 0.0),
        approach_sigma_deg=APPROACH_SIGMA_DEG.get(approach_source),
    )


def _score_fits(
    reg: KindRegistry,
    fits: dict[str, KindFit],
    failed: dict[str, str],
    track: Track,
    forced: bool,
    whole: bool = False,
) -> list[ScoredFit]:
    """The scored fits, plausible ones first and each group best first.  A kind without a
    usable board motion cannot be scored on the hand's turning: it joins ``failed`` (updated
    in place) and the others are scored without it."""
    infos = reg.kinds()
    while True:
        if not fits:
            raise NoKindFits(
                "no kind plugin produced a fit (see `imfurn plugins`)", list(failed.items())
            )
        sigma = shared_sigma(list(fits.values()), track.noise)
        indep = effective_fraction(list(fits.values()))
        turn = [0.0] * len(fits)
        if track.orientations is None:
            break
        plain = [score_fit(k, f, track, sigma, independent=indep) for k, f in fits.items()]
        turn, broken = turn_log_likelihoods(reg, plain, fits, track, indep)
        if not broken:
            break
        failed.update(broken)
        fits = {k: f for k, f in fits.items() if k not in broken}
    scored = [
        score_fit(
            k,
            f,
            track,
            sigma,
            infos[k].prior_weight,
            independent=indep,
            turn_ll=t,
            forced=forced,
            whole=whole,
        )
        for (k, f), t in zip(fits.items(), turn, strict=True)
    ]
    scored.sort(key=lambda sf: (sf.reason is not None, sf.score))
    return scored


# ----------------------------------------------------------------------------- helpers

#: A stretch is no handling phase when the hand goes on along its kind's motion after it: over
#: the samples until the hand is CONTINUE_PATH (m) from the stretch's end, by more than
#: CONTINUE_TRAVEL (m) — longer than a retreat after letting go
#: (:data:`~imfurn.model.segmentation.RETREAT`) and what the return may add along a line.
CONTINUE_PATH = 0.3
CONTINUE_TRAVEL = 0.18
#: ... of which at least this fraction are inliers of the fit (gross outliers are the rest).
CONTINUE_INLIERS = 0.6


def _fit(reg: KindRegistry, kind: str, track: Track) -> tuple[KindFit | None, str | None]:
    """The plugin's validated fit of ``kind`` to ``track``, or None and why."""
    joint_type = reg.kinds()[kind].joint_type
    return reg.answer(
        "imfurn_fit",
        kind,
        lambda f: checked_fit(f, track.n, joint_type),
        kind=kind,
        track=replace(track, rng=kind_rng(track.rng, kind)),  # each kind draws from its own
    )


def _approach(track_input: TrackInput, start: int) -> tuple[Vec3 | None, str]:
    """The approach direction (unit, horizontal) for a handling phase from ``start``, and where
    it came from: given by the caller; else the hand's z axis at the grasp (orientations); else
    the insertion (:func:`~imfurn.model.segmentation.insertion_direction`)."""
    if track_input.approach is not None:
        return track_input.approach, "given"
    orientations, up = track_input.orientations, track_input.up
    if orientations is not None:
        k = min(start + 3, len(orientations))
        v = horizontal_unit(orientations[start:k, :, 2].mean(axis=0), up, 0.3)
        if v is not None:
            return v, "orientations"
    if start > 0:
        v = insertion_direction(track_input.positions, start, up)
        if v is not None:
            return v, "approach phase"
    return None, "unknown"
