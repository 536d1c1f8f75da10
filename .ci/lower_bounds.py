"""Print a pip constraints file that pins every dependency of the repository's packages to the
lower bound its ``pyproject.toml`` allows (``name>=X`` becomes ``name==X``).

CI installs with it in a second fresh environment and runs the tests, so a lower bound that is
too low (a release that does not exist, or one the code no longer works with) fails CI instead of
a user's install.  Usage: ``python .ci/lower_bounds.py > constraints.txt``.
"""

from __future__ import annotations

import re
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PROJECTS = [ROOT / "pyproject.toml", *sorted(ROOT.glob("plugins/*/pyproject.toml"))]
EXTRAS = ("test", "ros")
LOCAL = {"imfurn", "imfurn-drawer", "imfurn-sliding-door", "imfurn-rotating-door"}
_REQ = re.compile(r"^\s*([A-Za-z0-9_.\-]+)\s*(?:\[[^\]]*\])?\s*([^;]*)(;.*)?$")


def lower_bounds() -> dict[str, str]:
    """``{name: constraint line}`` for every ``>=`` bound in the repository's projects."""
    out: dict[str, str] = {}
    for path in PROJECTS:
        project = tomllib.loads(path.read_text(encoding="utf-8"))["project"]
        reqs = list(project.get("dependencies", []))
        for extra in EXTRAS:
            reqs += project.get("optional-dependencies", {}).get(extra, [])
        for req in reqs:
            m = _REQ.match(req)
            if m is None:
                sys.exit(f"{path}: cannot read requirement {req!r}")
            name, spec, marker = m.group(1), m.group(2), m.group(3) or ""
            if name.lower() in LOCAL:
                continue
            low = re.search(r">=\s*([0-9][^,\s]*)", spec)
            if low is None:
                continue
            line = f"{name}=={low.group(1)}{marker}"
            key = name.lower().replace("_", "-")
            if key in out and out[key] != line:
                sys.exit(f"{path}: {name} has two different lower bounds")
            out[key] = line
    return out


if __name__ == "__main__":
    print("\n".join(lower_bounds()[k] for k in sorted(lower_bounds())))
