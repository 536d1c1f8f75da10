"""Board rectangles + the grasp point -> how well the grasp sits on each board.

In: rectangles ``(N, 4, 3)`` TL, TR, BR, BL and the grasp point ``(3,)``, one common frame (the
furniture frame in the pipeline).  Out: ``(N,)`` support in ``[0, 1]``: 1 inside the rectangle
and within a handle's standoff in front of it, a Gaussian fall-off beyond.
"""

from __future__ import annotations

import numpy as np

from imfurn._types import FloatArray, Points3, Vec3

__all__ = ["GRASP_MARGIN", "GRASP_SIGMA", "GRASP_STANDOFF", "grasp_support", "grasp_supports"]

GRASP_STANDOFF = (-0.015, 0.09)  # m: the grasp point's distance in front of the board face
GRASP_MARGIN = 0.02  # m: how far outside the rectangle the grasp may lie
GRASP_SIGMA = 0.02  # m: soft fall-off of the grasp support beyond the limits


def grasp_support(corners: Points3, grasp: Vec3, normal: Vec3 | None = None) -> float:
    """How well the grasp point ``grasp`` (3,) sits on the board rectangle ``corners`` (4, 3)
    (TL, TR, BR, BL, same frame): 1 inside the rectangle (plus :data:`GRASP_MARGIN`) and within
    a handle's standoff (:data:`GRASP_STANDOFF`) in front of it, falling off smoothly outside."""
    C = np.asarray(corners, dtype=np.float64)[None]
    n = None if normal is None else np.asarray(normal, dtype=np.float64)[None]
    return float(grasp_supports(C, grasp, n)[0])


def grasp_supports(
    corners: FloatArray, grasp: Vec3, normals: FloatArray | None = None
) -> FloatArray:
    """:func:`grasp_support` of many rectangles ``corners`` (N, 4, 3) at once (normals
    (N, 3) or, by default, those of the rectangles): (N,)."""
    C = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 3)
    c = C.mean(axis=1)
    hx = C[:, 1] - C[:, 0]
    vx = C[:, 0] - C[:, 3]
    wd, ht = np.linalg.norm(hx, axis=1), np.linalg.norm(vx, axis=1)
    flat = (wd < 1e-9) | (ht < 1e-9)
    hx = hx / np.where(flat, 1.0, wd)[:, None]
    vx = vx / np.where(flat, 1.0, ht)[:, None]
    n = np.cross(hx, vx) if normals is None else np.asarray(normals, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = n / np.linalg.norm(n, axis=1, keepdims=True)
    off = np.asarray(grasp, dtype=np.float64)[None] - c
    a = np.abs(np.einsum("ij,ij->i", off, hx))
    b = np.abs(np.einsum("ij,ij->i", off, vx))
    dn = np.einsum("ij,ij->i", off, n)
    ex = np.maximum(0.0, a - wd / 2 - GRASP_MARGIN) + np.maximum(0.0, b - ht / 2 - GRASP_MARGIN)
    ex += np.maximum(0.0, GRASP_STANDOFF[0] - dn) + np.maximum(0.0, dn - GRASP_STANDOFF[1])
    return np.where(flat, 0.0, np.exp(-0.5 * (ex / GRASP_SIGMA) ** 2))
