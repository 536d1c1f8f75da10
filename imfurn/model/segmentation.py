"""Segmentation of a hand track into the five phases of the paper's Fig. 5.

In: hand positions (N, 3) in the track frame (metres), optionally the gripper opening.  Out: the
handling phase ``[start, stop)`` and the :class:`~imfurn.models.Phases` around it (approach,
insert, handle, release, return); only insert..release enter the IM-model.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.ndimage import convolve1d, median_filter
from scipy.signal import savgol_coeffs

from imfurn.geometry import horizontal_unit
from imfurn.models import Phases

#: Insert and release are the samples within this distance (m) of the grasp / release point.
CONTACT_RADIUS = 0.05
#: Largest run of consecutive outliers bridged inside the handling phase.
MAX_GAP = 3
#: A handling phase begins and ends within this many samples of a slow one (grasp, release).
SETTLE = 3
#: Longest retreat (m) after letting go that still counts as part of the release.
RETREAT = 0.12
#: A track without a return is the handling alone: a kind must explain this much of its path.
MIN_COVERAGE = 0.75
#: A retreat has started once the hand is this far (m) from the release point ...
RETREAT_STARTED = 0.01
#: ... and has ended at the first sample that draws back less than this (m).
RETREAT_STEP = 0.002
#: Restrict the handling phase of a teaching track to the stretch between its grasp and release
#: pauses (:func:`grasp_and_release_pauses`).  Off: the pause detection is not yet reliable
#: enough (slow openings, the slowing-down before the insertion and after the retreat read as
#: pauses) — it refuses more negatives but loses real handling phases.
PAUSE_STRUCTURE = False
#: Five-sample quadratic smoothing weights (symmetric, so correlation and convolution agree).
_SAVGOL_5_2 = savgol_coeffs(5, 2)
#: "Slow": below this fraction of the track's median speed.
SLOW_FRACTION = 0.6
#: The insertion: samples this far (m) from the grasp point, among the last INSERT_LOOKBACK
#: before the handling phase, lying within INSERT_TOLERANCE (m) of one straight ray into it.
INSERT_BAND = (0.02, 0.15)
INSERT_LOOKBACK = 15
INSERT_TOLERANCE = 0.012


def phases_from_handle(positions: np.ndarray, start: int, stop: int) -> Phases:
    """The five phases around a handling phase ``[start, stop)``.

    Insert: the samples just before ``start`` within :data:`CONTACT_RADIUS` of the grasp point,
    back to where the hand paused before moving in (the end of the approach);
    release: the samples just after ``stop`` within that distance of the release point while
    the hand draws back from it.
    """
    P = np.asarray(positions, dtype=np.float64)
    n = len(P)
    a = start
    prev, last_step = 0.0, 0.0
    while a > 0 and (d := float(np.linalg.norm(P[a - 1] - P[start]))) < CONTACT_RADIUS:
        step = d - prev
        if prev > RETREAT_STARTED and step < max(RETREAT_STEP, last_step / 3):
            break  # going back in time, the hand was slowing into the pre-grasp pose: approach
        prev, last_step = d, step
        a -= 1
    b = stop
    last = P[stop - 1]
    prev = 0.0
    while b < n and (d := float(np.linalg.norm(P[b] - last))) < CONTACT_RADIUS:
        if prev > RETREAT_STARTED and d < prev + RETREAT_STEP:
            break  # the hand has stopped drawing back: the return begins
        prev = d
        b += 1
    return Phases(
        approach=(0, a),
        insert=(a, start),
        handle=(start, stop),
        release=(stop, b),
        **{"return": (b, n)},
    )


def insertion_direction(positions: np.ndarray, start: int, up: np.ndarray) -> np.ndarray | None:
    """The unit horizontal direction in which the hand moved into the grasp, or None.

    A person pushes the gripper straight onto the handle after a free, curved approach, so the
    insertion is the straight ray into the grasp point that most of the samples just before the
    handling phase lie along: every sample in :data:`INSERT_BAND` proposes the ray from itself
    to the grasp, the ray with the most samples within :data:`INSERT_TOLERANCE` wins (ties: the
    latest), and the direction is the mean of its supporters'.  Outliers and the end of the
    approach curve support no common ray.  ``up`` is the gravity-up direction of the frame.
    """
    P = np.asarray(positions, dtype=np.float64)
    grasp = np.median(P[max(0, start - 2) : start + 2], axis=0)
    D = grasp - P[max(0, start - INSERT_LOOKBACK) : start]
    dist = np.linalg.norm(D, axis=1)
    band = (dist > INSERT_BAND[0]) & (dist < INSERT_BAND[1])
    if not band.any():
        return None
    B = D[band]
    U = B / dist[band, None]
    along = B @ U.T  # [j, c]: sample j's offset along candidate ray c
    perp2 = np.maximum((dist[band] ** 2)[:, None] - along**2, 0.0)
    support = (along > 0) & (perp2 < INSERT_TOLERANCE**2)
    counts = support.sum(axis=0)
    best = int(np.flatnonzero(counts == counts.max())[-1])
    return horizontal_unit(U[support[:, best]].mean(axis=0), np.asarray(up, dtype=float), 0.3)


def handle_from_gripper(gripper: np.ndarray) -> tuple[int, int] | None:
    """``[start, stop)`` of the longest run with the gripper closed, or None if the signal shows
    no clear closing (less than 5 mm between open and closed).

    Closed means within a fifth of the stroke of the fully closed reading: the samples taken
    while the fingers are still closing or already opening belong to insert and release.
    """
    g = np.asarray(gripper, dtype=np.float64)
    if len(g) < 3 or not np.all(np.isfinite(g)):
        return None
    lo, hi = np.percentile(g, 5), np.percentile(g, 95)
    if hi - lo < 0.005:
        return None
    closed = g < lo + 0.2 * (hi - lo)
    runs = _runs(closed)
    if not runs:
        return None
    return max(runs, key=lambda r: r[1] - r[0])


def handle_from_constraint(
    positions: np.ndarray,
    candidates: Callable[[np.ndarray], list[tuple[np.ndarray, np.ndarray]]],
    plausible: Callable[[int, int], bool] | None = None,
    max_checks: int = 6,
    noise: float = 0.0,
) -> tuple[int, int]:
    """``[start, stop)`` of the handling phase from the kinematic constraint and pauses.

    ``candidates(points)`` returns, for every kind, ``(inliers, q)`` of its robust fit to all the
    points (q in metres of hand travel).  The handling phase is the stretch of inliers (gaps of up
    to :data:`MAX_GAP` outliers bridged) along which q moves one way the longest distance —
    among those that ``plausible(start, stop)`` accepts (a full fit of every kind with its prior
    knowledge), trying the ``max_checks`` longest.  A person grasps and lets go with the hand
    (nearly) still, so a stretch must begin and end where the hand is slow (or at the track's
    ends): a constrained-looking piece of a longer, smooth motion is no handling phase.
    """
    P = np.asarray(positions, dtype=np.float64)
    n = len(P)
    slow = slow_samples(P, noise)

    def settled(i: int) -> bool:
        return (
            i <= SETTLE
            or i >= n - 1 - SETTLE
            or bool(slow[max(0, i - SETTLE) : i + SETTLE + 1].any())
        )

    def shrink(s: int, e: int) -> tuple[int, int]:
        """Move the ends of ``[s, e)`` inward to the nearest settled samples."""
        while s < e - 1 and not settled(s):
            s += 1
        while e - 1 > s and not settled(e - 1):
            e -= 1
        return s, e

    teaching = returns_to_start(P)
    found = grasp_and_release_pauses(P, noise) if teaching and PAUSE_STRUCTURE else None
    window = handling_window(P, noise) if found is not None else None
    pieces: dict[tuple[int, int], float] = {}
    for inliers, q in candidates(P):
        for a, b in _runs(_bridge(inliers, MAX_GAP)):
            for s0, e0 in _monotone_pieces(q, a, b, inliers):
                s, e = shrink(*trim_release(q, s0, e0, slow))
                if found is not None:
                    if not _between_pauses((s, e), found[0][:2], found[1][:2]):
                        continue
                    # the retreat after letting go may continue a drawer's line: the handling
                    # phase ends with the release pause
                    e = min(e, found[1][2][0][1])
                if e - s >= 3:
                    travel = abs(float(q[e - 1] - q[s]))
                    pieces[(s, e)] = max(travel, pieces.get((s, e), -1.0))
    if window is not None:
        # the whole stretch from the grasp pause to the release pause: what a kind must explain
        # when no kind's consensus over the track found its constraint there (a long straight
        # approach outweighs a short arc)
        pieces.setdefault(window, -1.0)
    if not teaching:
        # a track that does not come back to where it began holds no return phase: it is the
        # handling alone (a motion-capture or tracking record), and a kind must explain most of
        # it — a piece of a longer motion that happens to look constrained is no handling phase
        path = _path_length(P)
        pieces = {
            (s, e): t for (s, e), t in pieces.items() if _path_length(P[s:e]) >= MIN_COVERAGE * path
        }
    ranked = sorted(pieces, key=lambda k: pieces[k], reverse=True)
    if not ranked:
        return 0, n
    if plausible is not None:
        checks = ranked[:max_checks]
        if window is not None and window not in checks:
            checks.append(window)
        for span in checks:
            if plausible(*span):
                return span
        if window is not None:
            return window  # the stretch between the pauses fits no kind: say why for each
    return ranked[0]


def handling_window(positions: np.ndarray, noise: float) -> tuple[int, int] | None:
    """``[start, stop)`` from the grasp pause to the release pause of a teaching track, or None
    when the track shows no such pauses (:func:`grasp_and_release_pauses`): from the last
    pause of the grasp to the first of the release."""
    found = grasp_and_release_pauses(positions, noise)
    if found is None:
        return None
    (_, g1, grasp_runs), (r0, _, release_runs) = found
    start, stop = grasp_runs[-1][0], release_runs[0][1]
    return (start, stop) if stop - start >= MIN_WINDOW else (found[0][0], found[1][1])


def grasp_and_release_pauses(
    positions: np.ndarray, noise: float
) -> tuple[tuple[int, int, list[tuple[int, int]]], tuple[int, int, list[tuple[int, int]]]] | None:
    """The grasp pause and the release pause of a teaching track: ``(start, stop, runs)`` of
    each, or None.

    A person approaches the furniture, pauses to grasp, opens it, pauses to let go and returns
    (Fig. 5), so the handling phase lies between the first pause away from the track's ends and
    the last — never in the approach before or the return after.  The approach slows down in
    front of the handle before the insertion, and the return starts slowly after the retreat:
    pauses within :data:`PAUSE_GROUP_GAP` samples and :data:`INSERT_BAND` of the first (last)
    one belong to the grasp (release).  The two may be one: a lone pause away from the ends
    holds the handling when it lasts (the hand barely moved holding the handle); a short one
    gives no window.
    """
    P = np.asarray(positions, dtype=np.float64)
    n = len(P)
    runs = [(a, b) for a, b in _runs(pauses(P, noise)) if a > SETTLE and b < n - SETTLE]
    if not runs or (len(runs) == 1 and runs[0][1] - runs[0][0] < 2 * MIN_WINDOW):
        return None

    def near(r0: tuple[int, int], r1: tuple[int, int]) -> bool:
        gap = r1[0] - r0[1] if r1[0] >= r0[1] else r0[0] - r1[1]
        d = np.median(P[r0[0] : r0[1]], axis=0) - np.median(P[r1[0] : r1[1]], axis=0)
        return gap <= PAUSE_GROUP_GAP and float(np.linalg.norm(d)) <= INSERT_BAND[1]

    grasp = [runs[0]]
    for r in runs[1:]:
        if not near(grasp[-1], r):
            break
        grasp.append(r)
    release = [runs[-1]]
    for r in reversed(runs[:-1]):
        if not near(release[0], r):
            break
        release.insert(0, r)
    return (grasp[0][0], grasp[-1][1], grasp), (release[0][0], release[-1][1], release)


#: Fewest samples of a window; a lone pause holds a handling phase from twice this.
MIN_WINDOW = 4
#: Pauses this few samples apart (the insertion, the retreat) belong to one grasp or release.
PAUSE_GROUP_GAP = 6


def _between_pauses(span: tuple[int, int], grasp: tuple, release: tuple) -> bool:
    """Whether ``span`` begins at the grasp pause and ends at the release pause (within
    :data:`SETTLE` samples: a drawer's line goes on into the insertion and the retreat, which
    the final fit trims)."""
    s, e = span
    return (
        grasp[0] - SETTLE <= s <= grasp[1] + SETTLE
        and release[0] - SETTLE <= e <= release[1] + SETTLE
    )


def trim_release(q: np.ndarray, s: int, e: int, slow: np.ndarray) -> tuple[int, int]:
    """End ``[s, e)`` at the release pause when one is followed by a short retreat.

    Letting go of a drawer's or a door's handle and backing off moves the hand on along the
    same line or tangent, so only the pause tells them apart: a slow run of at least two samples
    after which the hand travels less than :data:`RETREAT` (and under a third of the stretch)
    before the stretch ends is the release; a pause with more to come is a hesitation.
    """
    if e - s < 6:
        return s, e
    total = abs(float(q[e - 1] - q[s]))
    for a, b in reversed(_runs(slow[s:e])):
        a, b = a + s, b + s
        if b - a < 2 or a <= s + 2:
            continue
        if b >= e and e >= len(q) - 1:
            return s, e  # the track ends slowing down on the curve: no retreat to cut off
        after = abs(float(q[e - 1] - q[a]))
        if after < min(RETREAT, total / 3):
            # the hand slows down, stops and lets go somewhere in the slow run: cut midway
            return s, (a + b) // 2 + 1
        break
    return s, e


def returns_to_start(positions: np.ndarray) -> bool:
    """Whether the hand ends near where it began (a teaching session's return to the rest pose)
    rather than where the furniture left it: end-to-start distance under a third of the
    track's extent."""
    P = np.asarray(positions, dtype=np.float64)
    extent = float(np.linalg.norm(np.ptp(median_filter(P, size=(3, 1), mode="nearest"), axis=0)))
    # medians of the first and last three samples: an outlier at either end is shrugged off
    first, last = np.median(P[:3], axis=0), np.median(P[-3:], axis=0)
    return bool(np.linalg.norm(last - first) < extent / 3)


def _path_length(P: np.ndarray) -> float:
    if len(P) < 2:
        return 0.0
    S = median_filter(P, size=(3, 1), mode="nearest") if len(P) >= 3 else P
    return float(np.linalg.norm(np.diff(S, axis=0), axis=1).sum())


def slow_samples(positions: np.ndarray, noise: float) -> np.ndarray:
    """Per-sample flag: the hand moves slower than a third of its typical speed (or within the
    noise), after a running median (single outliers) and a quadratic smoothing."""
    P = np.asarray(positions, dtype=np.float64)
    n = len(P)
    if n < 5:
        return np.ones(n, dtype=bool)
    step = np.linalg.norm(np.diff(_smoothed(P), axis=0), axis=1)
    speed = np.r_[step[0], 0.5 * (step[1:] + step[:-1]), step[-1]]
    return speed < max(1.5 * noise, SLOW_FRACTION * float(np.median(speed)))


def _smoothed(P: np.ndarray) -> np.ndarray:
    """The track (N >= 5, 3) after a running median of three (single outliers) and a
    five-sample quadratic (Savitzky–Golay) smoothing, the ends held."""
    M = median_filter(P, size=(3, 1), mode="nearest")
    return convolve1d(M, _SAVGOL_5_2, axis=0, mode="nearest")


def pauses(positions: np.ndarray, noise: float) -> np.ndarray:
    """Per-sample flag: the hand is (nearly) still.

    Steps of the smoothed track shorter than ``max(2.5 σ, 20 % of the median step)`` are slow —
    relative, so that slow real teaching is not one long pause; a pause is at least two
    consecutive slow steps, and flags the samples at both ends of them.
    """
    P = np.asarray(positions, dtype=np.float64)
    n = len(P)
    if n < 5:
        return np.zeros(n, dtype=bool)
    step = np.linalg.norm(np.diff(_smoothed(P), axis=0), axis=1)
    slow = step < max(2.5 * noise, 0.2 * float(np.median(step)))
    flag = np.zeros(n, dtype=bool)
    for a, b in _runs(slow):
        if b - a >= 2:
            flag[a : b + 1] = True
    return flag


def trim_ends(inliers: np.ndarray, max_fraction: float = 0.3) -> tuple[int, int]:
    """``[first, last + 1)`` of the inliers, trimming at most ``max_fraction`` of the samples
    at each end: stray samples before the grasp or after the release."""
    n = len(inliers)
    idx = np.flatnonzero(inliers)
    if len(idx) == 0:
        return 0, n
    limit = int(max_fraction * n)
    return min(int(idx[0]), limit), max(int(idx[-1]) + 1, n - limit)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` of every run of True."""
    m = np.r_[False, np.asarray(mask, dtype=bool), False]
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _bridge(mask: np.ndarray, gap: int) -> np.ndarray:
    """``mask`` with runs of at most ``gap`` False between Trues filled in."""
    out = np.asarray(mask, dtype=bool).copy()
    for a, b in _runs(~out):
        if a > 0 and b < len(out) and b - a <= gap:
            out[a:b] = True
    return out


def _monotone_pieces(q: np.ndarray, a: int, b: int, inliers: np.ndarray) -> list[tuple[int, int]]:
    """Split ``[a, b)`` where the inliers' q reverses direction by more than noise.

    A reversal is a retreat of more than 2 cm (or 15 % of the travel so far) from the running
    extreme; the piece ends at that extreme.  q is taken through a running median of three
    inliers: an outlier displaced along the curve is still an inlier, and must not split it.
    """
    idx = (np.flatnonzero(inliers[a:b]) + a).tolist()
    if len(idx) < 2:
        return [(a, b)]
    q = q.copy()
    if len(idx) >= 3:
        q[idx] = median_filter(q[idx], size=3, mode="nearest")
    q = q.tolist()  # the scan below is sequential: Python floats, not numpy scalars
    pieces: list[tuple[int, int]] = []
    start = ext = idx[0]
    direction = 0.0
    for i in idx[1:]:
        if direction == 0.0:
            if abs(q[i] - q[start]) > 0.02:
                direction = 1.0 if q[i] > q[start] else -1.0
                ext = i
            continue
        if (q[i] - q[ext]) * direction >= 0:
            ext = i
        elif (q[ext] - q[i]) * direction > max(0.02, 0.15 * abs(q[ext] - q[start])):
            pieces.append((start, ext + 1))
            start, ext, direction = ext, i, 0.0
    pieces.append((start, b))
    return pieces
