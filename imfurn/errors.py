"""Exceptions raised by imfurn.

Every error that a user can cause (bad files, bad arrays, motion that no furniture kind explains)
derives from :class:`ImfurnError`, so an integrator can catch one class.  Messages say *what* was
wrong and *where*: the file, the field and the sample index when they are known.
"""

from __future__ import annotations


class ImfurnError(Exception):
    """Base class of every error imfurn raises on purpose."""


class InputError(ImfurnError, ValueError):
    """Input data is malformed: wrong shape, NaN, too few samples, non-monotonic times.

    ``source`` names the file (or argument), ``field`` the column or key, ``index`` the sample.
    """

    def __init__(
        self,
        message: str,
        *,
        source: str | None = None,
        field: str | None = None,
        index: int | None = None,
    ) -> None:
        self.source = source
        self.field = field
        self.index = index
        where = []
        if source is not None:
            where.append(str(source))
        if field is not None:
            where.append(f"field {field!r}")
        if index is not None:
            where.append(f"sample {index}")
        super().__init__(f"{': '.join([', '.join(where), message]) if where else message}")


class FormatError(InputError):
    """A file (track, session bundle, model) cannot be parsed or fails validation."""


class NoKindFits(ImfurnError):
    """No registered furniture kind explains the motion.

    ``candidates`` holds, best first, ``(kind, reason)`` pairs saying why each kind was rejected.
    """

    def __init__(self, message: str, candidates: list[tuple[str, str]] | None = None) -> None:
        self.candidates = list(candidates or [])
        super().__init__(message)


class UnknownKind(ImfurnError, KeyError):
    """A kind was asked for by name but no loaded plugin provides it."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class PluginError(ImfurnError):
    """A plugin failed to load or returned something invalid (raised only in strict mode)."""


class RobotError(ImfurnError):
    """A robot description is unusable: missing URDF, unknown joint or frame, no base."""


class PlanningError(ImfurnError):
    """The planner was given inputs it cannot work with (not: a plan that failed)."""


class OutputError(ImfurnError, OSError):
    """An output cannot be written: the path is a folder, lies under a file, or is read-only.

    Nothing is left behind: no half-written file and no temporary file.
    """


class StoreError(ImfurnError):
    """A model store cannot be opened or read: not a store, corrupt, or a missing entry."""
