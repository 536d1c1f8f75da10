"""The plugin contract and what every kind builds on: read this first to write a kind.

In: a plugin package's ``imfurn`` entry point.  Out: a :class:`registry.KindRegistry` that the
model, perception, planning and simulation stages ask about a kind — its prior knowledge, its
fit to a hand track, the board's motion — without ever naming one.

- :mod:`~imfurn.plugin.hookspecs`: the hooks a kind implements, one docstring each, and
  :class:`Kind` / :func:`register_kind`, to declare a kind once as a class;
- :mod:`~imfurn.plugin.registry`: loading (entry points, pluggy), validation of every answer,
  fault isolation;
- :mod:`~imfurn.plugin.primitives`: the fits kinds share (horizontal line, vertical hinge);
- :mod:`~imfurn.plugin.scoring`: the scores and checks of a kind's fit (``KindFit``).

(Called ``plugin`` rather than ``kinds``: ``imfurn.kinds()`` is the public function that lists
the installed kinds.)
"""

from imfurn.plugin.hookspecs import Kind, hookimpl, hookspec, register_kind
from imfurn.plugin.registry import KindRegistry, default_registry, get_plugin_manager, kind_rng

__all__ = [
    "Kind",
    "KindRegistry",
    "default_registry",
    "get_plugin_manager",
    "hookimpl",
    "hookspec",
    "kind_rng",
    "register_kind",
]
