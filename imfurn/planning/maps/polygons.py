"""Obstacle polygons, checked: finite, within the map's limits, of non-zero area and simple.

In: vertex lists ``(k, 2)`` (world frame, metres; either orientation; a closed ring's repeated
last vertex dropped); out: ``(k, 2)`` float64 arrays, or an :class:`~imfurn.errors.InputError`
naming the polygon (``polygons[i]``) and why."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from imfurn._types import FloatArray
from imfurn.errors import InputError
from imfurn.planning.maps import limits
from imfurn.planning.maps.batches import offsets, pieces

__all__ = [
    "as_polygon",
    "checked_polygons",
    "closed_ring_dropped",
    "first_not_simple",
    "names_heights",
    "point",
    "polygon_problem",
]

# candidate edge pairs tested at most when checking that a polygon does not cross itself
_MAX_PAIR_TESTS = 50_000_000


def _area(poly: FloatArray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def closed_ring_dropped(arr: FloatArray) -> FloatArray:
    if arr.ndim == 2 and arr.shape[0] > 3 and np.allclose(arr[0], arr[-1]):
        return arr[:-1]  # closed ring given: drop the repeated vertex
    return arr


def as_polygon(poly: Any, where: str) -> FloatArray:
    try:
        arr = np.asarray(poly, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(
            f"a polygon must be a (k >= 3, 2) array of numbers: {exc}", field=where
        ) from None
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 3:
        raise InputError(f"a polygon must be (k >= 3, 2), got shape {arr.shape}", field=where)
    if not np.all(np.isfinite(arr)):
        raise InputError("polygon has non-finite coordinates", field=where)
    return closed_ring_dropped(arr)


def checked_polygons(
    polygons: Iterable[Any], where: str, *, first: int = 0, vertices: int = 0
) -> list[FloatArray]:
    """``polygons`` as ``(k, 2)`` arrays, each a valid obstacle (:func:`polygon_problem`),
    within the map's limits counting ``first`` polygons and ``vertices`` vertices already
    there; InputError naming ``where[i]`` otherwise."""
    if isinstance(polygons, np.ndarray) and polygons.ndim == 3:
        polygons = list(polygons)
    out: list[FloatArray] = []
    for i, p in enumerate(polygons, start=first):
        if i >= limits.MAX_MAP_OBJECTS:
            raise InputError(f"a map holds at most {limits.MAX_MAP_OBJECTS} obstacles", field=where)
        field = f"{where}[{i}]"
        arr = as_polygon(p, field)
        vertices += len(arr)
        if vertices > limits.MAX_MAP_VERTICES:
            raise InputError(
                f"a map holds at most {limits.MAX_MAP_VERTICES} polygon vertices in all",
                field=field,
            )
        problem = polygon_problem(arr, simple=False)
        if problem is not None:
            raise InputError(problem, field=field)
        out.append(arr)
    hit = first_not_simple(out)
    if hit is not None:
        raise InputError(hit[1], field=f"{where}[{first + hit[0]}]")
    return out


def names_heights(
    n: int, names: Sequence[str] | None, heights: Sequence[float | None] | None
) -> tuple[tuple[str, ...], tuple[float | None, ...]]:
    """Names and heights of ``n`` polygons, checked: strings; None or finite and positive."""
    names_t = tuple(names) if names is not None else ("",) * n
    heights_t = tuple(heights) if heights is not None else (None,) * n
    if len(names_t) != n or len(heights_t) != n:
        raise InputError("names and heights need one entry per polygon", field="polygons")
    for i, name in enumerate(names_t):
        if not isinstance(name, str):
            raise InputError(
                f"a name must be a string, got {type(name).__name__}", field=f"names[{i}]"
            )
    out: list[float | None] = []
    for i, h in enumerate(heights_t):
        if h is not None:
            try:
                h = float(h)
            except (TypeError, ValueError):
                raise InputError(
                    f"a height must be a number or None, got {h!r}", field=f"heights[{i}]"
                ) from None
            if not (math.isfinite(h) and h > 0.0):
                raise InputError(
                    f"a height must be finite and positive (m) or None (full height), got {h}",
                    field=f"heights[{i}]",
                )
        out.append(h)
    return names_t, tuple(out)


def polygon_problem(arr: FloatArray, *, simple: bool = True) -> str | None:
    """Why ``arr`` (k, 2) is not a valid obstacle polygon, or None: finite, within
    :data:`~imfurn.planning.maps.limits.MAX_MAP_COORD`, non-zero area and (``simple``) not
    crossing or touching itself."""
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 3:
        return f"a polygon must be (k >= 3, 2), got shape {arr.shape}"
    if not np.all(np.isfinite(arr)):
        return "polygon has non-finite coordinates"
    if float(np.max(np.abs(arr))) > limits.MAX_MAP_COORD:
        return f"polygon coordinates must lie within {limits.MAX_MAP_COORD:g} m of the world origin"
    if abs(_area(arr)) < 1e-12:
        return "polygon has zero area"
    return _simplicity_problem(_self_intersection(arr)) if simple else None


def _simplicity_problem(hit: tuple[int, int] | None) -> str | None:
    if hit is None:
        return None
    i, j = hit
    if i < 0:
        return (
            f"polygon is too intricate to check that it does not cross itself (more than "
            f"{_MAX_PAIR_TESTS} overlapping edge pairs); split it into smaller polygons"
        )
    return (
        f"polygon crosses or touches itself: edge {i} (from vertex {i}) meets edge {j} "
        f"(from vertex {j}); obstacles must be simple polygons"
    )


def first_not_simple(polys: Sequence[FloatArray]) -> tuple[int, str] | None:
    """The first polygon of ``polys`` that crosses or touches itself and why, or None.
    Small polygons of one size are checked together (a map of many boxes)."""
    bad: list[tuple[int, str]] = []
    by_size: dict[int, list[int]] = {}
    for i, p in enumerate(polys):
        if 4 <= len(p) <= 16:
            by_size.setdefault(len(p), []).append(i)
        elif len(p) > 16:
            problem = _simplicity_problem(_self_intersection(p))
            if problem is not None:
                bad.append((i, problem))
                break  # later polygons cannot come first
    for k, members in by_size.items():
        V = np.stack([polys[i] for i in members])  # (m, k, 2)
        W = np.roll(V, -1, axis=1)
        dup = np.any(np.all(V == W, axis=2), axis=1)
        D = W - V
        Dn = np.roll(D, -1, axis=1)
        cross = D[..., 0] * Dn[..., 1] - D[..., 1] * Dn[..., 0]
        fold = np.any((cross == 0.0) & (np.einsum("mkj,mkj->mk", D, Dn) < 0.0), axis=1)
        ei, ej = np.triu_indices(k, 2)
        keep = ~((ei == 0) & (ej == k - 1))
        ei, ej = ei[keep], ej[keep]
        m = len(members)
        meet = _segments_meet(
            V[:, ei].reshape(-1, 2),
            W[:, ei].reshape(-1, 2),
            V[:, ej].reshape(-1, 2),
            W[:, ej].reshape(-1, 2),
        ).reshape(m, len(ei))
        for r in np.flatnonzero(dup | fold | meet.any(axis=1)):
            i = members[int(r)]
            problem = _simplicity_problem(_self_intersection(polys[i]))  # repeats dropped
            if problem is not None:
                bad.append((i, problem))
                break
    return min(bad) if bad else None


def _self_intersection(poly: FloatArray) -> tuple[int, int] | None:
    """Two edges of ``poly`` that cross, touch or fold back onto each other, as the indices
    of their first vertices (edge ``i`` runs from vertex ``i`` to ``i + 1``), or None when
    the polygon is simple; ``(-1, -1)`` when there are too many candidate pairs to test.
    Repeated consecutive vertices are ignored."""
    keep = np.any(poly != np.roll(poly, 1, axis=0), axis=1)
    ids = np.flatnonzero(keep)
    V = poly[keep]
    k = len(V)
    if k < 3:
        return None
    A, B = V, np.roll(V, -1, axis=0)
    D = B - A
    Dn = np.roll(D, -1, axis=0)
    cross = D[:, 0] * Dn[:, 1] - D[:, 1] * Dn[:, 0]
    fold = (cross == 0.0) & (np.einsum("ij,ij->i", D, Dn) < 0.0)
    if fold.any():  # an edge going straight back along the previous one
        i = int(np.flatnonzero(fold)[0])
        return int(ids[i]), int(ids[(i + 1) % k])
    if k == 3:
        return None
    for ei, ej in _candidate_pairs(A, B):
        if ei is None:
            return -1, -1
        adjacent = (np.abs(ei - ej) == 1) | (np.abs(ei - ej) == k - 1)
        ei, ej = ei[~adjacent], ej[~adjacent]
        hit = _segments_meet(A[ei], B[ei], A[ej], B[ej])
        if hit.any():
            m = int(np.flatnonzero(hit)[0])
            i, j = sorted((int(ei[m]), int(ej[m])))
            return int(ids[i]), int(ids[j])
    return None


def _candidate_pairs(A: FloatArray, B: FloatArray) -> Iterable[tuple[Any, Any]]:
    """Pairs of edges ``(ei, ej)`` whose bounding boxes overlap, in chunks (sort and sweep
    along the axis that gives fewer pairs); ``(None, None)`` when there are too many."""
    k = len(A)
    if k <= 32:
        ei, ej = np.triu_indices(k, 1)
        yield ei, ej
        return
    lo, hi = np.minimum(A, B), np.maximum(A, B)
    best = None
    for ax in (0, 1):
        order = np.argsort(lo[:, ax], kind="stable")
        end = np.searchsorted(lo[order, ax], hi[order, ax], side="right")
        cnt = np.maximum(end - np.arange(k) - 1, 0)
        total = int(cnt.sum())
        if best is None or total < best[0]:
            best = (total, ax, order, cnt)
    assert best is not None
    total, ax, order, cnt = best
    if total > _MAX_PAIR_TESTS:
        yield None, None
        return
    other = 1 - ax
    for p0, p1 in pieces(cnt):
        c = cnt[p0:p1]
        if c.sum():
            pos = np.repeat(np.arange(p0, p1), c)
            ei, ej = order[pos], order[pos + 1 + offsets(c)]
            ok = (lo[ei, other] <= hi[ej, other]) & (lo[ej, other] <= hi[ei, other])
            yield ei[ok], ej[ok]


def _segments_meet(
    p1: FloatArray, p2: FloatArray, p3: FloatArray, p4: FloatArray
) -> npt.NDArray[np.bool_]:
    """Whether the closed segments ``p1 p2`` and ``p3 p4`` (rows) have a point in common."""

    def orient(a: FloatArray, b: FloatArray, c: FloatArray) -> FloatArray:
        return (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])

    def on(a: FloatArray, b: FloatArray, c: FloatArray) -> npt.NDArray[np.bool_]:
        return np.all((np.minimum(a, b) <= c) & (c <= np.maximum(a, b)), axis=1)

    d1, d2 = np.sign(orient(p3, p4, p1)), np.sign(orient(p3, p4, p2))
    d3, d4 = np.sign(orient(p1, p2, p3)), np.sign(orient(p1, p2, p4))
    proper = (d1 * d2 < 0) & (d3 * d4 < 0)
    touch = (
        ((d1 == 0) & on(p3, p4, p1))
        | ((d2 == 0) & on(p3, p4, p2))
        | ((d3 == 0) & on(p1, p2, p3))
        | ((d4 == 0) & on(p1, p2, p4))
    )
    return proper | touch


def point(p: Any, field: str) -> FloatArray:
    """A finite world point ``(2,)``; InputError naming ``field`` otherwise."""
    try:
        arr = np.asarray(p, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{field} must be a point (x, y), got {p!r}", field=field) from None
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise InputError(
            f"{field} must be a finite point (x, y), got shape {arr.shape}", field=field
        )
    return arr
