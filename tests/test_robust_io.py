"""Session bundles, `imfurn simulate` and `imfurn model` under bad input: every input is refused
with an imfurn error naming the file and field, never a hang, an unbounded allocation, a
traceback from numpy / pydantic / json / cv2, or a half-written file."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import struct
import zlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from imfurn.camera import CameraIntrinsics
from imfurn.cli import main
from imfurn.errors import FormatError, InputError, OutputError
from imfurn.io.session import (
    JOINT_LIMIT_TOLERANCE_RAD,
    MANIFEST,
    TeachSession,
    write_session_schema,
)
from imfurn.sim import simulate_session

from .helpers import edit_manifest

needs_fifo = pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")


@pytest.fixture(scope="module")
def bundle(tmp_path_factory) -> Path:
    session, _truth = simulate_session("drawer", seed=3)
    return session.save(tmp_path_factory.mktemp("bundles") / "drawer")


@pytest.fixture(scope="module")
def session(bundle) -> TeachSession:
    return TeachSession.load(bundle)


@contextlib.contextmanager
def no_hang(seconds: int = 10) -> Iterator[None]:
    """Fail (instead of blocking the test run) when the body does not return in time."""

    def hang(*_a):
        pytest.fail(f"blocked for {seconds} s")  # not an OSError: no handler may catch it

    old = signal.signal(signal.SIGALRM, hang)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def png_header(width: int, height: int) -> bytes:
    """A small PNG file whose header claims ``width x height`` pixels (its data is short)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        crc = zlib.crc32(kind + data) & 0xFFFFFFFF
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"IDAT", zlib.compress(b"\0" * 10_000))
        + chunk(b"IEND", b"")
    )


def load_error(folder: Path) -> FormatError:
    with pytest.raises(FormatError) as exc:
        TeachSession.load(folder)
    return exc.value


# --------------------------------------------------------------------------------------------
# 1. hangs: regular files only
# --------------------------------------------------------------------------------------------


@needs_fifo
@pytest.mark.parametrize("name", [MANIFEST, "before.png", "scan.npy"])
def test_a_fifo_in_the_bundle_is_refused_not_read(copy, name) -> None:
    (copy / name).unlink()
    os.mkfifo(copy / name)
    with no_hang():
        err = load_error(copy)
    assert "regular file" in str(err) and err.source.endswith(name)


@needs_fifo
def test_a_fifo_as_the_robot_spec_is_refused_not_read(copy, tmp_path) -> None:
    fifo = tmp_path / "robot.json"
    os.mkfifo(fifo)
    edit_manifest(copy, lambda d: d["log"].update(robot=str(fifo)))
    with no_hang():
        err = load_error(copy)
    assert err.field == "log.robot" and "robot.json" in str(err) and "regular file" in str(err)


@needs_fifo
def test_cli_model_on_a_fifo_manifest_exits_2(copy, capsys) -> None:
    (copy / MANIFEST).unlink()
    os.mkfifo(copy / MANIFEST)
    with no_hang():
        assert main(["model", str(copy)]) == 2
    err = capsys.readouterr().err
    assert MANIFEST in err and len(err.strip().splitlines()) == 1


# --------------------------------------------------------------------------------------------
# 2. hostile JSON
# --------------------------------------------------------------------------------------------


def test_deeply_nested_manifest(copy) -> None:
    (copy / MANIFEST).write_text("[" * 100_000)
    err = load_error(copy)
    assert "nests" in str(err) and err.source.endswith(MANIFEST)


def test_huge_integer_in_the_manifest(copy) -> None:
    text = (copy / MANIFEST).read_text()
    text = text.replace('"sample": 0', '"sample": ' + "9" * 5000, 1)
    (copy / MANIFEST).write_text(text)
    err = load_error(copy)
    assert "digits" in str(err) and err.source.endswith(MANIFEST)


def test_a_manifest_with_a_byte_order_mark_loads(copy) -> None:
    (copy / MANIFEST).write_bytes(b"\xef\xbb\xbf" + (copy / MANIFEST).read_bytes())
    assert TeachSession.load(copy).n_samples > 2


