"""Validation of a hand track at the library's boundary.

In: what a caller passes to :func:`imfurn.fit_track` (array-likes of any type).  Out: a
:class:`TrackInput` of read-only float64 arrays in the caller's frame (metres, seconds,
rotation matrices), or an :class:`~imfurn.errors.InputError` naming source, field and sample.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from imfurn._types import FloatArray, Points3, Vec3
from imfurn.errors import InputError
from imfurn.geometry import quat_to_matrix
from imfurn.limits import MAX_COORDINATE, MAX_TIME
from imfurn.plugin.scoring import MIN_HANDLE_SAMPLES

__all__ = ["MAX_SAMPLES", "TrackInput", "check_track_input", "read_only"]

#: Most samples in one track (a 100 Hz record of a quarter of an hour).
MAX_SAMPLES = 100_000

_A = TypeVar("_A", np.ndarray, None)


@dataclass(frozen=True)
class TrackInput:
    """A validated hand track, every array a read-only view (plugins cannot change it):
    ``positions`` (N, 3), ``times`` (N,) increasing, ``orientations`` (N, 3, 3) hand rotations,
    ``gripper`` (N,) finger opening, ``up`` the unit gravity-up, ``approach`` the unit
    horizontal approach direction."""

    positions: Points3
    up: Vec3
    times: FloatArray | None = None
    orientations: FloatArray | None = None
    gripper: FloatArray | None = None
    approach: Vec3 | None = None

    @property
    def n(self) -> int:
        return len(self.positions)


def check_track_input(
    positions: object,
    *,
    times: object | None,
    orientations: object | None,
    gripper: object | None,
    up: Sequence[float],
    approach: Sequence[float] | None,
    seed: object,
    kind: object,
    source: str,
) -> TrackInput:
    """The validated track (see :func:`imfurn.model.analysis.fit_track` for what is allowed);
    ``seed`` and ``kind`` are checked too."""
    P = _positions(positions, source)
    n = len(P)
    t = None if times is None else _times(times, n, source)
    R = None if orientations is None else _orientations(orientations, n, source)
    g = None if gripper is None else _series(gripper, n, source, "gripper", MAX_COORDINATE)
    u = _direction(up, source, "up")
    a = (
        None
        if approach is None
        else _horizontal(_direction(approach, source, "approach"), u, source)
    )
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
    return TrackInput(
        positions=read_only(P),
        up=read_only(u),
        times=read_only(t),
        orientations=read_only(R),
        gripper=read_only(g),
        approach=read_only(a),
    )


def read_only(x: _A) -> _A:
    """A read-only view of ``x`` (the caller's array stays writable)."""
    if x is None:
        return None
    v = x.view()
    v.flags.writeable = False
    return v


def _horizontal(a: Vec3, up: Vec3, source: str) -> Vec3:
    """The approach ``a`` with its component along ``up`` removed, unit."""
    a = a - (a @ up) * up
    if np.linalg.norm(a) < 1e-6:
        raise InputError("must not be parallel to 'up'", source=source, field="approach")
    return a / np.linalg.norm(a)


def _array(value: object, source: str, field: str) -> FloatArray:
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


def _check_bound(arr: FloatArray, bound: float, source: str, field: str, unit: str) -> None:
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


def _check_finite(
    arr: FloatArray, source: str, field: str, message: str = "NaN or infinite"
) -> None:
    """InputError naming the first sample of ``arr`` that holds a NaN or an infinity."""
    bad = ~np.isfinite(arr)
    if bad.any():
        if arr.ndim > 1:
            bad = bad.any(axis=tuple(range(1, arr.ndim)))
        raise InputError(message, source=source, field=field, index=int(np.flatnonzero(bad)[0]))


def _positions(value: object, source: str) -> Points3:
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
    _check_finite(P, source, "positions", "position is NaN or infinite")
    _check_bound(P, MAX_COORDINATE, source, "positions", " m")
    distinct = len(np.unique(np.round(P, 6), axis=0))
    if distinct < 3:
        raise InputError(
            f"needs at least 3 distinct points, got {distinct}", source=source, field="positions"
        )
    return P


def _series(value: object, n: int, source: str, field: str, bound: float) -> FloatArray:
    a = _array(value, source, field)
    if a.shape != (n,):
        raise InputError(f"expected {n} values, got shape {a.shape}", source=source, field=field)
    _check_finite(a, source, field)
    _check_bound(a, bound, source, field, " s" if field == "t" else " m")
    return a


def _times(value: object, n: int, source: str) -> FloatArray:
    t = _series(value, n, source, "t", MAX_TIME)
    d = np.diff(t)
    if np.any(d <= 0):
        i = int(np.flatnonzero(d <= 0)[0]) + 1
        raise InputError(
            f"time does not increase ({t[i]} after {t[i - 1]})", source=source, field="t", index=i
        )
    return t


def _orientations(value: object, n: int, source: str) -> FloatArray:
    """(N, 3, 3) rotation matrices from (N, 4) quaternions ``x, y, z, w``."""
    q = _array(value, source, "orientations")
    if q.shape != (n, 4):
        raise InputError(
            f"expected ({n}, 4) quaternions qx qy qz qw, got shape {q.shape}",
            source=source,
            field="orientations",
        )
    _check_finite(q, source, "orientations")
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


def _direction(value: Sequence[float], source: str, field: str) -> Vec3:
    """A unit 3-vector from ``value`` (finite, non-zero; a huge one without overflow)."""
    v = _array(value, source, field)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise InputError("expected a non-zero 3-vector", source=source, field=field)
    if np.abs(v).max() > 1e150:  # the norm of a huge vector would overflow
        v = v / np.abs(v).max()
    if np.linalg.norm(v) < 1e-9:
        raise InputError("expected a non-zero 3-vector", source=source, field=field)
    return v / np.linalg.norm(v)
