"""2D maps: signed distances, gradients, grids, JSON round trip, base paths."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from imfurn.errors import FormatError, InputError
from imfurn.planning.maps import Map2D, OccupancyGrid

SQUARE = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]


def test_polygon_signed_distance_and_gradient() -> None:
    m = Map2D([SQUARE])
    pts = np.array([[2.0, 0.5], [0.5, 0.5], [0.9, 0.5], [-1.0, -1.0], [0.5, 1.25]])
    d, g = m.distance_and_gradient(pts)
    np.testing.assert_allclose(d, [1.0, -0.5, -0.1, math.sqrt(2), 0.25], atol=1e-12)
    # gradients point away from the obstacle (out of it when inside)
    np.testing.assert_allclose(g[0], [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(g[2], [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(g[3], [-1 / math.sqrt(2), -1 / math.sqrt(2)], atol=1e-12)
    # finite differences agree with the gradient outside
    p = np.array([1.7, 1.3])
    eps = 1e-6
    fd = [
        (m.signed_distance(p + e) - m.signed_distance(p - e)) / (2 * eps)
        for e in (np.array([eps, 0]), np.array([0, eps]))
    ]
    np.testing.assert_allclose(fd, m.distance_and_gradient(p)[1], atol=1e-6)


def test_concave_polygon_and_orientation() -> None:
    L = [[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]]  # an L, counter-clockwise
    for poly in (L, L[::-1]):
        m = Map2D([poly])
        assert m.signed_distance([1.5, 1.5]) == pytest.approx(0.5)  # in the notch: outside
        assert m.signed_distance([0.5, 1.5]) == pytest.approx(-0.5)


def test_empty_map_is_far() -> None:
    m = Map2D()
    assert m.empty
    assert m.signed_distance([0.0, 0.0]) > 1e3


def test_grid_distance_matches_polygon() -> None:
    rows = ["." * 40 for _ in range(40)]
    rows = [r if not 15 <= i < 25 else "." * 15 + "#" * 10 + "." * 15 for i, r in enumerate(rows)]
    g = OccupancyGrid(origin=(0.0, 0.0), resolution=0.05, rows=rows)
    mg = Map2D(grid=g)
    mp = Map2D([[[0.75, 0.75], [1.25, 0.75], [1.25, 1.25], [0.75, 1.25]]])
    pts = np.array([[1.6, 1.0], [1.0, 0.3], [0.2, 0.2]])
    np.testing.assert_allclose(mg.signed_distance(pts), mp.signed_distance(pts), atol=0.05)
    assert mg.signed_distance([1.0, 1.0]) < 0


def test_json_round_trip(tmp_path) -> None:
    g = OccupancyGrid(origin=(-1.0, -1.0), resolution=0.1, rows=["..#", "..."])
    m = Map2D([SQUARE], names=["box"], heights=[0.8], grid=g)
    path = tmp_path / "map.json"
    m.save(path)
    back = Map2D.load(path)
    assert back.names == ("box",) and back.heights == (0.8,)
    pts = np.random.default_rng(0).uniform(-2, 3, (50, 2))
    np.testing.assert_allclose(back.signed_distance(pts), m.signed_distance(pts))


@pytest.mark.parametrize(
    ("doc", "field"),
    [
        ({"obstacles": [{"polygon": [[0, 0], [1, 0]]}]}, "obstacles.0.polygon"),
        ({"obstacles": [{"polygon": [[0, 0], [1, 0], [2, 0]]}]}, "obstacles.0.polygon"),
        ({"format": "other"}, "format"),
        ({"grid": {"origin": [0, 0], "resolution": -1, "rows": ["."]}}, "grid.resolution"),
    ],
)
def test_bad_map_file_names_the_field(tmp_path, doc, field) -> None:
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(FormatError) as exc:
        Map2D.load(path)
    assert field in str(exc.value)


def test_not_json(tmp_path) -> None:
    path = tmp_path / "bad.json"
    path.write_text("{nope")
    with pytest.raises(FormatError):
        Map2D.load(path)


def test_bad_polygon_raises_input_error() -> None:
    with pytest.raises(InputError):
        Map2D([[[0, 0], [1, float("nan")], [1, 1]]])


def test_shortest_path_goes_around_a_wall() -> None:
    wall = [[-0.05, -1.0], [0.05, -1.0], [0.05, 1.0], [-0.05, 1.0]]
    m = Map2D([wall])
    r, c = 0.3, 0.03
    path = m.shortest_path([-1.0, 0.0], [1.0, 0.0], r, clearance=c)
    assert path is not None
    np.testing.assert_allclose(path[0], [-1, 0])
    np.testing.assert_allclose(path[-1], [1, 0])
    # every point along the path keeps the clearance (dense resampling)
    dense = np.concatenate(
        [np.linspace(a, b, 50) for a, b in zip(path[:-1], path[1:], strict=True)]
    )
    assert np.min(m.signed_distance(dense)) - r >= c - 1e-6
    assert np.max(np.abs(dense[:, 1])) > 1.0  # it went round the end of the wall


def test_shortest_path_none_when_boxed_in() -> None:
    a, w = 0.45, 0.1
    box = [
        [[-a - w, -a - w], [a + w, -a - w], [a + w, -a], [-a - w, -a]],
        [[-a - w, a], [a + w, a], [a + w, a + w], [-a - w, a + w]],
        [[-a - w, -a], [-a, -a], [-a, a], [-a - w, a]],
        [[a, -a], [a + w, -a], [a + w, a], [a, a]],
    ]
    m = Map2D(box)
    assert m.shortest_path([0.0, 0.0], [3.0, 0.0], 0.3, clearance=0.03) is None
