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
    from imfurn.hookspecs import hookimpl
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
    from imfurn.hookspecs import hookimpl

    @hookimpl
    def imfurn_kinds():
        return [{"name": "Bad Name!", "joint_type": "twisting"}]
"""

RAISING_KINDS = """
    from imfurn.hookspecs import hookimpl

    @hookimpl
    def imfurn_kinds():
        raise ValueError("cannot describe myself")
"""

CLASHING = GOOD.replace("{name}", "drawer")
