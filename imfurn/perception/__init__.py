"""Perception: the front-board model (paper section III-C/D), a teaching session in, a board out.

Scan -> triangle patches (:mod:`.patches`); before image -> segments (:mod:`.segments`) ->
quadrangles (:mod:`.quadrangles`); quadrangles cast onto the patches -> 3D rectangles in the
teach frame (:mod:`.lifting`); selection by the taught motion in the after image, furniture
frame (:mod:`.select`); the whole chain for a session (:func:`front_board`, :mod:`.board`).
A stored board found again in a new image, the furniture's pose corrected
(:func:`relocate_board`, :mod:`.relocate`).
"""

from imfurn.perception.board import appearance_patch, front_board
from imfurn.perception.lifting import Lifted, lift_quadrangles
from imfurn.perception.patches import scan_mesh
from imfurn.perception.quadrangles import (
    QuadrangleResult,
    detect_quadrangles,
    quad_iou,
    quadrangles,
)
from imfurn.perception.relocate import Relocation, relocate_board
from imfurn.perception.segments import merge_collinear, segments
from imfurn.perception.select import EdgeField, Selection, edge_field, grasp_support, select_board

__all__ = [
    "EdgeField",
    "Lifted",
    "QuadrangleResult",
    "Relocation",
    "Selection",
    "appearance_patch",
    "detect_quadrangles",
    "edge_field",
    "front_board",
    "grasp_support",
    "lift_quadrangles",
    "merge_collinear",
    "quad_iou",
    "quadrangles",
    "relocate_board",
    "scan_mesh",
    "segments",
    "select_board",
]
