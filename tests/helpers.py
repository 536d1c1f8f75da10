"""Small helpers that several test modules share."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any


def edit_manifest(folder: Path, fn: Callable[[dict], None]) -> None:
    """Apply ``fn`` to the parsed ``session.json`` of ``folder`` and write it back (NaN and
    Infinity as Python's json writes them)."""
    path = folder / "session.json"
    data = json.loads(path.read_text())
    fn(data)
    path.write_text(json.dumps(data))


def schema_semantics(schema: Any) -> Any:
    """A JSON Schema with the choices that differ between pydantic releases but mean the same
    taken out: ``allOf`` around a lone ``$ref``, ``additionalProperties: true`` (the default),
    a ``type`` beside a ``const``.  The published schemas are compared through this, so the
    test holds across the pydantic versions pyproject.toml allows."""
    if isinstance(schema, list):
        return [schema_semantics(v) for v in schema]
    if not isinstance(schema, dict):
        return schema
    out = {k: schema_semantics(v) for k, v in schema.items()}
    all_of = out.get("allOf")
    if isinstance(all_of, list) and len(all_of) == 1 and set(all_of[0]) == {"$ref"}:
        del out["allOf"]
        out["$ref"] = all_of[0]["$ref"]
    if out.get("additionalProperties") is True:
        del out["additionalProperties"]
    if "const" in out:
        out.pop("type", None)
    return out
