"""An IM-model file is refused, naming the file and the field, unless it is one the library
could have written: consistent kinds and joint types, finite and bounded numbers, rigid poses,
four board corners, a readable schema version, a small appearance patch."""

from __future__ import annotations

import base64
import copy
import json
import math
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

from imfurn.cli import main
from imfurn.cli._common import read_model
from imfurn.errors import FormatError
from imfurn.models import IMModel
from imfurn.sim.execute import random_scene


@pytest.fixture(scope="module")
def models(robot) -> dict[str, dict]:  # noqa: ANN001
    """A valid model of each kind, as JSON data (the simulator's perfect teaching)."""
    out = {}
    for kind in ("drawer", "rotating_door"):
        scene = random_scene(kind, np.random.default_rng(3), robot)
        out[kind] = json.loads(scene.model.model_dump_json())
    return out


def _write(tmp_path: Path, data: dict, name: str = "model.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(data), encoding="utf-8")  # NaN and Infinity as JSON allows
    return path


def _refused(tmp_path: Path, data: dict) -> FormatError:
    path = _write(tmp_path, data)
    with pytest.raises(FormatError) as info:
        read_model(path)
    assert str(path) in str(info.value)
    return info.value


def _png(width: int, height: int) -> bytes:
    """A PNG whose header says ``width`` x ``height`` (its pixel data is a stub)."""

    def chunk(tag: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + tag + body + struct.pack(">I", zlib.crc32(tag + body))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    idat = zlib.compress(b"\0" * 64)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat) + chunk(b"IEND", b"")


def test_the_library_s_own_models_still_validate(models, tmp_path) -> None:
    for data in models.values():
        assert read_model(_write(tmp_path, data)).kind == data["kind"]
    newer_minor = {**models["drawer"], "schema_version": "1.7"}
    assert read_model(_write(tmp_path, newer_minor)).schema_version == "1.7"


INJECTED = 'drawer"/><link name="injected"><visual><geometry><mesh filename="file:///etc/passwd"/>'


@pytest.mark.parametrize("kind", [INJECTED, "Drawer", "drawer\n", "", "drawer-2", "2drawer"])
def test_a_kind_that_is_not_a_kind_name_is_refused(models, tmp_path, kind) -> None:
    data = copy.deepcopy(models["drawer"])
    data["kind"] = data["articulation"]["kind"] = kind
    err = _refused(tmp_path, data)
    assert err.field in ("kind", "articulation.kind")
    assert "lower-case letters" in str(err)


def test_the_kind_must_agree_with_the_articulation(models, tmp_path) -> None:
    data = copy.deepcopy(models["rotating_door"])
    data["kind"] = "drawer"
    err = _refused(tmp_path, data)
    assert err.field == "kind" and "articulation.kind" in str(err)


def _art(data: dict, **fields: object) -> dict:
    data = copy.deepcopy(data)
    data["articulation"].update(fields)
    return data


@pytest.mark.parametrize(
    ("kind", "fields", "field", "match"),
    [
        ("rotating_door", {"radius": None}, "articulation.radius", "needs a radius"),
        ("drawer", {"radius": 0.3}, "articulation.radius", "has no radius"),
        # a drawer that says it turns: its grasp is on its own "axis", not on a circle
        ("drawer", {"joint_type": "revolute", "radius": 0.5}, "articulation.radius", "agree"),
        ("rotating_door", {"radius": 0.0}, "articulation.radius", "positive"),
        ("rotating_door", {"radius": -0.4}, "articulation.radius", "positive"),
        ("rotating_door", {"radius": math.nan}, "articulation.radius", "positive"),
        ("rotating_door", {"radius": 1e300}, "articulation.radius", "at most 100 m"),
        ("rotating_door", {"radius": 3.0}, "articulation.radius", "agree"),
        ("drawer", {"q_range": [0.0, 1e300]}, "articulation.q_range", "100 m"),
        ("drawer", {"q_range": [-150.0, 0.0]}, "articulation.q_range", "100 m"),
        ("drawer", {"q_range": [math.nan, 0.3]}, "articulation.q_range", "finite"),
        ("drawer", {"q_range": [0.0, math.inf]}, "articulation.q_range", "finite"),
        ("drawer", {"q_range": [0.3, 0.0]}, "articulation.q_range", "low, high"),
        ("rotating_door", {"q_range": [0.0, 7.0]}, "articulation.q_range", "2π"),
        ("rotating_door", {"q_range": [-4.0, 4.0]}, "articulation.q_range", "2π"),
        ("drawer", {"bic": math.nan}, "articulation.bic", "finite"),
        ("drawer", {"log_likelihood": -math.inf}, "articulation.log_likelihood", "finite"),
        ("drawer", {"rms": math.inf}, "articulation.rms", "finite"),
        ("drawer", {"n_inliers": 50, "n_samples": 10}, "articulation.n_inliers", "n_samples"),
        ("drawer", {"origin": [1e5, 0.0, 0.0]}, "articulation.origin", "at most"),
        ("drawer", {"origin": [1e308, 0.0, 0.0]}, "articulation.origin", "at most"),
        ("drawer", {"approach": [0.0, 0.0, 0.0]}, "articulation.approach", "zero"),
    ],
)
def test_inconsistent_or_absurd_articulations_are_refused(
    models, tmp_path, kind, fields, field, match
) -> None:
    err = _refused(tmp_path, _art(models[kind], **fields))
    assert err.field == field, str(err)
    assert match in str(err)


def _scaled(T: list, s: float) -> list:
    A = np.array(T)
    A[:3, :3] *= s
    return A.tolist()


def _bottom(T: list, row: list[float]) -> list:
    A = np.array(T)
    A[3] = row
    return A.tolist()


def _mirrored(T: list) -> list:
    A = np.array(T)
    A[:3, 0] *= -1
    return A.tolist()


@pytest.mark.parametrize(
    "bad",
    [
        lambda T: _scaled(T, 2.0),
        lambda T: _bottom(T, [0.0, 0.0, 1.0, 1.0]),
        lambda T: _bottom(T, [0.0, 0.0, 0.0, 2.0]),
        _mirrored,
    ],
)
def test_a_grasp_pose_that_is_not_rigid_is_refused(models, tmp_path, bad) -> None:
    data = copy.deepcopy(models["drawer"])
    data["grasp"]["T_furniture_hand"] = bad(data["grasp"]["T_furniture_hand"])
    err = _refused(tmp_path, data)
    assert err.field == "grasp.T_furniture_hand" and "rigid" in str(err)


def test_other_poses_must_be_rigid_and_bounded(models, tmp_path) -> None:
    data = copy.deepcopy(models["drawer"])
    data["T_teach_furniture"] = _scaled(data["T_teach_furniture"], 0.5)
    assert _refused(tmp_path, data).field == "T_teach_furniture"
    data = copy.deepcopy(models["drawer"])
    data["trajectory"]["poses"][3] = _bottom(data["trajectory"]["poses"][3], [1, 0, 0, 1])
    err = _refused(tmp_path, data)
    assert err.field == "trajectory.poses.3" and "pose 3" in str(err)
    data = copy.deepcopy(models["drawer"])
    data["trajectory"]["poses"][0][0][3] = 1e7
    assert _refused(tmp_path, data).field == "trajectory.poses"
    data = copy.deepcopy(models["drawer"])
    data["grasp"]["T_furniture_hand"][1][3] = 1e308
    assert _refused(tmp_path, data).field == "grasp.T_furniture_hand"


def test_a_zero_approach_is_refused(models, tmp_path) -> None:
    data = copy.deepcopy(models["drawer"])
    data["grasp"]["approach"] = [0.0, 0.0, 0.0]
    err = _refused(tmp_path, data)
    assert err.field == "grasp.approach" and "zero" in str(err)


@pytest.mark.parametrize("rows", [1, 3, 8])
def test_board_corners_are_four(models, tmp_path, rows) -> None:
    data = copy.deepcopy(models["drawer"])
    data["board"]["corners"] = (np.array(data["board"]["corners"] * 2)[:rows]).tolist()
    err = _refused(tmp_path, data)
    assert err.field == "board.corners" and "expected 4 corners" in str(err)


def test_board_numbers_are_finite_and_bounded(models, tmp_path) -> None:
    data = copy.deepcopy(models["drawer"])
    data["board"]["corners"][0][1] = 1e308  # the URDF got "inf" from this
    assert _refused(tmp_path, data).field == "board.corners"
    data = copy.deepcopy(models["drawer"])
    data["board"]["width"] = math.inf
    assert _refused(tmp_path, data).field == "board.width"
    cand = {"corners": models["drawer"]["board"]["corners"], "score": 1.0}
    for update, field in [
        ({"corners": cand["corners"][:3]}, "board.candidates.0.corners"),
        ({"score": math.nan}, "board.candidates.0.score"),
        ({"match": math.inf}, "board.candidates.0.match"),
        (
            {"predicted_corners": [[0, 0], [1, 1], [math.nan, 0], [2, 2]]},
            "board.candidates.0.predicted_corners",
        ),
        ({"image_corners": [[0, 0], [1, 1]]}, "board.candidates.0.image_corners"),
        (
            {"image_corners": [[0, 0], [1, 1], [1e300, 0], [2, 2]]},
            "board.candidates.0.image_corners",
        ),
    ]:
        data = copy.deepcopy(models["drawer"])
        data["board"]["candidates"] = [{**cand, **update}]
        assert _refused(tmp_path, data).field == field, update


@pytest.mark.parametrize("version", ["99.0", "2.0", "2"])
def test_a_newer_schema_is_refused(models, tmp_path, version) -> None:
    data = {**models["drawer"], "schema_version": version}
    err = _refused(tmp_path, data)
    assert err.field == "schema_version"
    if "." in version:
        assert "written by a newer imfurn" in str(err)


@pytest.mark.parametrize("version", ["0.9", "one", "1.0.0", ""])
def test_an_unknown_schema_is_refused(models, tmp_path, version) -> None:
    data = {**models["drawer"], "schema_version": version}
    assert _refused(tmp_path, data).field == "schema_version"


def test_a_huge_appearance_patch_is_refused_from_its_header(models, tmp_path) -> None:
    data = copy.deepcopy(models["drawer"])
    data["board"]["appearance_png"] = base64.b64encode(_png(20000, 20000)).decode()
    err = _refused(tmp_path, data)
    assert err.field == "board.appearance_png" and "20000x20000" in str(err)
    for bad in ("not base64 at all!", base64.b64encode(b"GIF89a" + b"\0" * 40).decode()):
        data["board"]["appearance_png"] = bad
        assert _refused(tmp_path, data).field == "board.appearance_png"
    data["board"]["appearance_png"] = base64.b64encode(_png(64, 32)).decode()
    assert read_model(_write(tmp_path, data)).board.appearance_png


def test_the_cli_says_which_file_and_field(models, tmp_path, capsys) -> None:
    path = _write(tmp_path, _art(models["rotating_door"], radius=1e300))
    assert main(["export-urdf", str(path), "--out", str(tmp_path / "x.urdf")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert str(path) in err and "articulation.radius" in err and "100 m" in err
    assert not (tmp_path / "x.urdf").exists()


def test_an_in_memory_model_is_checked_too(models) -> None:
    from pydantic import ValidationError

    with pytest.raises(ValidationError) as info:
        IMModel.model_validate(_art(models["drawer"], kind="rotating_door"))
    assert info.value.errors()[0]["loc"] == ("kind",)


# ----------------------------------------------------------------------------- imfurn show


def test_show_refuses_an_unwritable_out_and_leaves_nothing_behind(models, tmp_path, capsys):
    path = _write(tmp_path, models["drawer"])
    folder = tmp_path / "figures"
    folder.mkdir()
    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    for out, says in ((folder, "is a folder"), (plain / "fig.png", "is a file")):
        assert main(["show", str(path), "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and says in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["figures", "model.json", "plain.txt"]
    assert list(folder.iterdir()) == []
    out = tmp_path / "fig"  # no suffix: still a PNG, and only it is added
    assert main(["show", str(path), "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "fig",
        "figures",
        "model.json",
        "plain.txt",
    ]


def test_show_checks_the_appearance_patch_before_decoding_it(models, tmp_path, capsys):
    from imfurn.errors import InputError
    from imfurn.report.board import render_board_figure

    model = IMModel.model_validate(models["drawer"])
    huge = base64.b64encode(_png(20000, 20000)).decode()
    board = model.board.model_copy(update={"appearance_png": huge})  # not validated
    with pytest.raises(InputError, match="20000x20000") as info:
        render_board_figure(model.model_copy(update={"board": board}))
    assert info.value.field == "board.appearance_png"
    data = copy.deepcopy(models["drawer"])
    data["board"]["appearance_png"] = huge
    path = _write(tmp_path, data)
    assert main(["show", str(path), "--out", str(tmp_path / "fig.png")]) == 2
    assert "board.appearance_png" in capsys.readouterr().err
    assert not (tmp_path / "fig.png").exists()


def test_show_draws_over_grey_or_bgra_images_and_refuses_mismatched_ones(models) -> None:
    from imfurn.errors import InputError
    from imfurn.report.board import render_board_figure

    model = IMModel.model_validate(models["drawer"])
    rng = np.random.default_rng(0)
    grey = rng.integers(0, 255, (120, 160), dtype=np.uint8)
    bgra = rng.integers(0, 255, (120, 160, 4), dtype=np.uint8)
    fig = render_board_figure(model, (grey, bgra))
    assert fig.shape == (240, 320, 3) and fig.dtype == np.uint8
    with pytest.raises(InputError, match="same size"):
        render_board_figure(model, (grey, bgra[:60]))
    with pytest.raises(InputError, match="8-bit"):
        render_board_figure(model, (grey.astype(np.float32), bgra))
