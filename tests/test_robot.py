"""Tests of imfurn.robot: robot specs, the bundled robot, forward kinematics, Jacobians, IK."""

from __future__ import annotations

import json
import os
import shutil
import signal
import time
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from imfurn.errors import FormatError, ImfurnError, InputError, RobotError
from imfurn.robot import (
    MobileManipulator,
    RobotSpec,
    bundled_robot_spec,
    example_robot_data_dir,
    resolve_urdf,
)

REPO = Path(__file__).resolve().parents[1]
BUNDLED_DIR = REPO / "imfurn" / "robots"
TIAGO_SPEC = REPO / "robots" / "tiago.json"

# approach +x (forward), fingers closing along +y (left): columns x_hand, y_hand, z_hand
R_FORWARD = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


@pytest.fixture(scope="module")
def robot() -> MobileManipulator:
    return MobileManipulator.bundled()


def _pose(R: np.ndarray, p) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def _rand_q(r: MobileManipulator, rng: np.random.Generator, margin: float = 0.2) -> np.ndarray:
    th = rng.uniform(r.lower + margin, r.upper - margin)
    return r.configuration(*rng.uniform([-2.0, -2.0, -np.pi], [2.0, 2.0, np.pi]), theta=th)


# --------------------------------------------------------------------------------------------
# independent forward kinematics straight from the URDF XML (no pinocchio)
# --------------------------------------------------------------------------------------------


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _axis_angle(axis: np.ndarray, a: float) -> np.ndarray:
    k = axis / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K