# --------------------------------------------------------------------------------------------
# 4. scan and images: sizes from the headers, before anything is decoded
# --------------------------------------------------------------------------------------------


def test_an_npz_named_scan_npy(copy) -> None:
    with open(copy / "scan.npy", "wb") as fh:
        np.savez(fh, points=np.zeros((10, 3)))
    err = load_error(copy)
    assert err.field == "scan.file" and "scan.npy" in str(err)


def test_an_npy_header_claiming_a_terabyte(copy) -> None:
    with open(copy / "scan.npy", "wb") as fh:
        header = {"descr": "<f4", "fortran_order": False, "shape": (10**12, 3)}
        np.lib.format.write_array_header_1_0(fh, header)
        fh.write(b"\0" * 1200)
    err = load_error(copy)  # a MemoryError without the header check
    assert err.field == "scan.file" and "(1000000000000, 3)" in str(err)


def test_the_number_of_scan_points_is_bounded(copy, monkeypatch) -> None:
    import imfurn.io.session_read as mod

    monkeypatch.setattr(mod, "MAX_SCAN_POINTS", 1000)
    monkeypatch.setattr(mod.np, "load", lambda *a, **k: pytest.fail("the scan was read"))
    err = load_error(copy)
    assert err.field == "scan.file" and "at most 1000" in str(err)


@pytest.mark.parametrize(
    "header",
    [
        b"ply\nformat binary_little_endian 1.0\nelement vertex 100000000000\n"
        b"property float x\nproperty float y\nproperty float z\nend_header\n",
        b"ply\nformat ascii 1.0\nelement face 3\nend_header\n",
        b"not a ply file at all",
    ],
    ids=["huge", "no-vertices", "junk"],
)
def test_a_ply_scan_header_is_checked(copy, header) -> None:
    (copy / "scan.ply").write_bytes(header + b"\0" * 64)
    edit_manifest(copy, lambda d: d["scan"].update(file="scan.ply"))
    err = load_error(copy)
    assert err.field == "scan.file" and "scan.ply" in str(err)


def test_a_ply_scan_loads(session, tmp_path) -> None:
    s = session.model_copy(deep=True)
    s.scan = s.scan.model_copy(update={"file": "scan.ply"})
    back = TeachSession.load(s.save(tmp_path / "ply"))
    assert back.scan_points.ndim == 2 and len(back.scan_points) > 100


@pytest.mark.parametrize(
    ("w", "h", "match"),
    [
        (20_000, 20_000, "400000000 pixels"),
        (12_000, 12_000, "12000x12000"),
        (4000, 3000, "4000x3000 pixels but the camera intrinsics"),
    ],
    ids=["bomb", "too-many-pixels", "not-the-intrinsics"],
)
def test_a_large_png_is_refused_before_it_is_decoded(copy, monkeypatch, w, h, match) -> None:
    import imfurn.io.session_read as mod

    (copy / "before.png").write_bytes(png_header(w, h))  # a 2.4 GB decode without the check
    monkeypatch.setattr(mod.cv2, "imread", lambda *a: pytest.fail("the image was decoded"))
    err = load_error(copy)
    assert err.source.endswith("before.png") and match in str(err)


# --------------------------------------------------------------------------------------------
# 5. accepted before, refused now
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("key", ["fx", "cy", "width"])
def test_missing_camera_intrinsics_have_no_default(copy, key) -> None:
    edit_manifest(copy, lambda d: d["camera"].pop(key))
    err = load_error(copy)
    assert err.field == f"camera.{key}" and "no default" in str(err)


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("cx", float("nan")),
        ("cy", float("inf")),
        ("fx", float("inf")),
        ("fy", float("nan")),
        ("fx", "525"),
    ],
)
def test_non_finite_camera_intrinsics(copy, key, value) -> None:
    edit_manifest(copy, lambda d: d["camera"].update({key: value}))
    err = load_error(copy)
    assert err.field == f"camera.{key}" and MANIFEST in str(err)


def test_non_finite_camera_intrinsics_are_refused_at_the_source() -> None:
    """The intrinsics model itself refuses NaN, so no session can be created with one."""
    with pytest.raises(ValidationError) as exc:
        CameraIntrinsics(cx=float("nan"))
    assert exc.value.errors()[0]["loc"] == ("cx",)


