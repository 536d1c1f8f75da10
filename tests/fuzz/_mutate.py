"""Hypothesis strategies that turn a valid file into a hostile one.

A JSON document is mutated at one or a few places of its tree (a value replaced by a hostile
one, a key deleted, a list grown or emptied, a number scaled absurdly); raw bytes are truncated,
flipped or padded.  Seeded by Hypothesis' derandomised mode, so CI repeats the same inputs.
"""

from __future__ import annotations

import copy
import json
import math
from typing import Any

from hypothesis import strategies as st

#: values that break code which trusts its input: types, extremes, injection, encodings
HOSTILE: list[Any] = [
    None,
    True,
    False,
    0,
    -1,
    1,
    2**63,
    10**30,
    -(10**30),
    0.0,
    -0.0,
    1e-320,
    1e300,
    -1e300,
    1.7e308,
    math.nan,
    math.inf,
    -math.inf,
    "",
    "x",
    "nan",
    "1e999",
    "drawer\"/><link name='injected'/><!--",
    "../../../etc/passwd",
    "\udcff\x00",
    "a" * 5000,
    [],
    {},
    [None],
    [[[[]]]],
    [math.nan] * 3,
    [1e308] * 16,
    {"": None},
]


def _paths(doc: Any, prefix: tuple = (), out: list | None = None, limit: int = 4000) -> list:
    """Every path (tuple of keys / indices) into ``doc``, the root included, at most ``limit``."""
    out = [] if out is None else out
    out.append(prefix)
    if len(out) >= limit:
        return out
    if isinstance(doc, dict):
        for k, v in doc.items():
            _paths(v, (*prefix, k), out, limit)
    elif isinstance(doc, list):
        # long arrays: a few elements stand for the rest
        idx = range(len(doc)) if len(doc) <= 6 else [0, 1, len(doc) // 2, len(doc) - 1]
        for i in idx:
            _paths(doc[i], (*prefix, i), out, limit)
    return out


def _get(doc: Any, path: tuple) -> Any:
    for p in path:
        doc = doc[p]
    return doc


def _set(doc: Any, path: tuple, value: Any) -> Any:
    if not path:
        return value
    _get(doc, path[:-1])[path[-1]] = value
    return doc


def _delete(doc: Any, path: tuple) -> Any:
    if not path:
        return {}
    parent = _get(doc, path[:-1])
    del parent[path[-1]]
    return doc


@st.composite
def mutated_json(draw: st.DrawFn, doc: Any, max_edits: int = 3) -> str:
    """``doc`` (parsed JSON) changed at 1..``max_edits`` places, serialised (NaN allowed)."""
    doc = copy.deepcopy(doc)
    for _ in range(draw(st.integers(1, max_edits))):
        paths = _paths(doc)
        path = paths[draw(st.integers(0, len(paths) - 1))]
        target = _get(doc, path)
        op = draw(st.sampled_from(["hostile", "hostile", "delete", "scale", "resize", "type"]))
        if op == "hostile":
            doc = _set(doc, path, copy.deepcopy(draw(st.sampled_from(HOSTILE))))
        elif op == "delete":
            doc = _delete(doc, path)
        elif op == "scale" and isinstance(target, int | float) and not isinstance(target, bool):
            k = draw(st.sampled_from([-1.0, 0.0, 1e-9, 1e3, 1e9, 1e200]))
            doc = _set(doc, path, target * k)
        elif op == "resize" and isinstance(target, list):
            n = draw(st.sampled_from([0, 1, 2, 3, 5, 8, 200]))
            grown = (target * (n // max(len(target), 1) + 1))[:n] if target else [0.0] * n
            doc = _set(doc, path, grown)
        elif op == "type":
            swapped = [target] if isinstance(target, str) else json.dumps(target)[:50]
            doc = _set(doc, path, swapped)
    return json.dumps(doc, allow_nan=True)


@st.composite
def mutated_bytes(draw: st.DrawFn, data: bytes) -> bytes:
    """``data`` truncated, with bytes flipped, or padded."""
    op = draw(st.sampled_from(["truncate", "flip", "pad", "empty", "header"]))
    n = len(data)
    if op == "empty" or n == 0:
        return b""
    if op == "truncate":
        return data[: draw(st.integers(0, n - 1))]
    if op == "flip":
        buf = bytearray(data)
        for _ in range(draw(st.integers(1, 8))):
            i = draw(st.integers(0, min(n - 1, 256) if draw(st.booleans()) else n - 1))
            buf[i] = draw(st.integers(0, 255))
        return bytes(buf)
    if op == "header":
        return data[:64] + draw(st.binary(min_size=0, max_size=64))
    return data + draw(st.binary(min_size=1, max_size=256))
