"""The plugin manager: entry-point discovery, fault isolation and the kind registry.

In: the plugins of the entry-point group ``imfurn`` (``IMFURN_PLUGINS``, comma-separated names,
restricts them; empty loads none).  Out: a :class:`KindRegistry` that sends each kind's calls
to its plugin only and validates every answer; a faulty plugin costs only its own kinds.
"""

from __future__ import annotations

import contextlib
import logging
import os
import zlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from importlib import metadata
from typing import Any

import numpy as np
import pluggy
from pydantic import ValidationError

from imfurn.errors import PluginError, UnknownKind
from imfurn.geometry import rigid_problem
from imfurn.models import Articulation, BoardGeometry, KindInfo
from imfurn.plugin import hookspecs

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
    #: "ok" | "partial" (some of its kinds invalid or taken, skipped; the others loaded) |
    #: "broken" | "disabled" | "faulty" (a hook failed at run time)
    status: str = "ok"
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
            plugin, why = _guarded(ep.load)  # any import-time fault of third-party code
            if why is not None:
                self._fail(status, f"import failed: {why}")
                continue
            self.register(plugin, ep.name, status=status)

    def register(self, plugin: Any, name: str, *, status: PluginStatus | None = None) -> bool:
        """Register a plugin object (module or instance) under ``name``; True if it loaded."""
        status = status or PluginStatus(name=name)
        self._impls.clear()
        if self.pm.has_plugin(name):  # the caller's mistake: the loaded plugin stays as it is
            log.warning("imfurn plugin %r not registered: the name is taken", name)
            if self.strict:
                raise PluginError(f"a plugin named {name!r} is already registered")
            return False
        _, why = _guarded(lambda: self.pm.register(plugin, name=name))
        if why is None:
            why = self._unknown_hooks(name)
        if why is not None:  # pluggy's validation of hook signatures, or the plugin's attributes
            with contextlib.suppress(Exception):  # pluggy may have kept part of it
                self.pm.unregister(name=name)
            self._fail(status, f"invalid hooks: {why}")
            return False
        try:
            infos, problems = self._kinds_of(name)
        except PluginError as exc:
            self.pm.unregister(name=name)
            self._fail(status, str(exc))
            return False
        kept = []
        for info in infos:  # each kind on its own: a clash costs only the clashing kind
            if info.name in self._kinds:
                owner = self._owner[info.name]
                problems.append(f"kind {info.name!r} is already provided by {owner!r}")
            else:
                kept.append(info)
        if problems and not kept:
            self.pm.unregister(name=name)
            self._fail(status, "; ".join(problems))
            return False
        for info in kept:
            self._kinds[info.name] = info
            self._owner[info.name] = name
        status.kinds = [i.name for i in kept]
        self._status[name] = status
        if problems:
            status.status, status.reason = "partial", "; ".join(problems)
            log.warning("imfurn plugin %r: kinds skipped: %s", name, status.reason)
            if self.strict:
                raise PluginError(f"plugin {name!r}: {status.reason}")
        return True

    def _unknown_hooks(self, name: str) -> str | None:
        """What pluggy's ``check_pending`` says of plugin ``name`` alone: its hook
        implementations that match no hookspec (a misspelled ``imfurn_fitt``), or None."""
        plugin = self.pm.get_plugin(name)
        unknown = sorted(
            caller.name
            for caller in self.pm.get_hookcallers(plugin) or []
            if not caller.has_spec()
            and any(i.plugin_name == name and not i.optionalhook for i in caller.get_hookimpls())
        )
        if not unknown:
            return None
        hooks = ", ".join(repr(u) for u in unknown)
        return f"unknown hook {hooks}: not a hook of the imfurn hookspecs"

    def _kinds_of(self, name: str) -> tuple[list[KindInfo], list[str]]:
        """The valid kinds plugin ``name`` declares, and why each invalid one was left out;
        PluginError when ``imfurn_kinds`` itself failed (then no kind is usable)."""
        impls = [i for i in self.pm.hook.imfurn_kinds.get_hookimpls() if i.plugin_name == name]
        infos: list[KindInfo] = []
        problems: list[str] = []
        for impl in impls:
            raw, why = _guarded(impl.function)
            if why is not None:
                raise PluginError(f"imfurn_kinds raised {why}")
            if not isinstance(raw, (list, tuple)):
                raise PluginError(f"imfurn_kinds returned {type(raw).__name__}, not a list")
            for item in raw:
                info, why = _guarded(_check_kind_info, item)
                if why is not None:
                    label = _declared_name(item)
                    which = "" if label is None else f" for kind {label!r}"
                    problems.append(f"imfurn_kinds returned an invalid KindInfo{which}: {why}")
                elif info.name in (i.name for i in infos):
                    problems.append(f"imfurn_kinds declared kind {info.name!r} twice")
                else:
                    infos.append(info)
        return infos, problems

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
        return self.answer(hook, kind, check, **kwargs)[0]

    def answer(
        self, hook: str, kind: str, check: Callable[[Any], Any] | None = None, /, **kwargs: Any
    ) -> tuple[Any, str | None]:
        """Like :meth:`call`, with why there is no answer: ``(result, None)``, or
        ``(None, reason)`` when the plugin raised, returned something ``check`` rejects (both
        reported as the plugin's fault; strict mode raises :class:`PluginError`) or answered
        None.  ``reason`` names the plugin.

        This is the one place where the core runs a kind's code after loading: whatever the
        plugin does (raise, ``sys.exit``, return garbage) stays with that kind.
        """
        name = self.owner(kind)
        impls = self._impls.get((hook, name))
        if impls is None:
            found = getattr(self.pm.hook, hook).get_hookimpls()
            impls = [i for i in reversed(found) if i.plugin_name == name]  # pluggy's order
            self._impls[(hook, name)] = impls
        for impl in impls:
            args = {a: kwargs[a] for a in impl.argnames}
            result, why = _guarded(impl.function, **args)
            if why is None and result is not None and check is not None:
                result, why = _guarded(check, result)
                why = None if why is None else f"returned an invalid answer: {why}"
            if why is not None:
                reason = f"{hook} failed: {why}"
                self._runtime_fault(name, reason)
                return None, f"plugin {name!r}: {reason}"
            if result is not None:
                return result, None
        return None, f"plugin {name!r}: {hook} gave no answer for kind {kind!r}"

    def _runtime_fault(self, name: str, reason: str) -> None:
        status = self._status.setdefault(name, PluginStatus(name=name))
        if status.status == "ok":
            status.status = "faulty"
        if reason != status.reason:  # a fit asks a hook many times: say it once
            log.warning("imfurn plugin %r: %s", name, reason)
        status.reason = reason
        if self.strict:
            raise PluginError(f"plugin {name!r}: {reason}")

    def board_motion(self, articulation: Articulation, q: float) -> np.ndarray:
        """``D(q)``: the board's 4×4 displacement at joint coordinate ``q`` (see hookspecs)."""
        D, why = self.answer(
            "imfurn_board_motion", articulation.kind, _check_pose, articulation=articulation, q=q
        )
        if D is None:
            raise PluginError(f"no board motion for kind {articulation.kind!r}: {why}")
        return D

    def articulation_for_board(self, kind: str, board: BoardGeometry) -> Articulation:
        """Ground-truth articulation of a closed board of ``kind`` in the board frame."""
        art, why = self.answer(
            "imfurn_articulation_for_board",
            kind,
            lambda a: _check_articulation(a, kind),
            kind=kind,
            board=board,
        )
        if art is None:
            raise PluginError(f"no articulation for kind {kind!r}: {why}")
        return art