@pytest.mark.parametrize("value", [float("inf"), float("nan"), 0.0, "0.3"])
def test_a_bad_log_period(copy, value) -> None:
    edit_manifest(copy, lambda d: d["log"].update(period=value))
    err = load_error(copy)
    assert err.field == "log.period"


@pytest.mark.parametrize("value", [100.0, -100.0, 1e300])
def test_joint_values_far_outside_the_urdf_limits(copy, value) -> None:
    edit_manifest(copy, lambda d: d["log"]["samples"][4]["joints"].update(arm_joint_2=value))
    err = load_error(copy)
    assert (err.field, err.index) == ("log.samples.joints.arm_joint_2", 4)
    assert "URDF limits [-1.6, 2.35]" in str(err)


def test_joint_values_just_past_the_limits_are_tolerated(copy) -> None:
    upper = 2.35  # arm_joint_2 of the bundled robot's URDF
    value = upper + 0.5 * JOINT_LIMIT_TOLERANCE_RAD
    edit_manifest(copy, lambda d: d["log"]["samples"][4]["joints"].update(arm_joint_2=value))
    assert TeachSession.load(copy).log.samples[4].joints["arm_joint_2"] == value


# --------------------------------------------------------------------------------------------
# 6. names, seeds, scan points, metadata
# --------------------------------------------------------------------------------------------


def test_a_300_character_capture_file(copy) -> None:
    edit_manifest(copy, lambda d: d["captures"]["before"].update(file="b" * 300 + ".png"))
    err = load_error(copy)  # an OSError (file name too long) without the check
    assert err.field == "captures.before.file" and "255 bytes" in str(err)


@pytest.mark.parametrize("name", ["c" * 300, "a.b", "side view", ""])
def test_capture_names_are_safe(copy, name) -> None:
    edit_manifest(copy, lambda d: d["captures"].update({name: {"file": "before.png", "sample": 0}}))
    err = load_error(copy)
    assert err.field == "captures" and "capture name" in str(err)


def test_two_captures_in_one_file(copy) -> None:
    edit_manifest(copy, lambda d: d["captures"]["after"].update(file="before.png"))
    assert "used twice" in str(load_error(copy))


@pytest.mark.parametrize("points", ["abc", [["a", "b", "c"]], object(), {"x": 1}, [[1, 2]]])
def test_create_refuses_scan_points_that_are_not_points(session, points) -> None:
    with pytest.raises(InputError) as exc:
        TeachSession.create(
            log=session.log,
            camera=session.camera,
            before=session.before,
            after=session.after,
            scan_points=points,
        )
    assert exc.value.field == "scan_points"


def test_create_refuses_a_negative_gripper_opening(session) -> None:
    samples = [s.model_copy() for s in session.log.samples]
    samples[3] = samples[3].model_copy(update={"gripper": -0.5})
    log = session.log.model_copy(update={"samples": samples})
    with pytest.raises(InputError) as exc:
        TeachSession.create(
            log=log,
            camera=session.camera,
            before=session.before,
            after=session.after,
            scan_points=session.scan_points,
        )
    assert (exc.value.field, exc.value.index) == ("log.samples.gripper", 3)


@pytest.mark.parametrize(
    ("metadata", "field"),
    [
        ({"x": object()}, "metadata.x"),
        ({"x": {"y": [1, float("nan")]}}, "metadata.x.y.1"),
        ({"x": np.int64(3)}, "metadata.x"),
        ({"big": 10**30}, "metadata.big"),
        ({"deep": json.loads("[" * 80 + "]" * 80)}, "metadata.deep"),
    ],
    ids=["object", "nan", "numpy-int", "huge-int", "deep"],
)
def test_metadata_that_would_not_load_back_is_refused_before_writing(
    session, tmp_path, metadata, field
) -> None:
    s = session.model_copy(update={"metadata": metadata})
    with pytest.raises(InputError) as exc:
        s.save(tmp_path / "out")
    assert exc.value.field is not None and exc.value.field.startswith(field)
    assert list(tmp_path.iterdir()) == []


