"""The plugin contract: one hook per thing a furniture kind knows.

In: a kind plugin's ``@hookimpl`` functions (or a :class:`Kind` per kind, see below), published
through the entry-point group ``imfurn``.  Out: answers the core validates
(:mod:`imfurn.plugin.registry`): float64 arrays, SI units, in the frame each hook names.  Test a
plugin with :class:`imfurn.testing.KindPluginSuite`.

Dispatch is **owner-only**: the core calls a kind's hook of the one plugin that declared the kind
(through :meth:`~imfurn.plugin.registry.KindRegistry.answer`), never the hook of every plugin, so
one broken plugin cannot take every call down.  The kind-specific hooks therefore carry no
``firstresult`` flag: pluggy's own call of them (``pm.hook.imfurn_fit(...)``) is not how the core
uses them.  A hook implementation whose name is no hook below (a misspelling) makes the plugin
broken at load.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, TypeVar

import pluggy

if TYPE_CHECKING:  # pragma: no cover - types only
    import numpy as np

    from imfurn.models import Articulation, BoardGeometry, KindInfo
    from imfurn.plugin.scoring import KindFit, Track

PROJECT = "imfurn"

hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)

K = TypeVar("K", bound="Kind")


@hookspec
def imfurn_kinds() -> list[KindInfo]:
    """Describe the furniture kinds this plugin provides.

    Return a list of :class:`imfurn.models.KindInfo`: the kind's ``name`` (lower-case
    identifier, unique across plugins), ``joint_type`` (``"prismatic"`` or ``"revolute"``), a
    description, examples (Table I of the paper), the motion of the front board in words, and the
    ``priors`` the plugin uses to reject implausible fits (e.g. ``max_travel``).  Called once when
    the plugin is loaded; a plugin whose kinds are invalid or clash with an already loaded kind is
    reported and skipped.

    What moves, so that the core never guesses it (each optional; unset, it is filled in from
    ``joint_type`` and ``variants`` as before these fields existed):

    * ``moves``: ``"slides_out"`` (the board slides along its own normal), ``"slides_across"``
      (in its own plane) or ``"swings"`` (about a hinge of any direction); must agree with
      ``joint_type``.  Unset: ``"swings"`` for a revolute kind, for a prismatic one
      ``"slides_out"`` if its only variant is ``"default"``, else ``"slides_across"``.
    * ``pulls_out_cavity``: the board pulls a cavity (a drawer box) out of the carcass; the
      planner then adds its walls and floor as obstacles and places objects into it, the
      simulator builds one.  Only a board that slides out can; unset: exactly when it does.
    * ``handle``: ``"vertical_bar"``, ``"horizontal_bar"`` or ``"knob"``, the handle of
      simulated furniture (a bar may become a knob in the same place); unset: a horizontal bar
      on a board that slides out, else a vertical one.
    * ``handle_place``: ``"centred"`` across the board or ``"free_edge"``, near the edge that
      moves the most (away from the hinge; the trailing edge of a slide), found from
      :func:`imfurn_articulation_for_board`; unset: centred on a board that slides out, else
      near the free edge.

    Sign convention of the articulation (:class:`~imfurn.models.Articulation`): positive ``q``
    opens.  A prismatic ``axis`` points the way the board opens; ``origin`` is the grasp point
    when closed.  A revolute board turns by ``q`` about ``axis`` by the right-hand rule, and the
    turn swings it outward; ``origin`` is a point on the hinge axis, the foot of the
    perpendicular from the grasp (for a vertical hinge: at the grasp's height), ``radius`` the
    grasp's distance from the axis.
    """


@hookspec
def imfurn_fit(kind: str, track: Track) -> KindFit | None:
    """Fit the kind's motion primitive to the handling phase of a hand track.

    ``track`` (:class:`imfurn.plugin.scoring.Track`) holds the handling-phase hand positions
    ``(N, 3)`` in metres in the track's frame, optional orientations, the gravity-up direction
    ``up``, the direction ``approach`` in which the hand approached the board (into the
    furniture, or None if unknown, with ``approach_confidence`` saying how far to trust it), the
    robust noise scale and ``rng``, a random generator of the kind's own: spawned afresh for each
    call from the track's seed and the kind's name (:func:`imfurn.plugin.registry.kind_rng`,
    ``SeedSequence`` with the CRC-32 of the name as spawn key), so the same track gives the same
    fit whatever other kinds are installed and whatever they draw from theirs.

    Return a :class:`imfurn.plugin.scoring.KindFit`: the articulation parameters (axis, origin,
    radius), the distance of **every** sample from the fitted curve (``residuals``), each sample's
    joint coordinate ``q`` (0 at the first handling sample, increasing as the furniture opens), the
    number of free parameters, a log prior, and ``reason`` — a short sentence saying why the fit is
    physically implausible for this kind (None when plausible).  Name in ``at_bound`` the parameters
    the fit held at a bound of your priors (the primitives of :mod:`imfurn.plugin.primitives` do):
    when the kind is forced, such a fit is rejected.  Return None if ``kind`` is not one of yours.
    Must be robust to outliers (the core's fits use sample consensus).

    Checked by :func:`imfurn.plugin.scoring.checked_fit`: ``joint_type`` the kind's; ``residuals``
    (N,) finite and non-negative, ``q`` (N,) finite; ``axis`` a non-zero and ``origin`` a finite
    3-vector; ``n_params`` an integer 0–64; ``radius`` (required for a revolute fit) and ``scale``
    finite and positive; ``log_prior`` finite; ``reason`` a string or None; ``params`` string keys
    with string, boolean, integer or finite float values.
    """


@hookspec
def imfurn_board_motion(articulation: Articulation, q: float) -> np.ndarray | None:
    """The rigid displacement ``D(q)`` (4×4) of the front board at joint coordinate ``q``.

    ``D`` is expressed in ``articulation.frame``: a point ``p`` of the board at ``q = 0`` is at
    ``D(q) @ p`` when the joint is at ``q``.  ``D(0)`` must be the identity and ``D`` continuous
    in ``q``; the core refuses a ``D`` that is not a finite rigid transform (4×4, orthonormal
    rotation within 1e-6).  Used to move the grasp along the opening (planning), to predict the
    board's contour after teaching (perception) and to animate furniture (simulation).  Return
    None if ``articulation.kind`` is not yours.
    """


@hookspec
def imfurn_articulation_for_board(kind: str, board: BoardGeometry) -> Articulation | None:
    """Ground-truth articulation of a closed board of this kind, in the board's own frame.

    ``board`` (:class:`imfurn.models.BoardGeometry`) gives the board's width and height, the
    handle's position on it and a ``variant`` taken from ``KindInfo.variants``
    (e.g. hinge ``"left"`` / ``"right"``).  Board frame: origin at the centre of the
    closed board's outer face, x its outward normal, z up, y = z × x.  Return an
    :class:`~imfurn.models.Articulation` with ``frame="board"``, ``origin`` as the kind defines
    it for a grasp at the handle, and ``q_range`` the mechanism's full range (validated by the
    core; its ``kind`` must be ``kind``).  Used by the
    simulator, the benchmarks and the conformance kit to make ground truth.  Return None if
    ``kind`` is not yours.
    """


# ---------------------------------------------------------------------------- declare-once kinds

#: The hooks a :class:`Kind` answers, each with the argument that names the kind.
KIND_HOOKS = ("imfurn_kinds", "imfurn_fit", "imfurn_board_motion", "imfurn_articulation_for_board")


class Kind:
    """One furniture kind, declared once; decorate the subclass with :func:`register_kind`.

    Set the :class:`~imfurn.models.KindInfo` fields as class attributes (``name``,
    ``joint_type``, ``description``, ``examples``, ``motion``, ``priors``, ``variants``,
    ``prior_weight``, ``moves``, ``pulls_out_cavity``, ``handle``, ``handle_place``; the core
    validates them when the plugin loads) or override :meth:`info`,
    and implement :meth:`fit`, :meth:`board_motion` and :meth:`articulation_for_board`.  The
    module's hooks then send each call for ``name`` to the instance: no ``if kind != KIND:
    return None`` guard to write.
    """

    name: str = ""

    def info(self) -> KindInfo | dict[str, object]:
        """The kind's description (``imfurn_kinds``): by default its class attributes named as
        the fields of :class:`~imfurn.models.KindInfo`."""
        from imfurn.models import KindInfo

        return {f: getattr(self, f) for f in KindInfo.model_fields if hasattr(self, f)}

    def fit(self, track: Track) -> KindFit | None:
        """``imfurn_fit`` for this kind (see its hookspec)."""
        raise NotImplementedError(f"kind {self.name!r} has no fit")

    def board_motion(self, articulation: Articulation, q: float) -> np.ndarray | None:
        """``imfurn_board_motion`` for this kind (see its hookspec)."""
        raise NotImplementedError(f"kind {self.name!r} has no board motion")

    def articulation_for_board(self, board: BoardGeometry) -> Articulation | None:
        """``imfurn_articulation_for_board`` for this kind (see its hookspec)."""
        raise NotImplementedError(f"kind {self.name!r} has no articulation for a board")


class KindHooks:
    """The hook implementations of a module's :class:`Kind` instances, each call sent to the
    instance whose ``name`` it names (None for any other kind, as the hookspecs ask)."""

    def __init__(self) -> None:
        self.kinds: dict[str, Kind] = {}

    def add(self, kind: Kind) -> None:
        if not isinstance(kind.name, str) or not kind.name:
            raise TypeError(f"{type(kind).__name__}.name must be the kind's name")
        if kind.name in self.kinds:
            raise ValueError(f"kind {kind.name!r} is declared twice in this module")
        self.kinds[kind.name] = kind

    @hookimpl
    def imfurn_kinds(self) -> list[KindInfo | dict[str, object]]:
        return [k.info() for k in self.kinds.values()]

    @hookimpl
    def imfurn_fit(self, kind: str, track: Track) -> KindFit | None:
        k = self.kinds.get(kind)
        return None if k is None else k.fit(track)

    @hookimpl
    def imfurn_board_motion(self, articulation: Articulation, q: float) -> np.ndarray | None:
        k = self.kinds.get(articulation.kind)
        return None if k is None else k.board_motion(articulation, q)

    @hookimpl
    def imfurn_articulation_for_board(self, kind: str, board: BoardGeometry) -> Articulation | None:
        k = self.kinds.get(kind)
        return None if k is None else k.articulation_for_board(board)


#: Where :func:`register_kind` keeps a module's :class:`KindHooks`.
KIND_HOOKS_ATTRIBUTE = "_imfurn_kind_hooks"


def register_kind(cls: type[K]) -> type[K]:
    """Class decorator: make an instance of the :class:`Kind` subclass ``cls`` one of the kinds
    of its module, whose ``imfurn_*`` hook functions are created on first use (a module may
    declare several kinds; it must not define those hook functions itself too)."""
    import sys

    if not (isinstance(cls, type) and issubclass(cls, Kind)):
        raise TypeError("@register_kind decorates a subclass of imfurn.plugin.Kind")
    module = sys.modules[cls.__module__]
    hooks = getattr(module, KIND_HOOKS_ATTRIBUTE, None)
    if hooks is None:
        own = [h for h in KIND_HOOKS if h in vars(module)]
        if own:
            raise TypeError(f"{module.__name__} defines {own[0]} itself: use one style only")
        hooks = KindHooks()
        setattr(module, KIND_HOOKS_ATTRIBUTE, hooks)
        for h in KIND_HOOKS:
            setattr(module, h, getattr(hooks, h))
    hooks.add(cls())
    return cls
