"""Reading a session bundle folder: the manifest, the robot, the capture images and the scan,
each checked before anything large is read or decoded.

In: a bundle folder (``session.json``, PNG captures, ``scan.npy`` or a PLY file).  Out: a
validated :class:`~imfurn.io.session.TeachSession` with its images (BGR) and its scan points
(in the scan's frame at the scan's sample), or a :class:`~imfurn.errors.FormatError` naming the
file, field and sample.
"""

from __future__ import annotations

import math
import os
import stat
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
from pydantic import ValidationError

from imfurn._files import check_regular_file, image_size, load_npy, npy_header, read_json
from imfurn.camera import CameraIntrinsics
from imfurn.errors import FormatError, ImfurnError
from imfurn.io.session_base_scans import read_base_ranges
from imfurn.io.session_checks import (
    check_joint_limits,
    check_joint_names,
    prevalidate_camera,
    prevalidate_log,
)
from imfurn.io.session_format import (
    FORMAT_NAME,
    IMAGE_SUFFIXES,
    MANIFEST,
    MAX_SCAN_POINTS,
    SCAN_SUFFIXES,
    check_points,
    from_validation,
)
from imfurn.robot import MobileManipulator, RobotSpec

if TYPE_CHECKING:
    from imfurn.io.session import TeachSession

__all__ = ["read_bundle"]

_MAX_PLY_BYTES = 1 << 30
_PLY_HEADER_BYTES = 1 << 16
_SCAN_FIELD = "scan.file"


def read_bundle(
    cls: type[TeachSession], folder: Path, robot: MobileManipulator | None
) -> TeachSession:
    """The session of bundle ``folder`` (``cls`` is :class:`~imfurn.io.session.TeachSession`);
    ``robot`` replaces the bundle's robot model, its joint names checked instead."""
    src = str(folder / MANIFEST)
    data = _read_manifest(folder)
    try:
        session = cls.model_validate(data)
    except ValidationError as exc:
        raise from_validation(exc, src) from exc
    session._base_dir = folder.resolve()
    robot = _attach_robot(session, robot, src)
    check_joint_names(session, robot, src)
    check_joint_limits(session, robot, src)
    scans = {"scan": session.scan, "scan_after": session.scan_after}
    for name, ref in scans.items():
        if ref is not None and ref.frame is not None and not robot.model.existFrame(ref.frame):
            raise FormatError(
                f"frame {ref.frame!r} is not in robot {robot.name!r}",
                source=src,
                field=f"{name}.frame",
            )
    images = _read_captures(session, folder, src)
    points = {}
    for name, ref in scans.items():
        if ref is None:
            continue
        spath = folder / ref.file
        if spath.suffix.lower() not in SCAN_SUFFIXES:
            raise FormatError(
                "the scan must be a .npy or .ply file", source=src, field=f"{name}.file"
            )
        points[name] = _read_scan(spath, f"{name}.file")
    base = session.base_scans
    if base is not None:
        if base.frame is not None and not robot.model.existFrame(base.frame):
            raise FormatError(
                f"frame {base.frame!r} is not in robot {robot.name!r}",
                source=src,
                field="base_scans.frame",
            )
        session.base_scan_ranges = read_base_ranges(folder / base.file, base)
    session.images = images
    session.scan_points = points["scan"]
    session.scan_after_points = points.get("scan_after")
    return session


def _read_manifest(folder: Path) -> dict[str, Any]:
    """``session.json`` of ``folder``: format, version, log and camera checked, an embedded
    robot spec validated (relative to the folder)."""
    try:
        st = folder.stat()
    except (OSError, ValueError):
        st = None
    if st is None:
        raise FormatError("no such bundle folder", source=str(folder))
    if not stat.S_ISDIR(st.st_mode):
        raise FormatError(
            f"not a folder (a session bundle is a folder holding {MANIFEST})", source=str(folder)
        )
    mpath = folder / MANIFEST
    src = str(mpath)
    if not os.path.lexists(mpath):
        raise FormatError(f"the bundle has no {MANIFEST}", source=src)
    data = read_json(mpath, "session manifest")
    if not isinstance(data, dict):
        raise FormatError("the manifest must be a JSON object", source=src)
    if data.get("format") != FORMAT_NAME:
        raise FormatError(
            f"expected {FORMAT_NAME!r}, got {data.get('format')!r}", source=src, field="format"
        )
    version = str(data.get("version", ""))
    if not version.startswith("1."):
        raise FormatError(
            f"unsupported version {version!r} (this imfurn reads 1.x)",
            source=src,
            field="version",
        )
    prevalidate_log(data, src)
    prevalidate_camera(data, src)
    spec_data = data.get("robot_spec")
    if spec_data is not None:
        spec = RobotSpec.from_mapping(spec_data, base_dir=folder, source=f"{src}: robot_spec")
        data = {**data, "robot_spec": spec}
    return data


