"""Import paths from before the package was laid out as the pipeline, kept working.

``import imfurn.plugins`` gives the very module object ``imfurn.plugin.registry`` (not a copy),
so third-party plugins and scripts written against the old paths see the same registry, and
monkeypatching either name patches both.  New code uses the new paths.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import types

#: old module path -> where it lives now
MOVED: dict[str, str] = {
    "imfurn.hookspecs": "imfurn.plugin.hookspecs",
    "imfurn.plugins": "imfurn.plugin.registry",
    "imfurn.primitives": "imfurn.plugin.primitives",
    "imfurn.fitting": "imfurn.plugin.scoring",
    "imfurn.teaching": "imfurn.model.analysis",
    "imfurn.segmentation": "imfurn.model.segmentation",
    "imfurn.modeling": "imfurn.model.build",
    "imfurn.export": "imfurn.model.urdf",
    "imfurn.maps": "imfurn.planning.maps",
    "imfurn.manipulability": "imfurn.planning.manipulability",
    "imfurn.collision": "imfurn.planning.collision",
    "imfurn.synthetic": "imfurn.sim.synthetic",
    "imfurn.demo": "imfurn.report.demo",
    "imfurn.session_figure": "imfurn.report.teaching",
    "imfurn.planning.figure": "imfurn.report.plan",
}


class _AliasLoader(importlib.abc.Loader):
    """Creates the old name's module as the new module itself; nothing runs twice."""

    def __init__(self, target: str) -> None:
        self.target = target

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> types.ModuleType:
        return importlib.import_module(self.target)

    def exec_module(self, module: types.ModuleType) -> None:
        """Nothing to run: the new module is already imported."""


class _AliasFinder(importlib.abc.MetaPathFinder):
    """Finds the old names of :data:`MOVED` and hands out the new modules."""

    def find_spec(
        self, fullname: str, path: object, target: object = None
    ) -> importlib.machinery.ModuleSpec | None:
        new = MOVED.get(fullname)
        if new is None:
            return None
        return importlib.machinery.ModuleSpec(fullname, _AliasLoader(new))


def install() -> None:
    """Put the alias finder on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, _AliasFinder) for f in sys.meta_path):
        sys.meta_path.append(_AliasFinder())