def _xml_fk(urdf: Path, link: str, values: dict[str, float]) -> np.ndarray:
    """T_root_link by chaining the URDF joints; joints missing from ``values`` are at 0."""
    joints = {}
    for j in ET.parse(urdf).getroot().findall("joint"):
        joints[j.find("child").get("link")] = j
    chain = []
    while link in joints:
        chain.append(joints[link])
        link = joints[link].find("parent").get("link")
    T = np.eye(4)
    for j in reversed(chain):
        o = j.find("origin")
        xyz = [float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
        rpy = [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
        step = _pose(_rpy(*rpy), xyz)
        kind, val = j.get("type"), values.get(j.get("name"), 0.0)
        ax = j.find("axis")
        axis = np.array([float(v) for v in (ax.get("xyz") if ax is not None else "1 0 0").split()])
        motion = np.eye(4)
        if kind in ("revolute", "continuous"):
            motion[:3, :3] = _axis_angle(axis, val)
        elif kind == "prismatic":
            motion[:3, 3] = axis / np.linalg.norm(axis) * val
        T = T @ step @ motion
    return T


def _planar(x: float, y: float, phi: float) -> np.ndarray:
    return _pose(_rpy(0.0, 0.0, phi), [x, y, 0.0])


# --------------------------------------------------------------------------------------------
# specs
# --------------------------------------------------------------------------------------------


def test_bundled_spec_fields() -> None:
    spec = bundled_robot_spec()
    assert spec.base == "diff_drive"
    assert len(spec.arm_joints) == 6
    assert spec.ee_frame == "hand" and spec.camera_frame and spec.laser_frame
    assert 0.25 <= spec.footprint_radius <= 0.35
    assert spec.gripper_joints and set(spec.gripper_joints) <= set(spec.locked_joints)
    assert spec.urdf_path() == BUNDLED_DIR / "imfurn_katana.urdf"


def test_package_prefix_resolves_into_imfurn() -> None:
    assert resolve_urdf("package://imfurn/robots/imfurn_katana.urdf") == (
        BUNDLED_DIR / "imfurn_katana.urdf"
    )
    data = json.loads((BUNDLED_DIR / "imfurn_katana.json").read_text())
    data["urdf"] = "package://imfurn/robots/imfurn_katana.urdf"
    spec = RobotSpec.from_mapping(data, base_dir="/nonexistent")
    assert MobileManipulator(spec).n_arm == 6


def test_relative_urdf_is_relative_to_spec_file(tmp_path: Path, monkeypatch) -> None:
    sub = tmp_path / "desc"
    sub.mkdir()
    shutil.copy(BUNDLED_DIR / "imfurn_katana.urdf", sub / "k.urdf")
    data = json.loads((BUNDLED_DIR / "imfurn_katana.json").read_text())
    data["urdf"] = "desc/k.urdf"
    (tmp_path / "spec.json").write_text(json.dumps(data))
    monkeypatch.chdir(REPO)  # the cwd must not matter
    spec = RobotSpec.load(tmp_path / "spec.json")
    assert spec.urdf_path() == (sub / "k.urdf").resolve()
    assert spec.urdf == "desc/k.urdf"  # kept relative for serialisation
    assert Path(spec.resolved().urdf).is_absolute()
    assert MobileManipulator(spec).n_arm == 6


def _toml_value(v) -> str:
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)


def test_toml_and_json_give_the_same_spec(tmp_path: Path) -> None:
    data = json.loads((BUNDLED_DIR / "imfurn_katana.json").read_text())
    data["urdf"] = str(BUNDLED_DIR / "imfurn_katana.urdf")
    data["joint_limits"] = {"arm_joint_2": [-1.0, 1.5]}
    lines, tables = [], []
    for key, value in data.items():
        if isinstance(value, dict):
            tables.append(f"[{key}]")
            tables += [f"{k} = {_toml_value(v)}" for k, v in value.items()]
        else:
            lines.append(f"{key} = {_toml_value(value)}")
    (tmp_path / "r.toml").write_text("\n".join(lines + tables) + "\n")
    (tmp_path / "r.json").write_text(json.dumps(data))
    a, b = RobotSpec.load(tmp_path / "r.toml"), RobotSpec.load(tmp_path / "r.json")
    assert a.model_dump() == b.model_dump()  # (sources differ)
    assert a.joint_limits == {"arm_joint_2": (-1.0, 1.5)}


def _write_spec(tmp_path: Path, **changes) -> Path:
    data = json.loads((BUNDLED_DIR / "imfurn_katana.json").read_text())
    data["urdf"] = str(BUNDLED_DIR / "imfurn_katana.urdf")
    data.update(changes)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    return path


def test_missing_urdf_is_a_robot_error(tmp_path: Path) -> None:
    path = _write_spec(tmp_path, urdf="nowhere/robot.urdf")
    with pytest.raises(RobotError, match=r"bad\.json.*'urdf'.*not found"):
        RobotSpec.load(path)


@pytest.mark.parametrize(
    ("changes", "field", "name"),
    [
        ({"arm_joints": ["arm_joint_1", "elbow_joint"], "home": {}}, "arm_joints", "elbow_joint"),
        ({"locked_joints": {"torso_joint": 0.1}}, "locked_joints", "torso_joint"),
        ({"gripper_joints": ["finger_9_joint"]}, "gripper_joints", "finger_9_joint"),
        ({"ee_frame": "tool0"}, "ee_frame", "tool0"),
        ({"camera_frame": "kinect"}, "camera_frame", "kinect"),
        ({"laser_frame": "hokuyo"}, "laser_frame", "hokuyo"),
        ({"locked_joints": {"finger_1_joint": 0.5}}, "locked_joints", "finger_1_joint"),
        ({"extra_frames": {"tcp": {"parent": "nope"}}}, "extra_frames.tcp.parent", "nope"),
        ({"extra_frames": {"hand": {"parent": "gripper_link"}}}, "extra_frames.hand", "hand"),
        ({"home": {"arm_joint_2": 3.0}}, "home", "arm_joint_2"),
    ],
)
def test_names_unknown_to_the_urdf_are_robot_errors(
    tmp_path: Path, changes: dict, field: str, name: str
) -> None:
    path = _write_spec(tmp_path, **changes)
    spec = RobotSpec.load(path)
    with pytest.raises(RobotError) as info:
        MobileManipulator(spec)
    msg = str(info.value)
    assert "bad.json" in msg and f"'{field}'" in msg and name in msg


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"wheels": 2}, "wheels"),
        ({"base": "legs"}, "base"),
        ({"footprint_radius": -0.1}, "footprint_radius"),
        ({"footprint_radius": 0.0}, "footprint_radius"),
        ({"footprint_radius": float("inf")}, "footprint_radius"),
        ({"footprint_radius": float("nan")}, "footprint_radius"),
        ({"locked_joints": {"laser_tilt_joint": float("nan")}}, "locked_joints"),
        ({"home": {"arm_joint_1": float("inf")}}, "home"),
        (
            {"extra_frames": {"tcp": {"parent": "hand", "xyz": [0, 0, float("nan")]}}},
            "extra_frames",
        ),
        ({"arm_joints": []}, "arm_joints"),
        ({"arm_joints": ["arm_joint_1", "arm_joint_1"]}, "arm_joints"),
        ({"joint_limits": {"arm_joint_1": [1.0, -1.0]}}, "joint_limits"),
        ({"joint_limits": {"finger_1_joint": [0.0, 0.01]}}, "joint_limits"),
        ({"locked_joints": {"arm_joint_1": 0.0}}, "locked_joints"),
        ({"home": {"wrist": 0.0}}, "home"),
    ],
)
def test_malformed_specs_are_format_errors(tmp_path: Path, changes: dict, field: str) -> None:
    path = _write_spec(tmp_path, **changes)
    with pytest.raises(FormatError) as info:
        RobotSpec.load(path)
    assert "bad.json" in str(info.value)
    assert info.value.field is not None and info.value.field.startswith(field)


