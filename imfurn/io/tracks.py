"""Hand-track text files: CSV or whitespace-separated columns.

Columns ``x y z`` (metres) or ``x y z qx qy qz qw`` (quaternion of the hand, its z axis the
approach direction), optionally preceded by a time column ``t`` (seconds) — a time column is
recognised only when a header row names it ``t``.  A header row is optional; lines starting with
``#`` are comments.  Every problem is reported with the file, line and column.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imfurn.errors import FormatError

POSITION = ("x", "y", "z")
POSE = ("x", "y", "z", "qx", "qy", "qz", "qw")


@dataclass(frozen=True)
class TrackFile:
    """A parsed hand track: positions (N, 3), optional times (N,) and quaternions (N, 4)."""

    positions: np.ndarray
    times: np.ndarray | None
    orientations: np.ndarray | None
    source: str


def read_track(path: str | Path) -> TrackFile:
    """Read a hand-track file (see the module docstring); raises :class:`FormatError`."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise FormatError(f"cannot read: {exc}", source=str(p)) from None
    return parse_track(text, source=str(p))


def parse_track(text: str, *, source: str = "<text>") -> TrackFile:
    """Parse the text of a hand-track file."""
    rows: list[tuple[int, list[str]]] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        if "," in stripped or ";" in stripped:
            delimiter = ";" if ";" in stripped and "," not in stripped else ","
            fields = next(csv.reader(io.StringIO(stripped), delimiter=delimiter))
        else:
            fields = stripped.split()
        rows.append((lineno, [f.strip() for f in fields]))
    if not rows:
        raise FormatError("the file holds no samples", source=source)
    header: list[str] | None = None
    if not _is_number(rows[0][1][0]):
        header = [h.lower() for h in rows[0][1]]
        rows = rows[1:]
        if not rows:
            raise FormatError("the file holds a header but no samples", source=source)
    ncol = len(rows[0][1])
    has_time = header is not None and header[0] in ("t", "time")
    body = ncol - int(has_time)
    if body not in (3, 7):
        raise FormatError(
            f"expected 3 (x y z) or 7 (x y z qx qy qz qw) columns"
            f"{' after the time column' if has_time else ''}, got {ncol}",
            source=source,
            field="columns",
        )
    if header is not None:
        want = (("t",) if has_time else ()) + (POSITION if body == 3 else POSE)
        names = tuple("t" if h == "time" else h for h in header)
        if names != want:
            raise FormatError(
                f"header {' '.join(header)!r} does not name the columns {' '.join(want)!r}",
                source=source,
                field="header",
            )
    data = np.empty((len(rows), ncol))
    for i, (lineno, fields) in enumerate(rows):
        if len(fields) != ncol:
            raise FormatError(
                f"line {lineno} has {len(fields)} columns, expected {ncol}",
                source=source,
                field="columns",
                index=i,
            )
        for j, f in enumerate(fields):
            try:
                data[i, j] = float(f)
            except ValueError:
                raise FormatError(
                    f"line {lineno}: {f!r} is not a number",
                    source=source,
                    field=_column_name(j, has_time, body),
                    index=i,
                ) from None
            if not np.isfinite(data[i, j]):
                raise FormatError(
                    f"line {lineno}: {f!r} is not finite",
                    source=source,
                    field=_column_name(j, has_time, body),
                    index=i,
                )
    times = data[:, 0] if has_time else None
    cols = data[:, 1:] if has_time else data
    return TrackFile(
        positions=cols[:, :3].copy(),
        times=None if times is None else times.copy(),
        orientations=cols[:, 3:7].copy() if body == 7 else None,
        source=source,
    )


def write_track(
    path: str | Path,
    positions: np.ndarray,
    *,
    times: np.ndarray | None = None,
    orientations: np.ndarray | None = None,
) -> None:
    """Write a hand-track CSV file with a header row (atomically: temporary file, rename)."""
    cols = ([] if times is None else ["t"]) + list(POSITION if orientations is None else POSE)
    parts = ([] if times is None else [np.asarray(times)[:, None]]) + [np.asarray(positions)]
    if orientations is not None:
        parts.append(np.asarray(orientations))
    data = np.hstack(parts)
    buf = io.StringIO()
    buf.write(",".join(cols) + "\n")
    np.savetxt(buf, data, delimiter=",", fmt="%.6f")
    p = Path(path)
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(buf.getvalue(), encoding="utf-8")
    tmp.replace(p)


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _column_name(j: int, has_time: bool, body: int) -> str:
    names = (("t",) if has_time else ()) + (POSITION if body == 3 else POSE)
    return names[j]
