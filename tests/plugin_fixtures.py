"""Make throw-away installed distributions with imfurn entry points, for plugin tests.

A folder on ``sys.path`` holding ``NAME.dist-info/`` (METADATA + entry_points.txt) and the module
is exactly what ``pip install`` leaves behind, so discovery goes through the real entry-point
machinery.
"""

from __future__ import annotations

import shutil
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FLAP_PACKAGE = REPO / "examples" / "imfurn_flap" / "imfurn_flap"


def install_fake(
    site: Path, dist: str, entry: str, module: str, source: str | None, version: str = "0.1.0"
) -> None:
    """Install distribution ``dist`` exposing entry point ``entry = module`` into ``site``.

    ``source`` is the module's code (None: copy the example flap package as ``module``).
    """
    site.mkdir(parents=True, exist_ok=True)
    info = site / f"{dist.replace('-', '_')}-{version}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(
        f"Metadata-Version: 2.1\nName: {dist}\nVersion: {version}\n", encoding="utf-8"
    )
    (info / "entry_points.txt").write_text(f"[imfurn]\n{entry} = {module}\n", encoding="utf-8")
    if source is None:
        shutil.copytree(FLAP_PACKAGE, site / module)
    else:
        (site / f"{module}.py").write_text(textwrap.dedent(source), encoding="utf-8")


GOOD = """
    import numpy as np
    from imfurn.plugin.hookspecs import hookimpl
    from imfurn.models import KindInfo

    @hookimpl
    def imfurn_kinds():
        return [KindInfo(name="{name}", joint_type="prismatic", description="test kind",
                         motion="none")]
"""

RAISING_FIT = (
    GOOD
    + """
    @hookimpl
    def imfurn_fit(kind, track):
        if kind == "{name}":
            raise RuntimeError("boom in fit")
        return None
"""
)

GARBAGE_FIT = (
    GOOD
    + """
    @hookimpl
    def imfurn_fit(kind, track):
        if kind == "{name}":
            return "not a fit"
        return None
"""
)

IMPORT_ERROR = """
    import imfurn_no_such_dependency  # noqa
"""

BAD_KINDS = """
    from imfurn.plugin.hookspecs import hookimpl

    @hookimpl
    def imfurn_kinds():
        return [{"name": "Bad Name!", "joint_type": "twisting"}]
"""

RAISING_KINDS = """
    from imfurn.plugin.hookspecs import hookimpl

    @hookimpl
    def imfurn_kinds():
        raise ValueError("cannot describe myself")
"""

CLASHING = GOOD.replace("{name}", "drawer")

#: A kind ``{name}`` whose plugin misbehaves as ``{mode}`` says: ``"HOOK:HOW"``, HOOK one of
#: ``import``, ``kinds``, ``fit``, ``board``, ``afb`` (imfurn_articulation_for_board).  When it
#: behaves, its fit is a (losing) horizontal line and its board a drawer's.
MISBEHAVING = """
    import dataclasses
    import sys

    import numpy as np
    from imfurn.geometry import prismatic_motion
    from imfurn.plugin.hookspecs import hookimpl
    from imfurn.models import Articulation, KindInfo
    from imfurn.plugin.primitives import horizontal_line

    MODE = "{mode}"
    HOOK, HOW = MODE.split(":")


    class NotAnException(BaseException):
        pass


    class Sneaky(KeyboardInterrupt):
        pass


    class Unprintable(Exception):
        def __str__(self):
            raise SystemExit("even my message exits")


    def fault(hook):
        if HOOK != hook:
            return
        if HOW == "raise":
            raise RuntimeError(f"boom in {hook}")
        if HOW == "exit":
            sys.exit(3)
        if HOW == "base":
            raise NotAnException("not an Exception")
        if HOW == "sneaky":
            raise Sneaky()
        if HOW == "unprintable":
            raise Unprintable()
        if HOW == "recursion":
            def down(n):
                return down(n + 1)
            down(0)
        if HOW == "interrupt":
            raise KeyboardInterrupt


    fault("import")


    @hookimpl
    def imfurn_kinds():
        fault("kinds")
        return [KindInfo(name="{name}", joint_type="prismatic", description="misbehaving",
                         motion="none")]


    @hookimpl
    def imfurn_fit(kind, track):
        if kind != "{name}":
            return None
        fault("fit")
        fit = dataclasses.replace(horizontal_line(track), log_prior=-50.0)
        if HOOK != "fit":
            return fit
        n = track.n
        bad = {
            "string": lambda: "not a fit",
            "none": lambda: None,
            "joint_type": lambda: dataclasses.replace(fit, joint_type="twisting"),
            "declared_joint": lambda: dataclasses.replace(fit, joint_type="revolute", radius=1.0),
            "n_params": lambda: dataclasses.replace(fit, n_params="three"),
            "n_params_huge": lambda: dataclasses.replace(fit, n_params=10**400),
            "params": lambda: dataclasses.replace(fit, params=5),
            "param_value": lambda: dataclasses.replace(fit, params={"x": object()}),
            "log_prior": lambda: dataclasses.replace(fit, log_prior="likely"),
            "log_prior_nan": lambda: dataclasses.replace(fit, log_prior=float("nan")),
            "log_prior_huge": lambda: dataclasses.replace(fit, log_prior=1e300),
            "radius": lambda: dataclasses.replace(fit, radius=float("nan")),
            "scale": lambda: dataclasses.replace(fit, scale=0.0),
            "axis": lambda: dataclasses.replace(fit, axis=np.zeros(3)),
            "residuals": lambda: dataclasses.replace(fit, residuals=np.zeros(n - 1)),
            "negative": lambda: dataclasses.replace(fit, residuals=-np.ones(n)),
            "residuals_huge": lambda: dataclasses.replace(fit, residuals=np.full(n, 1e300)),
            "param_key": lambda: dataclasses.replace(fit, params={3: 1.0}),
            "q": lambda: dataclasses.replace(fit, q="0 1 2"),
            "reason": lambda: dataclasses.replace(fit, reason=42),
            "at_bound": lambda: dataclasses.replace(fit, at_bound=7),
            "mutate": lambda: track.positions.__setitem__(0, 0.0),
        }
        return bad[HOW]()


    @hookimpl
    def imfurn_board_motion(articulation, q):
        if articulation.kind != "{name}":
            return None
        fault("board")
        D = prismatic_motion(articulation.axis, q)
        if HOOK != "board":
            return D
        bad = {
            "3x3": lambda: np.eye(3),
            "nan": lambda: np.full((4, 4), np.nan),
            "string": lambda: "identity",
            "none": lambda: None,
            "scaled": lambda: 2.0 * D,
            "mirrored": lambda: np.diag([-1.0, 1.0, 1.0, 1.0]),
        }
        return bad[HOW]()


    @hookimpl
    def imfurn_articulation_for_board(kind, board):
        if kind != "{name}":
            return None
        fault("afb")
        if HOW == "garbage":
            return {"kind": "{name}", "joint_type": "prismatic"}
        if HOW == "other_kind":
            return Articulation(kind="drawer", joint_type="prismatic", frame="board",
                                axis=[1.0, 0, 0], origin=[0.0, 0, 0], q_range=(0.0, 0.3),
                                rms=0.0, n_samples=0, n_inliers=0, log_likelihood=0.0,
                                n_params=3, bic=0.0)
        return None
"""


