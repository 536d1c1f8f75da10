"""What ``imfurn robot check`` finds in a robot spec: the arm's chain, the named frames at the
home posture, and the usual mistakes.

In: a :class:`~imfurn.robot.MobileManipulator` (its spec already checked against the URDF:
unknown names are :class:`~imfurn.errors.RobotError` before this runs).  Out: a
:class:`RobotCheck` with rows to print and :class:`Finding` s, each with a ``code``:

* ``no_home`` -- the spec gives no ``home``: the arm rests at 0, clamped into its limits;
* ``hand_z`` -- the hand's z (the approach) does not point away from the wrist;
* ``hand_x`` -- the fingers (``gripper_joints``) do not close along the hand's x;
* ``camera_view`` -- from home the camera does not see a board at grasp height in front of the
  robot (:func:`check_board`), with the locked joints that could tilt it;
* ``head_joints`` -- a joint the spec names in ``head_joints`` does not move the camera (it is
  not between the base and the camera frame);
* ``self_collision`` -- the home posture is in self-collision (the URDF's collision shapes,
  pairs the SRDF disables or adjacent links left out);
* ``home_reach`` -- home holds the hand stretched out or far beyond the base's footprint.

Frames: every pose is in the robot's **base** frame (x forward, z up, floor z = 0), the camera's
optical frame x right, y down, z forward, the hand's z the approach and x the closing direction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import coal  # noqa: F401  (pinocchio's collision geometry needs coal loaded)
import numpy as np
import pinocchio as pin

from imfurn._types import FloatArray, Points3
from imfurn.camera import CameraIntrinsics, project
from imfurn.robot.build import urdf_joint_type
from imfurn.robot.kinematics import arm_reach
from imfurn.robot.manipulator import MobileManipulator

__all__ = ["BOARD", "Finding", "RobotCheck", "check_board", "check_robot", "self_collisions"]

#: the board the camera check looks for: (width, height) m, its centre's distance ahead of the
#: base origin (m) and height above the floor (m) -- a cupboard door at grasp height where the
#: simulated teacher places furniture (0.6-1.0 m ahead, handles 0.45-1.0 m high)
BOARD = (0.40, 0.40, 0.80, 0.70)
_IMAGE_MARGIN = 10.0  # pixels, as the simulated session asks of its random boards
_HAND_Z_COS = 0.5  # hand z within 60 degrees of the wrist-to-hand direction
_STRETCHED = 0.85  # home's hand beyond this share of the arm's reach is stretched out
_BEYOND_FOOTPRINT = 0.35  # m of hand beyond the footprint at home


@dataclass(frozen=True)
class Finding:
    """One mistake found: a stable ``code`` and the message in words."""

    code: str
    message: str


@dataclass
class RobotCheck:
    """What :func:`check_robot` found (see the module docstring)."""

    chain: list[tuple[str, str, str, str]] = field(default_factory=list)
    """Arm joints in ``theta`` order: (name, URDF type, limits, home)."""
    frames: list[tuple[str, str, str]] = field(default_factory=list)
    """(role, frame name, ``T_base_frame`` at home in words)."""
    locked: list[tuple[str, str]] = field(default_factory=list)
    """(joint, value): every locked 1-dof joint, ``neutral`` when the spec gives none."""
    findings: list[Finding] = field(default_factory=list)

    @property
    def codes(self) -> list[str]:
        return [f.code for f in self.findings]


def check_board(robot: MobileManipulator) -> Points3:
    """The corners ``(4, 3)`` of the :data:`BOARD` the camera check looks for (base frame)."""
    w, h, ahead, z = BOARD
    return np.array(
        [
            [ahead, 0.5 * w, z + 0.5 * h],
            [ahead, -0.5 * w, z + 0.5 * h],
            [ahead, -0.5 * w, z - 0.5 * h],
            [ahead, 0.5 * w, z - 0.5 * h],
        ]
    )


def check_robot(robot: MobileManipulator, intrinsics: CameraIntrinsics | None = None) -> RobotCheck:
    """The chain, the frames at home and the findings of ``robot`` (module docstring)."""
    out = RobotCheck()
    home = robot.neutral_arm()
    _chain(robot, home, out)
    _frames(robot, home, out)
    _locked(robot, out)
    if not robot.spec.home:
        out.findings.append(
            Finding(
                "no_home",
                "the spec gives no 'home': the arm rests with every joint at 0 (clamped into "
                "its limits), which is rarely a posture to drive with; give 'home'",
            )
        )
    out.findings += _hand_axes(robot, home)
    view = _camera_view(robot, home, intrinsics or CameraIntrinsics())
    if view is not None:
        out.findings.append(view)
    out.findings += _head_joints(robot)
    pairs = self_collisions(robot, home)
    if pairs:
        shown = ", ".join(f"{a} vs {b}" for a, b in pairs[:4])
        more = f" and {len(pairs) - 4} more" if len(pairs) > 4 else ""
        out.findings.append(Finding("self_collision", f"home is in self-collision: {shown}{more}"))
    out.findings += _home_reach(robot, home)
    return out


def _fmt_pose(T: FloatArray) -> str:
    rpy = pin.rpy.matrixToRpy(T[:3, :3])
    x, y, z = T[:3, 3]
    return f"xyz ({x:.3f}, {y:.3f}, {z:.3f}) m, rpy ({rpy[0]:.3f}, {rpy[1]:.3f}, {rpy[2]:.3f}) rad"


def _chain(robot: MobileManipulator, home: FloatArray, out: RobotCheck) -> None:
    full = robot.full_model
    for k, name in enumerate(robot.arm_joint_names):
        kind = urdf_joint_type(full.joints[full.getJointId(name)])
        lo, hi = robot.lower[k], robot.upper[k]
        if kind == "continuous" and name not in robot.spec.joint_limits:
            lim = f"none in the URDF (imfurn: [{lo:.3f}, {hi:.3f}])"
        else:
            lim = f"[{lo:.3f}, {hi:.3f}]"
        out.chain.append((name, kind, lim, f"{home[k]:.3f}"))


def _frames(robot: MobileManipulator, home: FloatArray, out: RobotCheck) -> None:
    for role, fname in (
        ("hand", robot.ee_frame),
        ("camera", robot.camera_frame),
        ("laser", robot.laser_frame),
    ):
        if fname is None:
            out.frames.append((role, "-", "none named"))
            continue
        out.frames.append((role, fname, _fmt_pose(robot.frame_pose_base(home, fname))))


def _locked(robot: MobileManipulator, out: RobotCheck) -> None:
    full, spec = robot.full_model, robot.spec
    arm = set(robot.arm_joint_names)
    for jid in range(1, full.njoints):
        name = full.names[jid]
        if name in arm or full.joints[jid].nv != 1:
            continue
        value = spec.locked_joints.get(name)
        out.locked.append((name, "neutral (0)" if value is None else f"{value:g}"))


def _hand_axes(robot: MobileManipulator, home: FloatArray) -> list[Finding]:
    """``hand_z``: the hand's z against the direction from the wrist (the last arm joint whose
    origin is at least 1 cm from the hand) to the hand; ``hand_x``: the fingers' spread."""
    T_hand = robot.hand_pose_base(home)
    m, data, found = robot.model, robot.data, []
    p_hand = T_hand[:3, 3]
    pin.forwardKinematics(m, data, robot.model_configuration(home))
    ids = sorted(m.getJointId(n) for n in robot.arm_joint_names)
    wrist = None
    for jid in reversed(ids):
        p = data.oMi[jid].translation
        if np.linalg.norm(p_hand - p) > 0.01:
            wrist = (m.names[jid], p.copy())
            break
    if wrist is not None:
        d = p_hand - wrist[1]
        c = float(T_hand[:3, 2] @ d / np.linalg.norm(d))
        if c < _HAND_Z_COS:
            found.append(
                Finding(
                    "hand_z",
                    f"the hand frame {robot.ee_frame!r}'s z (the approach) points "
                    f"{math.degrees(math.acos(max(-1.0, min(1.0, c)))):.0f} deg away from the "
                    f"direction from the wrist ({wrist[0]}) to the hand: imfurn's hand frame "
                    "has z out of the fingers, x the closing direction (docs/robots.md); add "
                    "a frame in 'extra_frames' with that convention",
                )
            )
    fingers = _finger_points(robot, home)
    if len(fingers) >= 2:
        local = (fingers - p_hand) @ T_hand[:3, :3]  # hand axes
        spread = local.max(axis=0) - local.min(axis=0)
        if spread[0] < max(spread[1], 1e-3):
            found.append(
                Finding(
                    "hand_x",
                    f"the fingers spread {spread[1] * 100:.1f} cm along the hand's y but "
                    f"{spread[0] * 100:.1f} cm along its x: x must be the closing direction "
                    "(turn the hand frame about its z)",
                )
            )
    return found


