"""Segments -> segments with the collinear pieces of one edge joined, duplicates dropped.

In and out: ``(K, 4)`` rows ``x1, y1, x2, y2`` in any consistent pixel frame (the working image's
in the pipeline).  :func:`merge_collinear` joins pieces across small gaps, :func:`collinear_lines`
adds one long hypothesis per group of collinear pieces whatever the gaps, :func:`drop_covered`
removes near-duplicates of longer segments.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from imfurn._types import FloatArray

__all__ = ["collinear_lines", "drop_covered", "merge_collinear"]


def _collinear_pairs(
    segs: FloatArray, angle_tol_deg: float, offset_tol: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pairs ``(i, j)`` of nearly collinear segments and the gap between them along the line.

    Directions within ``angle_tol_deg`` (found by sorting on angle, so the cost grows with the
    number of such pairs, not with ``K**2``), every endpoint of each within ``offset_tol`` of the
    other's line.  ``gap < 0`` means the two overlap.  Returns ``ii, jj, gap, length``.
    """
    p0, p1 = segs[:, :2], segs[:, 2:]
    d = p1 - p0
    length = np.hypot(d[:, 0], d[:, 1])
    u = d / np.maximum(length, 1e-12)[:, None]
    ang = np.arctan2(u[:, 1], u[:, 0]) % np.pi
    tol = np.radians(angle_tol_deg)
    order = np.argsort(ang, kind="stable")
    a_sorted = ang[order]
    # candidate pairs: following neighbours in angle order, plus wrap-around at 0 / pi
    a_ext = np.concatenate([a_sorted, a_sorted + np.pi])
    hi = np.searchsorted(a_ext, a_sorted + tol, side="right")
    first = np.arange(1, len(order) + 1)
    cnt = np.minimum(hi, np.arange(len(order)) + len(order)) - first
    cnt = np.maximum(cnt, 0)
    ri = np.repeat(np.arange(len(order)), cnt)
    rj = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt) + first[ri]
    ii, jj = order[ri], order[rj % len(order)]
    if len(ii) == 0:
        z = np.zeros(0, np.intp)
        return z, z, np.zeros(0), length
    nrm = np.stack([-u[:, 1], u[:, 0]], axis=1)
    off = np.einsum("ij,ij->i", nrm, p0)
    # perpendicular distances of each pair's endpoints to the other segment's line
    dist = np.maximum.reduce(
        [
            np.abs(np.einsum("ij,ij->i", nrm[ii], p0[jj]) - off[ii]),
            np.abs(np.einsum("ij,ij->i", nrm[ii], p1[jj]) - off[ii]),
            np.abs(np.einsum("ij,ij->i", nrm[jj], p0[ii]) - off[jj]),
            np.abs(np.einsum("ij,ij->i", nrm[jj], p1[ii]) - off[jj]),
        ]
    )
    sel = dist <= offset_tol
    ii, jj = ii[sel], jj[sel]
    ui = u[ii]
    a0 = np.einsum("ij,ij->i", ui, p0[ii])
    a1 = np.einsum("ij,ij->i", ui, p1[ii])
    b0 = np.einsum("ij,ij->i", ui, p0[jj])
    b1 = np.einsum("ij,ij->i", ui, p1[jj])
    gap = np.maximum(
        np.minimum(b0, b1) - np.maximum(a0, a1), np.minimum(a0, a1) - np.maximum(b0, b1)
    )
    return ii, jj, gap, length


def merge_collinear(
    segs: FloatArray,
    *,
    angle_tol_deg: float = 2.5,
    offset_tol: float = 1.5,
    gap_abs: float = 4.0,
    gap_rel: float = 0.5,
    max_passes: int = 4,
) -> FloatArray:
    """Join collinear pieces of line segments; returns a new ``(K', 4)`` array, longest first.

    Two segments are joined when their directions differ by at most ``angle_tol_deg``, every
    endpoint of each lies within ``offset_tol`` pixels of the other's line, and the gap between
    them along the line is at most ``gap_abs + gap_rel * (shorter length)`` (so a long edge broken
    by a handle is bridged, but two short specks far apart are not).  Chains of compatible pieces
    are fitted by one line (length-weighted total least squares); a chain whose pieces do not all
    lie within ``2 * offset_tol`` of that line (a gentle curve) is left unmerged.  Repeats until
    nothing changes or ``max_passes`` is reached.  Coordinates: any consistent pixel frame.
    """
    segs = np.asarray(segs, dtype=np.float64).reshape(-1, 4)
    segs = segs[np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]) > 1e-9]
    for _ in range(max_passes):
        n = len(segs)
        if n < 2:
            break
        ii, jj, gap, length = _collinear_pairs(segs, angle_tol_deg, offset_tol)
        sel = gap <= gap_abs + gap_rel * np.minimum(length[ii], length[jj])
        ii, jj = ii[sel], jj[sel]
        if len(ii) == 0:
            break
        graph = coo_matrix((np.ones(len(ii)), (ii, jj)), shape=(n, n))
        ncomp, label = connected_components(graph, directed=False)
        if ncomp == n:
            break
        merged, ok, _ = _fit_groups(segs, length, label, ncomp, 2.0 * offset_tol)
        # groups whose fit is poor keep their original pieces
        singles = ~ok[label]
        out = np.concatenate([merged[ok], segs[singles]])
        done = len(out) == n
        segs = out
        if done:
            break
    if len(segs) == 0:
        return np.zeros((0, 4))
    length = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
    return segs[np.argsort(-length, kind="stable")]


