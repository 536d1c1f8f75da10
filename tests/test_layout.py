"""The package is laid out as the pipeline: imports run down the stages only, and the import
paths of before the layout keep working."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

from imfurn._compat import MOVED

PACKAGE = Path(__file__).resolve().parents[1] / "imfurn"

#: each stage, and the stages it may import (errors, limits, geometry, _files, camera, models
#: and robot are the bottom every stage may use)
BOTTOM = {"errors", "limits", "geometry", "_files", "_compat", "_types", "camera", "models"}
BOTTOM |= {"robot", "io"}
MAY_IMPORT: dict[str, set[str]] = {
    "io": {"io"},
    "plugin": {"plugin"},
    "model": {"model", "plugin", "perception"},
    "perception": {"perception", "plugin"},
    "planning": {"planning", "plugin"},
    "control": {"control", "planning", "plugin"},
    "sim": {"sim", "control", "planning", "model", "perception", "plugin"},
    "report": {"report", "sim", "control", "planning", "model", "perception", "plugin", "store"},
    "store": {"store"},
}


def _stage(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _imports(path: Path) -> set[str]:
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("imfurn"):
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("imfurn"))
    return out


def _library_modules() -> list[Path]:
    return [p for p in PACKAGE.rglob("*.py") if "cli" not in p.relative_to(PACKAGE).parts]


@pytest.mark.parametrize("path", _library_modules(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_run_down_the_stages(path: Path) -> None:
    rel = path.relative_to(PACKAGE)
    stage = rel.parts[0].removesuffix(".py") if len(rel.parts) > 1 else ""
    for target in _imports(path):
        assert not target.startswith("imfurn.cli"), f"{rel} imports the CLI ({target})"
        t = _stage(target)
        if stage == "" and rel.stem in BOTTOM:  # the bottom imports only the bottom
            assert t in BOTTOM or t == "", f"{rel} (the bottom) imports {target}"
            continue
        if stage not in MAY_IMPORT or t in BOTTOM or t == "":
            continue
        assert t in MAY_IMPORT[stage], f"{rel} ({stage}) imports {target} ({t}), up the stages"


@pytest.mark.parametrize(("old", "new"), sorted(MOVED.items()))
def test_old_import_paths_are_the_new_modules(old: str, new: str) -> None:
    assert importlib.import_module(old) is importlib.import_module(new)


@pytest.mark.parametrize("path", _library_modules(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_modules_and_functions_stay_small(path: Path) -> None:
    """The architecture's size rule: no module over 600 lines, no function over 80."""
    src = path.read_text()
    assert len(src.splitlines()) <= 600, f"{path.name} has {len(src.splitlines())} lines"
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            length = node.end_lineno - node.lineno + 1
            assert length <= 80, f"{path.name}: {node.name} is {length} lines"