#: Longest description of a plugin's exception kept in a reason (one line of a terminal or so).
MAX_REASON_CHARS = 300


def _fatal(exc: BaseException) -> bool:
    """Whether ``exc`` must pass through a plugin guard: the user's Ctrl-C (exactly
    ``KeyboardInterrupt``, not a plugin's subclass of it) and a generator being closed."""
    return type(exc) is KeyboardInterrupt or isinstance(exc, GeneratorExit)


def _describe(exc: BaseException) -> str:
    """``"Type: message"`` of a plugin's exception on one bounded line (its ``__str__`` may be
    third-party code too)."""
    try:
        text = str(exc)
    except BaseException as inner:
        if _fatal(inner):
            raise
        text = "<unprintable>"
    text = " ".join(text.split())
    if len(text) > MAX_REASON_CHARS:
        text = text[: MAX_REASON_CHARS - 3] + "..."
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _guarded(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> tuple[Any, str | None]:
    """``(fn(...), None)``, or ``(None, description)`` when it raised anything but a fatal
    exception (see :func:`_fatal`)."""
    try:
        return fn(*args, **kwargs), None
    except BaseException as exc:
        if _fatal(exc):
            raise
        return None, _describe(exc)


def _validated(cls: type[Any], value: Any) -> Any:
    """``cls.model_validate(value)``, re-validating an instance too (a plugin may build one with
    ``model_construct`` or mutate it); the first error as a one-line ValueError."""
    if isinstance(value, cls):
        value = {k: getattr(value, k) for k in cls.model_fields}
    try:
        return cls.model_validate(value)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = ".".join(str(p) for p in err["loc"]) or "value"
        raise ValueError(f"{loc}: {err['msg']}") from None


def _declared_name(item: Any) -> str | None:
    """The name an invalid kind description gives itself, if it is a short string."""
    name = item.get("name") if isinstance(item, dict) else getattr(item, "name", None)
    return name if isinstance(name, str) and len(name) <= 64 else None


def _check_kind_info(item: Any) -> KindInfo:
    info = _validated(KindInfo, item)
    bad = [k for k, v in info.priors.items() if not np.isfinite(v)]
    if bad:
        raise ValueError(f"priors.{bad[0]}: must be a finite number")
    if not np.isfinite(info.prior_weight):
        raise ValueError("prior_weight: must be a finite number")
    return info


def _check_pose(D: Any) -> np.ndarray:
    """A plugin's board motion as a rigid 4×4 transform (float64), or TypeError."""
    if isinstance(D, (str, bytes)):
        raise TypeError(f"expected a 4x4 pose, got {type(D).__name__}")
    arr = np.array(D, dtype=np.float64)
    if arr.shape != (4, 4):
        raise TypeError(f"expected a 4x4 pose, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise TypeError("the pose is not finite")
    why = rigid_problem(arr)
    if why is not None:
        raise TypeError(f"the pose is not a rigid transform: {why}")
    return arr


def _check_articulation(a: Any, kind: str) -> Articulation:
    art = _validated(Articulation, a)
    if art.kind != kind:
        raise ValueError(f"an articulation of kind {art.kind!r}, not {kind!r}")
    vecs = [art.axis, art.origin, art.up] + ([] if art.approach is None else [art.approach])
    nums = [*art.q_range, art.rms, art.log_likelihood, art.bic, art.radius or 0.0]
    if not (all(np.all(np.isfinite(v)) for v in vecs) and np.all(np.isfinite(nums))):
        raise ValueError("the articulation holds a NaN or infinite number")
    return art


def kind_seed(seed: int | np.random.SeedSequence, kind: str) -> np.random.SeedSequence:
    """The seed sequence of ``kind`` under ``seed``: spawn key the CRC-32 of the kind's name, so
    that each kind's draws depend on ``seed`` and its own name only (not on which other kinds
    are installed, nor on their order)."""
    key = zlib.crc32(kind.encode("utf-8"))
    if isinstance(seed, np.random.SeedSequence):
        return np.random.SeedSequence(seed.entropy, spawn_key=(*seed.spawn_key, key))
    return np.random.SeedSequence(int(seed), spawn_key=(key,))


def kind_rng(parent: int | np.random.Generator, kind: str) -> np.random.Generator:
    """A fresh random generator of ``kind``'s own: from :func:`kind_seed` of ``parent``, a seed
    or a generator made from one (its seed sequence; what it has drawn does not matter)."""
    if isinstance(parent, np.random.Generator):
        seq = parent.bit_generator.seed_seq
        if not isinstance(seq, np.random.SeedSequence):
            raise TypeError("the parent generator has no seed sequence to spawn from")
        return np.random.default_rng(kind_seed(seq, kind))
    return np.random.default_rng(kind_seed(parent, kind))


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
