"""Export an IM-model's furniture as URDF: a carcass, a board link and one joint.

In: an :class:`~imfurn.models.IMModel` and its kind's board motion ``D(q)``.  Out: URDF text
whose root link ``furniture`` is the model's furniture frame; the joint is read off ``D(q)``,
not off the kind's name, and checked to reproduce it within 0.1 mm / 0.01°.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from imfurn.errors import InputError
from imfurn.geometry import invert, rigid_problem, unit
from imfurn.models import IMModel, check_kind_name
from imfurn.plugin.registry import KindRegistry, default_registry

__all__ = ["ExportError", "URDFJoint", "joint_from_motion", "to_urdf"]

#: board size (m) assumed when the model has no measured board
NOMINAL_BOARD = (0.40, 0.30)
BOARD_THICKNESS = 0.02
CARCASS_DEPTH = 0.40
_CHECK_POS = 1e-4  # m
_CHECK_ROT = np.radians(0.01)
#: characters XML 1.0 cannot hold (control characters) or UTF-8 cannot encode (lone
#: surrogates, from undecodable command-line bytes): refused in the robot name
_NOT_XML = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ud800-\udfff\ufffe\uffff]")
_MAX_NAME = 200


class ExportError(InputError):
    """The model's motion cannot be written as the asked format (e.g. no single URDF joint)."""


@dataclass(frozen=True)
class URDFJoint:
    """One URDF joint in the furniture frame: ``type`` ("prismatic" | "revolute"), a point on
    its axis (``origin``, m), the unit ``axis`` and the limits (m or rad)."""

    type: str
    origin: np.ndarray
    axis: np.ndarray
    lower: float
    upper: float

    def motion(self, q: float) -> np.ndarray:
        """``D(q)`` that this joint makes, in the furniture frame."""
        from imfurn.geometry import prismatic_motion, revolute_motion

        if self.type == "prismatic":
            return prismatic_motion(self.axis, q)
        return revolute_motion(self.axis, self.origin, q)


def _rotation_angle(R: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))


def joint_from_motion(model: IMModel, registry: KindRegistry | None = None) -> URDFJoint:
    """The single joint that makes the model's board motion over its taught range."""
    reg = registry or default_registry()
    art = model.articulation
    lo, hi = (float(v) for v in art.q_range)
    if not hi > lo:
        raise ExportError(f"the taught range {art.q_range} is empty", field="articulation.q_range")
    q_ref = hi if abs(hi) >= abs(lo) else lo
    D_ref = _rigid_motion(reg, art, q_ref)
    angle = _rotation_angle(D_ref[:3, :3])
    if angle < 1e-6:
        joint = _prismatic_joint(D_ref, q_ref, lo, hi)
    else:
        joint = _revolute_joint(D_ref, angle, q_ref, lo, hi)
    for q in np.linspace(lo, hi, 9):
        _check_joint(joint, reg, art, float(q))
    if joint.type != art.joint_type:
        raise ExportError(
            f"the {art.kind} board's motion is a {joint.type} joint but the model says "
            f"{art.joint_type}; the model does not belong to this kind",
            field="articulation.joint_type",
        )
    return joint


def _prismatic_joint(D_ref: np.ndarray, q_ref: float, lo: float, hi: float) -> URDFJoint:
    """The translation ``D_ref`` at ``q_ref`` as a prismatic joint: the direction per unit q,
    which must move the board 1 m per unit."""
    step = D_ref[:3, 3] / q_ref
    direction = unit(step)
    scale = float(np.linalg.norm(step))
    if abs(scale - 1.0) > 1e-6:
        raise ExportError(
            f"the board moves {scale:.3f} m per unit of q; URDF prismatic joints move 1",
            field="articulation",
        )
    return URDFJoint("prismatic", np.zeros(3), direction, lo, hi)