def drop_covered(
    segs: FloatArray,
    *,
    angle_tol_deg: float = 2.0,
    offset_tol: float = 2.5,
    min_cover: float = 0.8,
) -> FloatArray:
    """Remove segments that are near-duplicates of a longer one.

    A segment is dropped when a longer segment runs along it (directions within
    ``angle_tol_deg``, endpoints within ``offset_tol`` of each other's lines) and covers at least
    ``min_cover`` of its length.  Keeps the order of the survivors.
    """
    segs = np.asarray(segs, dtype=np.float64).reshape(-1, 4)
    if len(segs) < 2:
        return segs.copy()
    ii, jj, _, length = _collinear_pairs(segs, angle_tol_deg, offset_tol)
    if len(ii) == 0:
        return segs.copy()
    # orient pairs so that i is the longer one; measure the overlap along i's direction
    swap = length[ii] < length[jj]
    a = np.where(swap, jj, ii)
    b = np.where(swap, ii, jj)
    u = (segs[a, 2:] - segs[a, :2]) / np.maximum(length[a], 1e-12)[:, None]
    ta0 = np.einsum("ij,ij->i", u, segs[a, :2])
    ta1 = np.einsum("ij,ij->i", u, segs[a, 2:])
    tb0 = np.einsum("ij,ij->i", u, segs[b, :2])
    tb1 = np.einsum("ij,ij->i", u, segs[b, 2:])
    lo = np.maximum(np.minimum(ta0, ta1), np.minimum(tb0, tb1))
    hi = np.minimum(np.maximum(ta0, ta1), np.maximum(tb0, tb1))
    covered = (hi - lo) >= min_cover * length[b]
    # equal lengths: drop the later one only, so that one of two duplicates survives
    covered &= (length[a] > length[b]) | (a < b)
    drop = np.zeros(len(segs), bool)
    drop[b[covered]] = True
    return segs[~drop]


def collinear_lines(
    segs: FloatArray,
    *,
    angle_tol_deg: float = 1.5,
    offset_tol: float = 2.0,
    min_cover: float = 0.3,
) -> FloatArray:
    """Long line hypotheses through groups of collinear segments, whatever the gaps between them.

    An edge that is broken into many pieces (a textured front, occluders, low contrast) gives
    pieces that lie on one line but are too far apart for :func:`merge_collinear`.  Segments
    that are pairwise compatible (directions within ``angle_tol_deg``, endpoints within
    ``offset_tol`` of the other's line) are grouped; each group of two or more whose pieces all
    lie within ``offset_tol`` of the fitted line and cover at least ``min_cover`` of its span gives
    one segment spanning the group.  Returns only the new ``(M, 4)`` segments, longest first.
    """
    segs = np.asarray(segs, dtype=np.float64).reshape(-1, 4)
    n = len(segs)
    if n < 2:
        return np.zeros((0, 4))
    ii, jj, _, length = _collinear_pairs(segs, angle_tol_deg, offset_tol)
    if len(ii) == 0:
        return np.zeros((0, 4))
    graph = coo_matrix((np.ones(len(ii)), (ii, jj)), shape=(n, n))
    ncomp, label = connected_components(graph, directed=False)
    merged, ok, span = _fit_groups(segs, length, label, ncomp, offset_tol)
    members = np.bincount(label, minlength=ncomp)
    cover = np.bincount(label, weights=length, minlength=ncomp) / np.maximum(span, 1e-9)
    keep = ok & (members >= 2) & (cover >= min_cover)
    out = merged[keep]
    out_len = span[keep]
    return out[np.argsort(-out_len, kind="stable")]


def _fit_groups(
    segs: FloatArray,
    length: np.ndarray,
    label: np.ndarray,
    ncomp: int,
    resid_tol: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fit one segment per group (vectorised).

    Returns ``(ncomp, 4)`` segments spanning each group's pieces, whether all pieces' endpoints
    lie within ``resid_tol`` of the fitted line, and each fitted segment's length.
    """
    p0, p1 = segs[:, :2], segs[:, 2:]
    w = length
    mid = 0.5 * (p0 + p1)
    sw = np.bincount(label, weights=w, minlength=ncomp)
    cx = np.bincount(label, weights=w * mid[:, 0], minlength=ncomp) / sw
    cy = np.bincount(label, weights=w * mid[:, 1], minlength=ncomp) / sw
    # second moments of a uniform density along each segment, about the group centroid
    a = p0 - np.stack([cx[label], cy[label]], axis=1)
    b = p1 - np.stack([cx[label], cy[label]], axis=1)

    def moment(i: int, j: int) -> FloatArray:
        m = (a[:, i] * a[:, j] + b[:, i] * b[:, j]) / 3.0
        m += (a[:, i] * b[:, j] + b[:, i] * a[:, j]) / 6.0
        return np.bincount(label, weights=w * m, minlength=ncomp)

    sxx, syy, sxy = moment(0, 0), moment(1, 1), moment(0, 1)
    theta = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    ux, uy = np.cos(theta), np.sin(theta)
    pts = np.concatenate([p0, p1])
    lab2 = np.concatenate([label, label])
    rel = pts - np.stack([cx[lab2], cy[lab2]], axis=1)
    t = rel[:, 0] * ux[lab2] + rel[:, 1] * uy[lab2]
    r = np.abs(-rel[:, 0] * uy[lab2] + rel[:, 1] * ux[lab2])
    tmin = np.full(ncomp, np.inf)
    tmax = np.full(ncomp, -np.inf)
    rmax = np.zeros(ncomp)
    np.minimum.at(tmin, lab2, t)
    np.maximum.at(tmax, lab2, t)
    np.maximum.at(rmax, lab2, r)
    out = np.stack([cx + tmin * ux, cy + tmin * uy, cx + tmax * ux, cy + tmax * uy], axis=1)
    return out, rmax <= resid_tol, tmax - tmin
