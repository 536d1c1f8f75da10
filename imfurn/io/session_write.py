"""Writing a session bundle folder atomically: the manifest, the capture PNGs and the scan go
to a temporary sibling folder that is renamed into place at the end, so a crash leaves either
no bundle or the complete old one.

In: a :class:`~imfurn.io.session.TeachSession` and a target folder.  Out: the folder, or an
:class:`~imfurn.errors.InputError` (a bundle in the way, data missing, metadata that is not
JSON) / :class:`~imfurn.errors.OutputError` (cannot be written; nothing is left behind).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import stat
import uuid
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from imfurn._files import MAX_JSON_DEPTH, MAX_JSON_INT_DIGITS, check_output_path, loads_json
from imfurn.errors import InputError, OutputError
from imfurn.io.session_format import MANIFEST, MAX_NAME_BYTES

if TYPE_CHECKING:
    from imfurn.io.session import TeachSession

__all__ = ["check_bundle_target", "write_bundle"]


def _write_bytes(path: Path, data: bytes) -> None:
    with open(path, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())


def _bundle_error(target: Path, reason: object) -> OutputError:
    return OutputError(f"cannot write session bundle {str(target)!r}: {reason}")


def check_bundle_target(
    path: str | Path, *, overwrite: bool = False, hint: str = "pass overwrite=True to replace it"
) -> Path:
    """``path`` if a session bundle can be written there, checked before any work is done.

    Raises :class:`~imfurn.errors.InputError` when a bundle exists and ``overwrite`` is false
    (``hint`` says how to replace it) and :class:`~imfurn.errors.OutputError` when a file is in
    the way, a folder that is not a bundle would be replaced, the path lies under a file or its
    name is too long.
    """
    target = Path(path)
    name = target.name
    if name in ("", ".", "..") or "\0" in str(target):
        raise _bundle_error(target, "not a folder name")
    if len(os.fsencode(name)) > MAX_NAME_BYTES:
        raise _bundle_error(target, f"the folder name is longer than {MAX_NAME_BYTES} bytes")
    try:
        st: os.stat_result | None = os.stat(target)
    except (FileNotFoundError, NotADirectoryError):  # a file among the parents: checked below
        st = None
    except OSError as exc:
        raise _bundle_error(target, exc.strerror or exc) from exc
    if st is not None:
        if not stat.S_ISDIR(st.st_mode):
            raise _bundle_error(target, "a file is in the way (a bundle is a folder)")
        if not overwrite:
            raise InputError(f"already exists ({hint})", source=str(target))
        try:
            foreign = not (target / MANIFEST).is_file() and any(target.iterdir())
        except OSError as exc:
            raise _bundle_error(target, exc.strerror or exc) from exc
        if foreign:
            raise _bundle_error(
                target, f"the folder is not a session bundle (no {MANIFEST}); not replacing it"
            )
    check_output_path(target / MANIFEST, "session bundle")
    return target


def _json_problem(value: Any, where: str, depth: int) -> tuple[str, str] | None:
    """``(field, reason)`` for the first part of ``value`` that is not plain JSON which
    :func:`~imfurn._files.loads_json` reads back; ``depth`` is the nesting ``value`` sits at."""
    if value is None or isinstance(value, (bool, str)):
        return None
    if isinstance(value, int):
        if abs(value) >= 10**MAX_JSON_INT_DIGITS:
            return where, f"an integer of more than {MAX_JSON_INT_DIGITS} digits"
        return None
    if isinstance(value, float):
        return None if math.isfinite(value) else (where, f"{value} is not finite")
    if isinstance(value, (Mapping, list, tuple)):
        if depth > MAX_JSON_DEPTH:
            return where, f"nested deeper than {MAX_JSON_DEPTH} levels"
        if isinstance(value, Mapping):
            items = []
            for k, v in value.items():
                if k is not None and not isinstance(k, (str, int, float, bool)):
                    return where, f"key {k!r} is not a string"
                items.append((f"{where}.{k}", v))
        else:
            items = [(f"{where}.{i}", v) for i, v in enumerate(value)]
        for w, v in items:
            hit = _json_problem(v, w, depth + 1)
            if hit is not None:
                return hit
        return None
    return where, f"a {type(value).__name__} is not JSON (use numbers, strings, lists, objects)"


def _manifest_text(session: TeachSession, target: Path) -> str:
    """``session.json``'s text; InputError when it would not load back."""
    hit = _json_problem(session.metadata, "metadata", 2)  # the manifest, then metadata
    if hit is not None:
        raise InputError(hit[1], source=str(target), field=hit[0])
    try:
        text = json.dumps(session.manifest(), indent=1, allow_nan=False) + "\n"
        loads_json(text, str(target / MANIFEST), what="session manifest")
    except (TypeError, ValueError, RecursionError) as exc:  # FormatError is a ValueError
        raise InputError(f"cannot be written as JSON: {exc}", source=str(target)) from exc
    return text


