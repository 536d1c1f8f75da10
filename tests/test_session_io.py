"""Session bundles (imfurn.io.session): round trip, refusal of bad bundles, atomic writes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from imfurn.errors import FormatError, ImfurnError, InputError
from imfurn.io.session import MANIFEST, TeachSession, session_json_schema
from imfurn.sim import simulate_session

from .helpers import edit_manifest, schema_semantics

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def bundle(tmp_path_factory) -> Path:
    session, _truth = simulate_session("drawer", seed=3)
    return session.save(tmp_path_factory.mktemp("bundles") / "drawer")


def test_round_trip(bundle, tmp_path) -> None:
    s = TeachSession.load(bundle)
    assert s.n_samples == len(s.log.samples) > 20
    assert s.before.shape == (480, 640, 3) and s.after.dtype == np.uint8
    again = TeachSession.load(s.save(tmp_path / "again"))
    assert again.manifest() == s.manifest()
    assert np.array_equal(again.before, s.before) and np.array_equal(again.after, s.after)
    a, b = np.asarray(s.scan_points), np.asarray(again.scan_points)
    assert a.shape == b.shape and np.allclose(a, b, equal_nan=True)
    assert np.allclose(again.configurations(), s.configurations())


def test_capture_poses_follow_the_recorded_samples(bundle) -> None:
    s = TeachSession.load(bundle)
    robot = s.manipulator()
    q = s.configurations()
    for name, cap in s.captures.items():
        assert np.allclose(s.capture_pose(name), robot.camera_pose(q[cap.sample]))
    pts = s.scan_points_odom()
    assert pts.ndim == 2 and pts.shape[1] == 3 and np.all(np.isfinite(pts))
    # the scan sees the furniture in front of the robot, above the floor
    assert np.median(pts[:, 0]) > 0.3 and pts[:, 2].min() > -0.05


def test_published_session_schema_is_current() -> None:
    path = REPO / "docs" / "schema" / "session.schema.json"
    fix = "python -c 'from imfurn.io.session import write_session_schema as w; w()'"
    assert path.exists(), f"run: {fix}"
    published = json.loads(path.read_text())
    current = json.loads(json.dumps(session_json_schema()))
    assert schema_semantics(published) == schema_semantics(current), fix


def test_save_refuses_to_overwrite(bundle) -> None:
    s = TeachSession.load(bundle)
    with pytest.raises(InputError, match="already exists"):
        s.save(bundle)


def test_missing_image(copy) -> None:
    (copy / "after.png").unlink()
    with pytest.raises(FormatError) as exc:
        TeachSession.load(copy)
    assert "after.png" in str(exc.value) and exc.value.field == "captures.after.file"


def test_truncated_manifest(copy) -> None:
    text = (copy / MANIFEST).read_text()
    (copy / MANIFEST).write_text(text[: len(text) // 2])
    with pytest.raises(FormatError, match="not valid JSON") as exc:
        TeachSession.load(copy)
    assert exc.value.source.endswith(MANIFEST)


def test_unknown_joint_name(copy) -> None:
    def rename(d):
        j = d["log"]["samples"][5]["joints"]
        j["elbow_of_nobody"] = j.pop(next(iter(j)))

    edit_manifest(copy, rename)
    with pytest.raises(FormatError) as exc:
        TeachSession.load(copy)
    assert "elbow_of_nobody" in str(exc.value)
    assert exc.value.index == 5 and exc.value.field.startswith("log.samples.joints")


def test_nan_odometry(copy) -> None:
    edit_manifest(copy, lambda d: d["log"]["samples"][7].update(y=float("nan")))
    with pytest.raises(FormatError) as exc:
        TeachSession.load(copy)
    assert (exc.value.field, exc.value.index) == ("log.samples.y", 7)
    assert MANIFEST in str(exc.value) and "sample 7" in str(exc.value)


def test_time_going_backwards(copy) -> None:
    edit_manifest(copy, lambda d: d["log"]["samples"][9].update(t=0.1))
    with pytest.raises(FormatError, match="does not increase") as exc:
        TeachSession.load(copy)
    assert (exc.value.field, exc.value.index) == ("log.samples.t", 9)


def test_capture_sample_out_of_range(copy) -> None:
    edit_manifest(copy, lambda d: d["captures"]["after"].update(sample=10_000))
    with pytest.raises(FormatError) as exc:
        TeachSession.load(copy)
    assert "captures.after.sample" in str(exc.value)


def test_image_of_the_wrong_size(copy) -> None:
    import cv2

    cv2.imwrite(str(copy / "before.png"), np.zeros((100, 120, 3), np.uint8))
    with pytest.raises(FormatError, match="120x100") as exc:
        TeachSession.load(copy)
    assert exc.value.source.endswith("before.png")


def test_corrupt_scan(copy) -> None:
    (copy / "scan.npy").write_bytes(b"not a numpy file")
    with pytest.raises(FormatError) as exc:
        TeachSession.load(copy)
    assert "scan.npy" in str(exc.value)


def test_not_a_bundle(tmp_path) -> None:
    with pytest.raises(FormatError, match="no such bundle"):
        TeachSession.load(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FormatError, match="no session.json"):
        TeachSession.load(tmp_path / "empty")


def test_a_crash_while_writing_leaves_no_half_bundle(bundle, tmp_path, monkeypatch) -> None:
    import imfurn.io.session_write as mod

    s = TeachSession.load(bundle)
    target = tmp_path / "out"

    def boom(*_a, **_k):
        raise OSError("disk full")

    monkeypatch.setattr(mod.np, "save", boom)
    with pytest.raises(OSError, match="disk full"):
        s.save(target)
    assert list(tmp_path.iterdir()) == []  # neither the bundle nor its temporary folder
    # replacing an existing bundle: the old one survives a crash intact
    monkeypatch.undo()
    s.save(target)
    before = (target / MANIFEST).read_text()
    monkeypatch.setattr(mod.np, "save", boom)
    with pytest.raises(OSError):
        s.save(target, overwrite=True)
    assert (target / MANIFEST).read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_every_bundle_error_is_an_imfurn_error(copy) -> None:
    """Fuzz the manifest's fields with wrong types: never a raw pydantic / numpy traceback."""
    data = json.loads((copy / MANIFEST).read_text())
    rng = np.random.default_rng(0)
    paths = []

    def walk(node, path):
        if isinstance(node, dict):
            for k, v in node.items():
                walk(v, path + [k])
        elif isinstance(node, list):
            for i in (0, len(node) - 1) if node else ():
                walk(node[i], path + [i])
        else:
            paths.append(path)

    walk(data, [])
    for path in rng.choice(len(paths), size=min(40, len(paths)), replace=False):
        broken = json.loads(json.dumps(data))
        node = broken
        for key in paths[path][:-1]:
            node = node[key]
        node[paths[path][-1]] = [["wrong"]]
        (copy / MANIFEST).write_text(json.dumps(broken))
        try:
            TeachSession.load(copy)
        except ImfurnError:
            pass
