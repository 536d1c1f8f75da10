"""Data models: validation, JSON round trips and the published JSON Schemas."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pydantic import ValidationError

from imfurn.models import Articulation, Phases, TeachLog, TeachSample
from imfurn.schemas import json_schemas

from .conftest import REPO
from .helpers import schema_semantics


def _art(**kw):
    base = dict(
        kind="drawer",
        joint_type="prismatic",
        axis=[2, 0, 0],
        origin=[0, 0, 0],
        q_range=(0, 0.3),
        rms=0.001,
        n_samples=10,
        n_inliers=9,
        log_likelihood=1.0,
        n_params=3,
        bic=0.0,
    )
    return Articulation(**{**base, **kw})


def test_articulation_normalises_axis_and_round_trips():
    a = _art()
    assert np.allclose(a.axis, [1, 0, 0])
    b = Articulation.model_validate_json(a.model_dump_json())
    assert np.allclose(b.axis, a.axis) and b.q_range == a.q_range


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"joint_type": "revolute"}, "needs a radius"),
        ({"axis": [0, 0, 0]}, "must not be zero"),
        ({"axis": [1, 0]}, "shape"),
        ({"origin": [0, np.nan, 0]}, "NaN"),
        ({"q_range": (1.0, 0.0)}, "low, high"),
    ],
)
def test_articulation_rejects_bad_values(kw, match):
    with pytest.raises(ValidationError, match=match):
        _art(**kw)


def test_transformed_moves_origin_and_rotates_axis():
    a = _art(origin=[1, 0, 0], axis=[1, 0, 0])
    T = np.eye(4)
    T[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    T[:3, 3] = [0, 0, 1]
    b = a.transformed(T, "world")
    assert b.frame == "world"
    assert np.allclose(b.axis, [0, 1, 0]) and np.allclose(b.origin, [0, 1, 1])


def test_teach_log_names_the_bad_sample():
    ok = TeachSample(t=0, x=0, y=0, phi=0, joints={"a": 0.0})
    with pytest.raises(ValidationError, match="sample 1: field 't' does not increase"):
        TeachLog(robot="r", period=0.3, samples=[ok, ok])
    bad = TeachSample(t=1, x=float("nan"), y=0, phi=0, joints={"a": 0.0})
    with pytest.raises(ValidationError, match="sample 1: field 'x' is not finite"):
        TeachLog(robot="r", period=0.3, samples=[ok, bad])
    other = TeachSample(t=1, x=0, y=0, phi=0, joints={"b": 0.0})
    with pytest.raises(ValidationError, match="sample 1: joint names differ"):
        TeachLog(robot="r", period=0.3, samples=[ok, other])


def test_phases_labels():
    p = Phases(approach=(0, 2), insert=(2, 3), handle=(3, 6), release=(6, 7), **{"return": (7, 9)})
    assert p.labels().tolist() == [0, 0, 1, 2, 2, 2, 3, 4, 4]
    assert json.loads(p.model_dump_json(by_alias=True))["return"] == [7, 9]


def test_published_schemas_are_up_to_date():
    for stem, schema in json_schemas().items():
        path = REPO / "docs" / "schema" / f"{stem}.schema.json"
        assert path.exists(), f"run: python -m imfurn.schemas docs/schema ({path.name} missing)"
        published, current = json.loads(path.read_text()), json.loads(json.dumps(schema))
        assert schema_semantics(published) == schema_semantics(current), (
            f"{path.name} is stale: run python -m imfurn.schemas docs/schema"
        )
