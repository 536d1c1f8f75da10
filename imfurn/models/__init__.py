"""Data models of imfurn (pydantic v2): what crosses the public API and what goes to disk.

In: Python values or parsed JSON.  Out: validated models, NumPy arrays in Python and nested
lists in JSON, SI units, poses ``T_a_b`` (4x4, the pose of b in a) between the frames of
:data:`imfurn._types.Frame`; every file format is versioned by :data:`SCHEMA_VERSION`.  The
modules hold one idea each: :mod:`~imfurn.models.fields` (shared checks and array fields),
:mod:`~imfurn.models.articulation`, :mod:`~imfurn.models.teaching`,
:mod:`~imfurn.models.trajectory`, :mod:`~imfurn.models.board`, :mod:`~imfurn.models.im_model`.
"""

from imfurn.models.articulation import Articulation, BoardGeometry, KindInfo
from imfurn.models.board import BoardCandidate, FrontBoardModel
from imfurn.models.fields import (
    MAX_APPEARANCE_CHARS,
    MAX_PIXEL,
    MAX_RADIUS,
    MAX_TRAVEL,
    MAX_TURN,
    SCHEMA_VERSION,
    Points,
    Pose,
    Poses,
    Series,
    Vec3,
    check_appearance_png,
    check_kind_name,
    png_size,
)
from imfurn.models.im_model import IMModel
from imfurn.models.teaching import TeachLog, TeachSample
from imfurn.models.trajectory import PHASES, Grasp, HandTrajectory, PhaseName, Phases
from imfurn.models.uncertainty import ModelUncertainty

__all__ = [
    "ModelUncertainty",
    "MAX_APPEARANCE_CHARS",
    "MAX_PIXEL",
    "MAX_RADIUS",
    "MAX_TRAVEL",
    "MAX_TURN",
    "PHASES",
    "SCHEMA_VERSION",
    "Articulation",
    "BoardCandidate",
    "BoardGeometry",
    "FrontBoardModel",
    "Grasp",
    "HandTrajectory",
    "IMModel",
    "KindInfo",
    "PhaseName",
    "Phases",
    "Points",
    "Pose",
    "Poses",
    "Series",
    "TeachLog",
    "TeachSample",
    "Vec3",
    "check_appearance_png",
    "check_kind_name",
    "png_size",
]
