"""Scoring and selecting furniture kinds for a hand track (the core side of the plugin contract).

In: each plugin's :class:`KindFit` of a :class:`Track` (the handling phase, in the track frame).
Out: :class:`ScoredFit` records (an :class:`~imfurn.models.Articulation` with statistics computed
the same way for every kind) and the selection: lowest ``BIC - 2 log prior`` among plausible fits.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from imfurn.errors import NoKindFits
from imfurn.models import Articulation

#: Fraction of samples the likelihood treats as gross outliers.
OUTLIER_RATE = 0.1
#: Smallest noise scale used in the likelihood (m): a person's hand and the gripper's compliance
#: on the handle wobble by several millimetres; smaller deviations are no evidence of curvature.
MIN_SIGMA = 0.008
#: Inliers must lie within this many noise scales (and at least MIN_THRESHOLD) of the curve.
THRESHOLD_SIGMAS = 3.0
MIN_THRESHOLD = 0.01
#: Generic plausibility: at least this fraction of inliers, and inlier RMS below this bound.
MIN_INLIER_FRACTION = 0.6
MAX_RMS = 0.015
#: ... and where the stretch is known to run from the grasp to the release (a teaching track
#: segmented by its phases), so that nothing but gross outliers should be left over: a
#: wandering hand fits a line or an arc no better than this.
PHASE_MIN_INLIER_FRACTION = 0.7
PHASE_MAX_RMS = 0.012
#: Net progress of q over its path length: a person opening furniture moves one way.
MIN_PROGRESS = 0.5
#: Opening moves the hand out of the furniture (a drawer, a door) or along its board (a sliding
#: door), never into it: a handling phase whose net motion lies within this angle (degrees) of
#: the approach direction is refused for every kind — it is the approach or the insertion.
MAX_INTO_ANGLE_DEG = 60.0
#: ... judged only when the net motion is at least this long (m), and when the approach is
#: trusted this far (given, or from the hand's orientations; the direction of the insertion is
#: off by more than 30° in 2-4 % of synthetic teaching tracks, enough to put a sliding door's
#: motion within 60° of it).
MIN_NET_MOTION = 0.03
DIRECTION_CONFIDENCE = 0.5
#: From this confidence the approach tells a motion out of the furniture from one into it —
#: what the kinds' sign checks ask (:func:`direction_known`): the insertion into a grasp found
#: by the teaching phases is never that far off.
SIGN_CONFIDENCE = 0.45
#: Smallest noise scale (rad) of the hand's turning in the likelihood of its orientations.
MIN_TURN_SIGMA = np.radians(2.0)
#: Fraction of orientation samples treated as the hand turning on the handle (slip, re-grip).
TURN_OUTLIER_RATE = 0.1
#: Fewest samples in a handling phase: below, a line (2 free parameters across it) and a hinge
#: (4) leave too few samples over to tell the kinds apart or to find outliers.
MIN_HANDLE_SAMPLES = 8
#: Most free parameters a plugin may report for its fit.
MAX_PARAMS = 64
#: Most entries of ``KindFit.params``, and the longest string in it or in ``reason``.
MAX_FIT_PARAMS = 64
MAX_TEXT_CHARS = 300
#: Largest magnitude of any number of a plugin's fit (m, rad, log prior): positions are within
#: 1e4 m, so anything larger is garbage, and would overflow the statistics.
MAX_FIT_VALUE = 1e6
JOINT_TYPES = ("prismatic", "revolute")


@dataclass(frozen=True, eq=False)
class Track:
    """The handling phase of a hand track, as a plugin's :func:`imfurn_fit` receives it.

    ``positions`` (N, 3) in metres in the track's frame; ``orientations`` (N, 3, 3) hand rotation
    matrices or None; ``up`` the unit gravity-up direction; ``approach`` the unit horizontal
    direction in which the hand approached the board (into the furniture) or None;
    ``approach_confidence`` 1 when given by the caller, lower when inferred, 0 when unknown;
    ``approach_sigma_deg`` how far (1 σ) the approach may be off the board's normal, by its
    source (None when unknown);
    ``noise`` the robust position noise (m); ``threshold`` the inlier distance (m); ``rng`` a
    seeded generator for sample consensus.
    """

    positions: np.ndarray
    up: np.ndarray
    threshold: float
    noise: float
    rng: np.random.Generator
    times: np.ndarray | None = None
    orientations: np.ndarray | None = None
    approach: np.ndarray | None = None
    approach_confidence: float = 0.0
    approach_sigma_deg: float | None = None

    @property
    def n(self) -> int:
        return len(self.positions)


@dataclass
class KindFit:
    """What a plugin's fit returns (see :func:`imfurn.plugin.hookspecs.imfurn_fit`).

    ``residuals`` (N,) are the distances of every sample from the fitted curve (m); ``q`` (N,)
    each sample's joint coordinate, 0 at the first sample and growing with the opening; ``scale``
    converts q to metres of hand travel (1 for prismatic, the radius for revolute).
    ``at_bound`` names the parameters the fit held at a bound of the kind's prior (e.g.
    ``"radius"`` at the widest door): the motion asked for more than the kind allows, so when
    the kind is forced (nothing to compare it with) the core rejects the fit.
    ``params`` values are strings, booleans, integers or finite floats (they go to JSON).
    """

    joint_type: str
    axis: np.ndarray
    origin: np.ndarray
    residuals: np.ndarray
    q: np.ndarray
    n_params: int
    radius: float | None = None
    scale: float = 1.0
    log_prior: float = 0.0
    reason: str | None = None
    params: dict[str, Any] = field(default_factory=dict)
    at_bound: tuple[str, ...] = ()


def checked_fit(fit: object, n: int, joint_type: str | None = None) -> KindFit:
    """A plugin's answer to :func:`~imfurn.plugin.hookspecs.imfurn_fit` for ``n`` samples, validated
    field by field, as a new :class:`KindFit` of plain types (float64 arrays, Python numbers).

    ``joint_type`` is the kind's declared one (the fit must agree).  Raises TypeError or
    ValueError saying which field is wrong and what is allowed.
    """
    if not isinstance(fit, KindFit):
        raise TypeError(f"imfurn_fit returned {type(fit).__name__}, not KindFit")
    jt = fit.joint_type
    if not isinstance(jt, str) or jt not in JOINT_TYPES:
        raise ValueError(f"KindFit.joint_type must be 'prismatic' or 'revolute', got {jt!r:.40}")
    if joint_type is not None and jt != joint_type:
        raise ValueError(f"KindFit.joint_type is {jt!r}, but the kind is declared {joint_type!r}")
    residuals = _floats(fit.residuals, (n,), "residuals")
    if np.any(residuals < 0):
        raise ValueError("KindFit.residuals must be distances (>= 0)")
    axis = _floats(fit.axis, (3,), "axis")
    if np.linalg.norm(axis) < 1e-9:
        raise ValueError("KindFit.axis must not be zero")
    n_params = fit.n_params
    if not isinstance(n_params, (int, np.integer)) or isinstance(n_params, bool):
        raise TypeError(f"KindFit.n_params must be an integer, got {type(n_params).__name__}")
    if not 0 <= n_params <= MAX_PARAMS:
        raise ValueError(f"KindFit.n_params must be 0 to {MAX_PARAMS}, got {n_params}")
    radius = None if fit.radius is None else _real(fit.radius, "radius", positive=True)
    if jt == "revolute" and radius is None:
        raise ValueError("KindFit.radius is required for a revolute fit")
    reason = fit.reason
    if reason is not None:
        if not isinstance(reason, str):
            raise TypeError(f"KindFit.reason must be a string or None, got {type(reason).__name__}")
        reason = _one_line(reason) or "the plugin rejected the fit without saying why"
    at_bound = fit.at_bound
    if not isinstance(at_bound, (tuple, list)) or not all(isinstance(a, str) for a in at_bound):
        raise TypeError("KindFit.at_bound must be a tuple of parameter names")
    return KindFit(
        joint_type=jt,
        axis=axis,
        origin=_floats(fit.origin, (3,), "origin"),
        residuals=residuals,
        q=_floats(fit.q, (n,), "q"),
        n_params=int(n_params),
        radius=radius,
        scale=_real(fit.scale, "scale", positive=True),
        log_prior=_real(fit.log_prior, "log_prior"),
        reason=reason,
        params=_checked_params(fit.params),
        at_bound=tuple(_one_line(a) for a in at_bound[:MAX_FIT_PARAMS]),
    )


def _floats(value: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    if isinstance(value, (str, bytes)):
        raise TypeError(f"KindFit.{name} must be numbers, got {type(value).__name__}")
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != shape:
        raise ValueError(f"KindFit.{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(np.abs(arr) > MAX_FIT_VALUE):
        raise ValueError(f"KindFit.{name} must be finite numbers within ±{MAX_FIT_VALUE:g}")
    return arr


def _real(value: Any, name: str, *, positive: bool = False) -> float:
    if not isinstance(value, (int, float, np.integer, np.floating)) or isinstance(value, bool):
        raise TypeError(f"KindFit.{name} must be a number, got {type(value).__name__}")
    x = float(value)
    if not (np.isfinite(x) and abs(x) <= MAX_FIT_VALUE) or (positive and x <= 0):
        raise ValueError(
            f"KindFit.{name} must be a{' positive' if positive else ''} number within "
            f"±{MAX_FIT_VALUE:g}"
        )
    return x


def _one_line(text: str) -> str:
    text = " ".join(text.split())
    return text if len(text) <= MAX_TEXT_CHARS else text[: MAX_TEXT_CHARS - 3] + "..."


def _checked_params(params: Any) -> dict[str, Any]:
    if not isinstance(params, dict):
        raise TypeError(f"KindFit.params must be a dict, got {type(params).__name__}")
    if len(params) > MAX_FIT_PARAMS:
        raise ValueError(f"KindFit.params holds {len(params)} entries (at most {MAX_FIT_PARAMS})")
    out: dict[str, Any] = {}
    for key, value in params.items():
        if not isinstance(key, str) or not 0 < len(key) <= 64:
            raise TypeError("KindFit.params keys must be strings of 1 to 64 characters")
        if isinstance(value, str):
            out[key] = _one_line(value)
        elif isinstance(value, (bool, np.bool_)):
            out[key] = bool(value)
        elif isinstance(value, (int, np.integer)) and abs(int(value)) < 2**63:
            out[key] = int(value)
        elif isinstance(value, (float, np.floating)) and np.isfinite(value):
            out[key] = float(value)
        else:
            raise TypeError(
                f"KindFit.params[{key!r:.40}] must be a string, boolean, integer or finite "
                f"float, got {type(value).__name__}"
            )
    return out


@dataclass(frozen=True)
class ScoredFit:
    """A plugin's fit scored by the core: the articulation, the selection score and the reason
    it was rejected (None if plausible)."""

    kind: str
    articulation: Articulation
    score: float
    reason: str | None
    inliers: np.ndarray
    q: np.ndarray | None = None  #: each sample's joint coordinate (KindFit.q)


def inlier_threshold(noise: float) -> float:
    """Inlier distance (m) for a track with robust position noise ``noise``."""
    return max(THRESHOLD_SIGMAS * noise, MIN_THRESHOLD)


def shared_sigma(fits: list[KindFit], noise: float) -> float:
    """One noise scale for every kind's likelihood: the robust residual scale of the best fit,
    floored by the track's local noise and :data:`MIN_SIGMA` — so kinds are compared fairly."""
    scales = [
        1.4826 * float(np.median(f.residuals)) / 1.1774  # median of a 2D Rayleigh = 1.1774 σ
        for f in fits
        if len(f.residuals)
    ]
    best = min(scales) if scales else 0.0
    return max(best, noise, MIN_SIGMA)


