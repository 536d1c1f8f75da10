"""Fixture plugins that the conformance kit must catch, installed as tests/plugin_fixtures.py does.

Each is the source of a plugin module (old-style ``@hookimpl`` functions, as a third party
writes them) with an ``{name}`` to replace by the kind's name; install it with
:func:`install_kit_fixture`.
"""

from __future__ import annotations

from pathlib import Path

from .plugin_fixtures import install_fake

#: A kind that accepts everything: a horizontal line through any motion, never a ``reason``,
#: and a big prior (log-prior +50, i.e. a score bonus of 100).  Its own tracks (drawer-like
#: boards pulled out along the normal) it fits well, so its own round trips pass; with it
#: installed it takes the drawers and sliding doors.
GREEDY = """
    import dataclasses

    import numpy as np
    from imfurn.geometry import prismatic_motion
    from imfurn.models import Articulation, KindInfo
    from imfurn.plugin.hookspecs import hookimpl
    from imfurn.plugin.primitives import horizontal_line

    BIG_LOG_PRIOR = 50.0


    @hookimpl
    def imfurn_kinds():
        return [KindInfo(name="{name}", joint_type="prismatic",
                         description="accepts every motion, with a big prior",
                         motion="any", variants=["default", "deep"])]


    @hookimpl
    def imfurn_fit(kind, track):
        if kind != "{name}":
            return None
        return dataclasses.replace(horizontal_line(track), reason=None, log_prior=BIG_LOG_PRIOR)


    @hookimpl
    def imfurn_board_motion(articulation, q):
        if articulation.kind != "{name}":
            return None
        return prismatic_motion(articulation.axis, q)


    @hookimpl
    def imfurn_articulation_for_board(kind, board):
        if kind != "{name}":
            return None
        depth = board.depth * (1.0 if board.variant == "deep" else 0.6)
        return Articulation(kind="{name}", joint_type="prismatic", frame="board",
                            axis=np.array([1.0, 0.0, 0.0]),
                            origin=np.array([0.0, board.handle[0], board.handle[1]]),
                            q_range=(0.0, depth), rms=0.0, n_samples=0, n_inliers=0,
                            log_likelihood=0.0, n_params=3, bic=0.0,
                            approach=np.array([-1.0, 0.0, 0.0]))
"""


def install_kit_fixture(site: Path, source: str, name: str, module: str) -> None:
    """Install ``source`` (with ``{name}`` replaced) as distribution ``imfurn-<name>`` with entry
    point ``name = module`` into ``site`` (the ``site`` fixture of tests/conftest.py)."""
    install_fake(site, f"imfurn-{name}", name, module, source.replace('"{name}"', repr(name)))


#: A drawer-like kind with two variants whose second ("inward") opens into the carcass: the
#: board-motion tests must check every variant, not only the first.
INWARD_SECOND_VARIANT = """
    import numpy as np
    from imfurn.geometry import prismatic_motion
    from imfurn.models import Articulation, KindInfo
    from imfurn.plugin.hookspecs import hookimpl


    @hookimpl
    def imfurn_kinds():
        return [KindInfo(name="{name}", joint_type="prismatic", description="test kind",
                         motion="straight out", variants=["outward", "inward"])]


    @hookimpl
    def imfurn_fit(kind, track):
        return None


    @hookimpl
    def imfurn_board_motion(articulation, q):
        if articulation.kind != "{name}":
            return None
        return prismatic_motion(articulation.axis, q)


    @hookimpl
    def imfurn_articulation_for_board(kind, board):
        if kind != "{name}":
            return None
        sign = -1.0 if board.variant == "inward" else 1.0
        return Articulation(kind="{name}", joint_type="prismatic", frame="board",
                            axis=np.array([sign, 0.0, 0.0]),
                            origin=np.array([0.0, board.handle[0], board.handle[1]]),
                            q_range=(0.0, 0.3), rms=0.0, n_samples=0, n_inliers=0,
                            log_likelihood=0.0, n_params=3, bic=0.0)
"""
