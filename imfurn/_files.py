"""File helpers for every boundary of the library.

Reading: only regular files (a FIFO or a device would block or never end), a size limit checked
before reading, JSON with bounded nesting and integer size, and image and ``.npy`` sizes read
from their headers before anything is decoded.  Writing: a temporary file in the same folder,
renamed into place, so a reader never sees half a file; an unwritable path is an
:class:`~imfurn.errors.OutputError` naming it, and no temporary file is left behind.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import stat
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from pydantic import BaseModel, ValidationError

from imfurn.errors import FormatError, OutputError

__all__ = [
    "MAX_IMAGE_PIXELS",
    "MAX_JSON_BYTES",
    "MAX_JSON_DEPTH",
    "atomic_output",
    "atomic_write_bytes",
    "atomic_write_text",
    "atomic_write_with",
    "check_output_path",
    "check_regular_file",
    "image_size",
    "loads_json",
    "npy_header",
    "read_json",
    "read_model_file",
]

M = TypeVar("M", bound=BaseModel)

#: largest JSON file read (model, plan, map, session manifest, robot spec)
MAX_JSON_BYTES = 256 * 1024 * 1024
#: deepest nesting of arrays and objects accepted in JSON (the formats need fewer than 10)
MAX_JSON_DEPTH = 64
#: most digits of an integer literal in JSON (int64 needs 19)
MAX_JSON_INT_DIGITS = 24
#: largest image decoded (width x height), checked from the file's header
MAX_IMAGE_PIXELS = 64_000_000
#: the longest file name most file systems accept
_MAX_NAME_BYTES = 255


# --------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------


def check_regular_file(
    path: str | Path, what: str, *, field: str | None = None, max_bytes: int | None = None
) -> Path:
    """``path`` if it is a regular file (symlinks followed) of at most ``max_bytes``;
    :class:`~imfurn.errors.FormatError` naming the file otherwise."""
    path = Path(path)
    try:
        st = path.stat()
    except FileNotFoundError:
        raise FormatError(f"{what} file is missing", source=str(path), field=field) from None
    except OSError as exc:
        raise FormatError(
            f"cannot read {what}: {exc.strerror or exc}", source=str(path), field=field
        ) from exc
    if not stat.S_ISREG(st.st_mode):
        kind = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file"
        raise FormatError(
            f"{what} must be a regular file, this is {kind}", source=str(path), field=field
        )
    if max_bytes is not None and st.st_size > max_bytes:
        raise FormatError(
            f"{what} is {st.st_size} bytes, more than the {max_bytes} allowed",
            source=str(path),
            field=field,
        )
    return path


def _json_depth_ok(text: str, limit: int) -> bool:
    """Whether no array/object nesting in ``text`` exceeds ``limit`` (brackets inside strings
    are skipped), checked before parsing so a hostile file cannot exhaust the stack."""
    if text.count("[") + text.count("{") <= limit:
        return True
    depth = 0
    in_str = esc = False
    for ch in text:
        if in_str:
            if esc:
                esc = False
            elif ch == "\\":
                esc = True
            elif ch == '"':
                in_str = False
        elif ch == '"':
            in_str = True
        elif ch in "[{":
            depth += 1
            if depth > limit:
                return False
        elif ch in "]}":
            depth -= 1
    return True


_SURROGATE_ESCAPE = re.compile(r"\\u[dD][89a-fA-F][0-9a-fA-F]{2}")


def _lone_surrogate(doc: Any) -> str | None:
    """The first string in ``doc`` (keys included) that is not valid Unicode text (a lone
    surrogate from a ``\\udcff`` escape), or None."""
    stack = [doc]
    while stack:
        v = stack.pop()
        if isinstance(v, str):
            try:
                v.encode("utf-8")
            except UnicodeEncodeError:
                return v
        elif isinstance(v, dict):
            stack.extend(v.keys())
            stack.extend(v.values())
        elif isinstance(v, list):
            stack.extend(v)
    return None


def _parse_int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_JSON_INT_DIGITS:
        raise ValueError(f"an integer of {len(text)} digits (at most {MAX_JSON_INT_DIGITS})")
    return int(text)


def loads_json(text: str | bytes, source: str, *, what: str = "JSON") -> Any:
    """Parse JSON ``text`` read from ``source`` with bounded nesting and integer size.

    A leading UTF-8 byte-order mark is accepted; :class:`~imfurn.errors.FormatError` naming
    ``source`` for anything that is not valid JSON within the bounds.
    """
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise FormatError(f"{what} is not UTF-8 text: {exc}", source=source) from exc
    text = text.removeprefix("\ufeff")
    if not _json_depth_ok(text, MAX_JSON_DEPTH):
        raise FormatError(
            f"{what} nests arrays or objects deeper than {MAX_JSON_DEPTH} levels", source=source
        )
    try:
        doc = json.loads(text, parse_int=_parse_int)
    except json.JSONDecodeError as exc:
        raise FormatError(
            f"not valid JSON (truncated?): {exc.msg} at line {exc.lineno} column {exc.colno}",
            source=source,
        ) from exc
    except (ValueError, RecursionError) as exc:
        raise FormatError(f"not valid {what}: {exc}", source=source) from exc
    if _SURROGATE_ESCAPE.search(text) and (bad := _lone_surrogate(doc)) is not None:
        raise FormatError(
            f"{what} holds a string that is not Unicode text (a lone surrogate escape): "
            f"{bad.encode('utf-8', 'backslashreplace').decode()[:60]!r}",
            source=source,
        )
    return doc


def read_json(path: str | Path, what: str) -> Any:
    """The parsed JSON of ``path``; :class:`~imfurn.errors.FormatError` naming the file when it
    cannot be read or parsed (``what`` says which kind of file, e.g. ``"plan"``)."""
    path = check_regular_file(path, what, max_bytes=MAX_JSON_BYTES)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise FormatError(f"cannot read {what}: {exc.strerror}", source=str(path)) from exc
    return loads_json(raw, str(path), what=what)


def read_model_file(cls: type[M], path: str | Path, what: str) -> M:
    """A pydantic model ``cls`` from the JSON file ``path``; FormatError naming the file and the
    first bad field."""
    data = read_json(path, what)
    try:
        return cls.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        field = ".".join(str(p) for p in err["loc"]) or None
        raise FormatError(
            f"not a valid {what}: {err['msg']}", source=str(path), field=field
        ) from exc
    except RecursionError as exc:
        raise FormatError(f"not a valid {what}: nested too deeply", source=str(path)) from exc


def image_size(path: str | Path, *, field: str | None = None) -> tuple[int, int]:
    """``(width, height)`` of the image file ``path`` from its header, without decoding it;
    FormatError when it is not a readable image or larger than :data:`MAX_IMAGE_PIXELS`."""
    import warnings

    from PIL import Image, UnidentifiedImageError  # matplotlib's dependency

    path = check_regular_file(path, "image", field=field)
    try:
        with warnings.catch_warnings():  # the size is refused below, with the file named
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path) as im:
                w, h = im.size
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError) as exc:
        raise FormatError(f"not a readable image: {exc}", source=str(path), field=field) from exc
    except Image.DecompressionBombError as exc:  # pragma: no cover - PIL's own limit
        raise FormatError(f"image too large: {exc}", source=str(path), field=field) from exc
    if w <= 0 or h <= 0 or w * h > MAX_IMAGE_PIXELS:
        raise FormatError(
            f"image is {w}x{h} pixels; at most {MAX_IMAGE_PIXELS} pixels are read",
            source=str(path),
            field=field,
        )
    return int(w), int(h)


def load_npy(path: str | Path, field: str) -> np.ndarray:
    """The array of the ``.npy`` file ``path`` (no pickles); FormatError naming ``field`` when
    it cannot be read.  Check its header first (:func:`npy_header`)."""
    try:
        return np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise FormatError(
            f"not a readable .npy array: {exc}", source=str(path), field=field
        ) from exc


def npy_header(path: str | Path, *, field: str | None = None) -> tuple[tuple[int, ...], np.dtype]:
    """``(shape, dtype)`` of the ``.npy`` file ``path`` from its header, checked against the
    file's size before any array is allocated; FormatError otherwise (an ``.npz`` archive or a
    pickle named ``.npy`` included)."""
    path = check_regular_file(path, ".npy array", field=field)
    fmt = np.lib.format
    try:
        with open(path, "rb") as fh:
            version = fmt.read_magic(fh)
            if version == (1, 0):
                shape, fortran, dtype = fmt.read_array_header_1_0(fh)
            else:
                shape, fortran, dtype = fmt.read_array_header_2_0(fh)
            offset = fh.tell()
    except Exception as exc:  # numpy parses the header with ast/tokenize: any of their errors
        raise FormatError(
            f"not a .npy array file: {type(exc).__name__}: {exc}", source=str(path), field=field
        ) from exc
    if dtype.hasobject:
        raise FormatError("the array holds Python objects", source=str(path), field=field)
    n = 1
    for d in shape:
        n *= int(d)
    need = n * dtype.itemsize
    have = path.stat().st_size - offset
    if need > have:
        raise FormatError(
            f"the header says shape {shape} ({need} bytes) but the file holds {have}",
            source=str(path),
            field=field,
        )
    return tuple(int(d) for d in shape), dtype


# --------------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------------


def check_output_path(path: str | Path, what: str = "output") -> Path:
    """``path`` if a file can be written there (its folder created as needed);
    :class:`~imfurn.errors.OutputError` naming it when it is a folder, its folder is a file, or
    the name is too long — checked before any work is done."""
    path = Path(path)
    if path.name in ("", ".", ".."):
        raise OutputError(f"cannot write {what}: {str(path)!r} is not a file name")
    if len(os.fsencode(path.name)) > _MAX_NAME_BYTES:
        raise OutputError(
            f"cannot write {what} {str(path)!r}: the file name is longer than "
            f"{_MAX_NAME_BYTES} bytes"
        )
    if path.is_dir():
        raise OutputError(f"cannot write {what} {str(path)!r}: it is a folder")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise OutputError(
                    f"cannot write {what} {str(path)!r}: {str(parent)!r} is a file, not a folder"
                )
            break
    return path


def _output_error(path: Path, what: str, exc: OSError) -> OutputError:
    reason = exc.strerror or str(exc)
    return OutputError(f"cannot write {what} {str(path)!r}: {reason}")


@contextlib.contextmanager
def atomic_output(path: str | Path, what: str = "output") -> Iterator[Path]:
    """Yield a temporary path beside ``path`` (same suffix) to write to; on success it is
    renamed to ``path``, on any failure it is removed.  OSErrors become OutputError."""
    path = check_output_path(path, what)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _output_error(path, what, exc) from exc
    stem = path.name[: _MAX_NAME_BYTES // 2]
    tmp = path.with_name(f".{stem}.tmp-{uuid.uuid4().hex[:8]}{path.suffix}")
    try:
        yield tmp
        if not tmp.exists():
            raise OutputError(f"cannot write {what} {str(path)!r}: nothing was written")
        umask = os.umask(0)
        os.umask(umask)
        with contextlib.suppress(OSError):
            os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        if isinstance(exc, OutputError):
            raise
        raise _output_error(path, what, exc) from exc
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return


def atomic_write_bytes(path: str | Path, data: bytes, what: str = "output") -> Path:
    """Write ``data`` to ``path`` atomically; creates the folder; returns the path."""
    with atomic_output(path, what) as tmp:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
    return Path(path)


def atomic_write_text(path: str | Path, text: str, what: str = "output") -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; creates the folder; returns the path."""
    return atomic_write_bytes(path, text.encode("utf-8"), what)


def atomic_write_with(path: str | Path, write: Callable[[Path], Any], what: str = "output") -> Path:
    """Let ``write(tmp)`` write the file (a figure's ``savefig``, ``cv2.imwrite``) to a
    temporary path, then rename it to ``path``; nothing is left behind on failure."""
    with atomic_output(path, what) as tmp:
        result = write(tmp)
        if result is False:  # cv2.imwrite reports failure by its return value
            raise OutputError(f"cannot write {what} {str(path)!r}: the encoder failed")
    return Path(path)
