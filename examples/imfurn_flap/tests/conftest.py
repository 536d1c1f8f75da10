"""Lets the repository's test run import the example without installing it: the example's
folder goes on ``sys.path`` (no entry point is added, so no other test sees the kind)."""

import importlib.util
import sys
from pathlib import Path

if importlib.util.find_spec("imfurn_flap") is None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
