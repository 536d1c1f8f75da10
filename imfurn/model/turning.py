"""The hand's turning as evidence: how a hand that holds the handle turns with each kind's
board, and the approach read from its grip on the closed board.

In: a kind's scored fit of a handling phase (track frame) and the hand's orientations (N, 3, 3)
in the same frame.  Out: per-kind log-likelihoods of the orientations
(:func:`turn_log_likelihoods`) and the approach direction (:func:`grip_approach`).
"""

from __future__ import annotations

import numpy as np

from imfurn.errors import PluginError
from imfurn.geometry import horizontal_unit
from imfurn.models import Articulation
from imfurn.plugin.registry import KindRegistry
from imfurn.plugin.scoring import (
    KindFit,
    ScoredFit,
    Track,
    grip,
    turn_log_likelihood,
    turn_sigma,
)

#: Samples per kind at which the board's rotation is asked of the plugin to score the turning.
TURN_SAMPLES = 12


def grip_approach(reg: KindRegistry, best: ScoredFit, track: Track) -> np.ndarray | None:
    """The approach (unit, horizontal) as the hand's z axis in its grip on the closed board
    (:func:`~imfurn.plugin.scoring.grip`), over the inliers of ``best``; None if too few."""
    if track.orientations is None or best.q is None:
        return None
    try:
        sampled = board_rotations(reg, best.articulation, best.q, best.inliers, 2 * TURN_SAMPLES)
    except PluginError:
        if reg.strict:
            raise
        return None  # reported by the registry; the approach from the first samples stays
    if sampled is None:
        return None
    idx, D = sampled
    return horizontal_unit(grip(track.orientations[idx], D)[0][:, 2], track.up, 0.3)


def board_rotations(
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


def turn_log_likelihoods(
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
            sampled = board_rotations(reg, sf.articulation, f.q, sf.inliers, TURN_SAMPLES)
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