def _revolute_joint(
    D_ref: np.ndarray, angle: float, q_ref: float, lo: float, hi: float
) -> URDFJoint:
    """The rotation ``D_ref`` (by ``angle``) at ``q_ref`` as a revolute joint: the axis from the
    rotation, a point on it from the fixed points of ``D_ref``; 1 rad per unit q."""
    R, t = D_ref[:3, :3], D_ref[:3, 3]
    axis = unit(np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]))
    if abs(angle - abs(q_ref)) > 1e-6:
        raise ExportError(
            f"the board turns {np.degrees(angle):.2f}° at q = {q_ref:.4f}; URDF revolute "
            "joints turn 1 rad per unit q",
            field="articulation",
        )
    if q_ref < 0:
        axis = -axis
    # points p with D p = p: (I - R) p = t, least squares (the axis direction is free)
    p, *_ = np.linalg.lstsq(np.eye(3) - R, t, rcond=None)
    p = p - (p @ axis) * axis  # the point of the axis closest to the furniture origin
    return URDFJoint("revolute", p, axis, lo, hi)


def _check_joint(joint: URDFJoint, reg: KindRegistry, art: object, q: float) -> None:
    """ExportError unless ``joint`` makes the plugin's ``D(q)`` within 0.1 mm / 0.01°."""
    T_joint_plugin = invert(joint.motion(q)) @ _rigid_motion(reg, art, q)
    off = float(np.linalg.norm(T_joint_plugin[:3, 3]))
    if off > _CHECK_POS or _rotation_angle(T_joint_plugin[:3, :3]) > _CHECK_ROT:
        kind = getattr(art, "kind", "?")
        raise ExportError(
            f"the {kind} board's motion is not a single "
            f"{joint.type} joint (off by {off * 1000:.2f} mm at "
            f"q = {q:.3f}); URDF cannot express it",
            field="articulation",
        )


def _rigid_motion(reg: KindRegistry, art: object, q: float) -> np.ndarray:
    """The plugin's ``D(q)``, refused unless it is a rigid transform (a URDF joint is)."""
    D = np.asarray(reg.board_motion(art, q), dtype=np.float64)  # type: ignore[arg-type]
    why = rigid_problem(D)
    if why is not None:
        kind = getattr(art, "kind", "?")
        raise ExportError(
            f"the {kind} plugin's board motion at q = {q:.6g} is not a rigid transform ({why}); "
            "a URDF joint moves the board rigidly",
            field="articulation",
        )
    return D


def _fmt(v: np.ndarray | float, digits: int = 9) -> str:
    a = np.atleast_1d(np.asarray(v, dtype=np.float64))
    if not np.all(np.isfinite(a)):  # a URDF reader would take "inf" or fail on "nan"
        raise ExportError(f"the URDF would hold a non-finite number ({a.tolist()})", field="model")
    return " ".join(f"{float(x):.{digits}g}" for x in a)


def _check_model(model: IMModel, name: str) -> None:
    """Refuse what would not make a valid URDF, also for a model changed after validation."""
    try:
        check_kind_name(model.kind)
    except ValueError as exc:
        raise ExportError(str(exc), field="kind") from None
    if model.articulation.kind != model.kind:
        raise ExportError(
            f"the model's kind {model.kind!r} differs from articulation.kind "
            f"{model.articulation.kind!r}",
            field="articulation.kind",
        )
    if not name or len(name) > _MAX_NAME or _NOT_XML.search(name):
        raise ExportError(
            f"the robot name must be 1 to {_MAX_NAME} characters without control characters",
            field="name",
        )


