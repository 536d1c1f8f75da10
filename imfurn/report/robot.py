"""A picture of a robot at its home posture: its links, the hand and camera frames and what the
camera sees (matplotlib, Agg backend; what ``imfurn robot check --out`` draws).

In: a :class:`~imfurn.robot.MobileManipulator`.  Out: a figure with a side view (x forward,
z up) and a top view (x forward, y left) in the robot's **base** frame: the joints of the URDF
as a stick figure (the arm's chain thick), the base's footprint, the hand frame's axes
(x red -- the closing direction, y green, z blue -- the approach), the camera frame's axes and
its view cone out to 1.5 m, the laser frame, and the board the camera check looks for
(:data:`imfurn.robot.check.BOARD`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from imfurn._files import atomic_write_with
from imfurn._types import FloatArray, Pose
from imfurn.camera import CameraIntrinsics
from imfurn.report.plan import check_figure_path
from imfurn.robot import MobileManipulator
from imfurn.robot.check import check_board

__all__ = ["robot_figure"]

_AXES = ((0, "tab:red"), (1, "tab:green"), (2, "tab:blue"))
_VIEWS = (
    ("side view (base frame)", 0, 2, "x forward (m)", "z up (m)"),
    ("top view (base frame)", 0, 1, "x forward (m)", "y left (m)"),
)


def _joint_points(robot: MobileManipulator, theta: FloatArray) -> tuple[FloatArray, list[int]]:
    """Origins ``(njoints, 3)`` of every joint of the full model (base frame) at ``theta``,
    and each one's parent index."""
    full = robot.full_model
    data = full.createData()
    pin.forwardKinematics(full, data, robot.full_configuration(theta))
    pts = np.array([data.oMi[j].translation for j in range(full.njoints)])
    return pts, list(full.parents)


def _cone(T: Pose, k: CameraIntrinsics, depth: float) -> FloatArray:
    """The camera's view pyramid: apex then the four image corners at ``depth`` (base frame)."""
    uv = np.array([[0.0, 0.0], [k.width, 0.0], [k.width, k.height], [0.0, k.height]])
    rays = np.column_stack(((uv[:, 0] - k.cx) / k.fx, (uv[:, 1] - k.cy) / k.fy, np.ones(4)))
    far = depth * rays @ T[:3, :3].T + T[:3, 3]
    return np.vstack((T[:3, 3], far))


def _links(ax, pts: FloatArray, parents: list[int], arm_ids: set[int], a: int, b: int) -> None:
    """The stick figure: every joint to its parent, the arm's chain thick."""
    for j in range(1, len(pts)):
        p, q = pts[parents[j]], pts[j]
        thick = j in arm_ids
        ax.plot(
            [p[a], q[a]],
            [p[b], q[b]],
            color="0.2" if thick else "0.65",
            lw=2.2 if thick else 0.8,
            zorder=2,
        )
    ids = sorted(arm_ids)
    ax.plot([pts[j][a] for j in ids], [pts[j][b] for j in ids], "o", ms=3.5, color="0.2")


def _frames(ax, frames: list[tuple[Pose, float, str]], a: int, b: int) -> None:
    """Each frame's axes (x red, y green, z blue), ``scale`` m long, and its label."""
    for T, scale, label in frames:
        for axis, colour in _AXES:
            e = T[:3, 3] + scale * T[:3, axis]
            ax.plot([T[a, 3], e[a]], [T[b, 3], e[b]], color=colour, lw=1.8, zorder=4)
        ax.annotate(
            label, (T[a, 3], T[b, 3]), xytext=(4, 4), textcoords="offset points", fontsize=7
        )


def _view(ax, T_cam: Pose | None, k: CameraIntrinsics, board: FloatArray, a: int, b: int) -> None:
    """The camera's view cone out to 1.5 m and the check's board."""
    if T_cam is not None:
        cone = _cone(T_cam, k, 1.5)
        for c in cone[1:]:
            ax.plot([cone[0][a], c[a]], [cone[0][b], c[b]], color="tab:orange", lw=0.8, zorder=1)
        ring = np.vstack((cone[1:], cone[1:2]))
        ax.plot(ring[:, a], ring[:, b], color="tab:orange", lw=0.6, alpha=0.6, zorder=1)
    loop = np.vstack((board, board[:1]))
    ax.plot(loop[:, a], loop[:, b], color="tab:brown", lw=1.5, zorder=1)


def _footprint(ax, radius: float, side: bool) -> None:
    """The base's footprint: a bar on the floor from the side, a circle from above."""
    if side:
        ax.axhline(0.0, color="0.5", lw=0.8)
        ax.plot([-radius, radius], [0.0, 0.0], color="tab:purple", lw=3, zorder=1)
        return
    ang = np.linspace(0.0, 2 * np.pi, 90)
    ax.plot(radius * np.cos(ang), radius * np.sin(ang), color="tab:purple", lw=1.0)


def robot_figure(
    robot: MobileManipulator,
    path: str | Path,
    *,
    intrinsics: CameraIntrinsics | None = None,
    dpi: int = 90,
) -> Path:
    """Draw ``robot`` at home to ``path`` (PNG unless the extension says otherwise) and return
    the path; written atomically (module docstring)."""
    out = check_figure_path(path, field="--out")
    fmt = out.suffix[1:].lower() or "png"
    from matplotlib.figure import Figure  # not pyplot: no global figure to close on failure

    k = intrinsics or CameraIntrinsics()
    home = robot.neutral_arm()
    pts, parents = _joint_points(robot, home)
    arm_ids = {robot.full_model.getJointId(n) for n in robot.arm_joint_names}
    T_cam = robot.frame_pose_base(home, robot.camera_frame) if robot.camera_frame else None
    frames = [(robot.hand_pose_base(home), 0.12, "hand")]
    if T_cam is not None:
        frames.append((T_cam, 0.10, "camera"))
    if robot.laser_frame is not None:
        frames.append((robot.frame_pose_base(home, robot.laser_frame), 0.08, "laser"))
    board = check_board(robot)
    fig = Figure(figsize=(10, 4.8))
    for ax, (title, a, b, xl, yl) in zip(fig.subplots(1, 2), _VIEWS, strict=True):
        _links(ax, pts, parents, arm_ids, a, b)
        _frames(ax, frames, a, b)
        _view(ax, T_cam, k, board, a, b)
        _footprint(ax, robot.footprint_radius, side=b == 2)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(xl, fontsize=8)
        ax.set_ylabel(yl, fontsize=8)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=7)
        ax.grid(True, lw=0.3, alpha=0.5)
    fig.suptitle(
        f"{robot.name} at home: hand x red (closing), z blue (approach); camera view cone "
        "orange; the check's board brown; footprint purple",
        fontsize=9,
    )
    fig.tight_layout()
    return atomic_write_with(out, lambda tmp: fig.savefig(tmp, dpi=dpi, format=fmt), "figure")
