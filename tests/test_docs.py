"""The documentation: every hook, page and public name is documented; the site builds."""

from __future__ import annotations

import importlib.util
import inspect
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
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


# ------------------------------------------------------------------ the plugin tutorial

EXAMPLE = REPO / "examples" / "imfurn_flap"
#: a code block of the plugin guide that is (a piece of) a file of the example package
_FILE_BLOCK = re.compile(r"<!-- file: (\S+) -->\n```\w+\n(.*?)\n```", re.S)


def guide_files() -> dict[str, str]:
    """The files the plugin guide's code blocks make, in order: ``{path: text}`` (a path
    relative to the package's folder; the pieces of one file joined by two blank lines)."""
    parts: dict[str, list[str]] = {}
    for path, body in _FILE_BLOCK.findall((DOCS / "plugin-guide.md").read_text()):
        parts.setdefault(path, []).append(body)
    return {path: "\n\n\n".join(bodies) + "\n" for path, bodies in parts.items()}


def test_the_plugin_guide_is_the_example_package_whole() -> None:
    files = guide_files()
    assert set(files) == {
        "pyproject.toml",
        "imfurn_flap/__init__.py",
        "imfurn_flap/declared_once.py",
        "tests/test_flap_conformance.py",
    }
    for path, text in files.items():
        assert text == (EXAMPLE / path).read_text(), f"the guide's {path} is not the example's"


def test_the_plugin_guide_code_runs_as_written(tmp_path, monkeypatch) -> None:
    """The guide's files, written out and imported from there (not the example's copy), give a
    kind that fits a synthetic flap teaching, in both styles alike."""
    from imfurn.plugin.registry import get_plugin_manager
    from imfurn.sim.synthetic import synthetic_track

    for path, text in guide_files().items():
        (tmp_path / path).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / path).write_text(text)
    monkeypatch.syspath_prepend(str(tmp_path))
    for name in ("imfurn_flap", "imfurn_flap.declared_once"):
        monkeypatch.delitem(sys.modules, name, raising=False)
    hooks = importlib.import_module("imfurn_flap")
    once = importlib.import_module("imfurn_flap.declared_once")
    assert Path(hooks.__file__).resolve().parent == (tmp_path / "imfurn_flap").resolve()
    fits = []
    for module in (hooks, once):
        reg = get_plugin_manager(strict=True, entrypoints=False)
        assert reg.register(module, f"guide-{module.__name__}")
        assert reg.kinds()["flap"].moves == "swings"
        st = synthetic_track("flap", np.random.default_rng(3), registry=reg)
        an = imfurn.analyse_track(
            st.positions, times=st.times, orientations=st.orientations, registry=reg
        )
        art, truth = an.articulation, st.truth
        assert art.kind == "flap" and abs(float(art.axis @ truth.axis)) > 0.999
        off = art.origin - truth.origin
        assert np.linalg.norm(off - (off @ truth.axis) * truth.axis) < 0.03  # m
        fits.append(art)
    assert np.allclose(fits[0].origin, fits[1].origin) and fits[0].radius == fits[1].radius