def test_unparsable_and_unknown_files(tmp_path: Path) -> None:
    (tmp_path / "a.json").write_text("{not json")
    (tmp_path / "a.toml").write_text("name = ")
    (tmp_path / "a.yaml").write_text("name: x")
    for name in ("a.json", "a.toml", "a.yaml", "missing.json"):
        with pytest.raises(FormatError, match=name):
            RobotSpec.load(tmp_path / name)
    assert issubclass(FormatError, ImfurnError) and issubclass(RobotError, ImfurnError)


def test_hostile_spec_files_are_format_errors(tmp_path: Path) -> None:
    """Deep nesting, huge integers, a BOM: a clean FormatError naming the file, never a
    RecursionError / ValueError from the parser."""
    cases = {
        "deep.json": "[" * 100_000,
        "bigint.json": '{"name": "r", "footprint_radius": ' + "9" * 5000 + "}",
        "deep.toml": "a = " + "[" * 100_000,
        "bigint.toml": "a = " + "9" * 5000,
        "binary.toml": b"\xff\xfe\x00name",
    }
    for name, text in cases.items():
        path = tmp_path / name
        if isinstance(text, bytes):
            path.write_bytes(text)
        else:
            path.write_text(text)
        with pytest.raises(FormatError, match=name):
            RobotSpec.load(path)
    bom = _write_spec(tmp_path)
    bom.write_bytes(b"\xef\xbb\xbf" + bom.read_bytes())
    assert RobotSpec.load(bom).name == "imfurn_katana"


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_fifos_are_refused_not_read(tmp_path: Path) -> None:
    """A FIFO as the spec or as its URDF would block forever: refused from its type."""
    fifo = tmp_path / "robot.json"
    os.mkfifo(fifo)
    os.mkfifo(tmp_path / "robot.urdf")

    def hang(*_a):
        pytest.fail("blocked on a FIFO")  # not an OSError: no handler may catch it

    old = signal.signal(signal.SIGALRM, hang)
    signal.alarm(10)
    try:
        with pytest.raises(FormatError, match="regular file") as info:
            RobotSpec.load(fifo)
        assert "robot.json" in str(info.value)
        spec = _write_spec(tmp_path, urdf="robot.urdf")
        with pytest.raises(RobotError, match=r"'urdf'.*robot\.urdf.*regular file"):
            RobotSpec.load(spec)
        with pytest.raises(RobotError, match="regular file"):
            _write_spec(tmp_path, urdf=str(tmp_path))  # a folder
            RobotSpec.load(tmp_path / "bad.json")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def test_bundled_urdf_loads_without_warnings(capfd) -> None:
    capfd.readouterr()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model = pin.buildModelFromUrdf(str(BUNDLED_DIR / "imfurn_katana.urdf"))
        MobileManipulator.bundled()
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    # every link with geometry has a positive mass and inertia
    root = ET.parse(BUNDLED_DIR / "imfurn_katana.urdf").getroot()
    for link in root.iter("link"):
        if link.find("collision") is not None:
            assert float(link.find("inertial/mass").get("value")) > 0, link.get("name")
    assert all(inertia.mass >= 0 for inertia in model.inertias)


