"""The published JSON Schemas of every file format, in one place above the stages that define
them (models, plans, maps, session bundles).

In: the pydantic models.  Out: ``<stem>.schema.json`` files; ``python -m imfurn.schemas
docs/schema`` rewrites ``docs/schema/`` and a test keeps the files in step with the code.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from imfurn._files import atomic_write_text
from imfurn.io.session import session_json_schema
from imfurn.models import Articulation, IMModel, TeachLog
from imfurn.planning.maps import MapFile
from imfurn.planning.plan import Plan

__all__ = ["json_schemas", "write_json_schemas"]


def json_schemas() -> dict[str, dict[str, Any]]:
    """JSON Schemas of the on-disk formats, keyed by file stem (written to docs/schema/)."""
    return {
        "articulation": Articulation.model_json_schema(),
        "teach_log": TeachLog.model_json_schema(),
        "im_model": IMModel.model_json_schema(),
        "plan": Plan.model_json_schema(),
        "map": MapFile.model_json_schema(),
        "session": session_json_schema(),
    }


def write_json_schemas(folder: str | Path) -> list[str]:
    """Write :func:`json_schemas` as ``<stem>.schema.json`` files into ``folder``."""
    out = Path(folder)
    written = []
    for stem, schema in json_schemas().items():
        path = out / f"{stem}.schema.json"
        text = json.dumps(schema, indent=2, sort_keys=stem != "session")  # as published
        atomic_write_text(path, text + "\n", "schema")
        written.append(str(path))
    return written


if __name__ == "__main__":
    for p in write_json_schemas(sys.argv[1] if len(sys.argv) > 1 else "docs/schema"):
        print(p)
