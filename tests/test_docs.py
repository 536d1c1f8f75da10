"""The documentation: every hook, page and public name is documented; the site builds."""

from __future__ import annotations

import importlib.util
import inspect
import re
import subprocess
import sys
from pathlib import Path

import pytest

import imfurn
from imfurn.cli import build_parser
from imfurn.plugin import hookspecs

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"


def hook_names() -> list[str]:
    return [
        n for n, f in inspect.getmembers(hookspecs, inspect.isfunction) if n.startswith("imfurn_")
    ]


def test_every_hook_is_documented_for_plugin_authors() -> None:
    guide = (DOCS / "plugin-guide.md").read_text()
    api = (DOCS / "api.md").read_text()
    names = hook_names()
    assert len(names) >= 4
    for name in names:
        assert f"`{name}(" in guide or f"def {name}(" in guide, f"{name} not in plugin-guide.md"
        assert name in api, f"{name} not in api.md"
        assert inspect.getdoc(getattr(hookspecs, name)), f"{name} has no docstring"


def test_every_page_of_the_site_exists() -> None:
    nav = re.findall(r":\s*([\w./-]+\.md)\s*$", (REPO / "mkdocs.yml").read_text(), re.M)
    assert {
        "index.md",
        "quickstart.md",
        "concepts.md",
        "formats.md",
        "plugin-guide.md",
        "api.md",
        "benchmarks.md",
    } <= set(nav)
    for page in nav:
        assert (DOCS / page).exists(), page


def test_public_names_and_commands_are_in_the_reference() -> None:
    api = (DOCS / "api.md").read_text()
    for name in imfurn.__all__:
        if name != "__version__" and name[0].islower():
            assert f"imfurn.{name}" in api, name
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    for command in sub.choices:
        assert f"imfurn {command}" in api, command


@pytest.mark.skipif(importlib.util.find_spec("mkdocs") is None, reason="mkdocs not installed")
def test_the_site_builds_strictly(tmp_path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d", str(tmp_path / "site")],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "site" / "index.html").exists()
