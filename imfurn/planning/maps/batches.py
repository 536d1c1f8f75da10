"""Work in bounded batches: the index arithmetic the map's vectorised queries share.

In: counts of work items (``cnt[i]`` temporaries each) or group keys; out: index ranges and
offsets.  No frame: pure bookkeeping."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import numpy.typing as npt

__all__ = ["CHUNK", "groups", "offsets", "pieces"]

#: points x edges evaluated at once (bounds the temporaries of a query to some 100 MB)
CHUNK = 1 << 20


def pieces(cnt: npt.NDArray[np.intp]) -> Iterable[tuple[int, int]]:
    """Consecutive ranges ``[i, j)`` of ``cnt`` summing to at most :data:`CHUNK` (at least one
    item each): work items whose temporaries have ``cnt`` elements each, a bounded batch at
    a time."""
    cum = np.concatenate(([0], np.cumsum(cnt)))
    i, n = 0, len(cnt)
    while i < n:
        j = int(np.searchsorted(cum, cum[i] + CHUNK, side="right")) - 1
        j = min(max(j, i + 1), n)
        yield i, j
        i = j


def offsets(cnt: npt.NDArray[np.intp]) -> npt.NDArray[np.intp]:
    """``0 .. cnt[i] - 1`` for every ``i``, concatenated."""
    starts = np.concatenate(([0], np.cumsum(cnt)[:-1]))
    return np.arange(int(np.sum(cnt))) - np.repeat(starts, cnt)


def groups(keys: npt.NDArray[np.intp]) -> Iterable[tuple[int, npt.NDArray[np.intp]]]:
    """``(key, positions)`` for every distinct value of ``keys``."""
    order = np.argsort(keys, kind="stable")
    k = keys[order]
    cuts = np.flatnonzero(k[1:] != k[:-1]) + 1
    for idx in np.split(order, cuts):
        if len(idx):
            yield int(keys[idx[0]]), idx
