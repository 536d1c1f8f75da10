"""imfurn: learn to open furniture from one direct-teaching demonstration and plan the
whole-body motion of a mobile manipulator to open it (the IM-model).

Public API::

    imfurn.kinds()              # kind name -> KindInfo, from the installed plugins
    imfurn.fit_track(positions, up=..., approach=...)   # -> Articulation
    imfurn.Planner(robot, world_map).plan(model, furniture_pose, q0)   # -> Plan
    imfurn.errors               # ImfurnError and its subclasses
"""

from __future__ import annotations

from imfurn import _compat, errors
from imfurn.model.analysis import analyse_track, fit_track
from imfurn.models import Articulation, IMModel, KindInfo
from imfurn.plugin.registry import default_registry, get_plugin_manager

__version__ = "0.1.0"

_compat.install()  # the import paths of before the pipeline layout


def kinds() -> dict[str, KindInfo]:
    """Kind name → :class:`KindInfo` for every kind of every installed, healthy plugin."""
    return default_registry().kinds()


#: names imported on first use: planning pulls in pinocchio, coal and the maps
_LAZY = {
    "Plan": "imfurn.planning",
    "Planner": "imfurn.planning",
    "PlannerConfig": "imfurn.planning",
}


def __getattr__(name: str) -> object:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'imfurn' has no attribute {name!r}")


__all__ = [
    "Articulation",
    "IMModel",
    "KindInfo",
    "Plan",
    "Planner",
    "PlannerConfig",
    "analyse_track",
    "errors",
    "fit_track",
    "get_plugin_manager",
    "kinds",
    "__version__",
]
