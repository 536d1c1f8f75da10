"""Bad and hostile input to the 2D maps, the planner and `imfurn plan`: refused cleanly with an
ImfurnError naming the field, or handled within bounded memory and time -- never a traceback,
a hang, an unbounded allocation or a half-written file."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

import imfurn.planning.maps as maps
import imfurn.planning.maps.edges as map_edges
import imfurn.planning.maps.limits as map_limits
from imfurn.cli import main
from imfurn.errors import FormatError, InputError, OutputError
from imfurn.planning import Plan, Planner, PlannerConfig
from imfurn.planning.maps import Map2D, OccupancyGrid
from imfurn.report.plan import plan_figure
from imfurn.robot import MobileManipulator, bundled_robot_spec
from imfurn.sim.execute import PlanningScene, random_scene

REPO = Path(__file__).resolve().parents[1]
SQUARE = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
POSE = ["--furniture-pose", "2,0,3.14"]


@pytest.fixture(scope="module")
def robot() -> MobileManipulator:
    return MobileManipulator(bundled_robot_spec())


@pytest.fixture(scope="module")
def scene(robot: MobileManipulator) -> PlanningScene:
    return random_scene("drawer", np.random.default_rng(4), robot)


@pytest.fixture(scope="module")
def model_file(tmp_path_factory: pytest.TempPathFactory, scene: PlanningScene) -> Path:
    path = tmp_path_factory.mktemp("robust") / "model.json"
    path.write_text(scene.model.model_dump_json(indent=1))
    return path


def _no_temporaries(folder: Path) -> None:
    left = [p.name for p in folder.rglob(".*tmp*")]
    assert not left, f"temporary files left behind: {left}"


def run_limited(code: str, *, gib: int = 3, timeout: float = 240) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter whose address space is capped at ``gib`` GiB (an
    unbounded allocation fails there instead of pushing the machine into the OOM killer)."""
    head = textwrap.dedent(
        f"""
        import resource, sys
        resource.setrlimit(resource.RLIMIT_AS, ({gib} << 30, {gib} << 30))
        """
    )
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    return subprocess.run(
        [sys.executable, "-c", head + textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=REPO,
        env=env,
    )


# -------------------------------------------------------------------- 1. large maps, memory


def _wavy_wall(n: int = 50_000) -> np.ndarray:
    """A wall behind the furniture whose front is a fine wave: 2 n vertices."""
    x = np.linspace(-5.0, 5.0, n)
    front = np.c_[x, 3.0 + 0.02 * np.sin(40.0 * x)]
    back = np.c_[x[::-1], np.full(n, 3.3)]
    return np.concatenate([front, back])


def _boxes(n: int = 5000) -> list[list[list[float]]]:
    out = []
    for k in range(n):
        x0, y0 = 5.0 + 0.2 * (k // 72), -7.0 + 0.2 * (k % 72)
        out.append([[x0, y0], [x0 + 0.05, y0], [x0 + 0.05, y0 + 0.05], [x0, y0 + 0.05]])
    return out


@pytest.mark.parametrize("which", ["polygon_100k", "boxes_5000"])
def test_large_maps_plan_in_bounded_memory(model_file: Path, tmp_path: Path, which: str) -> None:
    """A 100,000-vertex polygon or 5,000 boxes: `imfurn plan` used 17-24 GB (dense points x
    edges arrays); now it plans under a 3 GiB address-space cap in reasonable time."""
    if which == "polygon_100k":
        doc = {"obstacles": [{"name": "wavy", "polygon": _wavy_wall().tolist()}]}
    else:
        doc = {"obstacles": [{"polygon": b, "height": 0.5} for b in _boxes()]}
    mp = tmp_path / "map.json"
    mp.write_text(json.dumps(doc))
    out = tmp_path / "plan.json"
    t = time.perf_counter()
    res = run_limited(
        f"""
        from imfurn.cli import main
        sys.exit(main(["plan", {str(model_file)!r}, "--furniture-pose", "2,0,3.14",
                       "--map", {str(mp)!r}, "--out", {str(out)!r}, "--figure", "none"]))
        """
    )
    assert res.returncode == 0, res.stderr[-2000:]
    assert time.perf_counter() - t < 120  # generous: shared machines
    plan = Plan.load(out)
    assert plan.success


_GEOMETRY = """
import numpy as np
def wavy_wall(n=50_000):
    x = np.linspace(-5.0, 5.0, n)
    front = np.c_[x, 3.0 + 0.02 * np.sin(40.0 * x)]
    return np.concatenate([front, np.c_[x[::-1], np.full(n, 3.3)]])
def boxes(n=5000):
    out = []
    for k in range(n):
        x0, y0 = 5.0 + 0.2 * (k // 72), -7.0 + 0.2 * (k % 72)
        out.append([[x0, y0], [x0 + 0.05, y0], [x0 + 0.05, y0 + 0.05], [x0, y0 + 0.05]])
    return out
"""


def test_large_map_queries_stay_small() -> None:
    """Distances of 20,000 points to a 100,000-vertex polygon (the dense version needed
    2e9-element arrays) and to 5,000 boxes, with the temporaries bounded."""
    res = run_limited(
        _GEOMETRY
        + """
import time, tracemalloc
from imfurn.planning.maps import Map2D
rng = np.random.default_rng(0)
for polys in ([wavy_wall()], boxes()):
    m = Map2D(polys)
    P = rng.uniform(-8, 20, (20_000, 2))
    tracemalloc.start()
    t = time.perf_counter()
    d = m.signed_distance(P)
    took = time.perf_counter() - t
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert np.all(np.isfinite(d))
    assert peak < 600e6, peak
    assert took < 60, took
"""
    )
    assert res.returncode == 0, res.stderr[-2000:]


def test_small_map_many_points_is_chunked() -> None:
    """50,000 points on a 500-edge map: evaluated a chunk at a time (the unchunked query
    needed ~2.5 GB of temporaries), with the same numbers."""
    res = run_limited(
        """
import tracemalloc
import numpy as np
import imfurn.planning.maps as maps
import imfurn.planning.maps.edges as map_edges
rng = np.random.default_rng(1)
polys = []
for _ in range(5):
    ang = np.sort(rng.uniform(0, 2 * np.pi, 100))
    r = rng.uniform(0.2, 1.0, 100)
    c = rng.uniform(-3, 3, 2)
    polys.append(np.c_[c[0] + r * np.cos(ang), c[1] + r * np.sin(ang)])
m = maps.Map2D(polys)
P = rng.uniform(-4, 4, (50_000, 2))
tracemalloc.start()
sd = m.signed_distance(P)
peak = tracemalloc.get_traced_memory()[1]
tracemalloc.stop()
assert peak < 400e6, peak
parts = [map_edges.Edges(polys)._query_dense(P[i : i + 1000])[0] for i in range(0, len(P), 1000)]
assert np.array_equal(sd, np.concatenate(parts))
""",
        gib=2,
    )
    assert res.returncode == 0, res.stderr[-2000:]


def _star(rng: np.random.Generator, c: np.ndarray, r0: float, r1: float, k: int) -> np.ndarray:
    ang = np.sort(rng.uniform(0.0, 2 * np.pi, k))
    r = rng.uniform(r0, r1, k)
    return np.c_[c[0] + r * np.cos(ang), c[1] + r * np.sin(ang)]


def test_indexed_query_gives_the_dense_answers() -> None:
    """Maps of more than a few hundred edges go through the spatial index: the distances,
    signs and nearest points are bit for bit those of evaluating every edge, with nested and
    overlapping polygons and points on vertices, edges and the crossing ray's level."""
    rng = np.random.default_rng(0)
    for _ in range(3):
        polys = [
            _star(
                rng,
                rng.uniform(-5, 5, 2),
                0.1,
                float(rng.uniform(0.2, 3)),
                int(rng.integers(3, 200)),
            )
            for _ in range(int(rng.integers(2, 30)))
        ]
        polys.append(_star(rng, np.zeros(2), 0.5, 6.0, 700))  # around many of the others
        V = np.concatenate(polys)
        P = np.concatenate(
            [
                rng.uniform(-8, 8, (1500, 2)),
                V[rng.integers(0, len(V), 200)],
                0.5 * (V[:-1] + V[1:])[rng.integers(0, len(V) - 1, 200)],
                np.round(rng.uniform(-6, 6, (200, 2)), 1),
            ]
        )
        edges = map_edges.Edges(polys)
        assert len(edges.a) > map_edges.DENSE_EDGES
        sd0, near0 = edges._query_dense(P)
        sd1, near1 = edges.query(P)
        np.testing.assert_array_equal(sd0.view(np.uint64), sd1.view(np.uint64))
        np.testing.assert_array_equal(near0.view(np.uint64), near1.view(np.uint64))
    boxes = [np.array(b) for b in _boxes(400)]
    P = np.concatenate([rng.uniform(4, 12, (3000, 2)), np.round(rng.uniform(4, 12, (500, 2)), 2)])
    edges = map_edges.Edges(boxes)
    sd0, near0 = edges._query_dense(P)
    sd1, near1 = edges.query(P)
    np.testing.assert_array_equal(sd0.view(np.uint64), sd1.view(np.uint64))
    np.testing.assert_array_equal(near0.view(np.uint64), near1.view(np.uint64))


def test_map_size_limits_are_checked_before_anything_is_built(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(map_limits, "MAX_MAP_OBJECTS", 10)
    monkeypatch.setattr(map_limits, "MAX_MAP_VERTICES", 100)
    built: list[int] = []
    monkeypatch.setattr(maps.MapFile, "model_validate", lambda *a, **k: built.append(1))
    path = tmp_path / "map.json"
    path.write_text(json.dumps({"obstacles": [{"polygon": SQUARE}] * 11}))
    with pytest.raises(FormatError) as exc:
        Map2D.load(path)
    assert "map.json" in str(exc.value) and "'obstacles'" in str(exc.value)
    assert "10" in str(exc.value)
    path.write_text(json.dumps({"obstacles": [{"polygon": [[0, 0]] * 60}] * 2}))
    with pytest.raises(FormatError) as exc:
        Map2D.load(path)
    assert "obstacles.1.polygon" in str(exc.value) and "100 vertices" in str(exc.value)
    assert not built  # refused before validation built anything
    with pytest.raises(InputError) as exc:
        Map2D([SQUARE] * 30)
    assert "polygons" in str(exc.value)


def test_grid_cell_limit(tmp_path: Path) -> None:
    path = tmp_path / "map.json"
    rows = ["." * 4000] * 3000  # 12e6 cells
    path.write_text(json.dumps({"grid": {"origin": [0, 0], "resolution": 0.05, "rows": rows}}))
    with pytest.raises(FormatError) as exc:
        Map2D.load(path)
    assert "grid.rows" in str(exc.value) and str(maps.MAX_GRID_CELLS) in str(exc.value)


def test_grid_rows_conversion_unchanged() -> None:
    rows = ["..#0 x", "##.. .", "é....#"]
    g = OccupancyGrid(origin=(0.0, 0.0), resolution=0.1, rows=rows)
    want = np.array([[c not in ".0 " for c in r] for r in rows], dtype=bool)
    np.testing.assert_array_equal(g.occupied(), want)


# ------------------------------------------------------------- 2. distances of the planning


def test_far_start_is_refused_naming_the_flag(model_file: Path, tmp_path: Path) -> None:
    """`--start 1e6,0,0` took 16 GB in segment_clearance; now it is refused up front."""
    out = tmp_path / "p.json"
    res = run_limited(
        f"""
        from imfurn.cli import main
        sys.exit(main(["plan", {str(model_file)!r}, "--furniture-pose", "2,0,3.14",
                       "--start", "1e6,0,0", "--out", {str(out)!r}]))
        """,
        timeout=120,
    )
    assert res.returncode == 2, res.stderr[-2000:]
    assert "--start" in res.stderr and "100 m" in res.stderr
    assert "Traceback" not in res.stderr
    assert not out.exists()


def test_far_start_is_refused_by_the_planner(
    robot: MobileManipulator, scene: PlanningScene
) -> None:
    q0 = scene.q0.copy()
    q0[0] += 150.0
    with pytest.raises(InputError) as exc:
        Planner(robot, scene.world_map).plan(scene.model, scene.T_world_furniture, q0)
    assert "'q0'" in str(exc.value) and "100 m" in str(exc.value)
    q0[0] = 1e300
    with pytest.raises(InputError) as exc:
        Planner(robot, scene.world_map).plan(scene.model, scene.T_world_furniture, q0)
    assert "'q0'" in str(exc.value)


def test_far_furniture_is_refused(model_file: Path, tmp_path: Path, capsys) -> None:
    rc = main(
        [
            "plan",
            str(model_file),
            "--furniture-pose",
            "1e300,0,0",
            "--out",
            str(tmp_path / "p.json"),
        ]
    )
    assert rc == 2
    assert "--furniture-pose" in capsys.readouterr().err
    assert not (tmp_path / "p.json").exists()


def test_long_segment_clearance_is_bounded() -> None:
    """A 25 km segment (1.25 million samples) is checked in pieces: same answer, small
    temporaries; a longer one than MAX_SEGMENT_SAMPLES allows is refused."""
    m = Map2D([SQUARE])
    a, b = [-12_500.0, 1.5], [12_500.0, 1.5]
    tracemalloc.start()
    c = m.segment_clearance(a, b, radius=0.1, step=0.02)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert c == pytest.approx(0.4)
    assert peak < 150e6, peak
    # the pieces sample exactly the points np.linspace would
    n = 70_001
    short = m.segment_clearance([-7.0, 1.3], [7.0, 1.3], step=14.0 / (n - 1) * 1.000001)
    t = np.linspace(0.0, 1.0, n)[:, None]
    pts = np.array([-7.0, 1.3]) + t * np.array([14.0, 0.0])
    assert short == float(np.min(m.signed_distance(pts)))
    with pytest.raises(InputError) as exc:
        m.segment_clearance([0.0, 2.0], [1e6, 2.0], step=0.025)
    assert "'step'" in str(exc.value)
    for bad in ([np.nan, 0.0], [0.0, np.inf], [1.0]):
        with pytest.raises(InputError):
            m.segment_clearance(bad, [0.0, 2.0])
    with pytest.raises(InputError):
        m.segment_clearance([0.0, 2.0], [1.0, 2.0], step=0.0)


def test_shortest_path_bad_and_far_inputs() -> None:
    m = Map2D([SQUARE])
    for kwargs, field in (
        ({"start": [np.nan, 0.0]}, "start"),
        ({"goal": [np.inf, 0.0]}, "goal"),
        ({"resolution": 0.0}, "resolution"),
        ({"resolution": np.inf}, "resolution"),
        ({"radius": np.nan}, "radius"),
    ):
        args = {"start": [-2.0, 0.5], "goal": [3.0, 0.5], "radius": 0.3, **kwargs}
        with pytest.raises(InputError) as exc:
            m.shortest_path(args.pop("start"), args.pop("goal"), args.pop("radius"), **args)
        assert f"'{field}'" in str(exc.value)
    wall = Map2D([[[0, -1e5], [1, -1e5], [1, 1e5], [0, 1e5]]])  # across the way, 200 km
    assert wall.shortest_path([-2.0, 0.0], [3.0, 0.0], 0.3) is None  # searched near the way
    with pytest.raises(InputError) as exc:
        wall.shortest_path([-2.0, 0.0], [3.0, 0.0], 0.3, resolution=0.001)
    assert "'resolution'" in str(exc.value)


def test_path_on_a_map_much_larger_than_the_way() -> None:
    """The path grid spans the whole map; when that is too many cells the search stays round
    start and goal instead of giving up."""
    wall = [[-0.05, -1.0], [0.05, -1.0], [0.05, 1.0], [-0.05, 1.0]]
    far = [[500.0, 500.0], [501.0, 500.0], [501.0, 501.0], [500.0, 501.0]]
    near_only = Map2D([wall]).shortest_path([-1.0, 0.0], [1.0, 0.0], 0.3, clearance=0.03)
    path = Map2D([wall, far]).shortest_path([-1.0, 0.0], [1.0, 0.0], 0.3, clearance=0.03)
    assert path is not None and near_only is not None
    assert np.max(np.abs(path[:, 1])) > 1.0  # round the end of the wall
    dense = np.concatenate(
        [np.linspace(a, b, 50) for a, b in zip(path[:-1], path[1:], strict=True)]
    )
    assert np.min(Map2D([wall]).signed_distance(dense)) - 0.3 >= 0.03 - 1e-6


# --------------------------------------------------------------- 3. crashes on bad values


@pytest.mark.parametrize("rows", [1, 3])
def test_board_corners_of_wrong_shape(
    robot: MobileManipulator, scene: PlanningScene, rows: int
) -> None:
    """A model built in Python with 1 or 3 board corners (IndexError deep in the planner)."""
    board = scene.model.board.model_copy(
        update={"corners": np.asarray(scene.model.board.corners)[:rows]}
    )
    model = scene.model.model_copy(update={"board": board})
    with pytest.raises(InputError) as exc:
        Planner(robot, scene.world_map).plan(model, scene.T_world_furniture, scene.q0)
    assert "board.corners" in str(exc.value) and "4" in str(exc.value)


def test_grid_origin_nan_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "map.json"
    path.write_text('{"grid": {"origin": [NaN, 0], "resolution": 0.1, "rows": [".#"]}}')
    with pytest.raises(FormatError) as exc:
        Map2D.load(path)
    assert "grid.origin" in str(exc.value) and "map.json" in str(exc.value)
    g = OccupancyGrid.model_construct(origin=(math.nan, 0.0), resolution=0.1, rows=[".#"])
    with pytest.raises(InputError) as exc:
        Map2D(grid=g)
    assert "grid.origin" in str(exc.value)
    g = OccupancyGrid.model_construct(origin=(0.0, 0.0), resolution=math.inf, rows=[".#"])
    with pytest.raises(InputError) as exc:
        Map2D(grid=g)
    assert "grid.resolution" in str(exc.value)


@pytest.mark.parametrize("steps", ["0", "-5", "100000", "x"])
def test_bad_steps_are_a_usage_error(model_file: Path, tmp_path: Path, capsys, steps) -> None:
    rc = main(["plan", str(model_file), *POSE, "--steps", steps, "--out", str(tmp_path / "p.json")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "--steps" in err and "Traceback" not in err
    assert not list(tmp_path.iterdir())


def test_n_steps_bounded_in_the_config() -> None:
    from pydantic import ValidationError

    with pytest.raises(ValidationError):
        PlannerConfig(n_steps=10**9)


def test_unknown_figure_format_is_refused_before_planning(
    model_file: Path, tmp_path: Path, capsys
) -> None:
    """`--figure plan.xyz` failed in matplotlib after the plan JSON was written."""
    out = tmp_path / "p.json"
    rc = main(
        ["plan", str(model_file), *POSE, "--out", str(out), "--figure", str(tmp_path / "plan.xyz")]
    )
    assert rc == 2
    err = capsys.readouterr().err
    assert "--figure" in err and ".xyz" in err and ".png" in err
    assert not list(tmp_path.iterdir())  # nothing written


# ------------------------------------------------------- 4. values accepted that are not


@pytest.mark.parametrize("value", ["1e300", "nan", "-1", "0", "inf", "5"])
def test_bad_opening_is_refused(model_file: Path, tmp_path: Path, capsys, value: str) -> None:
    rc = main(
        ["plan", str(model_file), *POSE, "--opening", value, "--out", str(tmp_path / "p.json")]
    )
    assert rc == 2
    err = capsys.readouterr().err
    assert "--opening" in err and "Traceback" not in err
    assert not (tmp_path / "p.json").exists()


@pytest.mark.parametrize("target", [1e300, math.nan, -0.2, math.inf, 3.5])
def test_bad_target_names_the_range(
    robot: MobileManipulator, scene: PlanningScene, target: float
) -> None:
    with pytest.raises(InputError) as exc:
        Planner(robot, scene.world_map).plan(scene.model, scene.T_world_furniture, scene.q0, target)
    text = str(exc.value)
    assert "'target'" in text and "(0, 3] m" in text and "prismatic" in text


def test_revolute_target_range(robot: MobileManipulator) -> None:
    sc = random_scene("rotating_door", np.random.default_rng(2), robot)
    with pytest.raises(InputError) as exc:
        Planner(robot, sc.world_map).plan(sc.model, sc.T_world_furniture, sc.q0, 4.0)
    assert "(0, 3.14159] rad" in str(exc.value)


@pytest.mark.parametrize(
    ("doc", "field", "words"),
    [
        (
            {
                "obstacles": [
                    {"polygon": SQUARE},
                    {"polygon": [[0, 0], [4, 0], [4, 2], [1, -1], [0, 2]]},
                ]
            },
            "obstacles.1.polygon",
            "crosses",
        ),
        (
            {"obstacles": [{"polygon": [[0, 0], [1, 0], [0.5, 0.5], [1, 1], [0, 1], [0.5, 0.5]]}]},
            "obstacles.0.polygon",
            "touches",
        ),
        (
            {"obstacles": [{"polygon": [[0, 0], [2, 0], [2, 1], [3, 1], [2, 1], [0, 1]]}]},
            "obstacles.0.polygon",
            "crosses or touches",
        ),
        ({"obstacles": [{"polygon": SQUARE, "height": 1e999}]}, "obstacles.0.height", "finite"),
        ({"obstacles": [{"polygon": SQUARE, "height": 0}]}, "obstacles.0.height", "greater"),
        (
            {"obstacles": [{"polygon": [[0, 0], [1e300, 0], [0, 1e300]]}]},
            "obstacles.0.polygon",
            "within",
        ),
        (
            {"grid": {"origin": [0, 0], "resolution": 1e999, "rows": ["."]}},
            "grid.resolution",
            "finite",
        ),
        (
            {"grid": {"origin": [0, 0], "resolution": 0, "rows": ["."]}},
            "grid.resolution",
            "greater",
        ),
        ({"grid": {"origin": [0, 0], "resolution": 1e300, "rows": [".#"]}}, "grid", "beyond"),
        ({"grid": {"origin": [0, 0], "resolution": 0.1, "rows": [".", ".."]}}, "grid.rows", "same"),
        (
            {"grid": {"origin": [0, 0], "resolution": 0.1, "data": [[0], [0, 1]]}},
            "grid.data",
            "rectangular",
        ),
    ],
)
def test_bad_map_content_is_refused_at_load(tmp_path: Path, doc, field: str, words: str) -> None:
    path = tmp_path / "map.json"
    path.write_text(json.dumps(doc).replace("Infinity", "1e999"))
    with pytest.raises(FormatError) as exc:
        Map2D.load(path)
    text = str(exc.value)
    assert "map.json" in text and f"'{field}'" in text and words in text


def test_self_intersecting_polygon_in_python() -> None:
    with pytest.raises(InputError) as exc:
        Map2D([SQUARE, [[0, 0], [4, 0], [4, 2], [1, -1], [0, 2]]])
    assert "polygons[1]" in str(exc.value)
    with pytest.raises(InputError) as exc:
        Map2D([SQUARE]).with_polygons([[[0, 0], [4, 0], [4, 2], [1, -1], [0, 2]]])
    assert "polygons[1]" in str(exc.value)
    with pytest.raises(InputError) as exc:
        Map2D([SQUARE], heights=[math.inf])
    assert "heights[0]" in str(exc.value)
    # simple polygons stay fine: concave, repeated vertices, a closed ring, collinear points
    Map2D(
        [
            [[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]],
            [[0, 0], [1, 0], [1, 0], [1, 1], [0, 1], [0, 0]],
            [[0, 0], [1, 0], [2, 0], [2, 1], [0, 1]],
        ]
    )


def test_large_simple_polygons_pass_the_check_quickly() -> None:
    rng = np.random.default_rng(0)
    a = np.linspace(0, 2 * np.pi, 100_000, endpoint=False)
    r = 5 + rng.uniform(-0.01, 0.01, len(a))
    ring = np.c_[r * np.cos(a), r * np.sin(a)]
    t = time.perf_counter()
    Map2D([ring, _wavy_wall()])
    assert time.perf_counter() - t < 30
    bad = ring.copy()
    bad[500] = 0.5 * (ring[500] + ring[20_000])  # a spike across the ring
    with pytest.raises(InputError) as exc:
        Map2D([bad])
    assert "crosses" in str(exc.value)


def test_figure_folder_is_refused(model_file: Path, tmp_path: Path, capsys) -> None:
    """`--figure DIR` wrote DIR.png but reported DIR."""
    folder = tmp_path / "DIR"
    folder.mkdir()
    out = tmp_path / "p.json"
    rc = main(["plan", str(model_file), *POSE, "--out", str(out), "--figure", str(folder)])
    assert rc == 2
    assert "folder" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["DIR"]
    assert not list(folder.iterdir())


def test_figure_without_extension_is_a_png_at_that_path(
    model_file: Path, tmp_path: Path, capsys
) -> None:
    out, fig = tmp_path / "p.json", tmp_path / "picture"
    rc = main(["plan", str(model_file), *POSE, "--out", str(out), "--figure", str(fig)])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"wrote {out} and {fig}\n" in text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.json", "picture"]


# ------------------------------------------------------------------ 5. unwritable outputs


def _blocker(tmp_path: Path) -> Path:
    f = tmp_path / "file"
    f.write_text("x")
    return f


def _no_planning(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args, **kwargs):
        raise AssertionError("planned although the output cannot be written")

    monkeypatch.setattr(Planner, "plan", refuse)


@pytest.mark.parametrize("where", ["folder", "under_file"])
def test_unwritable_out_is_refused_before_planning(
    model_file: Path, tmp_path: Path, capsys, monkeypatch: pytest.MonkeyPatch, where: str
) -> None:
    if where == "folder":
        out = tmp_path / "plans"
        out.mkdir()
    else:
        out = _blocker(tmp_path) / "p.json"
    _no_planning(monkeypatch)
    rc = main(["plan", str(model_file), *POSE, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert str(out) in err and "Traceback" not in err
    _no_temporaries(tmp_path)
    assert not (tmp_path / "p.png").exists() and not (tmp_path / "plans.png").exists()


def test_unwritable_figure_is_refused_before_anything_is_written(
    model_file: Path, tmp_path: Path, capsys, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "p.json"
    fig = _blocker(tmp_path) / "p.png"
    _no_planning(monkeypatch)
    rc = main(["plan", str(model_file), *POSE, "--out", str(out), "--figure", str(fig)])
    assert rc == 2
    assert "figure" in capsys.readouterr().err
    assert not out.exists()
    _no_temporaries(tmp_path)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes to read-only folders")
def test_read_only_out_folder(model_file: Path, tmp_path: Path, capsys) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        rc = main(["plan", str(model_file), *POSE, "--out", str(ro / "p.json")])
        assert rc == 2
        assert "cannot write" in capsys.readouterr().err
        assert not list(ro.iterdir())
    finally:
        ro.chmod(0o700)


def test_writers_raise_output_error_and_leave_nothing(
    robot: MobileManipulator, scene: PlanningScene, tmp_path: Path
) -> None:
    plan = Planner(robot, scene.world_map, PlannerConfig(store=False)).plan(
        scene.model, scene.T_world_furniture, scene.q0
    )
    blocker = _blocker(tmp_path)
    folder = tmp_path / "folder"
    folder.mkdir()
    for bad in (folder, blocker / "x.json"):
        with pytest.raises(OutputError):
            plan.save(bad)
        with pytest.raises(OutputError):
            scene.world_map.save(bad)
        with pytest.raises(OutputError):
            plan_figure(plan, scene.model, bad.with_suffix(".png") if bad != folder else bad)
    with pytest.raises(InputError):
        plan_figure(plan, scene.model, tmp_path / "x.xyz")
    assert not (tmp_path / "x.xyz").exists()
    _no_temporaries(tmp_path)
    # a failing encoder: the figure's temporary file goes too
    with pytest.raises(OutputError):
        plan_figure(plan, scene.model, tmp_path / "huge.png", dpi=10**6)
    assert not (tmp_path / "huge.png").exists()
    _no_temporaries(tmp_path)
    good = plan_figure(plan, scene.model, tmp_path / "ok.svg", world_map=scene.world_map)
    assert good.read_text()[:200].lstrip().startswith("<?xml")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes to read-only folders")
def test_read_only_folder_for_map_and_figure(
    robot: MobileManipulator, scene: PlanningScene, tmp_path: Path
) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(OutputError):
            scene.world_map.save(ro / "map.json")
        plan = Plan.model_validate_json(
            Planner(robot, scene.world_map, PlannerConfig(store=False, approach=False))
            .plan(scene.model, scene.T_world_furniture, scene.q0)
            .model_dump_json()
        )
        with pytest.raises(OutputError):
            plan_figure(plan, scene.model, ro / "p.png")
        assert not list(ro.iterdir())
    finally:
        ro.chmod(0o700)
