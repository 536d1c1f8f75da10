"""From a hand track to an articulation: validation, segmentation, kind fits and selection.

:func:`fit_track` is the public entry point for hand tracks from any source (a teaching
session's forward kinematics, motion capture, visual tracking).  Positions are in one frame of the
caller's choice, in metres; ``up`` is the gravity-up direction in that frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np

from imfurn.errors import InputError, NoKindFits, PluginError
from imfurn.geometry import horizontal_unit, local_noise, quat_to_matrix
from imfurn.limits import MAX_COORDINATE, MAX_TIME
from imfurn.model.segmentation import (
    handle_from_constraint,
    handle_from_gripper,
    insertion_direction,
    phases_from_handle,
    returns_to_start,
    trim_ends,
)
from imfurn.models import Articulation, Phases
from imfurn.plugin.primitives import shared_fits
from imfurn.plugin.registry import KindRegistry, default_registry
from imfurn.plugin.scoring import (
    MIN_HANDLE_SAMPLES,
    KindFit,
    ScoredFit,
    Track,
    checked_fit,
    effective_fraction,
    grip,
    inlier_threshold,
    score_fit,
    select,
    shared_sigma,
    turn_log_likelihood,
    turn_sigma,
)

#: Cap (m) on the noise behind the inlier threshold: a hand on a handle stays this close to the
#: constraint, however much free motion or outliers inflate the local estimate.
MAX_SEGMENTATION_NOISE = 0.008
#: How far each source of the approach direction is trusted (1 = given by the caller).
#: Hard limits on directions apply from 0.5 up; below, priors are soft.
APPROACH_CONFIDENCE = {"given": 1.0, "orientations": 0.8, "approach phase": 0.4}
#: How far (degrees, 1 σ) each source of the approach may be off the board's normal: a caller
#: knows the furniture's pose; a gripper closed on a handle sits square to the board within a
#: degree or two; the direction of the insertion is a person's.
APPROACH_SIGMA_DEG = {"given": 1.0, "orientations": 1.5, "approach phase": 5.0}
#: Most samples in one track (a 100 Hz record of a quarter of an hour).
MAX_SAMPLES = 100_000

_A = TypeVar("_A", np.ndarray, None)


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
    P = _positions(positions, source)
    n = len(P)
    T = None if times is None else _times(times, n, source)
    R = None if orientations is None else _orientations(orientations, n, source)
    g = None if gripper is None else _series(gripper, n, source, "gripper", MAX_COORDINATE)
    u = _direction(up, source, "up")
    a = None if approach is None else _direction(approach, source, "approach")
    if a is not None:
        a = a - (a @ u) * u
        if np.linalg.norm(a) < 1e-6:
            raise InputError("must not be parallel to 'up'", source=source, field="approach")
        a = a / np.linalg.norm(a)
    if n < MIN_HANDLE_SAMPLES:
        raise InputError(
            f"needs at least {MIN_HANDLE_SAMPLES} samples (a handling phase), got {n}",
            source=source,
            field="positions",
        )
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise InputError(
            f"expected a non-negative integer, got {seed!r:.40}", source=source, field="seed"
        )
    if kind is not None and not isinstance(kind, str):
        raise InputError(
            f"expected a kind's name, got {type(kind).__name__}", source=source, field="kind"
        )
    # plugins get read-only views: one kind's plugin cannot change another's input
    P, u = _read_only(P), _read_only(u)
    T, R, g, a = _read_only(T), _read_only(R), _read_only(g), _read_only(a)
    kinds = [kind] if kind is not None else list(reg.kinds())
    forced = kind is not None
    for k in kinds:
        reg.owner(k)  # UnknownKind with the known ones listed
    if not kinds:
        raise NoKindFits("no furniture kind is registered: install a kind plugin")
    rng = np.random.default_rng(seed)

    trim_fraction = 0.2 if returns_to_start(P) else 0.1
    attempts: dict[tuple[int, int], _Attempt] = {}

    def attempt(s0: int, e0: int) -> _Attempt:
        """The final fit of a handling phase ``[s0, e0)``: every kind with the approach as found
        for it and the hand's turning; then stray samples at its ends (the last of the
        insertion, the first of the release) that the best fit calls outliers are dropped and
        it is fitted once more."""
        if (s0, e0) in attempts:
            return attempts[(s0, e0)]
        s, e = (s0, e0) if e0 - s0 >= 3 else (0, n)

        def fit(s: int, e: int) -> _Attempt:
            av, src = _approach(a, R, P, s, u)
            scored, track, failed = _fit_span(
                reg, kinds, P, s, e, u, av, src, seed, times=T, orientations=R, forced=forced
            )
            return _Attempt(scored, track, s, e, src, failed)

        found = fit(s, e)
        a0, b0 = trim_ends(found.scored[0].inliers, trim_fraction)
        # trimming must not leave too short a handling phase to be judged
        if (a0, b0) != (0, e - s) and b0 - a0 >= max(4, MIN_HANDLE_SAMPLES):
            found = fit(s + a0, s + b0)
        attempts[(s0, e0)] = found
        return found

    # -- handling phase
    span = handle_from_gripper(g) if g is not None else None
    if span is None:
        # free motion inflates the local noise estimate; a hand on a handle stays closer
        seg_noise = min(local_noise(P), MAX_SEGMENTATION_NOISE)
        whole = Track(P, u, inlier_threshold(seg_noise), seg_noise, rng)

        def candidates(_: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
            out = []
            for k in kinds:
                f = _fit(reg, k, whole)[0]
                if f is not None:
                    out.append((f.residuals < whole.threshold, f.q * f.scale))
            return out

        def plausible(a0: int, b0: int) -> bool:
            return any(sf.reason is None for sf in attempt(a0, b0).scored)

        span = handle_from_constraint(P, candidates, plausible, noise=seg_noise)
    final = attempt(*span)
    scored, track, a_src, failed = final.scored, final.track, final.approach_source, final.failed
    phases = phases_from_handle(P, final.start, final.stop)
    best = select(scored, failed)
    if a_src == "orientations":
        # the approach from the grip over the whole handling phase (the hand's rotations
        # carried back to the closed board by the selected kind's motion), not from the first
        # samples alone: a better normal for the kinds' priors and the furniture frame
        v = _grip_approach(reg, best, track)
        if v is not None and track.approach is not None and v @ track.approach < 1.0 - 1e-10:
            scored, track, failed = _fit_span(
                reg,
                kinds,
                P,
                final.start,
                final.stop,
                u,
                _read_only(v),
                a_src,
                seed,
                times=T,
                orientations=R,
                forced=forced,
            )
            best = select(scored, failed)
    return TrackAnalysis(best.articulation, scored, phases, a_src, track, failed)


@dataclass(frozen=True)
class _Attempt:
    """The fits of one candidate handling phase ``[start, stop)``, best first."""

    scored: list[ScoredFit]
    track: Track
    start: int
    stop: int
    approach_source: str
    failed: dict[str, str]


def _fit_span(
    reg: KindRegistry,
    kinds: list[str],
    P: np.ndarray,
    s: int,
    e: int,
    up: np.ndarray,
    approach: np.ndarray | None,
    approach_source: str,
    seed: int,
    *,
    times: np.ndarray | None = None,
    orientations: np.ndarray | None = None,
    forced: bool = False,
) -> tuple[list[ScoredFit], Track, dict[str, str]]:
    """Fit every kind to ``P[s:e]``: all the scored fits, plausible ones first and each group
    best first, the :class:`Track` they were fitted to, and the kinds whose plugin failed
    (kind → why; they are left out of the scores, so they change no other kind's)."""
    Ph = P[s:e]
    nz = min(local_noise(Ph), MAX_SEGMENTATION_NOISE)
    track = Track(
        positions=Ph,
        up=up,
        threshold=inlier_threshold(nz),
        noise=nz,
        rng=np.random.default_rng(seed),
        times=None if times is None else times[s:e],
        orientations=None if orientations is None else orientations[s:e],
        approach=approach,
        approach_confidence=APPROACH_CONFIDENCE.get(approach_source, 0.0),
        approach_sigma_deg=APPROACH_SIGMA_DEG.get(approach_source),
    )
    fits: dict[str, KindFit] = {}
    failed: dict[str, str] = {}
    for k in kinds:
        f, why = _fit(reg, k, track)
        if f is not None:
            fits[k] = f
        else:
            failed[k] = why or "no fit"
    infos = reg.kinds()
    while True:
        if not fits:
            raise NoKindFits(
                "no kind plugin produced a fit (see `imfurn plugins`)", list(failed.items())
            )
        sigma = shared_sigma(list(fits.values()), nz)
        indep = effective_fraction(list(fits.values()))
        turn = [0.0] * len(fits)
        if track.orientations is None:
            break
        plain = [score_fit(k, f, track, sigma, independent=indep) for k, f in fits.items()]
        turn, broken = _turn_log_likelihoods(reg, plain, fits, track, indep)
        if not broken:
            break
        # a kind without a usable board motion cannot be scored: score the others without it
        failed.update(broken)
        fits = {k: f for k, f in fits.items() if k not in broken}
    scored = [
        score_fit(
            k, f, track, sigma, infos[k].prior_weight, independent=indep, turn_ll=t, forced=forced
        )
        for (k, f), t in zip(fits.items(), turn, strict=True)
    ]
    scored.sort(key=lambda sf: (sf.reason is not None, sf.score))
    return scored, track, failed


# ----------------------------------------------------------------------------- helpers

#: Samples per kind at which the board's rotation is asked of the plugin to score the turning.
TURN_SAMPLES = 12


def _grip_approach(reg: KindRegistry, best: ScoredFit, track: Track) -> np.ndarray | None:
    """The approach (unit, horizontal) as the hand's z axis in its grip on the closed board
    (:func:`~imfurn.plugin.scoring.grip`), over the inliers of ``best``; None if too few."""
    if track.orientations is None or best.q is None:
        return None
    try:
        sampled = _board_rotations(reg, best.articulation, best.q, best.inliers, 2 * TURN_SAMPLES)
    except PluginError:
        if reg.strict:
            raise
        return None  # reported by the registry; the approach from the first samples stays
    if sampled is None:
        return None
    idx, D = sampled
    return horizontal_unit(grip(track.orientations[idx], D)[0][:, 2], track.up, 0.3)


def _board_rotations(
    reg: KindRegistry, art: Articulation, q: np.ndarray, inliers: np.ndarray, most: int
) -> tuple[np.ndarray, np.ndarray] | None:
    """Up to ``most`` inlier indices spread over the handling phase and the board's rotation
    (k, 3, 3) at each one's joint coordinate ``q`` (the kind's board motion); None with fewer
    than three inliers."""
    idx = np.flatnonzero(inliers)
    if len(idx) < 3:
        return None
    idx = idx[np.linspace(0, len(idx) - 1, min(most, len(idx))).round().astype(int)]
    return idx, np.array([reg.board_motion(art, float(q[i]))[:3, :3] for i in idx])


def _turn_log_likelihoods(
    reg: KindRegistry,
    scored: list[ScoredFit],
    fits: dict[str, KindFit],
    track: Track,
    independent: float,
) -> tuple[list[float], dict[str, str]]:
    """Per kind (in ``fits`` order), the log-likelihood of the hand's orientations: a hand
    holding the handle turns as the kind's board motion turns at each sample's q (a drawer's
    not at all, a door's about its hinge).  Scored on up to :data:`TURN_SAMPLES` inliers,
    scaled to all of them, with one noise scale shared by every kind.  Also the kinds whose
    plugin gave no usable board motion (kind → why; strict mode raises instead)."""
    assert track.orientations is not None
    by_kind = {sf.kind: sf for sf in scored}
    residuals = []
    broken: dict[str, str] = {}
    for k, f in fits.items():
        sf = by_kind[k]
        try:
            sampled = _board_rotations(reg, sf.articulation, f.q, sf.inliers, TURN_SAMPLES)
        except PluginError as exc:
            if reg.strict:
                raise
            broken[k] = str(exc)
            sampled = None
        if sampled is None:
            residuals.append(np.zeros(0))
            continue
        idx, D = sampled
        residuals.append(grip(track.orientations[idx], D)[1])
    if broken:
        return [], broken
    sigma = turn_sigma(residuals)
    lls = [
        turn_log_likelihood(a, sigma) * independent * (sf.inliers.sum() / len(a)) if len(a) else 0.0
        for a, sf in zip(residuals, (by_kind[k] for k in fits), strict=True)
    ]
    return lls, broken


def _fit(reg: KindRegistry, kind: str, track: Track) -> tuple[KindFit | None, str | None]:
    """The plugin's validated fit of ``kind`` to ``track``, or None and why."""
    joint_type = reg.kinds()[kind].joint_type
    return reg.answer(
        "imfurn_fit",
        kind,
        lambda f: checked_fit(f, track.n, joint_type),
        kind=kind,
        track=track,
    )


def _read_only(x: _A) -> _A:
    """A read-only view of ``x`` (the caller's array stays writable)."""
    if x is None:
        return None
    v = x.view()
    v.flags.writeable = False
    return v


def _approach(
    given: np.ndarray | None,
    R: np.ndarray | None,
    P: np.ndarray,
    start: int,
    up: np.ndarray,
) -> tuple[np.ndarray | None, str]:
    """The approach direction (unit, horizontal) and where it came from.

    Given by the caller; else the hand's z axis at the grasp (orientations); else the
    insertion (:func:`~imfurn.model.segmentation.insertion_direction`).
    """

    if given is not None:
        return given, "given"
    if R is not None:
        k = min(start + 3, len(R))
        v = horizontal_unit(R[start:k, :, 2].mean(axis=0), up, 0.3)
        if v is not None:
            return v, "orientations"
    if start > 0:
        v = insertion_direction(P, start, up)
        if v is not None:
            return v, "approach phase"
    return None, "unknown"


def _array(value: object, source: str, field: str) -> np.ndarray:
    if np.iscomplexobj(value):
        raise InputError("not numeric: complex numbers", source=source, field=field)
    try:
        arr = np.asarray(value, dtype=np.float64)
    except OverflowError:  # a Python integer beyond the float range
        raise InputError(
            "a number beyond the floating-point range (±1.8e308)",
            source=source,
            field=field,
            index=_overflow_index(value),
        ) from None
    except (TypeError, ValueError) as exc:
        raise InputError(f"not numeric: {exc}", source=source, field=field) from None
    return arr


def _overflow_index(value: object) -> int | None:
    """The first sample of ``value`` that does not fit a float, if it can be told."""
    try:
        rows = list(value)  # type: ignore[call-overload]
    except TypeError:
        return None
    for i, row in enumerate(rows):
        try:
            np.asarray(row, dtype=np.float64)
        except OverflowError:
            return i
        except (TypeError, ValueError):
            return None
    return None


def _check_bound(arr: np.ndarray, bound: float, source: str, field: str, unit: str) -> None:
    """InputError naming the first sample of ``arr`` (finite) with a value beyond ``bound``."""
    big = np.abs(arr) > bound
    if big.any():
        if arr.ndim > 1:
            big = big.any(axis=tuple(range(1, arr.ndim)))
        raise InputError(
            f"value beyond ±{bound:g}{unit}",
            source=source,
            field=field,
            index=int(np.flatnonzero(big)[0]),
        )


def _first_bad(arr: np.ndarray) -> int:
    bad = ~np.isfinite(arr)
    if arr.ndim > 1:
        bad = bad.any(axis=tuple(range(1, arr.ndim)))
    return int(np.flatnonzero(bad)[0])


def _positions(value: object, source: str) -> np.ndarray:
    P = _array(value, source, "positions")
    if P.ndim != 2 or P.shape[1] != 3:
        raise InputError(
            f"expected an (N, 3) array of x, y, z, got shape {P.shape}",
            source=source,
            field="positions",
        )
    if len(P) > MAX_SAMPLES:
        raise InputError(
            f"{len(P)} samples, more than the {MAX_SAMPLES} allowed",
            source=source,
            field="positions",
        )
    if not np.all(np.isfinite(P)):
        raise InputError(
            "position is NaN or infinite", source=source, field="positions", index=_first_bad(P)
        )
    _check_bound(P, MAX_COORDINATE, source, "positions", " m")
    distinct = len(np.unique(np.round(P, 6), axis=0))
    if distinct < 3:
        raise InputError(
            f"needs at least 3 distinct points, got {distinct}", source=source, field="positions"
        )
    return P


def _series(value: object, n: int, source: str, field: str, bound: float) -> np.ndarray:
    a = _array(value, source, field)
    if a.shape != (n,):
        raise InputError(f"expected {n} values, got shape {a.shape}", source=source, field=field)
    if not np.all(np.isfinite(a)):
        raise InputError("NaN or infinite", source=source, field=field, index=_first_bad(a))
    _check_bound(a, bound, source, field, " s" if field == "t" else " m")
    return a


def _times(value: object, n: int, source: str) -> np.ndarray:
    t = _series(value, n, source, "t", MAX_TIME)
    d = np.diff(t)
    if np.any(d <= 0):
        i = int(np.flatnonzero(d <= 0)[0]) + 1
        raise InputError(
            f"time does not increase ({t[i]} after {t[i - 1]})", source=source, field="t", index=i
        )
    return t


def _orientations(value: object, n: int, source: str) -> np.ndarray:
    q = _array(value, source, "orientations")
    if q.shape != (n, 4):
        raise InputError(
            f"expected ({n}, 4) quaternions qx qy qz qw, got shape {q.shape}",
            source=source,
            field="orientations",
        )
    if not np.all(np.isfinite(q)):
        raise InputError(
            "NaN or infinite", source=source, field="orientations", index=_first_bad(q)
        )
    _check_bound(q, MAX_COORDINATE, source, "orientations", "")
    norms = np.linalg.norm(q, axis=1)
    if np.any(norms < 1e-6):
        raise InputError(
            "zero quaternion",
            source=source,
            field="orientations",
            index=int(np.flatnonzero(norms < 1e-6)[0]),
        )
    return quat_to_matrix(q)


def _direction(value: Sequence[float], source: str, field: str) -> np.ndarray:
    v = _array(value, source, field)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise InputError("expected a non-zero 3-vector", source=source, field=field)
    if np.abs(v).max() > 1e150:  # the norm of a huge vector would overflow
        v = v / np.abs(v).max()
    if np.linalg.norm(v) < 1e-9:
        raise InputError("expected a non-zero 3-vector", source=source, field=field)
    return v / np.linalg.norm(v)