def effective_fraction(fits: list[KindFit]) -> float:
    """Fraction of samples that count as independent, from the residuals' lag-1 autocorrelation
    of the best-fitting kind: a person's hand wobbles smoothly, so neighbouring samples share
    their error and N samples carry less evidence than N independent ones.  In (0, 1]."""
    if not fits:
        return 1.0
    best = min(fits, key=lambda f: float(np.median(f.residuals)))
    r = np.asarray(best.residuals, dtype=np.float64)
    r = r - r.mean()
    den = float(r @ r)
    if len(r) < 4 or den <= 0:
        return 1.0
    rho = float(np.clip((r[1:] @ r[:-1]) / den, 0.0, 0.95))
    return (1 - rho) / (1 + rho)


def log_likelihood(residuals: np.ndarray, sigma: float, extent: float) -> float:
    """Log-likelihood of perpendicular residuals under a 2D Gaussian / uniform-disc mixture.

    ``extent`` (m) is the radius of the disc over which outliers are spread.
    """
    r2 = np.asarray(residuals) ** 2
    gauss = (1 - OUTLIER_RATE) * np.exp(-0.5 * r2 / sigma**2) / (2 * np.pi * sigma**2)
    uniform = OUTLIER_RATE / (np.pi * max(extent, 10 * sigma) ** 2)
    return float(np.sum(np.log(gauss + uniform)))


