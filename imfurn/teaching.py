"""From a hand track to an articulation: validation, segmentation, kind fits and selection.

:func:`fit_track` is the public entry point for hand tracks from any source (a teaching
session's forward kinematics, motion capture, visual tracking).  Positions are in one frame of the
caller's choice, in metres; ``up`` is the gravity-up direction in that frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from imfurn.errors import InputError, NoKindFits
from imfurn.fitting import (
    KindFit,
    ScoredFit,
    Track,
    effective_fraction,
    grip,
    inlier_threshold,
    score_fit,
    select,
    shared_sigma,
    turn_log_likelihood,
    turn_sigma,
)
from imfurn.geometry import horizontal_unit, local_noise, quat_to_matrix
from imfurn.models import Articulation, Phases
from imfurn.plugins import KindRegistry, default_registry
from imfurn.primitives import shared_fits
from imfurn.segmentation import (
    handle_from_constraint,
    handle_from_gripper,
    insertion_direction,
    phases_from_handle,
    returns_to_start,
    trim_ends,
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


@dataclass(frozen=True)
class TrackAnalysis:
    """Everything :func:`analyse_track` found: the selected articulation, every kind's scored
    fit (best first), the phases, and where the approach direction came from."""

    articulation: Articulation
    candidates: list[ScoredFit]
    phases: Phases
    approach_source: str
    track: Track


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

    ``positions`` (N, 3) in metres; ``times`` (N,) seconds, increasing; ``orientations`` (N, 4)
    quaternions ``x, y, z, w`` of the hand (its z axis the approach direction); ``up`` the
    gravity-up direction of the track's frame; ``approach`` the direction in which the hand
    approached the furniture (into it) — inferred when not given; ``kind`` restricts the fit to one
    kind; ``gripper`` (N,) finger opening in metres, used to find the handling phase.  When the
    track holds more than the handling phase it is segmented first.  ``source`` names the input in
    error messages.

    Raises :class:`~imfurn.errors.InputError` for malformed input and
    :class:`~imfurn.errors.NoKindFits` when no kind explains the motion.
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
    g = None if gripper is None else _series(gripper, n, source, "gripper")
    u = _direction(up, source, "up")
    a = None if approach is None else _direction(approach, source, "approach")
    if a is not None:
        a = a - (a @ u) * u
        if np.linalg.norm(a) < 1e-6:
            raise InputError("must not be parallel to 'up'", source=source, field="approach")
        a = a / np.linalg.norm(a)
    kinds = [kind] if kind is not None else list(reg.kinds())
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

        def fit(s: int, e: int) -> tuple[list[ScoredFit], Track, str]:
            av, src = _approach(a, R, P, s, u)
            return (*_fit_span(reg, kinds, P, s, e, u, av, src, seed, times=T, orientations=R), src)

        scored, track, src = fit(s, e)
        a0, b0 = trim_ends(scored[0].inliers, trim_fraction)
        if (a0, b0) != (0, e - s) and b0 - a0 >= 4:
            s, e = s + a0, s + b0
            scored, track, src = fit(s, e)
        attempts[(s0, e0)] = _Attempt(scored, track, s, e, src)
        return attempts[(s0, e0)]

    # -- handling phase
    span = handle_from_gripper(g) if g is not None else None
    if span is None:
        # free motion inflates the local noise estimate; a hand on a handle stays closer
        seg_noise = min(local_noise(P), MAX_SEGMENTATION_NOISE)
        whole = Track(P, u, inlier_threshold(seg_noise), seg_noise, rng)

        def candidates(_: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
            out = []
            for k in kinds:
                f = _fit(reg, k, whole)
                if f is not None:
                    out.append((f.residuals < whole.threshold, f.q * f.scale))
            return out

        def plausible(a0: int, b0: int) -> bool:
            return any(sf.reason is None for sf in attempt(a0, b0).scored)

        span = handle_from_constraint(P, candidates, plausible, noise=seg_noise)
    final = attempt(*span)
    scored, track, a_src = final.scored, final.track, final.approach_source
    phases = phases_from_handle(P, final.start, final.stop)
    best = select(scored)
    if a_src == "orientations":
        # the approach from the grip over the whole handling phase (the hand's rotations
        # carried back to the closed board by the selected kind's motion), not from the first
        # samples alone: a better normal for the kinds' priors and the furniture frame
        v = _grip_approach(reg, best, track)
        if v is not None and track.approach is not None and v @ track.approach < 1.0 - 1e-10:
            scored, track = _fit_span(
                reg, kinds, P, final.start, final.stop, u, v, a_src, seed, times=T, orientations=R
            )
            best = select(scored)
    return TrackAnalysis(best.articulation, scored, phases, a_src, track)


@dataclass(frozen=True)
class _Attempt:
    """The fits of one candidate handling phase ``[start, stop)``, best first."""

    scored: list[ScoredFit]
    track: Track
    start: int
    stop: int
    approach_source: str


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
) -> tuple[list[ScoredFit], Track]:
    """Fit every kind to ``P[s:e]``: all the scored fits, plausible ones first and each group
    best first, and the :class:`Track` they were fitted to."""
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
    for k in kinds:
        f = _fit(reg, k, track)
        if f is not None:
            fits[k] = f
    if not fits:
        raise NoKindFits("no kind plugin produced a fit (see `imfurn plugins`)")
    sigma = shared_sigma(list(fits.values()), nz)
    indep = effective_fraction(list(fits.values()))
    infos = reg.kinds()
    turn = [0.0] * len(fits)
    if track.orientations is not None:
        plain = [score_fit(k, f, track, sigma, independent=indep) for k, f in fits.items()]
        turn = _turn_log_likelihoods(reg, plain, fits, track, indep)
    scored = [
        score_fit(k, f, track, sigma, infos[k].prior_weight, independent=indep, turn_ll=t)
        for (k, f), t in zip(fits.items(), turn, strict=True)
    ]
    scored.sort(key=lambda sf: (sf.reason is not None, sf.score))
    return scored, track


# ----------------------------------------------------------------------------- helpers

#: Samples per kind at which the board's rotation is asked of the plugin to score the turning.
TURN_SAMPLES = 12


def _grip_approach(reg: KindRegistry, best: ScoredFit, track: Track) -> np.ndarray | None:
    """The approach (unit, horizontal) as the hand's z axis in its grip on the closed board
    (:func:`~imfurn.fitting.grip`), over the inliers of ``best``; None if too few."""
    if track.orientations is None or best.q is None:
        return None
    sampled = _board_rotations(reg, best.articulation, best.q, best.inliers, 2 * TURN_SAMPLES)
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
) -> list[float]:
    """Per kind (in ``fits`` order), the log-likelihood of the hand's orientations: a hand
    holding the handle turns as the kind's board motion turns at each sample's q (a drawer's
    not at all, a door's about its hinge).  Scored on up to :data:`TURN_SAMPLES` inliers,
    scaled to all of them, with one noise scale shared by every kind."""
    assert track.orientations is not None
    by_kind = {sf.kind: sf for sf in scored}
    residuals = []
    for k, f in fits.items():
        sf = by_kind[k]
        sampled = _board_rotations(reg, sf.articulation, f.q, sf.inliers, TURN_SAMPLES)
        if sampled is None:
            residuals.append(np.zeros(0))
            continue
        idx, D = sampled
        residuals.append(grip(track.orientations[idx], D)[1])
    sigma = turn_sigma(residuals)
    return [
        turn_log_likelihood(a, sigma) * independent * (sf.inliers.sum() / len(a)) if len(a) else 0.0
        for a, sf in zip(residuals, (by_kind[k] for k in fits), strict=True)
    ]


def _fit(reg: KindRegistry, kind: str, track: Track) -> KindFit | None:
    n = track.n

    def check(f: object) -> KindFit:
        if not isinstance(f, KindFit):
            raise TypeError(f"imfurn_fit returned {type(f).__name__}, not KindFit")
        for name in ("residuals", "q"):
            arr = np.asarray(getattr(f, name), dtype=np.float64)
            if arr.shape != (n,) or not np.all(np.isfinite(arr)):
                raise TypeError(f"KindFit.{name} must be {n} finite numbers, got {arr.shape}")
            setattr(f, name, arr)
        for name in ("axis", "origin"):
            arr = np.asarray(getattr(f, name), dtype=np.float64)
            if arr.shape != (3,) or not np.all(np.isfinite(arr)):
                raise TypeError(f"KindFit.{name} must be a finite 3-vector")
            setattr(f, name, arr)
        return f

    return reg.call("imfurn_fit", kind, check, kind=kind, track=track)


def _approach(
    given: np.ndarray | None,
    R: np.ndarray | None,
    P: np.ndarray,
    start: int,
    up: np.ndarray,
) -> tuple[np.ndarray | None, str]:
    """The approach direction (unit, horizontal) and where it came from.

    Given by the caller; else the hand's z axis at the grasp (orientations); else the
    insertion (:func:`~imfurn.segmentation.insertion_direction`).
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
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"not numeric: {exc}", source=source, field=field) from None
    return arr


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
    if not np.all(np.isfinite(P)):
        raise InputError(
            "position is NaN or infinite", source=source, field="positions", index=_first_bad(P)
        )
    distinct = len(np.unique(np.round(P, 6), axis=0))
    if distinct < 3:
        raise InputError(
            f"needs at least 3 distinct points, got {distinct}", source=source, field="positions"
        )
    return P


def _series(value: object, n: int, source: str, field: str) -> np.ndarray:
    a = _array(value, source, field)
    if a.shape != (n,):
        raise InputError(f"expected {n} values, got shape {a.shape}", source=source, field=field)
    if not np.all(np.isfinite(a)):
        raise InputError("NaN or infinite", source=source, field=field, index=_first_bad(a))
    return a


def _times(value: object, n: int, source: str) -> np.ndarray:
    t = _series(value, n, source, "t")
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
    if v.shape != (3,) or not np.all(np.isfinite(v)) or np.linalg.norm(v) < 1e-9:
        raise InputError("expected a non-zero 3-vector", source=source, field=field)
    return v / np.linalg.norm(v)
