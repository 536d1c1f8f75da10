"""Where the hand took hold of the handle in a teaching track: the end of the insertion.

In: hand positions (N, 3) in the track frame (metres), ``up`` and optionally the approach
direction in that frame.  Out: the grasp sample (:func:`grasp_index`), the first sample of the
handling phase after it (:func:`grasp_start`), the insertion's direction; and the smoothed
tracks and the still samples that the segmentation (:mod:`imfurn.model.segmentation`) shares.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from scipy.ndimage import convolve1d, median_filter
from scipy.signal import savgol_coeffs

from imfurn.geometry import horizontal_unit

#: Five-sample quadratic smoothing weights (symmetric, so correlation and convolution agree).
_SAVGOL_5_2 = savgol_coeffs(5, 2)
#: The insertion: samples this far (m) from the grasp point, among the last INSERT_LOOKBACK
#: before the handling phase, lying within INSERT_TOLERANCE (m) of one straight ray into it.
INSERT_BAND = (0.02, 0.15)
INSERT_LOOKBACK = 15
INSERT_TOLERANCE = 0.012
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


def grasp_start(positions: np.ndarray, g: int, still: np.ndarray | None = None) -> int:
    """The first sample of the handling phase after the grasp at ``g``: up to two samples on
    into the pause there (:func:`still_samples`)."""
    still = still_samples(positions) if still is None else still
    start = g
    while start + 1 < len(still) and still[start + 1] and start - g < 2:
        start += 1
    return start


def lightly_smoothed(P: np.ndarray) -> np.ndarray:
    """The track (N, 3) after a running median of three (single outliers) and a five-sample
    quadratic (Savitzky–Golay) smoothing, the ends held; for path lengths and speeds, where
    the running median of five would cut the corners of small loops."""
    P = np.asarray(P, dtype=np.float64)
    if len(P) < 5:
        return P
    M = median_filter(P, size=(3, 1), mode="nearest")
    return convolve1d(M, _SAVGOL_5_2, axis=0, mode="nearest")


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
        return g  # with the approach, a stop is judged along it alone (a wobble goes deeper)
    return _after_insertion(g, arrivals, H)


def _after_insertion(g: int, arrivals: Iterator[int], H: np.ndarray) -> int:
    """Without the approach: the stop ``g``, or the later one of ``arrivals`` that the hand
    reached from it by a short straight move further in (away from where the track began): the
    insertion after an approach that ended sideways.  ``H``: the robustly smoothed track seen
    from above, so that a run of outliers in the insertion does not make it crooked."""
    while True:
        later = next(arrivals, None)
        if later is None or later - g > INSERT_LOOKBACK:
            return g
        step = H[later] - H[g]
        length = float(np.linalg.norm(step))
        if length < ARRIVAL_IN:
            continue  # the same stop
        out = H[g] - H[0]
        inward = float(out @ step) / max(float(np.linalg.norm(out)), 1e-12)
        rel = H[g : later + 1] - H[g]
        off = np.linalg.norm(rel - np.outer(rel @ step, step) / length**2, axis=1).max()
        if length > INSERT_BAND[1] or inward < 0.2 * length or off > STRAIGHT:
            return g  # not a straight move further in: the handling began at g
        g = later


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
