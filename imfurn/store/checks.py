"""What the model store accepts: furniture ids, notes, robots, teaching times, versions and
locations, checked before any SQL runs (see :mod:`imfurn.store` for the rules)."""

from __future__ import annotations

import numbers
import unicodedata
from datetime import UTC, datetime
from pathlib import Path

from imfurn.errors import InputError

#: longest furniture id, in characters
MAX_ID_LENGTH = 256
#: longest note, in characters
MAX_NOTE_LENGTH = 1000
#: largest version number: SQLite's largest integer
MAX_VERSION = 2**63 - 1


class _BadText(bytes):
    """A TEXT value of a tampered row that is not UTF-8 (SQLite does not check)."""


def _decode(raw: bytes) -> str | _BadText:
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return _BadText(raw)


def _show(value: object) -> str:
    """A value of a row, or an id, for a message: quoted, escaped, never too long."""
    if value is None:
        return "NULL"
    if isinstance(value, _BadText):
        return "(text that is not UTF-8)"
    if isinstance(value, bytes):
        return f"(a BLOB of {len(value)} bytes)"
    if isinstance(value, bool) or not isinstance(value, str | int | float):
        return f"(a {type(value).__name__})"
    if isinstance(value, int) and value.bit_length() > 64:
        return f"(a number of {value.bit_length()} bits)"
    text = repr(value) if isinstance(value, str) else str(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _name(furniture_id: object) -> str:
    """An id for a message: as it is when it is one line of text, else quoted and escaped."""
    if (
        isinstance(furniture_id, str)
        and furniture_id.strip()
        and len(furniture_id) <= 80
        and not _bad_char(furniture_id, controls=True)
    ):
        return furniture_id
    return _show(furniture_id)


def _bad_char(text: str, *, controls: bool) -> str | None:
    """Why ``text`` cannot be stored as UTF-8 text on one line, or None if it can."""
    for i, ch in enumerate(text):
        code = ord(ch)
        if 0xDC80 <= code <= 0xDCFF:  # how Python keeps a byte that was not UTF-8
            return (
                f"is not valid UTF-8 text: byte 0x{code - 0xDC00:02x} at character {i} "
                "(an argument or file name in another encoding?)"
            )
        if 0xD800 <= code <= 0xDFFF:
            return f"is not valid Unicode text: a lone surrogate U+{code:04X} at character {i}"
        if controls and unicodedata.category(ch) in ("Cc", "Zl", "Zp"):
            return (
                f"contains the control character U+{code:04X} at character {i} "
                "(one line of printable text is allowed)"
            )
    return None


def _check_text(value: object, field: str, max_len: int, *, controls: bool = True) -> str:
    if not isinstance(value, str):
        raise InputError(f"must be a string, got {type(value).__name__}", field=field)
    if len(value) > max_len:
        raise InputError(
            f"is {len(value)} characters long; at most {max_len} are allowed", field=field
        )
    problem = _bad_char(value, controls=controls)
    if problem:
        raise InputError(problem, field=field)
    return value


def check_furniture_id(furniture_id: object) -> str:
    """``furniture_id`` if it may name a furniture in a store; InputError saying why not.

    Allowed: 1 to :data:`MAX_ID_LENGTH` characters of valid Unicode text, not blank, without
    control characters or line breaks.
    """
    fid = _check_text(furniture_id, "furniture_id", MAX_ID_LENGTH)
    if not fid.strip():
        raise InputError("must be a non-empty string (not blank)", field="furniture_id")
    return fid


def _lookup_id(furniture_id: object) -> str:
    """An id to look up: any text SQLite can hold (older stores may hold ids the rules of
    :func:`check_furniture_id` no longer allow)."""
    return _check_text(furniture_id, "furniture_id", 1 << 20, controls=False)


def check_version(version: object) -> int:
    """``version`` as an int if it is a whole number from 1 to :data:`MAX_VERSION`;
    InputError otherwise."""
    allowed = f"a version is a whole number from 1 to {MAX_VERSION}"
    if isinstance(version, bool) or not isinstance(version, numbers.Integral):
        raise InputError(
            f"{allowed}, got {type(version).__name__} {_show(version)}", field="version"
        )
    v = int(version)
    if not 1 <= v <= MAX_VERSION:
        raise InputError(f"{allowed}, got {_show(v)}", field="version")
    return v


def store_path(location: str | Path) -> Path:
    """The file of a store given as a path or an ``sqlite:///`` URL."""
    text = str(location)
    if "://" in text:
        scheme, _, rest = text.partition("://")
        if scheme != "sqlite":
            raise InputError(
                f"unsupported store URL scheme {scheme!r} (use a path, sqlite:///path or "
                "postgresql://user@host/dbname)",
                source=text,
            )
        if not rest.startswith("/"):
            raise InputError(
                "an SQLite URL is sqlite:///relative or sqlite:////absolute", source=text
            )
        return Path(rest[1:])
    return Path(text)


def check_robot(robot: object, field: str = "robot") -> str:
    """The name of the robot that taught a model: one line of 1 to :data:`MAX_ID_LENGTH`
    characters, not blank."""
    name = _check_text(robot, field, MAX_ID_LENGTH)
    if not name.strip():
        raise InputError("must be a non-empty string (not blank)", field=field)
    return name


def check_taught_at(when: object, field: str = "taught_at") -> str:
    """When a model was taught, as ISO 8601 text in UTC with milliseconds; ``when`` is a
    :class:`~datetime.datetime` or ISO 8601 text (without a UTC offset it is taken as UTC)."""
    if isinstance(when, str):
        _check_text(when, field, 64)
        try:
            when = datetime.fromisoformat(when)
        except ValueError:
            raise InputError(
                f"expected an ISO 8601 time such as 2026-03-01T14:05:00+01:00, got {_show(when)}",
                field=field,
            ) from None
    if not isinstance(when, datetime):
        raise InputError(
            f"must be a datetime or ISO 8601 text, got {type(when).__name__}", field=field
        )
    if when.tzinfo is None:
        when = when.replace(tzinfo=UTC)
    try:
        return when.astimezone(UTC).isoformat(timespec="milliseconds")
    except (OverflowError, ValueError) as exc:  # a time past year 9999 once in UTC
        raise InputError(f"cannot be a time in UTC: {exc}", field=field) from None
