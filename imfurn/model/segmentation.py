"""Segmentation of a hand track into the five phases of the paper's Fig. 5.

In: hand positions (N, 3) in the track frame (metres), optionally the gripper opening.  Out: the
handling phase ``[start, stop)`` and the :class:`~imfurn.models.Phases` around it (approach,
insert, handle, release, return); only insert..release enter the IM-model.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.ndimage import median_filter

from imfurn.model.grasp_search import (
    STILL,
    grasp_index,
    grasp_start,
    insertion_direction,
    lightly_smoothed,
    robust_smoothed,
    still_samples,
)
from imfurn.models import Phases

__all__ = [
    "grasp_index",
    "grasp_start",
    "handle_from_constraint",
    "handle_from_gripper",
    "handle_from_phases",
    "insertion_direction",
    "lightly_smoothed",
    "moved_along",
    "phases_from_handle",
    "release_candidates",
    "returns_to_start",
    "robust_smoothed",
    "slow_samples",
    "still_samples",
    "trim_ends",
    "trim_release",
]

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
#: "Slow": below this fraction of the track's median speed.
SLOW_FRACTION = 0.6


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
    accept: Callable[[int, int], tuple[int, int, np.ndarray, str] | None],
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
    ``(start, stop, q, kind)`` (the span as fitted, q in metres of hand travel, the kind that
    explains it).  Never an earlier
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
        # a grasp with no release after it (nothing but the return follows): no stretch is a
        # handling phase, and the rest of the track is fitted so that every kind says why
        return start, len(P)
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
        # past the last pause, the stretch must have moved along before it too
        paused = None
        if group[0] not in pauses:
            paused = max((p for p in pauses if start < p < group[0]), default=None)
        span = _first_accepted(group, start, accept, still, light, paused)
        if span is not None:
            return span
        refused = refused or (start, group[0])
    return refused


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
    accept: Callable[[int, int], tuple[int, int, np.ndarray, str] | None],
    still: np.ndarray,
    light: np.ndarray,
    paused: int | None = None,
) -> tuple[int, int] | None:
    """The longest stretch from ``start`` to a member of the release ``group`` that a kind
    explains (``accept``), cut back to the earliest pause of the group it then backed off
    from by at most :data:`RETREAT` (or by :func:`trim_release`); None if there is none.
    ``paused``: the last pause before a group of mere slowings-down: the hand must have
    moved along the kind's motion before it, as before any earlier pause of the group."""
    for i in reversed(range(len(group))):
        e = group[i]
        found = accept(start, e)
        if found is None:
            continue
        s1, e1, q, kind = found
        earlier = group[i - 1] if i > 0 else paused
        before = slice(0, max(earlier - s1, 0)) if earlier is not None else slice(0, 0)
        if earlier is not None and not moved_along(q[before], light[s1:e1][before], net=True):
            continue  # the fit owes its travel to the backing off after the earlier pause
        for c in group[:i]:  # the hand let go at the earliest pause it then backed off from
            k = min(max(c - s1, 1), len(q)) - 1
            if abs(float(q[-1] - q[k])) > RETREAT:
                continue
            cut = accept(start, c)
            # the same motion up to its release: a stretch that only another kind explains
            # once cut back was not backed off from, it went on along this kind's motion
            if cut is not None and cut[3] == kind:
                return start, c
        s2, e2 = trim_release(q, 0, len(q), still[s1:e1])
        if (s2, e2) != (0, len(q)) and accept(s1 + s2, s1 + e2) is not None:
            return s1 + s2, s1 + e2
        return start, e
    return None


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
