"""What one simulated teaching leaves behind: the robot's log and the ground truth.

In: the :class:`~imfurn.sim.teacher.recorder.Recorder`'s true samples.  Out: the
:class:`~imfurn.models.TeachLog` as the robot's sensors read it (encoder, gripper and clock noise;
odometry ``(x, y, phi)`` in the ``teach`` frame) and the :class:`TeachTruth` (``world`` frame).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from imfurn._types import Config, FloatArray, Pose, Poses
from imfurn.errors import InputError
from imfurn.geometry import invert, planar_pose
from imfurn.models import Articulation, Phases, TeachLog, TeachSample
from imfurn.robot import MobileManipulator
from imfurn.sim.furniture import Furniture, FurnitureSpec
from imfurn.sim.teacher.recorder import Recorder
from imfurn.sim.teacher.style import TeacherStyle

__all__ = ["TeachTruth", "log_and_truth", "phases_from_labels"]


@dataclass(frozen=True, eq=False)
class TeachTruth:
    """Ground truth of one simulated teaching (WORLD frame unless said otherwise).

    * ``q`` (N, 3 + n): true configurations ``(x, y, phi, theta)`` per sample;
    * ``T_world_base``, ``T_world_hand`` (N, 4, 4): true base and hand poses per sample (the hand
      by forward kinematics of ``q``); ``T_world_handle`` (N, 4, 4) the grasp frame on the handle
      (furniture ``H`` frame) at the furniture's joint coordinate of that sample;
    * ``furniture_q`` (N,): the furniture's joint coordinate; ``gripper`` (N,): true opening (m);
    * ``labels`` (N,) phase index 0..4 and ``phases`` the same as ranges;
    * ``T_world_odom``: pose of the ``teach`` (odometry) frame in the world (the recorded
      odometry is ``T_teach_base`` and drifts from ``inv(T_world_odom) @ T_world_base``);
    * ``articulation_board`` in the board frame (what the kind's plugin gave, full range) and
      ``articulation_world`` in the world with ``q_range = (0, opening)``, the taught range;
    * ``opening``: the joint coordinate reached (m or rad; less than ``requested_opening``
      when the robot could not follow further); ``base_path`` (M, 3): true base poses at
      every integration step; ``T_board_hand``: the nominal hand pose on the handle in the
      board frame.
    """

    q: FloatArray
    T_world_base: Poses
    T_world_hand: Poses
    T_world_handle: Poses
    furniture_q: FloatArray
    gripper: FloatArray
    labels: np.ndarray
    phases: Phases
    T_world_odom: Pose
    furniture: FurnitureSpec
    articulation_board: Articulation
    articulation_world: Articulation
    opening: float
    base_path: FloatArray
    T_board_hand: Pose
    times: FloatArray = field(default_factory=lambda: np.zeros(0))
    requested_opening: float = 0.0

    @property
    def n_samples(self) -> int:
        return int(len(self.labels))


def phases_from_labels(labels: np.ndarray) -> Phases:
    """:class:`Phases` from per-sample phase indices 0..4 (which must be non-decreasing)."""
    lab = np.asarray(labels, dtype=np.int64)
    if np.any(np.diff(lab) < 0):
        raise InputError("phase labels must be non-decreasing", field="labels")
    bounds = np.searchsorted(lab, np.arange(6), side="left")
    rng = [(int(bounds[k]), int(bounds[k + 1])) for k in range(5)]
    return Phases(
        approach=rng[0], insert=rng[1], handle=rng[2], release=rng[3], **{"return": rng[4]}
    )


def _read_log(
    robot: MobileManipulator,
    rec: Recorder,
    style: TeacherStyle,
    period: float,
    robot_ref: str | None,
) -> tuple[TeachLog, FloatArray]:
    """The log as the robot's sensors read the true samples, and the sample times (s)."""
    rng = rec.rng
    q = np.array(rec.q)
    n = len(q)
    theta_meas = q[:, 3:] + rng.normal(0.0, style.encoder_sigma, q[:, 3:].shape)
    theta_meas = np.clip(theta_meas, robot.lower, robot.upper)
    g_true = np.array(rec.gripper)
    g_meas = np.maximum(g_true + rng.normal(0.0, style.gripper_sigma, n), 0.0)
    jitter = np.clip(rng.normal(0.0, style.time_jitter, n), -0.2 * period, 0.2 * period)
    times = np.arange(n) * period + jitter
    times[0] = 0.0
    odom = np.array(rec.odom_rec)
    names = robot.arm_joint_names
    samples = [
        TeachSample(
            t=float(times[i]),
            x=float(odom[i, 0]),
            y=float(odom[i, 1]),
            phi=float(odom[i, 2]),
            joints=dict(zip(names, theta_meas[i].tolist(), strict=True)),
            gripper=float(g_meas[i]),
        )
        for i in range(n)
    ]
    log = TeachLog(robot=robot_ref or robot.spec.source, period=period, samples=samples)
    return log, times


def log_and_truth(
    robot: MobileManipulator,
    rec: Recorder,
    furniture: Furniture,
    articulation: Articulation,
    style: TeacherStyle,
    period: float,
    T_board_hand: Pose,
    robot_ref: str | None,
) -> tuple[TeachLog, TeachTruth]:
    """The recorded :class:`TeachLog` and the :class:`TeachTruth` of a finished teaching."""
    log, times = _read_log(robot, rec, style, period, robot_ref)
    q: Config = np.array(rec.q)
    labels = np.array(rec.labels, dtype=np.int64)
    odom = np.array(rec.odom_rec)
    fq = np.array(rec.furniture_q)
    opening = float(fq.max())
    art_w = articulation.transformed(furniture.T_world_furniture, "world").model_copy(
        update={"q_range": (0.0, opening)}
    )
    truth = TeachTruth(
        q=q,
        T_world_base=np.array([planar_pose(*b) for b in q[:, :3]]),
        T_world_hand=np.array([robot.hand_pose(qi) for qi in q]),
        T_world_handle=np.array(rec.handle_T),
        furniture_q=fq,
        gripper=np.array(rec.gripper),
        labels=labels,
        phases=phases_from_labels(labels),
        T_world_odom=planar_pose(*q[0, :3]) @ invert(planar_pose(*odom[0])),
        furniture=furniture.spec,
        articulation_board=articulation,
        articulation_world=art_w,
        opening=opening,
        base_path=np.array(rec.path),
        T_board_hand=T_board_hand,
        times=times,
    )
    return log, truth
