"""How sure the IM-model is: covariances of what the robot uses to open, in the furniture frame.

Each covariance describes the error of the model against the scene as the robot saw it at the
start of teaching (the scan and the before image): the fit's own noise, and the odometry's
heading drift during teaching that the second scan did not remove.  Frame ``furniture``: z up,
x the board's outward normal.

* ``axis``: a prismatic kind's direction, as (yaw about z, pitch about the horizontal normal
  to it) in rad²;
* ``hinge``: a revolute kind's hinge, the point of its axis nearest the grasp, in the plane
  normal to the axis (two directions ``hinge_basis``, m²); ``radius`` its variance (m²);
* ``grasp``: the grasp point with the furniture closed (m², x y z);
* ``heading_sd``: the odometry's heading standard deviation (rad) over the handling phase.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, field_validator

from imfurn.models.fields import Basis2, Cov2, Cov3, _Model

__all__ = ["ModelUncertainty"]


def _covariance(v: np.ndarray) -> np.ndarray:
    if not np.allclose(v, v.T, atol=1e-12 + 1e-6 * float(np.abs(v).max())):
        raise ValueError("a covariance must be symmetric")
    if np.linalg.eigvalsh(0.5 * (v + v.T)).min() < -1e-12:
        raise ValueError("a covariance must be positive semi-definite")
    return 0.5 * (v + v.T)


class ModelUncertainty(_Model):
    """Covariances of the model's articulation and grasp (see the module docstring)."""

    frame: Literal["furniture"] = "furniture"
    method: Literal["jacobian"] = Field(
        "jacobian",
        description="the fit's Gauss-Newton covariance at the optimum, noise from its "
        "residuals, widened for their correlation, plus the heading drift left",
    )
    axis: Cov2 | None = Field(None, description="prismatic: (yaw, pitch) of the axis, rad²")
    hinge: Cov2 | None = Field(None, description="revolute: hinge point in hinge_basis, m²")
    hinge_basis: Basis2 | None = Field(
        None, description="revolute: rows = the two furniture-frame directions (x, y) of hinge"
    )
    radius: float | None = Field(None, ge=0, description="revolute: radius variance, m²")
    grasp: Cov3 = Field(description="grasp point with the furniture closed, m²")
    heading_sd: float = Field(0.0, ge=0, description="odometry heading sd over handling, rad")

    @field_validator("axis", "hinge", "grasp")
    @classmethod
    def _psd(cls, v: np.ndarray | None) -> np.ndarray | None:
        return None if v is None else _covariance(v)

    def sd(self, name: str) -> np.ndarray:
        """Standard deviations (square roots of the diagonal) of covariance ``name``."""
        cov = getattr(self, name)
        return np.sqrt(np.diag(np.atleast_2d(cov)))
