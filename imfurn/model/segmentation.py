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
    """``[start, stop)`` of the handling phase of a track *without* the teaching structure
    around it (or where that structure is not found), from the kinematic constraint and pauses.

    ``candidates(points)`` returns, for every kind, ``(inliers, q)`` of its robust fit to all the
    points (q in metres of hand travel).  The handling phase is the stretch of inliers (gaps of up
    to :data:`MAX_GAP` outliers bridged) along which q moves one way the longest distance —
    among those that ``plausible(start, stop)`` accepts (a full fit of every kind with its prior
    knowledge), trying the ``max_checks`` longest.  A person grasps and lets go with the hand
    (nearly) still, so a stretch must begin and end where the hand is slow (or at the track's
    ends): a constrained-looking piece of a longer, smooth motion is no handling phase.  A track
    that does not return to its start is the handling alone, and a kind must explain most of it.
    Teaching tracks are segmented by their phases first (:func:`handle_from_phases`).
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

    pieces: dict[tuple[int, int], float] = {}
    for inliers, q in candidates(P):
        for a, b in _runs(_bridge(inliers, MAX_GAP)):
            for s0, e0 in _monotone_pieces(q, a, b, inliers):
                s, e = shrink(*trim_release(q, s0, e0, slow))
                if e - s >= 3:
                    travel = abs(float(q[e - 1] - q[s]))
                    pieces[(s, e)] = max(travel, pieces.get((s, e), -1.0))
    if not returns_to_start(P):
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
        for span in ranked[:max_checks]:
            if plausible(*span):
                return span
    return ranked[0]


#: The grasp (:func:`grasp_index`): the hand stops — its smoothed position moves less than
#: STILL (m) over two sample intervals — having come in by at least ARRIVAL_IN (m) over the
#: last ARRIVAL_LOOKBACK samples ...
STILL = 0.015
ARRIVAL_IN = 0.03
ARRIVAL_LOOKBACK = 8
#: ... and goes no further in: over the next ARRIVAL_PATH (m) of its path (at most
#: ARRIVAL_MAX_SAMPLES samples) it ends less than max(ARRIVAL_GAIN, ARRIVAL_FRACTION of that
#: path) deeper along the direction it came in (the approach, when given) ...
ARRIVAL_PATH = 0.12
ARRIVAL_MAX_SAMPLES = 30
ARRIVAL_GAIN = 0.04
ARRIVAL_FRACTION = 0.35
#: ... within ARRIVAL_DEPTH (m) of the deepest sample along that direction (the board was
#: closed when the hand took its handle: nothing before or after is much deeper).
ARRIVAL_DEPTH = 0.15
#: A move is straight when, seen from above, no sample strays this far (m) from its chord.
STRAIGHT = 0.015
#: A local minimum of the speed below this (m over two samples) may hide a release pause.
SLOWED = 0.035
#: Along a stretch from the grasp, the kind's travel is at least this fraction of the hand's
#: path (:func:`moved_along`): a hand that wandered about the handle opened nothing.
MIN_EFFICIENCY = 0.4
#: Most candidate release pauses tried (the latest ones).
MAX_RELEASES = 8
#: The release: the last pause before the return, or one this far (m of path) before it.
RELEASE_SLACK = 0.15
LEAVE_PAUSE = 0.02
LEAVE_FRACTION = 0.85
#: A pause with less than this path (m) after it is the rest at the track's end.
REST_PATH = 0.05
#: A kind explains the stretch from the grasp to the release but for at most this fraction at
#: each end (:func:`trim_ends`): the last sample of the insertion, the first of the retreat.
PHASE_TRIM_FRACTION = 0.1


def handle_from_phases(
    positions: np.ndarray,
    up: np.ndarray,
    accept: Callable[[int, int], tuple[int, int, np.ndarray] | None],
    approach: np.ndarray | None = None,
    grasp: int | None = None,
) -> tuple[int, int] | None:
    """``[start, stop)`` of the handling phase of a teaching track (approach, insertion,
    grasp, handling, release, retreat, return: Fig. 5), or None when the track shows no grasp.

    It starts at the grasp pause, found by its place in the track — where the hand stops after
    its insertion and goes no further into the furniture (:func:`grasp_index`) — and ends at a
    release pause (:func:`release_candidates`): the last pause before the return, or one at
    most :data:`RELEASE_SLACK` of path before it that the hand only backed off from; the
    latest of those for which ``accept(start, stop)`` (every kind's final fit) returns
    ``(start, stop, q)`` (the span as fitted, q in metres of hand travel).  Never an earlier
    pause: what the hand did after it, holding the handle, a kind must explain too.  A drawer's
    retreat goes on along its line: only the pause tells them apart.  When no stretch fits,
    the whole stretch is returned, so that every kind says why.  Positions (N, 3), ``up`` and
    ``approach`` (into the furniture, or None) in the track frame; ``grasp`` if already found.
    """
    P = np.asarray(positions, dtype=np.float64)
    g = grasp_index(P, up, approach) if grasp is None else grasp
    if g is None:
        return None
    S = robust_smoothed(P)
    still = still_samples(P, S)
    start = grasp_start(P, g, still)
    ends = [e for e in release_candidates(P, start) if e - start >= SETTLE + 2]
    if not ends:
        return None
    pauses = set(release_candidates(P, start, pauses_only=True))
    light = lightly_smoothed(P)
    # the last pause before the return; if the last candidate is a mere slowing-down (in the
    # return, or where outliers hide the release), after the last true pause
    lasts = [e for e in reversed(ends[:-1]) if e in pauses][:1] if ends[-1] not in pauses else []
    lasts.append(ends[-1])
    refused = None
    for last in dict.fromkeys(lasts):
        group = _release_group(S, ends, last, pauses)
        if last not in pauses and len(group) > 1:
            group = group[:-1]  # the slowing-down where the hand, backed off, sets out for rest
        span = _first_accepted(group, start, accept, still, light)
        if span is not None:
            return span
        refused = refused or (start, group[0])
    return refused


def grasp_start(positions: np.ndarray, g: int, still: np.ndarray | None = None) -> int:
    """The first sample of the handling phase after the grasp at ``g``: up to two samples on
    into the pause there (:func:`still_samples`)."""
    still = still_samples(positions) if still is None else still
    start = g
    while start + 1 < len(still) and still[start + 1] and start - g < 2:
        start += 1
    return start


def _release_group(S: np.ndarray, ends: list[int], last: int, pauses: set[int]) -> list[int]:
    """``last`` and the pauses before it that the hand only backed off from to reach it
    (:func:`_near_end`, on the robustly smoothed track ``S``), in order: where the hand may
    have let go."""
    group = [last]
    for e in reversed([e for e in ends if e < last][-MAX_RELEASES:]):
        if not _near_end(S, e - 1, last - 1):
            break  # the hand went on moving about the handle after it: no release
        if e in pauses:  # a mere slowing-down before the last pause lets nothing go
            group.insert(0, e)
    return group


def _first_accepted(
    group: list[int],
    start: int,
    accept: Callable[[int, int], tuple[int, int, np.ndarray] | None],
    still: np.ndarray,
    light: np.ndarray,
) -> tuple[int, int] | None:
    """The longest stretch from ``start`` to a member of the release ``group`` that a kind
    explains (``accept``), cut back to the earliest pause of the group it then backed off
    from by at most :data:`RETREAT` (or by :func:`trim_release`); None if there is none."""
    for i in reversed(range(len(group))):
        e = group[i]
        found = accept(start, e)
        if found is None:
            continue
        s1, e1, q = found
        before = slice(0, max(group[i - 1] - s1, 0)) if i > 0 else slice(0, 0)
        if i > 0 and not moved_along(q[before], light[s1:e1][before], net=True):
            continue  # the fit owes its travel to the backing off after the earlier pause
        for c in group[:i]:  # the hand let go at the earliest pause it then backed off from
            k = min(max(c - s1, 1), len(q)) - 1
            if abs(float(q[-1] - q[k])) <= RETREAT and accept(start, c) is not None:
                return start, c
        s2, e2 = trim_release(q, 0, len(q), still[s1:e1])
        if (s2, e2) != (0, len(q)) and accept(s1 + s2, s1 + e2) is not None:
            return s1 + s2, s1 + e2
        return start, e
    return None


def lightly_smoothed(P: np.ndarray) -> np.ndarray:
    """The track (N, 3) after a running median of three (single outliers) and a five-sample
    quadratic (Savitzky–Golay) smoothing, the ends held; for path lengths and speeds, where
    the running median of five would cut the corners of small loops."""
    P = np.asarray(P, dtype=np.float64)
    if len(P) < 5:
        return P
    M = median_filter(P, size=(3, 1), mode="nearest")
    return convolve1d(M, _SAVGOL_5_2, axis=0, mode="nearest")


def moved_along(q: np.ndarray, S: np.ndarray, *, net: bool = False) -> bool:
    """Whether the joint coordinate ``q`` (m of hand travel) of a stretch went at least
    :data:`MIN_EFFICIENCY` of the hand's path along the lightly smoothed track ``S`` of the
    same samples: the hand moved along the kind's motion, not about the handle.  The travel
    is the range of ``q``, or with ``net`` its net progress (medians of the first and last
    three: a hand wobbling on the spot makes none)."""
    if len(q) < 2:
        return False
    path = float(np.linalg.norm(np.diff(S, axis=0), axis=1).sum())
    k = max(1, min(3, len(q) // 3))
    travel = abs(float(np.median(q[-k:]) - np.median(q[:k]))) if net else float(np.ptp(q))
    return travel >= MIN_EFFICIENCY * path


def _near_end(S: np.ndarray, i: int, j: int) -> bool:
    """Whether, from sample ``i`` to ``j`` of the smoothed track ``S``, the hand only backed
    off — the pause at ``i`` may be the release, the one at ``j`` where the hand sets out for
    the rest: it stayed within one pause (:data:`LEAVE_PAUSE` m of path), or went at most
    :data:`RELEASE_SLACK` m of path, nearly straight (its end at least
    :data:`LEAVE_FRACTION` of its path from its start)."""
    path = float(np.linalg.norm(np.diff(S[i : j + 1], axis=0), axis=1).sum())
    if path <= LEAVE_PAUSE:
        return True
    return path <= RELEASE_SLACK and float(np.linalg.norm(S[j] - S[i])) >= LEAVE_FRACTION * path


def grasp_index(
    positions: np.ndarray, up: np.ndarray, approach: np.ndarray | None = None
) -> int | None:
    """The sample at which the hand took hold of the handle in a teaching track, or None.

    Where the hand first stops, having come in (along ``approach`` when given, else along its
    own last straight motion), and goes no further into the furniture over the next few
    centimetres of its path, near the deepest point of the track: the end of the insertion.
    The pause at the end of the approach, in front of the handle, is followed by the
    insertion, which goes further in; pauses in the opening came from further in.  Without the
    approach, a stop whose next stop the hand reaches by a short straight move further in (the
    insertion after an approach that ended sideways) gives way to that one.  On a smoothed
    track (running median of five: runs of outliers; then quadratic smoothing).
    """
    P = np.asarray(positions, dtype=np.float64)
    n = len(P)
    if n < 8:
        return None
    upv = np.asarray(up, dtype=np.float64)
    S = robust_smoothed(P)
    H = S - np.outer(S @ upv, upv)
    cum = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(S, axis=0), axis=1))]
    still = still_samples(P, S)
    a = None if approach is None else horizontal_unit(np.asarray(approach, float), upv)

    def arrival(t: int, depth: float) -> bool:
        lo = max(0, t - ARRIVAL_LOOKBACK)
        if a is not None:
            u = a
            if H[t] @ u - float(np.min(H[lo:t] @ u)) < ARRIVAL_IN:
                return False
        else:
            far = np.flatnonzero(np.linalg.norm(H[t] - H[lo:t], axis=1) >= ARRIVAL_IN)
            if not len(far):
                return False
            v = H[t] - H[lo + int(far[-1])]
            ray = insertion_direction(P, t + 1, upv)  # the straight ray in, if there is one
            u = ray if ray is not None else v / max(float(np.linalg.norm(v)), 1e-12)
        stop = min(n, int(np.searchsorted(cum, cum[t] + ARRIVAL_PATH)) + 1)
        stop = min(stop, t + ARRIVAL_MAX_SAMPLES + 1)
        if stop - t < 3:
            return False
        # the deepest it gets (through a running median of three: runs of outliers)
        gain = float(np.max(median_filter(H[t:stop] @ u, size=3, mode="nearest"))) - H[t] @ u
        if gain > max(ARRIVAL_GAIN, ARRIVAL_FRACTION * (cum[stop - 1] - cum[t])):
            return False
        return float(np.max(H @ u)) - float(H[t] @ u) <= depth

    # the first samples of each stop (within a long one, the hand came in long ago)
    before = [np.r_[np.zeros(k, dtype=bool), still[:-k]] for k in (1, 2, 3)]
    first = still & ~(before[0] & before[1] & before[2])
    stops = [t for t in range(2, n - 2) if first[t]]
    arrivals = (t for t in stops if arrival(t, ARRIVAL_DEPTH))
    g = next(arrivals, None)
    if g is None:
        # the hand went deeper later (holding no handle), or stopped too briefly to show in
        # the smoothed track: the first stop anywhere, else the first arrival at all
        g = next((t for t in stops if arrival(t, np.inf)), None)
        if g is None:
            g = next((t for t in range(2, n - 2) if arrival(t, ARRIVAL_DEPTH)), None)
    if g is None or a is not None:
        return g
    rest, light = H[0], lightly_smoothed(P)
    while True:  # without the approach: a short straight move further in to the next stop
        later = next(arrivals, None)
        if later is None or later - g > INSERT_LOOKBACK:
            return g
        step = H[later] - H[g]
        length = float(np.linalg.norm(step))
        if length < ARRIVAL_IN:
            continue  # the same stop
        out = H[g] - rest
        inward = float(out @ step) / max(float(np.linalg.norm(out)), 1e-12)
        rel = light[g : later + 1] - light[g]
        rel -= np.outer(rel @ upv, upv)  # seen from above, as the move in ``step``
        off = np.linalg.norm(rel - np.outer(rel @ step, step) / length**2, axis=1).max()
        if length > INSERT_BAND[1] or inward < 0.2 * length or off > STRAIGHT:
            return g  # not a straight move further in: the handling began at g
        g = later


def release_candidates(
    positions: np.ndarray, start: int, *, pauses_only: bool = False
) -> list[int]:
    """Candidate ends (exclusive) of a handling phase beginning at ``start`` of a teaching
    track, in order: at the end of each pause after it (the hand lets go with the hand
    still), a little into the long ones, and — unless ``pauses_only`` — after each local
    minimum of the hand's speed below :data:`SLOWED` (a pause that outliers hide); not the
    rest at the track's end."""
    P = np.asarray(positions, dtype=np.float64)
    n = len(P)
    S = robust_smoothed(P)
    speed = np.r_[np.inf, np.linalg.norm(S[2:] - S[:-2], axis=1), np.inf]
    out: list[int] = []
    for a, b in _runs(speed[start + 1 :] < STILL):
        a, b = a + start + 1, b + start + 1
        out += ([a + 2] if b - a > 4 else []) + [b]
    if not pauses_only:
        # a pause hidden by outliers or cut short still slows the hand: the slowest samples
        low = speed[1:-1] < SLOWED
        slowest = (speed[1:-1] <= speed[:-2]) & (speed[1:-1] <= speed[2:]) & low
        out += [int(i) + 2 for i in np.flatnonzero(slowest) + 1 if i > start + 1]
    return sorted(
        {e for e in out if e < n - SETTLE and _path_length(P[e:]) >= REST_PATH}  # not the rest
    )


def still_samples(positions: np.ndarray, smoothed: np.ndarray | None = None) -> np.ndarray:
    """Per-sample flag: the hand has (nearly) stopped — its robustly smoothed position moves
    less than :data:`STILL` (m) from the sample before to the sample after."""
    S = robust_smoothed(np.asarray(positions, dtype=np.float64)) if smoothed is None else smoothed
    if len(S) < 3:
        return np.ones(len(S), dtype=bool)
    return np.r_[False, np.linalg.norm(S[2:] - S[:-2], axis=1) < STILL, False]


def robust_smoothed(P: np.ndarray) -> np.ndarray:
    """The track (N, 3) after a running median of five (pairs of outliers) and a five-sample
    quadratic smoothing, the ends held."""
    M = median_filter(P, size=(5, 1), mode="nearest") if len(P) >= 5 else P
    return convolve1d(M, _SAVGOL_5_2, axis=0, mode="nearest") if len(P) >= 5 else M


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
    step = np.linalg.norm(np.diff(lightly_smoothed(P), axis=0), axis=1)
    speed = np.r_[step[0], 0.5 * (step[1:] + step[:-1]), step[-1]]
    return speed < max(1.5 * noise, SLOW_FRACTION * float(np.median(speed)))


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
