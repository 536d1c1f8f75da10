"""The plugin contract: one hook per thing a furniture kind knows.

In: a kind plugin's ``@hookimpl`` functions, published through the entry-point group
``imfurn``.  Out: answers the core validates (:mod:`imfurn.plugin.registry`): float64 arrays,
SI units, in the frame each hook names.  Test a plugin with :class:`imfurn.testing.KindPluginSuite`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pluggy

if TYPE_CHECKING:  # pragma: no cover - types only
    import numpy as np

    from imfurn.models import Articulation, BoardGeometry, KindInfo
    from imfurn.plugin.scoring import KindFit, Track

PROJECT = "imfurn"

hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def imfurn_kinds() -> list[KindInfo]:
    """Describe the furniture kinds this plugin provides.

    Return a list of :class:`imfurn.models.KindInfo`: the kind's ``name`` (lower-case
    identifier, unique across plugins), ``joint_type`` (``"prismatic"`` or ``"revolute"``), a
    description, examples (Table I of the paper), the motion of the front board in words, and the
    ``priors`` the plugin uses to reject implausible fits (e.g. ``max_travel``).  Called once when
    the plugin is loaded; a plugin whose kinds are invalid or clash with an already loaded kind is
    reported and skipped.
    """


@hookspec(firstresult=True)
def imfurn_fit(kind: str, track: Track) -> KindFit | None:
    """Fit the kind's motion primitive to the handling phase of a hand track.

    ``track`` (:class:`imfurn.plugin.scoring.Track`) holds the handling-phase hand positions
    ``(N, 3)`` in metres in the track's frame, optional orientations, the gravity-up direction
    ``up``, the direction ``approach`` in which the hand approached the board (into the
    furniture, or None if unknown, with ``approach_confidence`` saying how far to trust it), the
    robust noise scale and a seeded random generator.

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


@hookspec(firstresult=True)
def imfurn_board_motion(articulation: Articulation, q: float) -> np.ndarray | None:
    """The rigid displacement ``D(q)`` (4×4) of the front board at joint coordinate ``q``.

    ``D`` is expressed in ``articulation.frame``: a point ``p`` of the board at ``q = 0`` is at
    ``D(q) @ p`` when the joint is at ``q``.  ``D(0)`` must be the identity and ``D`` continuous
    in ``q``; the core refuses a ``D`` that is not a finite rigid transform (4×4, orthonormal
    rotation within 1e-6).  Used to move the grasp along the opening (planning), to predict the
    board's contour after teaching (perception) and to animate furniture (simulation).  Return
    None if ``articulation.kind`` is not yours.
    """


@hookspec(firstresult=True)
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
