"""The physical bounds every reader applies: one home, so a track the fitter accepts is never a
model the model reader refuses.  Values past them are refused with the field named; see the
"Limits" section of ``docs/formats.md``."""

from __future__ import annotations

#: largest |coordinate| (m) of a position or a pose's translation: a building, not the sky
MAX_COORDINATE = 1e4
#: largest |time stamp| (s): seconds since 1970 fit (some 300 years), milliseconds do not
MAX_TIME = 1e10
#: largest absolute world coordinate (m): a map's vertices and grid, the furniture, the start pose
MAX_WORLD_COORD = 1e6
#: largest random seed: keeps a seed a JSON int64 (a bundle's metadata, a demo's report)
MAX_SEED = 2**63 - 1
