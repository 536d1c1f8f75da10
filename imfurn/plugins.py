"""The plugin manager: entry-point discovery, fault isolation and the kind registry.

Kinds are found through the entry-point group ``imfurn`` — the built-in drawer, sliding door and
rotating door are installed exactly the way a third party's package is, and the core never
imports them.  ``IMFURN_PLUGINS`` (comma-separated entry-point names) restricts which plugins
load; unset loads all, empty loads none.

A plugin that fails to import, whose ``imfurn_kinds`` raises or returns something invalid, or
whose kind clashes with one already loaded is reported (:meth:`KindRegistry.statuses`) and
skipped; a hook that raises or returns garbage later is reported and treated as "no answer".
With ``strict=True`` every such fault raises :class:`~imfurn.errors.PluginError` instead.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from importlib import metadata
from typing import Any

import numpy as np
import pluggy
from pydantic import ValidationError

from imfurn import hookspecs
from imfurn.errors import PluginError, UnknownKind
from imfurn.models import Articulation, BoardGeometry, KindInfo

log = logging.getLogger(__name__)

ENTRY_POINT_GROUP = "imfurn"
ENV_VAR = "IMFURN_PLUGINS"


@dataclass
class PluginStatus:
    """What ``imfurn plugins`` reports for one plugin."""

    name: str
    version: str = ""
    distribution: str = ""
    kinds: list[str] = field(default_factory=list)
    status: str = "ok"  # "ok" | "broken" | "disabled"
    reason: str = ""


class KindRegistry:
    """A pluggy plugin manager plus the map from kind name to the plugin that provides it.

    Build one with :func:`get_plugin_manager`; most users use :func:`default_registry`.
    """

    def __init__(self, strict: bool = False) -> None:
        self.strict = strict
        self.pm = pluggy.PluginManager(hookspecs.PROJECT)
        self.pm.add_hookspecs(hookspecs)
        self._kinds: dict[str, KindInfo] = {}
        self._owner: dict[str, str] = {}
        self._status: dict[str, PluginStatus] = {}
        # (hook, plugin) -> its implementations, last registered first; fits call hooks
        # thousands of times, pluggy's lookup would dominate
        self._impls: dict[tuple[str, str], list[Any]] = {}

    # ------------------------------------------------------------------ loading

    def load_entrypoints(self, only: Iterable[str] | None = None) -> None:
        """Load every plugin of the ``imfurn`` entry-point group (or only the named ones)."""
        wanted = None if only is None else {n.strip() for n in only if n.strip()}
        for ep in sorted(metadata.entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
            dist = getattr(ep, "dist", None)
            status = PluginStatus(
                name=ep.name,
                version=getattr(dist, "version", "") or "",
                distribution=(dist.metadata["Name"] if dist is not None else "") or "",
            )
            if wanted is not None and ep.name not in wanted:
                status.status, status.reason = "disabled", f"not listed in {ENV_VAR}"
                self._status[ep.name] = status
                continue
            if self.pm.has_plugin(ep.name) or ep.name in self._status:
                continue
            try:
                plugin = ep.load()
            except Exception as exc:  # any import-time fault of third-party code
                self._fail(status, f"import failed: {type(exc).__name__}: {exc}")
                continue
            self.register(plugin, ep.name, status=status)

    def register(self, plugin: Any, name: str, *, status: PluginStatus | None = None) -> bool:
        """Register a plugin object (module or instance) under ``name``; True if it loaded."""
        status = status or PluginStatus(name=name)
        self._impls.clear()
        try:
            self.pm.register(plugin, name=name)
        except Exception as exc:  # pluggy validation of hook signatures
            self._fail(status, f"invalid hooks: {exc}")
            return False
        try:
            infos = self._kinds_of(name)
        except PluginError as exc:
            self.pm.unregister(name=name)
            self._fail(status, str(exc))
            return False
        clash = [i.name for i in infos if i.name in self._kinds]
        if clash:
            self.pm.unregister(name=name)
            self._fail(
                status, f"kind {clash[0]!r} is already provided by {self._owner[clash[0]]!r}"
            )
            return False
        for info in infos:
            self._kinds[info.name] = info
            self._owner[info.name] = name
        status.kinds = [i.name for i in infos]
        self._status[name] = status
        return True

    def _kinds_of(self, name: str) -> list[KindInfo]:
        impls = [i for i in self.pm.hook.imfurn_kinds.get_hookimpls() if i.plugin_name == name]
        infos: list[KindInfo] = []
        for impl in impls:
            try:
                raw = impl.function()
            except Exception as exc:
                raise PluginError(f"imfurn_kinds raised {type(exc).__name__}: {exc}") from exc
            if not isinstance(raw, (list, tuple)):
                raise PluginError(f"imfurn_kinds returned {type(raw).__name__}, not a list")
            for item in raw:
                try:
                    infos.append(KindInfo.model_validate(item))
                except ValidationError as exc:
                    msg = exc.errors()[0]
                    raise PluginError(
                        f"imfurn_kinds returned an invalid KindInfo: {msg['loc']}: {msg['msg']}"
                    ) from exc
        return infos

    def _fail(self, status: PluginStatus, reason: str) -> None:
        status.status, status.reason = "broken", reason
        self._status[status.name] = status
        log.warning("imfurn plugin %r skipped: %s", status.name, reason)
        if self.strict:
            raise PluginError(f"plugin {status.name!r}: {reason}")

    # ------------------------------------------------------------------ queries

    def kinds(self) -> dict[str, KindInfo]:
        """Kind name → description, for every kind of every healthy plugin."""
        return dict(self._kinds)

    def owner(self, kind: str) -> str:
        """Name of the plugin that provides ``kind``."""
        try:
            return self._owner[kind]
        except KeyError:
            known = ", ".join(sorted(self._kinds)) or "none"
            raise UnknownKind(f"unknown furniture kind {kind!r} (known: {known})") from None

    def statuses(self) -> list[PluginStatus]:
        """Every plugin seen, healthy or not, sorted by name."""
        return [self._status[k] for k in sorted(self._status)]

    # ------------------------------------------------------------------ calls

    def call(
        self, hook: str, kind: str, check: Callable[[Any], Any] | None = None, /, **kwargs: Any
    ) -> Any:
        """Call ``hook`` of the plugin owning ``kind`` only; faults are isolated.

        Returns the (checked) result, or None when the plugin raised, answered None or returned
        something ``check`` rejects (the fault is reported; strict mode raises).
        """
        name = self.owner(kind)
        impls = self._impls.get((hook, name))
        if impls is None:
            found = getattr(self.pm.hook, hook).get_hookimpls()
            impls = [i for i in reversed(found) if i.plugin_name == name]  # pluggy's order
            self._impls[(hook, name)] = impls
        for impl in impls:
            args = {a: kwargs[a] for a in impl.argnames}
            try:
                result = impl.function(**args)
                if result is not None and check is not None:
                    result = check(result)
            except Exception as exc:
                self._runtime_fault(name, hook, exc)
                return None
            if result is not None:
                return result
        return None

    def _runtime_fault(self, name: str, hook: str, exc: Exception) -> None:
        status = self._status.setdefault(name, PluginStatus(name=name))
        reason = f"{hook} failed: {type(exc).__name__}: {exc}"
        status.reason = reason
        log.warning("imfurn plugin %r: %s", name, reason)
        if self.strict:
            raise PluginError(f"plugin {name!r}: {reason}") from exc

    def board_motion(self, articulation: Articulation, q: float) -> np.ndarray:
        """``D(q)``: the board's 4×4 displacement at joint coordinate ``q`` (see hookspecs)."""
        D = self.call(
            "imfurn_board_motion", articulation.kind, _check_pose, articulation=articulation, q=q
        )
        if D is None:
            raise PluginError(
                f"plugin {self.owner(articulation.kind)!r} gave no board motion for "
                f"kind {articulation.kind!r}"
            )
        return D

    def articulation_for_board(self, kind: str, board: BoardGeometry) -> Articulation:
        """Ground-truth articulation of a closed board of ``kind`` in the board frame."""
        art = self.call(
            "imfurn_articulation_for_board",
            kind,
            lambda a: Articulation.model_validate(a),
            kind=kind,
            board=board,
        )
        if art is None:
            raise PluginError(f"plugin {self.owner(kind)!r} gave no articulation for {kind!r}")
        return art


def _check_pose(D: Any) -> np.ndarray:
    arr = np.asarray(D, dtype=np.float64)
    if arr.shape != (4, 4) or not np.all(np.isfinite(arr)):
        raise TypeError(f"expected a finite 4x4 pose, got shape {arr.shape}")
    return arr


def get_plugin_manager(
    *,
    strict: bool = False,
    entrypoints: bool = True,
    only: Iterable[str] | None = None,
    env: dict[str, str] | None = None,
) -> KindRegistry:
    """Build a :class:`KindRegistry`: entry-point plugins, restricted by ``only`` or by the
    ``IMFURN_PLUGINS`` environment variable."""
    reg = KindRegistry(strict=strict)
    if entrypoints:
        env = os.environ if env is None else env
        if only is None and ENV_VAR in env:
            only = env[ENV_VAR].split(",")
        reg.load_entrypoints(only)
    return reg


_default: KindRegistry | None = None


def default_registry() -> KindRegistry:
    """The process-wide registry, built on first use."""
    global _default
    if _default is None:
        _default = get_plugin_manager()
    return _default


def reset_default_registry() -> None:
    """Forget the process-wide registry (after installing plugins, or in tests)."""
    global _default
    _default = None