def _finger_points(robot: MobileManipulator, home: FloatArray) -> FloatArray:
    """The gripper joints' child links' origins (base frame) at home, spec values locked."""
    if not robot.gripper_joint_names:
        return np.zeros((0, 3))
    full = robot.full_model
    data = full.createData()
    pin.forwardKinematics(full, data, robot.full_configuration(home))
    pts = [data.oMi[full.getJointId(n)].translation.copy() for n in robot.gripper_joint_names]
    return np.array(pts)


def _camera_view(robot: MobileManipulator, home: FloatArray, k: CameraIntrinsics) -> Finding | None:
    """``camera_view`` when the camera at home does not see every corner of the board."""
    if robot.camera_frame is None:
        return None
    T_base_camera = robot.frame_pose_base(home, robot.camera_frame)
    corners = check_board(robot)
    p = (corners - T_base_camera[:3, 3]) @ T_base_camera[:3, :3]  # camera frame
    uv = project(p, k.K)
    inside = (
        (p[:, 2] > 0.05)
        & (uv[:, 0] >= _IMAGE_MARGIN)
        & (uv[:, 0] <= k.width - 1 - _IMAGE_MARGIN)
        & (uv[:, 1] >= _IMAGE_MARGIN)
        & (uv[:, 1] <= k.height - 1 - _IMAGE_MARGIN)
    )
    if inside.all():
        return None
    w, h, ahead, z = BOARD
    look = T_base_camera[:3, 2]
    pitch = math.degrees(math.asin(max(-1.0, min(1.0, -float(look[2]))))) + 0.0
    looks = (
        f"{pitch:.0f} deg below level"
        if pitch >= 0.5
        else (f"{-pitch:.0f} deg above level" if pitch <= -0.5 else "level")
    )
    tilt = _locked_revolute_above(robot, robot.camera_frame)
    hint = (
        f"; lock the head's tilt lower in 'locked_joints' (e.g. {', '.join(tilt)})" if tilt else ""
    )
    return Finding(
        "camera_view",
        f"from home the camera {robot.camera_frame!r} does not see a {w:.2f} x {h:.2f} m board "
        f"{ahead:.2f} m ahead at {z:.2f} m height ({int((~inside).sum())} of 4 corners out of "
        f"the image; the camera looks {looks}){hint}",
    )