# --------------------------------------------------------------------------------------------
# the bundled robot: geometry and frame conventions
# --------------------------------------------------------------------------------------------


def test_bundled_robot_geometry(robot: MobileManipulator) -> None:
    theta0 = np.zeros(robot.n_arm)
    shoulder = robot.frame_pose_base(theta0, "arm_link_2")[:3, 3]
    assert shoulder[2] == pytest.approx(0.75, abs=0.02)
    camera = robot.frame_pose_base(theta0, "camera")
    assert camera[2, 3] == pytest.approx(1.10, abs=0.02)
    laser = robot.frame_pose_base(theta0, "laser")
    assert laser[2, 3] == pytest.approx(0.40, abs=0.02) and laser[0, 3] > 0.1
    np.testing.assert_allclose(laser[:3, :3], np.eye(3), atol=1e-12)  # x forward, z up
    # camera optical frame: z forward and slightly down, x right, y down
    z, x, y = camera[:3, 2], camera[:3, 0], camera[:3, 1]
    assert z[0] > 0.85 and -0.5 < z[2] < -0.1
    np.testing.assert_allclose(x, [0, -1, 0], atol=1e-9)
    assert y[2] < -0.85
    # base top at ~0.35 m, 0.45 x 0.40 box
    box = (
        ET.parse(BUNDLED_DIR / "imfurn_katana.urdf")
        .getroot()
        .find("link[@name='base_link']/collision/geometry/box")
    )
    size = [float(v) for v in box.get("size").split()]
    assert size[:2] == pytest.approx([0.45, 0.40])
    # straight up at zero: reach ~0.6 m above the shoulder
    hand = robot.hand_pose_base(theta0)
    assert 0.55 < hand[2, 3] - shoulder[2] < 0.72
    np.testing.assert_allclose(hand[:3, :3], np.eye(3), atol=1e-12)


def test_hand_x_is_the_finger_closing_direction(robot: MobileManipulator) -> None:
    full = robot.full_model
    data = full.createData()
    q = robot.locked_configuration.copy()
    fid_hand, fid_f1 = full.getFrameId("hand"), full.getFrameId("finger_1_link")
    j1 = full.joints[full.getJointId("finger_1_joint")]

    def finger_in_hand(v: float) -> np.ndarray:
        q[j1.idx_q] = v
        pin.framesForwardKinematics(full, data, q)
        return (data.oMf[fid_hand].inverse() * data.oMf[fid_f1]).translation.copy()

    d = finger_in_hand(0.04) - finger_in_hand(0.01)
    np.testing.assert_allclose(d, [0.03, 0.0, 0.0], atol=1e-12)
    # the grasp point lies between the fingertips, ahead of the palm along z
    tip = finger_in_hand(0.0)
    assert 0.0 < -tip[2] < 0.06


def test_home_posture_is_compact(robot: MobileManipulator) -> None:
    q = robot.configuration()
    assert robot.within_limits(q)
    for name, T in robot.link_poses(q).items():
        if name.startswith(("arm_", "gripper", "finger")) or name == "hand":
            assert np.hypot(*T[:2, 3]) < robot.footprint_radius + 0.02, name
            assert T[2, 3] > 0.4, name