def board_box(model: IMModel) -> tuple[np.ndarray, np.ndarray]:
    """(centre, size) of the board as a box in the furniture frame at ``q = 0``."""
    b = model.board
    if b.corners is not None and len(b.corners) >= 4:
        C = np.asarray(b.corners, dtype=np.float64)
        if not np.all(np.isfinite(C)):
            raise ExportError("the board's corners hold non-finite numbers", field="board.corners")
        lo, hi = C.min(axis=0), C.max(axis=0)
        centre = 0.5 * (lo + hi)
        size = np.maximum(hi - lo, BOARD_THICKNESS)
        centre[0] -= BOARD_THICKNESS / 2  # the corners are on the outer face
        size[0] = BOARD_THICKNESS
        return centre, size
    w, h = (b.width, b.height) if b.width and b.height else NOMINAL_BOARD
    # the grasp is at the furniture origin, a few cm in front of the board's face
    return np.array([-0.04 - BOARD_THICKNESS / 2, 0.0, 0.0]), np.array([BOARD_THICKNESS, w, h])


def to_urdf(
    model: IMModel, *, name: str = "furniture", registry: KindRegistry | None = None
) -> str:
    """The URDF text of the model's furniture (see the module docstring)."""
    _check_model(model, name)
    joint = joint_from_motion(model, registry)
    centre, size = board_box(model)
    carcass_centre = centre - np.array([BOARD_THICKNESS / 2 + CARCASS_DEPTH / 2, 0.0, 0.0])
    carcass_size = np.array([CARCASS_DEPTH, size[1] + 0.04, size[2] + 0.04])
    # the board link's frame is the joint frame (on the axis); its geometry is offset back
    board_xyz = centre - joint.origin
    mass = 1000.0 * float(np.prod(size)) * 0.6  # wood, for simulators that want inertia
    inertia = (
        mass
        / 12.0
        * np.array(
            [size[1] ** 2 + size[2] ** 2, size[0] ** 2 + size[2] ** 2, size[0] ** 2 + size[1] ** 2]
        )
    )
    effort, velocity = (100.0, 0.5) if joint.type == "prismatic" else (50.0, 1.0)

    def origin(parent: ET.Element, xyz: np.ndarray | str) -> None:
        ET.SubElement(parent, "origin", xyz=xyz if isinstance(xyz, str) else _fmt(xyz), rpy="0 0 0")

    def box(link: ET.Element, xyz: np.ndarray, sz: np.ndarray) -> None:
        for tag in ("visual", "collision"):
            el = ET.SubElement(link, tag)
            origin(el, xyz)
            ET.SubElement(ET.SubElement(el, "geometry"), "box", size=_fmt(sz))

    robot = ET.Element("robot", name=name)
    note = (
        f" imfurn export: {model.kind} ({joint.type}), furniture frame = root link; "
        f"taught range {_fmt(joint.lower, 6)} .. {_fmt(joint.upper, 6)} "
    )
    robot.append(ET.Comment(note.replace("--", "- -")))
    ET.SubElement(robot, "link", name="furniture")
    fixed = ET.SubElement(robot, "joint", name="carcass_fixed", type="fixed")
    ET.SubElement(fixed, "parent", link="furniture")
    ET.SubElement(fixed, "child", link="carcass")
    origin(fixed, "0 0 0")
    box(ET.SubElement(robot, "link", name="carcass"), carcass_centre, carcass_size)
    moving = ET.SubElement(robot, "joint", name=f"{model.kind}_joint", type=joint.type)
    ET.SubElement(moving, "parent", link="carcass")
    ET.SubElement(moving, "child", link="board")
    origin(moving, joint.origin)
    ET.SubElement(moving, "axis", xyz=_fmt(joint.axis))
    ET.SubElement(
        moving,
        "limit",
        lower=_fmt(joint.lower),
        upper=_fmt(joint.upper),
        effort=_fmt(effort),
        velocity=_fmt(velocity),
    )
    board = ET.SubElement(robot, "link", name="board")
    box(board, board_xyz, size)
    inertial = ET.SubElement(board, "inertial")
    origin(inertial, board_xyz)
    ET.SubElement(inertial, "mass", value=_fmt(mass, 6))
    ixx, iyy, izz = (_fmt(v, 6) for v in inertia)
    ET.SubElement(inertial, "inertia", ixx=ixx, ixy="0", ixz="0", iyy=iyy, iyz="0", izz=izz)
    ET.indent(robot, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