def write_bundle(session: TeachSession, target: Path, overwrite: bool) -> Path:
    """Write ``session`` to the bundle folder ``target`` (see the module docstring)."""
    for name in session.captures:
        if name not in session.images:
            raise InputError(f"no image data for capture {name!r}", field=f"images.{name}")
    if session.scan_points is None:
        raise InputError("no scan points to write", field="scan_points")
    text = _manifest_text(session, target)
    check_bundle_target(target, overwrite=overwrite)
    parent = target.parent
    tag = uuid.uuid4().hex[:8]
    stem = target.name[: MAX_NAME_BYTES // 2]
    tmp = parent / f".{stem}.tmp-{tag}"
    old = parent / f".{stem}.old-{tag}"
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp.mkdir()
    except OSError as exc:
        raise _bundle_error(target, exc.strerror or exc) from exc
    try:
        _write_files(session, text, tmp, target)
        _replace(target, tmp, old)
    except OutputError:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise _bundle_error(target, exc.strerror or exc) from exc
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    session._base_dir = target.resolve()
    return target


def _write_files(session: TeachSession, text: str, tmp: Path, target: Path) -> None:
    """The manifest ``text``, the captures and the scan into the folder ``tmp``."""
    _write_bytes(tmp / MANIFEST, text.encode("utf-8"))
    for name, cap in session.captures.items():
        try:
            ok = cv2.imwrite(str(tmp / cap.file), session.images[name])
        except cv2.error as exc:
            raise _bundle_error(target, f"cannot encode {cap.file}: {exc}") from exc
        if not ok:
            raise _bundle_error(target, f"cv2.imwrite failed for {cap.file}")
    _write_scan(tmp / session.scan.file, session.scan_points)
    if session.scan_after is not None:
        if session.scan_after_points is None:
            raise InputError("no points for the second scan", field="scan_after_points")
        _write_scan(tmp / session.scan_after.file, session.scan_after_points)
    if session.base_scans is not None:
        if session.base_scan_ranges is None:
            raise InputError("no ranges for the base scans", field="base_scan_ranges")
        with open(tmp / session.base_scans.file, "wb") as fh:
            np.save(fh, session.base_scan_ranges.astype(np.float32), allow_pickle=False)
            fh.flush()
            os.fsync(fh.fileno())


def _write_scan(spath: Path, points: np.ndarray) -> None:
    """Scan points to ``spath``: PLY (valid points only) or ``.npy`` (float32, as given)."""
    P = np.asarray(points, dtype=np.float64)
    if spath.suffix.lower() == ".ply":
        import trimesh

        trimesh.PointCloud(P.reshape(-1, 3)[np.all(np.isfinite(P.reshape(-1, 3)), axis=1)]).export(
            str(spath)
        )
    else:
        with open(spath, "wb") as fh:
            np.save(fh, P.astype(np.float32), allow_pickle=False)
            fh.flush()
            os.fsync(fh.fileno())


def _replace(target: Path, tmp: Path, old: Path) -> None:
    """Rename the complete folder ``tmp`` to ``target``; an existing ``target`` is moved to
    ``old`` first and back when the rename fails."""
    if target.exists():
        os.replace(target, old)
        try:
            os.replace(tmp, target)
        except BaseException:
            os.replace(old, target)
            raise
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, target)
