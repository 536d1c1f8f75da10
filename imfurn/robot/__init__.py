"""The robot: its description and its whole-body kinematics.

In: a :class:`RobotSpec` (a small JSON or TOML file next to a URDF, :mod:`imfurn.robot.spec`).
Out: a :class:`MobileManipulator` (:mod:`imfurn.robot.manipulator`) giving poses ``T_world_*``
and ``T_base_*`` and Jacobians in **world** axes for ``q = (x, y, phi, theta)``, with the base's
motion model (:mod:`imfurn.robot.base`).  Frames, ``q`` and the paper's eq. 2 are described in
docs/architecture.md.
"""

from imfurn.robot.base import BASES, Base, DiffDrive, Fixed, Omni
from imfurn.robot.compliance import Compliance
from imfurn.robot.manipulator import MobileManipulator
from imfurn.robot.spec import _PACKAGE_DIR as _PACKAGE_DIR  # the imfurn package's folder
from imfurn.robot.spec import (
    BUNDLED_SPEC,
    ERD_PREFIX,
    PACKAGE_PREFIX,
    FrameMount,
    RobotSpec,
    bundled_robot_spec,
    example_robot_data_dir,
    resolve_urdf,
)
from imfurn.robot.spec import MAX_SPEC_BYTES as MAX_SPEC_BYTES
from imfurn.robot.spec import MAX_URDF_BYTES as MAX_URDF_BYTES

__all__ = [
    "BUNDLED_SPEC",
    "BASES",
    "Base",
    "Compliance",
    "DiffDrive",
    "Fixed",
    "Omni",
    "ERD_PREFIX",
    "PACKAGE_PREFIX",
    "FrameMount",
    "MobileManipulator",
    "RobotSpec",
    "bundled_robot_spec",
    "example_robot_data_dir",
    "resolve_urdf",
]