def test_writing_where_a_file_is_in_the_way(session, tmp_path) -> None:
    (tmp_path / "file").write_text("keep me")
    for target, overwrite in [
        (tmp_path / "file", False),
        (tmp_path / "file", True),
        (tmp_path / "file" / "bundle", False),
        (tmp_path / "file" / "a" / "bundle", True),
    ]:
        with pytest.raises(OutputError, match="file"):
            session.save(target, overwrite=overwrite)
    assert [p.name for p in tmp_path.iterdir()] == ["file"]
    assert (tmp_path / "file").read_text() == "keep me"


def test_overwrite_replaces_bundles_only(session, tmp_path) -> None:
    folder = tmp_path / "photos"
    folder.mkdir()
    (folder / "holiday.jpg").write_text("precious")
    with pytest.raises(OutputError, match="not a session bundle"):
        session.save(folder, overwrite=True)
    assert [p.name for p in folder.iterdir()] == ["holiday.jpg"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["photos"]
    (tmp_path / "empty").mkdir()
    assert TeachSession.load(session.save(tmp_path / "empty", overwrite=True)).n_samples > 2


def test_a_bundle_name_too_long(session, tmp_path) -> None:
    with pytest.raises(OutputError, match="255 bytes"):
        session.save(tmp_path / ("b" * 300))
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes anywhere")
def test_a_read_only_folder(session, tmp_path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(OutputError):
            session.save(ro / "bundle")
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o700)


def test_write_session_schema_under_a_file(tmp_path) -> None:
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="is a file"):
        write_session_schema(tmp_path / "file" / "session.schema.json")
    out = write_session_schema(tmp_path / "schema" / "session.schema.json")
    assert json.loads(out.read_text())["title"].startswith("imfurn")
    assert [p.name for p in out.parent.iterdir()] == ["session.schema.json"]


@pytest.mark.parametrize("seed", ["-1", str(2**64), "x"])
def test_cli_simulate_refuses_bad_seeds(tmp_path, capsys, seed) -> None:
    assert main(["simulate", "drawer", "--seed", seed, "--out", str(tmp_path / "s")]) == 2
    assert "--seed" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_cli_simulate_checks_its_target_first(tmp_path, capsys, monkeypatch) -> None:
    import imfurn.sim

    monkeypatch.setattr(
        imfurn.sim,
        "simulate_session",
        lambda *a, **k: pytest.fail("simulated before checking --out"),
    )
    (tmp_path / "file").write_text("x")
    assert main(["simulate", "drawer", "--out", str(tmp_path / "file" / "s")]) == 2
    assert "is a file" in capsys.readouterr().err
    assert main(["simulate", "drawer", "--out", str(tmp_path / ("s" * 300))]) == 2
    assert "255 bytes" in capsys.readouterr().err
    assert main(["simulate", "k" * 300]) == 2  # an unknown kind, not a too-long default --out
    assert "unknown furniture kind" in capsys.readouterr().err
    assert [p.name for p in tmp_path.iterdir()] == ["file"]


def test_cli_model_checks_its_output_first(copy, tmp_path, capsys, monkeypatch) -> None:
    import imfurn.model.build

    monkeypatch.setattr(
        imfurn.model.build,
        "build_model",
        lambda *a, **k: pytest.fail("modelled before checking --out"),
    )
    (tmp_path / "file").write_text("x")
    assert main(["model", str(copy), "--out", str(tmp_path / "file" / "m.json")]) == 2
    assert "is a file" in capsys.readouterr().err
    assert main(["model", str(tmp_path / "file")]) == 2
    assert "not a folder" in capsys.readouterr().err


def test_a_scan_header_that_numpy_cannot_tokenize(copy) -> None:
    """Found by the fuzz suite: a .npy header cut inside its dict literal made numpy's parser
    raise tokenize.TokenError, which no reader caught."""
    header = b"{'descr': '<f4', 'fortran_order': False, 'shape': (3"
    header += b" " * (118 - len(header) - 1) + b"\n"
    (copy / "scan.npy").write_bytes(b"\x93NUMPY\x01\x00" + struct.pack("<H", 118) + header)
    assert main(["model", str(copy), "--out", str(copy.parent / "m.json")]) == 2