@pytest.mark.parametrize("height", [0.5, 1.0])
def test_reaches_forward_targets(robot: MobileManipulator, height: float) -> None:
    target = _pose(R_FORWARD, [0.55, 0.0, height])
    q0 = robot.configuration(theta=[0.0, 0.8, 1.0, 0.0, -0.4, 0.0])
    q, ok, err = robot.ik(target, q0)
    assert ok and err < 1e-4
    assert robot.within_limits(q)
    np.testing.assert_allclose(q[:3], 0.0)  # the base did not move
    T = robot.hand_pose(q)
    np.testing.assert_allclose(T[:3, 3], [0.55, 0.0, height], atol=2e-4)
    np.testing.assert_allclose(T[:3, 2], [1.0, 0.0, 0.0], atol=2e-4)  # approach forward


# --------------------------------------------------------------------------------------------
# forward kinematics
# --------------------------------------------------------------------------------------------


def test_fk_matches_independent_urdf_composition(robot: MobileManipulator) -> None:
    rng = np.random.default_rng(1)
    urdf = robot.spec.urdf_path()
    locked = dict(robot.spec.locked_joints)
    for _ in range(10):
        q = _rand_q(robot, rng)
        values = locked | robot.theta_to_names(q[3:])
        for frame in ("hand", "camera", "laser", "arm_link_4"):
            expected = _planar(*q[:3]) @ _xml_fk(urdf, frame, values)
            np.testing.assert_allclose(robot.frame_pose(q, frame), expected, atol=1e-10)
        np.testing.assert_allclose(
            robot.hand_pose(q), _planar(*q[:3]) @ robot.hand_pose_base(q[3:]), atol=1e-12
        )


def test_link_poses_agree_with_frame_pose(robot: MobileManipulator) -> None:
    q = _rand_q(robot, np.random.default_rng(2))
    poses = robot.link_poses(q)
    assert {"base_link", "hand", "camera", "laser", "arm_link_1", "finger_2_link"} <= set(poses)
    for name in ("base_link", "arm_link_3", "finger_1_link"):
        np.testing.assert_allclose(poses[name], robot.frame_pose(q, name), atol=1e-12)
    np.testing.assert_allclose(poses["base_link"], _planar(*q[:3]), atol=1e-12)


def test_bad_inputs(robot: MobileManipulator) -> None:
    with pytest.raises(InputError, match="shape"):
        robot.hand_pose(np.zeros(4))
    with pytest.raises(InputError):
        robot.arm_jacobian(np.zeros(robot.nq))
    with pytest.raises(RobotError, match="nope"):
        robot.frame_pose(robot.configuration(), "nope")
    with pytest.raises(InputError, match="arm_joint_6"):
        robot.theta_from_names({f"arm_joint_{i}": 0.0 for i in range(1, 6)})
    with pytest.raises(InputError):
        robot.ik(np.eye(3), robot.configuration())


def test_theta_names_round_trip(robot: MobileManipulator) -> None:
    th = np.arange(robot.n_arm) * 0.1
    names = robot.theta_to_names(th) | {"finger_1_joint": 0.02}
    np.testing.assert_array_equal(robot.theta_from_names(names), th)


# --------------------------------------------------------------------------------------------
# Jacobians against finite differences
# --------------------------------------------------------------------------------------------