def _attach_robot(
    session: TeachSession, robot: MobileManipulator | None, src: str
) -> MobileManipulator:
    """``robot``, or the session's own robot built; a robot that does not load is a
    FormatError of the field that names it."""
    try:
        if robot is None:
            return session.manipulator()
        session._robot = robot
        return robot
    except ImfurnError as exc:
        field = "robot_spec" if session.robot_spec is not None else "log.robot"
        raise FormatError(f"cannot load the robot: {exc}", source=src, field=field) from exc


def _read_captures(session: TeachSession, folder: Path, src: str) -> dict[str, np.ndarray]:
    k = session.camera
    images: dict[str, np.ndarray] = {}
    for name, cap in session.captures.items():
        ipath = folder / cap.file
        if ipath.suffix.lower() not in IMAGE_SUFFIXES:
            raise FormatError(
                "captures must be PNG files", source=src, field=f"captures.{name}.file"
            )
        images[name] = _read_image(ipath, f"captures.{name}.file", k)
    return images


def _read_image(path: Path, field: str, k: CameraIntrinsics) -> np.ndarray:
    """The image ``path``, its size checked (header) against the intrinsics before decoding."""
    from PIL import Image

    with warnings.catch_warnings():  # image_size refuses it: no second line on stderr
        warnings.simplefilter("ignore", Image.DecompressionBombWarning)
        w, h = image_size(path, field=field)
    if (w, h) != (k.width, k.height):
        raise FormatError(
            f"image is {w}x{h} pixels but the camera intrinsics in {MANIFEST} say "
            f"{k.width}x{k.height}",
            source=str(path),
            field="camera.width" if w != k.width else "camera.height",
        )
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None or img.shape[:2] != (h, w):
        raise FormatError(
            "not a readable image (corrupt or not PNG)", source=str(path), field=field
        )
    return img


def _ply_vertices(path: Path) -> int:
    """The vertex count in the header of the PLY file ``path`` (every element count bounded)."""
    field = _SCAN_FIELD
    try:
        with open(path, "rb") as fh:
            head = fh.read(_PLY_HEADER_BYTES)
    except OSError as exc:
        raise FormatError(f"cannot read: {exc.strerror}", source=str(path), field=field) from exc
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        raise FormatError(
            "not a PLY file (no 'ply' ... 'end_header' header)", source=str(path), field=field
        )
    vertices = None
    for line in head[:end].decode("ascii", "replace").splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0] == "element":
            if not parts[2].isdigit() or len(parts[2]) > 12 or int(parts[2]) > 2 * MAX_SCAN_POINTS:
                raise FormatError(
                    f"element {parts[1]!r} count {parts[2]!r}: at most {MAX_SCAN_POINTS} points "
                    "are read",
                    source=str(path),
                    field=field,
                )
            if parts[1] == "vertex":
                vertices = int(parts[2])
    if vertices is None:
        raise FormatError("the PLY header has no vertex element", source=str(path), field=field)
    return vertices


def _read_scan(path: Path, field: str = _SCAN_FIELD) -> np.ndarray:
    """The scan points of ``path`` (``.ply`` or ``.npy``), their count checked from the header
    before anything is read; errors name ``field``."""
    if path.suffix.lower() == ".ply":
        return _read_ply_scan(path, field)
    return _read_npy_scan(path, field)


def _check_count(
    n: int, path: Path, shape: tuple[int, ...] | None = None, field: str = _SCAN_FIELD
) -> None:
    if n > MAX_SCAN_POINTS:
        what = f"{n} points" if shape is None else f"{n} points (shape {shape})"
        raise FormatError(
            f"the scan has {what}; at most {MAX_SCAN_POINTS} are read",
            source=str(path),
            field=field,
        )


def _read_ply_scan(path: Path, field: str = _SCAN_FIELD) -> np.ndarray:
    check_regular_file(path, "scan", field=field, max_bytes=_MAX_PLY_BYTES)
    _check_count(_ply_vertices(path), path, field=field)
    try:
        import trimesh

        geom = trimesh.load(str(path), process=False)
        P = np.asarray(geom.vertices, dtype=np.float64)
    except Exception as exc:  # trimesh raises many types for a broken file
        raise FormatError(
            f"not a readable PLY point cloud: {exc}", source=str(path), field=field
        ) from exc
    return check_points(P, str(path))


def _read_npy_scan(path: Path, field: str = _SCAN_FIELD) -> np.ndarray:
    check_regular_file(path, "scan", field=field)
    shape, dtype = npy_header(path, field=field)
    if dtype.kind != "f":
        raise FormatError(f"scan points must be floats, got {dtype}", source=str(path), field=field)
    if len(shape) not in (2, 3) or shape[-1] != 3:
        raise FormatError(
            f"scan points must have shape (lines, beams, 3) or (M, 3), got {shape}",
            source=str(path),
            field=field,
        )
    _check_count(math.prod(shape[:-1]), path, shape, field)
    P = load_npy(path, field)
    return check_points(P, str(path))