def _head_joints(robot: MobileManipulator) -> list[Finding]:
    """``head_joints`` that the camera does not hang from (turning them would not turn it)."""
    names = robot.spec.head_joints
    if not names:
        return []
    above = set(_locked_above(robot, robot.camera_frame)) if robot.camera_frame else set()
    return [
        Finding(
            "head_joints",
            f"head joint {name!r} does not move the camera "
            f"{robot.camera_frame or '(none named)'!r}: it is not between the base and the "
            "camera frame, so turning it cannot bring the furniture into view",
        )
        for name in names
        if name not in above
    ]


def _locked_above(robot: MobileManipulator, frame: str) -> list[str]:
    """Every locked joint between the base and ``frame``, nearest the frame first."""
    full = robot.full_model
    if not full.existFrame(frame):  # an extra frame: use its parent's chain
        frame = robot.spec.extra_frames[frame].parent
        if not full.existFrame(frame):
            return []
    jid = full.frames[full.getFrameId(frame)].parentJoint
    names = []
    arm = set(robot.arm_joint_names)
    while jid > 0:
        if full.names[jid] not in arm:
            names.append(full.names[jid])
        jid = full.parents[jid]
    return names


def _locked_revolute_above(robot: MobileManipulator, frame: str) -> list[str]:
    """The locked revolute joints between the base and ``frame`` (a head's pan and tilt)."""
    full = robot.full_model
    return [
        n
        for n in _locked_above(robot, frame)
        if urdf_joint_type(full.joints[full.getJointId(n)]) == "revolute"
    ]


