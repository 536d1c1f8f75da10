"""How a robot's hand yields and how hard its grip holds: the :class:`Compliance` of a RobotSpec.

In: a spec's ``compliance`` mapping (SI units).  Out: a validated :class:`Compliance`.  The arm
is taken to run a Cartesian impedance controller about the hand frame: the force the hand
exerts is ``f = K (x_commanded - x_actual)`` (world frame, N) and the torque
``tau = K_rot * log(R_commanded R_actual^T)`` (N·m).  The grip holds the handle while the force
through it stays within ``grip_force`` and the torque about axes other than the handle's bar
within ``grip_torque``.  See docs/control.md for the model and where the defaults come from.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

__all__ = ["Compliance"]


class Compliance(BaseModel):
    """Cartesian impedance of the hand and the limits of its grip (SI units).

    The defaults are those of a light mobile manipulator's arm in impedance mode (2000 N/m,
    100 N·m/rad, as typical defaults of 7-dof torque-controlled arms' Cartesian impedance
    controllers run soft for contact tasks) with a parallel gripper that holds a handle bar
    up to about 20 N before it slips.  Measure them on the robot and set them in its spec.
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    stiffness: float = Field(2000.0, gt=0, description="Translational stiffness K (N/m).")
    rot_stiffness: float = Field(100.0, gt=0, description="Rotational stiffness K_rot (N·m/rad).")
    damping_ratio: float = Field(
        0.7,
        ge=0,
        description="Damping ratio of the impedance (the quasi-static simulation does not use "
        "it; a real controller does).",
    )
    grip_force: float = Field(
        20.0, gt=0, description="Largest force through the grip before the handle slips (N)."
    )
    grip_torque: float = Field(
        3.0,
        gt=0,
        description="Largest torque about the grip (about axes other than a bar handle's) "
        "before the handle slips (N·m).",
    )
    wrist_ft: bool = Field(
        False,
        description="The wrist has a force-torque sensor (else the force is estimated "
        "from the impedance: commanded minus measured).",
    )
    ft_noise: float = Field(
        0.3, ge=0, description="Force sensing noise (N, standard deviation) of a wrist sensor."
    )