def _twist_fd(pose_fn, x: np.ndarray, direction: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central difference of a pose map along ``direction``: (v, omega), world (outer) axes."""
    Tp, Tm = pose_fn(x + h * direction), pose_fn(x - h * direction)
    v = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
    w = pin.log3(Tp[:3, :3] @ Tm[:3, :3].T) / (2 * h)
    return np.concatenate([v, w])


def test_arm_jacobian_matches_finite_differences(robot: MobileManipulator) -> None:
    rng = np.random.default_rng(3)
    for _ in range(5):
        th = _rand_q(robot, rng)[3:]
        J = robot.arm_jacobian(th)
        assert J.shape == (6, robot.n_arm)
        fd = np.column_stack([_twist_fd(robot.hand_pose_base, th, e) for e in np.eye(robot.n_arm)])
        np.testing.assert_allclose(J, fd, atol=1e-7)


def test_full_and_base_jacobians_match_finite_differences(robot: MobileManipulator) -> None:
    rng = np.random.default_rng(4)
    for _ in range(5):
        q = _rand_q(robot, rng)
        J = robot.whole_body_jacobian_full(q)
        assert J.shape == (6, 3 + robot.n_arm)
        fd = np.column_stack([_twist_fd(robot.hand_pose, q, e) for e in np.eye(robot.nq)])
        np.testing.assert_allclose(J, fd, atol=1e-7)
        np.testing.assert_allclose(robot.base_jacobian(q), fd[:, :3], atol=1e-7)
        # the arm block is J_m rotated from base into world axes
        R6 = np.kron(np.eye(2), _rpy(0, 0, q[2]))
        np.testing.assert_allclose(J[:, 3:], R6 @ robot.arm_jacobian(q[3:]), atol=1e-12)


def test_diff_drive_jacobian_moves_along_admissible_motions(robot: MobileManipulator) -> None:
    """Columns of J S(phi) are hand twists of real (nonholonomic) motions: drive the base
    forward / turn it / move a joint with :meth:`integrate` and difference the hand pose."""
    assert robot.base == "diff_drive" and robot.nu == 2 + robot.n_arm
    rng = np.random.default_rng(5)
    h = 1e-6
    for _ in range(5):
        q = _rand_q(robot, rng)
        J = robot.whole_body_jacobian(q)
        S = robot.S(q[2])
        assert J.shape == (6, robot.nu) and S.shape == (robot.nq, robot.nu)
        np.testing.assert_allclose(J, robot.whole_body_jacobian_full(q) @ S, atol=1e-12)
        for k, u in enumerate(np.eye(robot.nu)):
            Tp = robot.hand_pose(robot.integrate(q, u, h))
            Tm = robot.hand_pose(robot.integrate(q, u, -h))
            fd = np.concatenate([(Tp[:3, 3] - Tm[:3, 3]), pin.log3(Tp[:3, :3] @ Tm[:3, :3].T)])
            np.testing.assert_allclose(J[:, k], fd / (2 * h), atol=1e-7)
        # the base cannot move sideways: no column moves the base origin along its y axis
        lateral = np.array([-np.sin(q[2]), np.cos(q[2]), 0.0])
        base_point_vel = S[:3, :]  # (x_dot, y_dot, phi_dot) per input
        np.testing.assert_allclose(lateral[:2] @ base_point_vel[:2], 0.0, atol=1e-12)


def test_integrate_diff_drive_arc(robot: MobileManipulator) -> None:
    q = robot.configuration(1.0, 2.0, 0.3)
    u = np.zeros(robot.nu)
    u[0], u[1] = 0.5, 0.0
    np.testing.assert_allclose(
        robot.integrate(q, u, 2.0)[:3], [1.0 + np.cos(0.3), 2.0 + np.sin(0.3), 0.3]
    )
    u[1] = np.pi / 2  # quarter turn with radius v / omega
    out = robot.integrate(q.copy(), u, 1.0)
    r = 0.5 / (np.pi / 2)
    centre = np.array([1.0, 2.0]) + r * np.array([-np.sin(0.3), np.cos(0.3)])
    assert np.linalg.norm(out[:2] - centre) == pytest.approx(r)
    assert out[2] == pytest.approx(0.3 + np.pi / 2)


@pytest.mark.parametrize("base", ["omni", "none"])
def test_other_base_types(robot: MobileManipulator, base: str) -> None:
    r = MobileManipulator(robot.spec.model_copy(update={"base": base}))
    q = _rand_q(r, np.random.default_rng(6))
    J = r.whole_body_jacobian(q)
    full = r.whole_body_jacobian_full(q)
    if base == "omni":
        assert J.shape == (6, 3 + r.n_arm)
        np.testing.assert_allclose(r.S(q[2]), np.eye(r.nq))
        np.testing.assert_allclose(J, full, atol=1e-12)
    else:
        assert J.shape == (6, r.n_arm)
        np.testing.assert_allclose(J, full[:, 3:], atol=1e-12)
        with pytest.raises(RobotError, match="no mobile base"):
            r.ik(r.hand_pose(q), q, move_base=True)
    u = np.full(r.nu, 0.1)
    np.testing.assert_allclose(r.integrate(q, u, 1.0), q + r.S(q[2]) @ u, atol=1e-12)


# --------------------------------------------------------------------------------------------
# IK and limits
# --------------------------------------------------------------------------------------------


def test_ik_converges_from_nearby_start(robot: MobileManipulator) -> None:
    rng = np.random.default_rng(7)
    for _ in range(20):
        q_true = _rand_q(robot, rng, margin=0.3)
        target = robot.hand_pose(q_true)
        q0 = q_true.copy()
        q0[3:] += rng.normal(0.0, 0.15, robot.n_arm)
        q, ok, err = robot.ik(target, q0)
        assert ok, err
        assert robot.within_limits(q)
        np.testing.assert_array_equal(q[:3], q_true[:3])
        Td = np.linalg.inv(robot.hand_pose(q)) @ target
        assert np.linalg.norm(pin.log6(pin.SE3(Td)).vector) < 1e-4


def test_ik_position_only_and_move_base(robot: MobileManipulator) -> None:
    q0 = robot.configuration(0.2, -0.1, 0.4)
    T0 = robot.hand_pose(q0)
    target = T0.copy()
    target[:3, 3] += [0.05, -0.04, 0.06]
    target[:3, :3] = _rpy(0.0, 1.0, 0.0) @ T0[:3, :3]  # orientation ignored below
    q, ok, err = robot.ik(target, q0, position_only=True)
    assert ok and err < 1e-4
    np.testing.assert_allclose(robot.hand_pose(q)[:3, 3], target[:3, 3], atol=1e-4)
    # a target 1.5 m away: unreachable by the arm alone, reachable with the base
    far = _pose(R_FORWARD, [2.0, 1.0, 0.8])
    _, ok_arm, _ = robot.ik(far, q0)
    assert not ok_arm
    q, ok, err = robot.ik(far, q0, move_base=True)
    assert ok and robot.within_limits(q)
    np.testing.assert_allclose(robot.hand_pose(q), far, atol=1e-4)


def test_ik_respects_joint_limit_overrides(tmp_path: Path) -> None:
    path = _write_spec(tmp_path, joint_limits={"arm_joint_1": [-0.2, 0.2]})
    r = MobileManipulator.from_file(path)
    assert r.lower[0] == -0.2 and r.upper[0] == 0.2
    assert r.model.lowerPositionLimit[0] == -0.2  # pinocchio sees the override too
    default = MobileManipulator.bundled()
    np.testing.assert_array_equal(r.lower[1:], default.lower[1:])
    # a target to the left needs arm_joint_1 ~ 0.8: the IK must stop at the limit
    q_true = r.configuration(theta=[0.8, 0.8, 1.0, 0.0, -0.4, 0.0])
    target = r.hand_pose(q_true)
    q, ok, err = r.ik(target, r.configuration(theta=[0.0, 0.8, 1.0, 0.0, -0.4, 0.0]))
    assert not ok and err > 1e-3
    assert r.within_limits(q) and q[3] == pytest.approx(0.2)


def test_clamp_within_limits_and_margin(robot: MobileManipulator) -> None:
    q = robot.configuration(theta=robot.upper + 0.5)
    assert not robot.within_limits(q)
    assert robot.limit_margin(q) == pytest.approx(-0.5)
    c = robot.clamp(q)
    assert robot.within_limits(c) and robot.limit_margin(c) == pytest.approx(0.0)
    np.testing.assert_array_equal(c[3:], robot.upper)
    np.testing.assert_array_equal(q[3:], robot.upper + 0.5)  # input untouched
    mid = robot.configuration(theta=(robot.lower + robot.upper) / 2)
    assert robot.limit_margin(mid) == pytest.approx(np.min((robot.upper - robot.lower) / 2))


def test_arm_joint_order_follows_the_spec(robot: MobileManipulator) -> None:
    order = [5, 0, 3, 1, 4, 2]
    names = [robot.arm_joint_names[i] for i in order]
    r = MobileManipulator(robot.spec.model_copy(update={"arm_joints": names}))
    assert r.arm_joint_names == tuple(names)
    q = _rand_q(robot, np.random.default_rng(8))
    qr = np.concatenate([q[:3], q[3:][order]])
    np.testing.assert_allclose(r.hand_pose(qr), robot.hand_pose(q), atol=1e-12)
    np.testing.assert_allclose(r.lower, robot.lower[order])
    np.testing.assert_allclose(
        r.whole_body_jacobian(qr)[:, 2:], robot.whole_body_jacobian(q)[:, 2:][:, order]
    )
    np.testing.assert_allclose(r.arm_jacobian(qr[3:]), robot.arm_jacobian(q[3:])[:, order])


def test_hot_path_is_fast(robot: MobileManipulator) -> None:
    q = robot.configuration(0.3, 0.2, 0.1)
    for fn in (robot.hand_pose, robot.whole_body_jacobian):
        fn(q)
        n = 2000
        t = time.perf_counter()
        for _ in range(n):
            fn(q)
        per_call = (time.perf_counter() - t) / n
        assert per_call < 200e-6, f"{fn.__name__}: {per_call * 1e6:.1f} us"  # target < 50 us


# --------------------------------------------------------------------------------------------
# TIAGo from example-robot-data
# --------------------------------------------------------------------------------------------

needs_erd = pytest.mark.skipif(
    example_robot_data_dir() is None, reason="example-robot-data is not installed"
)


@needs_erd
def test_tiago_loads(tiago: MobileManipulator) -> None:
    assert tiago.n_arm == 7 and tiago.base == "diff_drive"
    assert tiago.arm_joint_names == tuple(f"arm_{i}_joint" for i in range(1, 8))
    assert tiago.spec.urdf_path().name == "tiago.urdf"
    q = tiago.configuration()
    assert tiago.within_limits(q)
    # hand frame: z = approach = x of TIAGo's hand_grasping_frame, at the same point
    G = tiago.frame_pose(q, "hand_grasping_frame")
    H = tiago.hand_pose(q)
    np.testing.assert_allclose(H[:3, 3], G[:3, 3], atol=1e-12)
    np.testing.assert_allclose(H[:3, 2], G[:3, 0], atol=1e-12)
    # torso locked at 0.15 m: arm_1 sits 0.15 m above its lowest position
    urdf = tiago.spec.urdf_path()
    low = _xml_fk(urdf, "arm_1_link", {})
    np.testing.assert_allclose(
        tiago.frame_pose_base(q[3:], "arm_1_link")[:3, 3] - low[:3, 3], [0, 0, 0.15], atol=1e-9
    )
    # camera looks forward and down; laser low at the front
    cam = tiago.camera_pose(q)
    assert cam[0, 2] > 0.7 and cam[2, 2] < -0.2 and cam[2, 3] > 1.0
    assert tiago.laser_pose(q)[2, 3] < 0.2


@needs_erd
def test_tiago_fk_jacobian_and_ik(tiago: MobileManipulator) -> None:
    rng = np.random.default_rng(9)
    urdf = tiago.spec.urdf_path()
    locked = dict(tiago.spec.locked_joints)
    for _ in range(3):
        q = _rand_q(tiago, rng, margin=0.3)
        expected = _planar(*q[:3]) @ _xml_fk(
            urdf, "hand_grasping_frame", locked | tiago.theta_to_names(q[3:])
        )
        np.testing.assert_allclose(tiago.frame_pose(q, "hand_grasping_frame"), expected, atol=1e-9)
        fd = np.column_stack([_twist_fd(tiago.hand_pose, q, e) for e in np.eye(tiago.nq)])
        np.testing.assert_allclose(tiago.whole_body_jacobian_full(q), fd, atol=1e-7)
        target = tiago.hand_pose(q)
        q0 = q.copy()
        q0[3:] = np.clip(q0[3:] + rng.normal(0, 0.1, 7), tiago.lower, tiago.upper)
        qs, ok, err = tiago.ik(target, q0)
        assert ok, err
        assert tiago.within_limits(qs)