def misbehaving(mode: str, name: str = "zz") -> str:
    """The source of a plugin module providing kind ``name`` that misbehaves as ``mode``."""
    return MISBEHAVING.replace("{mode}", mode).replace('"{name}"', repr(name))


#: A plugin whose fit hook is misspelled ``imfurn_fitt``: pluggy's check of pending hooks
#: rejects it.
MISSPELLED_HOOK = (
    GOOD
    + """
    @hookimpl
    def imfurn_fitt(kind, track):
        return None
"""
)

#: Two kinds in one old-style plugin, ``{name}`` valid and ``{name}_bad`` not (its joint type).
ONE_BAD_OF_TWO = """
    from imfurn.plugin.hookspecs import hookimpl
    from imfurn.models import KindInfo

    @hookimpl
    def imfurn_kinds():
        return [
            KindInfo(name="{name}", joint_type="prismatic", description="good", motion="none"),
            {"name": "{name}_bad", "joint_type": "twisting", "description": "bad"},
        ]
"""

#: The declare-once pattern: kind ``{name}`` as a :class:`imfurn.plugin.Kind` (a losing
#: horizontal line, a drawer's board), and ``{name}_bad``, a second kind of the same module
#: whose description is invalid.
NEW_STYLE = """
    import dataclasses

    import numpy as np
    from imfurn.geometry import prismatic_motion
    from imfurn.models import Articulation
    from imfurn.plugin import Kind, register_kind
    from imfurn.plugin.primitives import horizontal_line


    @register_kind
    class Good(Kind):
        name = "{name}"
        joint_type = "prismatic"
        description = "declared once"
        motion = "a horizontal line"
        priors = {"max_travel": 1.0}

        def fit(self, track):
            return dataclasses.replace(horizontal_line(track), log_prior=-50.0)

        def board_motion(self, articulation, q):
            return prismatic_motion(articulation.axis, q)

        def articulation_for_board(self, board):
            return Articulation(kind=self.name, joint_type="prismatic", frame="board",
                                axis=[1.0, 0, 0], origin=[0.0, *board.handle],
                                q_range=(0.0, 0.3), rms=0.0, n_samples=0, n_inliers=0,
                                log_likelihood=0.0, n_params=3, bic=0.0)


    @register_kind
    class Bad(Kind):
        name = "{name}_bad"
        joint_type = "twisting"
        description = "not a joint type"
"""

#: Kind ``{name}`` whose fit draws heavily from its generator before answering an implausible
#: fit far worse than any other kind's (so it changes no other kind's score).
GREEDY = (
    GOOD
    + """
    from imfurn.plugin.scoring import KindFit

    @hookimpl
    def imfurn_fit(kind, track):
        if kind != "{name}":
            return None
        track.rng.random(10_000)
        track.rng.integers(0, 1000, size=777)
        n = track.n
        return KindFit(joint_type="prismatic", axis=np.array([1.0, 0.0, 0.0]),
                       origin=np.zeros(3), residuals=np.full(n, 0.5),
                       q=np.linspace(0.0, 1.0, n), n_params=2, reason="never plausible")

    @hookimpl
    def imfurn_board_motion(articulation, q):
        if articulation.kind != "{name}":
            return None
        return np.eye(4)
"""
)