def self_collisions(robot: MobileManipulator, theta: FloatArray) -> list[tuple[str, str]]:
    """Pairs of links ``(a, b)`` whose URDF collision shapes intersect at arm angles ``theta``
    (locked joints at their spec values).  Left out: pairs an SRDF beside the URDF disables,
    pairs on the same or on adjacent joints, and pairs within the hand (the last arm joint and
    below it: a gripper's parts touch by design).  Safety volumes (names with
    ``safety``) are not the robot's shape and are left out."""
    full = robot.full_model
    path = robot.spec.urdf_path()
    geom = robot.collision_geometry()
    geom.addAllCollisionPairs()
    srdf = _srdf_for(path)
    if srdf is not None:
        pin.removeCollisionPairs(full, geom, str(srdf))
    objs = geom.geometryObjects
    last = max(full.getJointId(n) for n in robot.arm_joint_names)

    def in_hand(j: int) -> bool:  # on the last arm joint or below it: palm and fingers
        while j > 0 and j != last:
            j = full.parents[j]
        return j == last

    keep = []
    for k, cp in enumerate(geom.collisionPairs):
        a, b = objs[cp.first].parentJoint, objs[cp.second].parentJoint
        if a == b or full.parents[a] == b or full.parents[b] == a or in_hand(a) and in_hand(b):
            continue
        keep.append(k)
    data, gdata = full.createData(), geom.createData()
    q = robot.full_configuration(theta)
    pin.updateGeometryPlacements(full, data, geom, gdata, q)
    hits: list[tuple[str, str]] = []
    for k in keep:
        cp = geom.collisionPairs[k]
        if pin.computeCollision(geom, gdata, k):
            pair = tuple(
                sorted(
                    (
                        str(full.frames[objs[cp.first].parentFrame].name),
                        str(full.frames[objs[cp.second].parentFrame].name),
                    )
                )
            )
            if pair not in hits:
                hits.append(pair)  # type: ignore[arg-type]
    return hits


def _srdf_for(urdf: Path) -> Path | None:
    """An SRDF beside the URDF: same stem in the folder or in a sibling ``srdf`` folder."""
    for cand in (
        urdf.with_suffix(".srdf"),
        urdf.parent.parent / "srdf" / f"{urdf.stem}.srdf",
    ):
        if cand.is_file():
            return cand
    return None


def _home_reach(robot: MobileManipulator, home: FloatArray) -> list[Finding]:
    """``home_reach``: the hand at home stretched out or far beyond the footprint."""
    shoulder, reach = arm_reach(robot)
    p = robot.hand_pose_base(home)[:3, 3]
    found = []
    share = float(np.linalg.norm(p - shoulder)) / reach
    if share > _STRETCHED:
        found.append(
            Finding(
                "home_reach",
                f"home stretches the arm out: the hand is {share:.0%} of the arm's reach from "
                "the shoulder; fold it so that the robot can drive up to furniture",
            )
        )
    beyond = float(np.hypot(p[0], p[1])) - robot.footprint_radius
    if beyond > _BEYOND_FOOTPRINT:
        found.append(
            Finding(
                "home_reach",
                f"home holds the hand {beyond:.2f} m beyond the base's footprint "
                f"(footprint_radius {robot.footprint_radius:g} m); fold the arm in",
            )
        )
    return found