def grip(R: np.ndarray, D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The hand's fixed grip on the board, ``X`` with ``R_i ≈ D_i X`` for the hand's rotations
    ``R`` (N, 3, 3) and the board's ``D`` (N, 3, 3) (track frame), and the angles (rad) by which
    each sample departs from it.

    ``X`` (3, 3) is the chordal mean of ``D_i^T R_i``, taken again over the samples within three
    median residuals so that a slip does not bias it; with the board closed (``D = I``) it is
    the hand's rotation at the grasp.
    """
    G = np.einsum("nji,njk->nik", D, R)
    X = _mean_rotation(G)
    angles = _angles_from(X, G)
    keep = angles <= 3.0 * max(float(np.median(angles)), 1e-6)
    if 3 <= keep.sum() < len(angles):
        X = _mean_rotation(G[keep])
        angles = _angles_from(X, G)
    return X, angles


def _mean_rotation(G: np.ndarray) -> np.ndarray:
    """The chordal mean of rotation matrices (N, 3, 3): the rotation nearest their sum."""
    U, _, Vt = np.linalg.svd(G.sum(axis=0))
    if np.linalg.det(U @ Vt) < 0:
        U[:, -1] = -U[:, -1]
    return U @ Vt


def _angles_from(X: np.ndarray, G: np.ndarray) -> np.ndarray:
    """Rotation angles (rad) of ``X^T G_i``, from the trace."""
    cos = (np.einsum("ij,nij->n", X, G) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


def turn_log_likelihood(angles: np.ndarray, sigma: float) -> float:
    """Log-likelihood of turn residuals of magnitude ``angles``: the rotation vector of the
    error as an isotropic 3D Gaussian of scale ``sigma``, mixed with slips spread evenly over
    the ball of rotations (radius π)."""
    a2 = np.asarray(angles) ** 2
    gauss = np.exp(-0.5 * a2 / sigma**2) / (2 * np.pi * sigma**2) ** 1.5
    uniform = 1.0 / (4.0 / 3.0 * np.pi**4)
    return float(np.sum(np.log((1 - TURN_OUTLIER_RATE) * gauss + TURN_OUTLIER_RATE * uniform)))


def turn_sigma(residual_sets: list[np.ndarray]) -> float:
    """One angular noise scale for every kind: the robust scale of the best kind's turn
    residuals (the median of a Maxwell variable is 1.538 σ), floored by MIN_TURN_SIGMA."""
    medians = [float(np.median(a)) for a in residual_sets if len(a)]
    return max(min(medians) / 1.538 if medians else 0.0, MIN_TURN_SIGMA)


def progress(q: np.ndarray) -> float:
    """Net change of ``q`` over its path length (1 = strictly monotone, 0 = back and forth)."""
    if len(q) < 2:
        return 0.0
    path = float(np.sum(np.abs(np.diff(q))))
    return abs(float(q[-1] - q[0])) / path if path > 0 else 0.0


def _generic_reason(
    fit: KindFit,
    track: Track,
    inl: np.ndarray,
    qi: np.ndarray,
    rms: float,
    forced: bool,
    whole: bool = False,
) -> str | None:
    """The core's own checks of a plausible-looking fit, the same for every kind: enough
    samples, enough inliers, a small RMS, one-way progress, not into the furniture, and (when
    the kind was forced) not held at its prior's bound; the first that fails, or None.
    ``whole``: the track runs from the grasp to the release (stricter inliers and RMS)."""
    n = track.n
    reason = None
    frac = inl.mean()
    prog = progress(_smooth(qi))
    min_frac = PHASE_MIN_INLIER_FRACTION if whole else MIN_INLIER_FRACTION
    max_rms = PHASE_MAX_RMS if whole else MAX_RMS
    if n < MIN_HANDLE_SAMPLES:
        reason = (
            f"the handling phase holds only {n} samples; at least {MIN_HANDLE_SAMPLES} are "
            "needed to tell the kinds apart"
        )
    elif frac < min_frac:
        reason = (
            f"only {frac:.0%} of samples lie within {track.threshold * 1000:.0f} mm of the "
            f"fitted {fit.joint_type} motion"
        )
    elif rms > max_rms:
        reason = f"the motion deviates {rms * 1000:.0f} mm RMS from the fitted curve"
    elif prog < MIN_PROGRESS:
        reason = f"the motion goes back and forth (net progress {prog:.0%} of its path)"
    elif (
        track.approach_confidence >= DIRECTION_CONFIDENCE
        and (into := into_furniture_angle(track.positions, inl, track.approach)) is not None
    ):
        reason = (
            f"the hand moves into the furniture ({into:.0f}° from the approach direction); "
            "opening moves it out of the furniture or along its board"
        )
    elif forced and fit.at_bound:
        held = ", ".join(
            f"radius {fit.radius:.2f} m" if a == "radius" and fit.radius else a
            for a in fit.at_bound
        )
        reason = (
            f"the kind does not explain the motion: the fit needs its {held} at the bound "
            "of the kind's prior"
        )
    return reason


def score_fit(
    kind: str,
    fit: KindFit,
    track: Track,
    sigma: float,
    prior_weight: float = 1.0,
    frame: str = "track",
    independent: float = 1.0,
    turn_ll: float = 0.0,
    forced: bool = False,
    whole: bool = False,
) -> ScoredFit:
    """Turn a plugin's :class:`KindFit` into a scored :class:`Articulation` (core statistics).

    ``independent`` is the fraction of samples counted as independent evidence
    (:func:`effective_fraction`); it scales the log-likelihood and the BIC's sample count.
    ``turn_ll`` is the log-likelihood of the hand's orientations under the kind's board motion
    (:func:`turn_log_likelihood`, already scaled), 0 when they are not known.  ``forced``: the
    kind was asked for by name, so a fit held at its prior's bound (``fit.at_bound``) is
    rejected — with no other kind to lose to, its prior's penalty alone would not reject it.
    ``whole``: the track is known to run from the grasp to the release (the stricter
    :data:`PHASE_MIN_INLIER_FRACTION` and :data:`PHASE_MAX_RMS` apply).
    """
    r = np.asarray(fit.residuals, dtype=np.float64)
    q = np.asarray(fit.q, dtype=np.float64)
    n = track.n
    inl = r < track.threshold
    extent = float(np.linalg.norm(np.ptp(track.positions, axis=0))) / 2
    ll = log_likelihood(r, sigma, extent) * independent + turn_ll
    bic = fit.n_params * np.log(max(n * independent, 2.0)) - 2 * ll
    qi = q[inl] if inl.sum() >= 2 else q
    rms = float(np.sqrt(np.mean(r[inl] ** 2))) if inl.any() else float(np.sqrt(np.mean(r**2)))
    reason = (
        fit.reason
        if fit.reason is not None
        else _generic_reason(fit, track, inl, qi, rms, forced, whole)
    )
    art = Articulation(
        kind=kind,
        joint_type=fit.joint_type,  # type: ignore[arg-type]
        frame=frame,
        axis=fit.axis,
        origin=fit.origin,
        radius=fit.radius,
        q_range=(float(np.min(qi)), float(np.max(qi))),
        rms=rms,
        n_samples=n,
        n_inliers=int(inl.sum()),
        log_likelihood=ll,
        n_params=fit.n_params,
        bic=float(bic),
        up=track.up,
        approach=track.approach,
        params=dict(fit.params),
    )
    score = float(bic) - 2.0 * fit.log_prior - 2.0 * np.log(prior_weight)
    return ScoredFit(kind, art, score, reason, inl, q)


def direction_known(track: Track) -> bool:
    """Whether ``track.approach`` is trusted enough to tell a motion out of the furniture from
    one into it (:data:`SIGN_CONFIDENCE`): for a kind's checks of the sign of its motion (a
    drawer comes out, a door's arc starts out of the board), which an error of tens of degrees
    cannot flip — not for limits on angles."""
    return track.approach is not None and track.approach_confidence >= SIGN_CONFIDENCE


def net_motion(positions: np.ndarray, inliers: np.ndarray) -> np.ndarray:
    """The hand's net displacement over a handling phase: from the median of its first few
    inliers to the median of its last few (three from nine inliers on: medians shrug off an
    outlier that happens to lie on the fitted curve)."""
    P = np.asarray(positions, dtype=np.float64)
    idx = np.flatnonzero(inliers)
    if len(idx) < 2:
        idx = np.arange(len(P))
    k = max(1, min(3, len(idx) // 3))
    return np.median(P[idx[-k:]], axis=0) - np.median(P[idx[:k]], axis=0)


def into_furniture_angle(
    positions: np.ndarray, inliers: np.ndarray, approach: np.ndarray | None
) -> float | None:
    """The angle (degrees) between the hand's net motion and the approach direction when the
    hand moves into the furniture (within :data:`MAX_INTO_ANGLE_DEG` of the approach), else
    None — a kind-agnostic check of the motion's direction, not only of its line."""
    if approach is None or len(positions) < 2:
        return None
    d = net_motion(positions, inliers)
    length = float(np.linalg.norm(d))
    if length < MIN_NET_MOTION:
        return None
    a = np.asarray(approach, dtype=np.float64)
    cos = float(d @ a) / (length * max(float(np.linalg.norm(a)), 1e-12))
    angle = float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    return angle if angle < MAX_INTO_ANGLE_DEG else None


#: Joint coordinates are judged for progress on at most about this many block medians.
PROGRESS_BLOCKS = 25


def _smooth(q: np.ndarray, width: int = 3) -> np.ndarray:
    """q with its noise tamed for :func:`progress`: a running mean of ``width``, or for long,
    densely sampled tracks block medians (the noise of hundreds of tiny steps would otherwise
    outweigh the travel)."""
    if len(q) <= width:
        return q
    block = len(q) // PROGRESS_BLOCKS
    if block > width:
        m = len(q) // block
        return np.median(q[: m * block].reshape(m, block), axis=1)
    kernel = np.ones(width) / width
    return np.convolve(q, kernel, mode="valid")


def select(scored: list[ScoredFit], failed: dict[str, str] | None = None) -> ScoredFit:
    """The plausible fit with the lowest score; :class:`NoKindFits` if there is none.

    ``failed`` maps the kinds whose plugin gave no usable answer to why; they are listed last
    among the candidates of :class:`NoKindFits`.
    """
    failures = list((failed or {}).items())
    if not scored:
        if failures:
            raise NoKindFits("no kind plugin produced a fit (see `imfurn plugins`)", failures)
        raise NoKindFits("no furniture kind is registered: install a kind plugin")
    ok = [s for s in scored if s.reason is None]
    if ok:
        return min(ok, key=lambda s: s.score)
    ranked = sorted(scored, key=lambda s: s.score)
    best = ranked[0]
    raise NoKindFits(
        f"no furniture kind explains the motion; best candidate {best.kind!r} was rejected: "
        f"{best.reason}",
        [(s.kind, s.reason or "") for s in ranked] + failures,
    )
