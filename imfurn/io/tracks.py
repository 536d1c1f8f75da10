"""Hand-track text files: CSV or whitespace-separated columns, in the **track** frame.

In: UTF-8 text (a byte-order mark allowed) of columns ``[t] x y z [qx qy qz qw]`` (metres, the
hand's quaternion, its z axis the approach); ``t`` only when a header row names it; ``#``
comments.  Out: a :class:`TrackFile`, or a :class:`~imfurn.errors.FormatError` naming the file,
line and column.  At most :data:`MAX_TRACK_BYTES` bytes and :data:`MAX_TRACK_ROWS` samples.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imfurn._files import atomic_write_text, check_regular_file
from imfurn.errors import FormatError

POSITION = ("x", "y", "z")
POSE = ("x", "y", "z", "qx", "qy", "qz", "qw")
#: Largest track file read (checked before reading).
MAX_TRACK_BYTES = 16 * 1024 * 1024
#: Most samples (data rows) in a track file: :data:`imfurn.model.analysis.MAX_SAMPLES`.
MAX_TRACK_ROWS = 100_000
#: Longest line of a track file (characters); a 7-column row needs about 100.
MAX_LINE_CHARS = 4096


@dataclass(frozen=True)
class TrackFile:
    """A parsed hand track: positions (N, 3), optional times (N,) and quaternions (N, 4)."""

    positions: np.ndarray
    times: np.ndarray | None
    orientations: np.ndarray | None
    source: str


def read_track(path: str | Path) -> TrackFile:
    """Read a hand-track file (see the module docstring); raises :class:`FormatError`."""
    if not Path(path).exists():
        raise FormatError("cannot read: no such file", source=str(path))
    p = check_regular_file(path, "track", max_bytes=MAX_TRACK_BYTES)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise FormatError(f"cannot read: {exc.strerror or exc}", source=str(p)) from None
    if len(raw) > MAX_TRACK_BYTES:  # grew since it was checked
        raise FormatError(f"more than the {MAX_TRACK_BYTES} bytes allowed", source=str(p))
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise FormatError(
            f"line {line}: byte 0x{raw[exc.start]:02x} is not UTF-8 text (at byte {exc.start})",
            source=str(p),
        ) from None
    return parse_track(text, source=str(p))


def parse_track(text: str, *, source: str = "<text>") -> TrackFile:
    """Parse the text of a hand-track file."""
    rows = _split_rows(text, source)
    header: list[str] | None = None
    if not _is_number(rows[0][1][0]):
        header = [h.lower() for h in rows[0][1]]
        rows = rows[1:]
        if not rows:
            raise FormatError("the file holds a header but no samples", source=source)
    if len(rows) > MAX_TRACK_ROWS:
        raise _too_many(source)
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
        _check_header(header, has_time, body, source)
    data = _numbers(rows, ncol, has_time, body, source)
    times = data[:, 0] if has_time else None
    cols = data[:, 1:] if has_time else data
    return TrackFile(
        positions=cols[:, :3].copy(),
        times=None if times is None else times.copy(),
        orientations=cols[:, 3:7].copy() if body == 7 else None,
        source=source,
    )


def _split_rows(text: str, source: str) -> list[tuple[int, list[str]]]:
    """``(line number, fields)`` of every row that is not blank or a comment (at least one)."""
    text = text.removeprefix("\ufeff")
    rows: list[tuple[int, list[str]]] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        if len(stripped) > MAX_LINE_CHARS:
            raise FormatError(
                f"line {lineno} is {len(stripped)} characters long (at most {MAX_LINE_CHARS})",
                source=source,
            )
        if len(rows) > MAX_TRACK_ROWS:  # a header and MAX_TRACK_ROWS samples are already in
            raise _too_many(source)
        if "," in stripped or ";" in stripped:
            delimiter = ";" if ";" in stripped and "," not in stripped else ","
            try:
                fields = next(csv.reader(io.StringIO(stripped), delimiter=delimiter))
            except (csv.Error, StopIteration) as exc:
                raise FormatError(f"line {lineno} is not CSV: {exc}", source=source) from None
        else:
            fields = stripped.split()
        rows.append((lineno, [f.strip() for f in fields]))
    if not rows:
        raise FormatError("the file holds no samples", source=source)
    return rows


def _check_header(header: list[str], has_time: bool, body: int, source: str) -> None:
    want = _column_names(has_time, body)
    names = tuple("t" if h == "time" else h for h in header)
    if names != want:
        raise FormatError(
            f"header {' '.join(header)!r} does not name the columns {' '.join(want)!r}",
            source=source,
            field="header",
        )


def _numbers(
    rows: list[tuple[int, list[str]]], ncol: int, has_time: bool, body: int, source: str
) -> np.ndarray:
    """(N, ncol) finite numbers of the data rows."""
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
    return data


def write_track(
    path: str | Path,
    positions: np.ndarray,
    *,
    times: np.ndarray | None = None,
    orientations: np.ndarray | None = None,
) -> None:
    """Write a hand-track CSV file with a header row (atomically: temporary file, rename;
    :class:`~imfurn.errors.OutputError` when the path cannot be written)."""
    cols = ([] if times is None else ["t"]) + list(POSITION if orientations is None else POSE)
    parts = ([] if times is None else [np.asarray(times)[:, None]]) + [np.asarray(positions)]
    if orientations is not None:
        parts.append(np.asarray(orientations))
    data = np.hstack(parts)
    buf = io.StringIO()
    buf.write(",".join(cols) + "\n")
    np.savetxt(buf, data, delimiter=",", fmt="%.6f")
    atomic_write_text(path, buf.getvalue(), "track")


def _too_many(source: str) -> FormatError:
    return FormatError(
        f"more than the {MAX_TRACK_ROWS} samples allowed", source=source, field="rows"
    )


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _column_names(has_time: bool, body: int) -> tuple[str, ...]:
    return (("t",) if has_time else ()) + (POSITION if body == 3 else POSE)


def _column_name(j: int, has_time: bool, body: int) -> str:
    return _column_names(has_time, body)[j]
