"""File helpers: writing so that a reader never sees half a file (a temporary file in the same
folder, renamed into place), and reading JSON files into models with errors that name the file
and the field."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from imfurn.errors import FormatError

__all__ = ["atomic_write_text", "read_json", "read_model_file"]

M = TypeVar("M", bound=BaseModel)


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; creates the folder; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it private; these are ordinary files
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def read_json(path: str | Path, what: str) -> Any:
    """The parsed JSON of ``path``; :class:`~imfurn.errors.FormatError` naming the file when it
    cannot be read or parsed (``what`` says which kind of file, e.g. ``"plan"``)."""
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise FormatError(f"cannot read {what}: {exc.strerror}", source=str(path)) from exc
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FormatError(f"not valid JSON: {exc}", source=str(path)) from exc


def read_model_file(cls: type[M], path: str | Path, what: str) -> M:
    """A pydantic model ``cls`` from the JSON file ``path``; FormatError naming the file and the
    first bad field."""
    data = read_json(path, what)
    try:
        return cls.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        field = ".".join(str(p) for p in err["loc"]) or None
        raise FormatError(f"not a valid {what}: {err['msg']}", source=str(path),
                          field=field) from exc
