"""Image -> straight line segments (stage 2a of the front-board model, paper section III.C).

Segments come from OpenCV's line segment detector (LSD, von Gioi et al.), run on a grey copy of the
image scaled so that its longer side is at most :data:`WORK_SIZE` pixels, and are then merged:
collinear pieces of one physical edge (an edge broken by a handle, a knob, a reflection or by LSD
itself) are joined into one segment.

Frame: pixel coordinates of the *input* image, x to the right, y down, origin at the centre of the
top-left pixel (so the pixel ``image[r, c]`` covers ``[c - 0.5, c + 0.5] x [r - 0.5, r + 0.5]``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from imfurn.errors import ImfurnError, InputError

__all__ = [
    "WORK_SIZE",
    "EdgeMaps",
    "canny_image",
    "collinear_lines",
    "edge_bins",
    "drop_covered",
    "extend_segments",
    "hough_segments",
    "merge_collinear",
    "near_bin_lut",
    "oriented_edges",
    "refine_on_edges",
    "segments",
]

#: Longer side (pixels) of the working image the detectors run on; larger inputs are shrunk.
WORK_SIZE = 640
#: Images whose shorter side is below this many pixels cannot hold a quadrangle: nothing is found.
MIN_SIDE = 8
#: Orientation bins of the edge maps (180 / 8 = 22.5 deg each).
N_BINS = 8
#: Hysteresis thresholds of Canny on the Sobel gradient (L2) of the 5x5-blurred working image.
CANNY_LOW, CANNY_HIGH = 40.0, 100.0
#: A line within this many pixels of an edge pixel (of its direction) is supported by it.
EDGE_TOL = 2

_LSD_SCALE = 0.8  # OpenCV's default internal down-scaling of the LSD
# LSD reports coordinates of its internally scaled image divided by the scale; in the pixel-centre
# convention the exact mapping adds 0.5 / scale - 0.5.
_LSD_OFFSET = 0.5 / _LSD_SCALE - 0.5


@dataclass(frozen=True)
class WorkImage:
    """A working copy of an input image and how its pixels map back.

    ``gray`` is ``(h, w)`` uint8; ``color`` is the ``(h, w, 3)`` BGR uint8 copy, or ``None`` for
    grey inputs.  A working coordinate ``p`` maps to the input frame as ``(p + 0.5) / scale - 0.5``
    (pixel-centre convention in both frames).
    """

    gray: np.ndarray
    color: np.ndarray | None
    scale: float
    input_shape: tuple[int, int]

    def to_input(self, pts: np.ndarray) -> np.ndarray:
        """Map working-image coordinates (any shape ``(..., 2)`` or ``(..., 4)``) to the input."""
        if self.scale == 1.0:
            return np.asarray(pts, dtype=np.float64).copy()
        return (np.asarray(pts, dtype=np.float64) + 0.5) / self.scale - 0.5


def as_uint8_image(image: np.ndarray, *, name: str = "image") -> np.ndarray:
    """Check ``image`` and return it as a C-contiguous ``uint8`` array ``(H, W)`` or ``(H, W, 3)``.

    Accepted: ``(H, W)``, ``(H, W, 1)``, ``(H, W, 3)`` (BGR) or ``(H, W, 4)`` (BGRA) arrays of
    dtype ``uint8``, ``uint16`` (scaled by 1/257), ``bool``, or float with values in ``[0, 1]``.
    ``H`` or ``W`` may be 0.  Anything else raises :class:`InputError`.
    """
    if not isinstance(image, np.ndarray):
        if image is None:
            raise InputError("expected an image array, got None", source=name)
        try:
            image = np.asarray(image)
        except (TypeError, ValueError) as exc:  # ragged nested lists and the like
            raise InputError(f"cannot be read as an array: {exc}", source=name) from exc
    if image.ndim not in (2, 3):
        raise InputError(
            f"expected shape (H, W) or (H, W, C), got {image.shape}", source=name, field="shape"
        )
    if image.ndim == 3 and image.shape[2] not in (1, 3, 4):
        raise InputError(
            f"expected 1, 3 (BGR) or 4 (BGRA) channels, got {image.shape[2]}",
            source=name,
            field="shape",
        )
    dt = image.dtype
    if dt == np.uint8:
        img = image
    elif dt == np.bool_:
        img = image.astype(np.uint8) * 255
    elif dt == np.uint16:
        img = (image.astype(np.uint32) // 257).astype(np.uint8)
    elif np.issubdtype(dt, np.floating):
        if image.size:
            if not np.isfinite(image).all():
                raise InputError("float image contains NaN or infinity", source=name)
            lo, hi = float(image.min()), float(image.max())
            if lo < -1e-6 or hi > 1.0 + 1e-6:
                raise InputError(
                    f"float image must have values in [0, 1], got [{lo:.4g}, {hi:.4g}]",
                    source=name,
                )
        img = np.clip(np.rint(image.astype(np.float32) * 255.0), 0, 255).astype(np.uint8)
    else:
        raise InputError(
            f"unsupported dtype {dt}; use uint8 (or uint16, bool, float in [0, 1])",
            source=name,
            field="dtype",
        )
    if img.ndim == 3:
        if img.shape[2] == 1 or img.size == 0:
            img = img[:, :, 0]
        elif img.shape[2] == 4:
            img = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_BGRA2BGR)
    return np.ascontiguousarray(img)


def work_image(image: np.ndarray, *, work_size: int = WORK_SIZE) -> WorkImage | None:
    """Validate ``image`` and return its working copy, or ``None`` if it is too small.

    The working copy is shrunk (area interpolation) so that its longer side is ``<= work_size``;
    images are never enlarged.  Raises :class:`InputError` for anything that is not an image.
    """
    img = as_uint8_image(image)
    h, w = img.shape[:2]
    if min(h, w) < MIN_SIDE:
        return None
    scale = min(1.0, float(work_size) / max(h, w))
    if scale < 1.0:
        nw, nh = max(1, round(w * scale)), max(1, round(h * scale))
        img = cv2.resize(img, (nw, nh), interpolation=cv2.INTER_AREA)
        # the exact per-axis scale differs from `scale` by rounding; use the mean of both
        scale = 0.5 * (nw / w + nh / h)
    if img.ndim == 3:
        color = img
        gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        if np.array_equal(color[..., 0], color[..., 1]) and np.array_equal(
            color[..., 1], color[..., 2]
        ):
            color = None  # a grey picture stored as BGR
    else:
        color, gray = None, img
    return WorkImage(gray=gray, color=color, scale=scale, input_shape=(h, w))


# ----------------------------------------------------------------------------- edge evidence


@dataclass(frozen=True)
class EdgeMaps:
    """Edge evidence of a working image (see :func:`oriented_edges`).

    ``bins``: ``(h, w)`` uint8, the direction bin of each Canny edge pixel (255 where none);
    ``maps``: ``(N_BINS, h, w)`` uint8 0/1, edge pixels within one bin of ``b``, dilated by
    :data:`EDGE_TOL` pixels; ``density``: ``(N_BINS,)`` fraction of pixels set in each map.
    """

    bins: np.ndarray
    maps: np.ndarray

    @property
    def density(self) -> np.ndarray:
        """``(N_BINS,)`` fraction of pixels set in each map."""
        return np.array([cv2.countNonZero(m) for m in self.maps]) / max(1, self.bins.size)

    @property
    def canny(self) -> np.ndarray:
        """``(h, w)`` uint8 Canny edge image (255 on edges)."""
        return canny_image(self.bins)


def _sobel(img: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(gx, gy)`` int16 3 x 3 Sobel gradients of a grey or BGR image; for BGR, per pixel
    those of the channel with the largest L1 gradient (the first of equals).

    Channel by channel with OpenCV masked copies: numpy over interleaved channels costs
    several times more."""
    if img.ndim == 2:
        return cv2.Sobel(img, cv2.CV_16S, 1, 0, ksize=3), cv2.Sobel(img, cv2.CV_16S, 0, 1, ksize=3)
    chans = cv2.split(img)
    xs = [cv2.Sobel(c, cv2.CV_16S, 1, 0, ksize=3) for c in chans]
    ys = [cv2.Sobel(c, cv2.CV_16S, 0, 1, ksize=3) for c in chans]
    m0, m1, m2 = (np.abs(x) + np.abs(y) for x, y in zip(xs, ys, strict=True))
    s1 = cv2.compare(m1, m0, cv2.CMP_GT)
    s2 = cv2.compare(m2, cv2.max(m0, m1), cv2.CMP_GT)
    gx, gy = xs[0], ys[0]
    for m, k in ((s1, 1), (s2, 2)):
        cv2.copyTo(xs[k], m, gx)
        cv2.copyTo(ys[k], m, gy)
    return gx, gy


def edge_bins(wi: WorkImage, canny: tuple[float, float] | None = None) -> np.ndarray:
    """``(h, w)`` uint8 direction bin of each Canny edge pixel of a working image (255 where
    none); see :func:`oriented_edges`."""
    lo, hi = (CANNY_LOW, CANNY_HIGH) if canny is None else canny
    src = wi.gray if wi.color is None else wi.color
    gx, gy = _sobel(cv2.GaussianBlur(src, (5, 5), 1.0))
    edges = cv2.Canny(gx, gy, lo, hi, L2gradient=True)
    b = np.full(edges.shape, 255, np.uint8)
    on = np.flatnonzero(edges)  # the direction is only needed on edge pixels
    if len(on):
        ang = cv2.phase(
            gx.reshape(-1)[on].astype(np.float32), gy.reshape(-1)[on].astype(np.float32)
        ).reshape(-1)  # [0, 2 pi)
        k = np.floor(ang * np.float32(N_BINS / np.pi) + np.float32(N_BINS / 2 + 0.5))
        b.reshape(-1)[on] = k.astype(np.uint8) % N_BINS
    return b


_CANNY_LUT = np.where(np.arange(256) == 255, 0, 255).astype(np.uint8)


def canny_image(bins: np.ndarray) -> np.ndarray:
    """``(h, w)`` uint8 edge image (255 on edges) of an edge bin image (see :func:`edge_bins`)."""
    return cv2.LUT(bins, _CANNY_LUT)


def near_bin_lut(b: int) -> np.ndarray:
    """``(256,)`` uint8 table mapping an edge bin image (see :func:`edge_bins`) to 1 where the
    pixel's bin is within one of ``b`` and 0 elsewhere (for ``cv2.LUT``)."""
    lut = np.zeros(256, np.uint8)
    lut[[(b - 1) % N_BINS, b % N_BINS, (b + 1) % N_BINS]] = 1
    return lut


def oriented_edges(wi: WorkImage, canny: tuple[float, float] | None = None) -> EdgeMaps:
    """Canny edges of a working image, split by direction (working frame).

    The edge direction of a pixel is its gradient direction + 90 deg, binned into :data:`N_BINS`
    bins of ``180 / N_BINS`` deg.  For colour images the gradient of each pixel is taken from the
    BGR channel where it is strongest, so edges between equally bright colours are kept.
    ``canny`` = ``(low, high)`` hysteresis thresholds (default ``(CANNY_LOW, CANNY_HIGH)``).
    """
    b = edge_bins(wi, canny)
    kernel = np.ones((2 * EDGE_TOL + 1, 2 * EDGE_TOL + 1), np.uint8)
    out = np.empty((N_BINS, *b.shape), np.uint8)
    for k in range(N_BINS):
        cv2.dilate(cv2.LUT(b, near_bin_lut(k)), kernel, dst=out[k])
    return EdgeMaps(bins=b, maps=out)


def hough_segments(edges: EdgeMaps) -> np.ndarray:
    """Long straight runs of Canny edge pixels (probabilistic Hough), refined on the edges.

    Complements LSD, which works on the grey image only and breaks low-contrast or colour edges
    into pieces.  Working frame, ``(K, 4)``.
    """
    h, w = edges.bins.shape
    size = max(h, w)
    min_len = max(15, round(0.04 * size))
    lines = cv2.HoughLinesP(
        edges.canny,
        1.0,
        np.pi / 180.0,
        threshold=max(10, round(0.6 * min_len)),
        minLineLength=min_len,
        maxLineGap=max(3, round(0.006 * size)),
    )
    if lines is None or len(lines) == 0:
        return np.zeros((0, 4))
    return refine_on_edges(lines.reshape(-1, 4).astype(np.float64), edges)


def refine_on_edges(segs: np.ndarray, edges: EdgeMaps, *, tol: int = 2) -> np.ndarray:
    """Move each segment onto the edge pixels (of its direction) within ``tol`` px of it.

    Along the segment, each pixel step looks for the nearest edge pixel perpendicular to it; a
    straight line ``offset = a + b t`` is fitted to those offsets and applied.  Segments with
    edge evidence at fewer than half their samples are returned unchanged.  Working frame.
    """
    segs = np.asarray(segs, dtype=np.float64).reshape(-1, 4)
    if len(segs) == 0:
        return segs.copy()
    h, w = edges.bins.shape
    p0, p1 = segs[:, :2], segs[:, 2:]
    d = p1 - p0
    length = np.hypot(d[:, 0], d[:, 1])
    u = d / np.maximum(length, 1e-12)[:, None]
    nrm = np.stack([-u[:, 1], u[:, 0]], axis=1)
    n = np.floor(length).astype(np.int64) + 1
    sid = np.repeat(np.arange(len(segs)), n)
    t = (np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)).astype(np.float64)
    b = direction_bin(u)[sid]
    best = np.full(len(t), np.inf)
    for o in sorted(range(-tol, tol + 1), key=abs):
        x = np.rint(p0[sid, 0] + t * u[sid, 0] + o * nrm[sid, 0]).astype(np.intp)
        y = np.rint(p0[sid, 1] + t * u[sid, 1] + o * nrm[sid, 1]).astype(np.intp)
        inside = (x >= 0) & (x < w) & (y >= 0) & (y < h)
        eb = np.full(len(t), 255, np.int16)
        eb[inside] = edges.bins[y[inside], x[inside]]
        diff = (eb - b) % N_BINS
        hit = (eb != 255) & ((diff <= 1) | (diff == N_BINS - 1)) & np.isinf(best)
        best[hit] = o
    ok = np.isfinite(best)
    k = len(segs)
    cnt = np.bincount(sid[ok], minlength=k).astype(np.float64)
    st = np.bincount(sid[ok], weights=t[ok], minlength=k)
    so = np.bincount(sid[ok], weights=best[ok], minlength=k)
    stt = np.bincount(sid[ok], weights=t[ok] ** 2, minlength=k)
    sto = np.bincount(sid[ok], weights=t[ok] * best[ok], minlength=k)
    den = cnt * stt - st * st
    good = (cnt >= 0.5 * n) & (den > 1e-9)
    slope = np.where(good, (cnt * sto - st * so) / np.where(good, den, 1.0), 0.0)
    icpt = np.where(good, (so - slope * st) / np.maximum(cnt, 1.0), 0.0)
    q0 = p0 + icpt[:, None] * nrm
    q1 = p0 + length[:, None] * u + (icpt + slope * length)[:, None] * nrm
    return np.concatenate([q0, q1], axis=1)


def direction_bin(u: np.ndarray) -> np.ndarray:
    """Orientation bin (see :func:`oriented_edges`) of unit direction vectors ``(K, 2)``."""
    ang = np.arctan2(u[:, 1], u[:, 0]) % np.pi
    return (np.floor(ang * (N_BINS / np.pi) + 0.5).astype(np.intp)) % N_BINS


@dataclass
class LineProfiles:
    """Segments as infinite lines with their edge profiles (working frame).

    Line ``k`` is ``c[k] + t * u[k]``; the segment itself is ``|t| <= hl[k]``.  The line is sampled
    every pixel from ``t0[k]`` for ``n[k]`` samples inside the image; ``cum`` holds, per line, the
    cumulative count of samples lying on an edge of the line's direction (``cum[off[k]] == 0``).
    """

    c: np.ndarray
    u: np.ndarray
    hl: np.ndarray
    t0: np.ndarray
    off: np.ndarray
    n: np.ndarray
    cum: np.ndarray
    hits: np.ndarray  # per-sample 0/1 edge evidence, concatenated (line k at off[k] - k ...)

    def support(self, k: np.ndarray, ta: np.ndarray, tb: np.ndarray) -> np.ndarray:
        """Fraction of ``[ta, tb]`` (``ta < tb``) on line ``k`` covered by oriented edges.

        Parts of the interval outside the image count as uncovered.
        """
        t0, n = self.t0[k], self.n[k]
        ia = np.minimum(np.maximum(ta - t0 + 0.5, 0.0), n).astype(np.int64)
        ib = np.minimum(np.maximum(tb - t0 + 0.5, 0.0), n).astype(np.int64)
        base = self.off[k]
        hits = self.cum[base + ib] - self.cum[base + ia]
        return np.minimum(np.maximum(hits / np.maximum(tb - ta, 1.0), 0.0), 1.0)


def line_profiles(
    segs: np.ndarray,
    edges: np.ndarray,
    orient: str | None = None,
    reach: np.ndarray | float | None = None,
) -> LineProfiles:
    """Profile the lines of ``segs`` on ``edges`` (from :func:`oriented_edges`).

    ``orient``: ``"h"`` turns directions to point right, ``"v"`` to point down, ``None`` keeps them.
    ``reach``: profile only up to this far beyond each segment's ends (default: the whole line
    inside the image).  Supports asked for beyond the profiled range count as uncovered.
    """
    _, h, w = edges.shape
    segs = np.asarray(segs, dtype=np.float64).reshape(-1, 4)
    k = len(segs)
    p0, p1 = segs[:, :2], segs[:, 2:]
    d = p1 - p0
    length = np.hypot(d[:, 0], d[:, 1])
    u = d / np.maximum(length, 1e-12)[:, None]
    if orient == "h":
        u[u[:, 0] < 0] *= -1.0
    elif orient == "v":
        u[u[:, 1] < 0] *= -1.0
    c = 0.5 * (p0 + p1)
    # parameter range of the line inside [0, w-1] x [0, h-1]
    big = 1e9
    lo = np.full(k, -big)
    hi = np.full(k, big)
    for axis, top in ((0, w - 1.0), (1, h - 1.0)):
        ua = u[:, axis]
        nz = np.abs(ua) > 1e-9
        safe = np.where(nz, ua, 1.0)
        ta = (0.0 - c[:, axis]) / safe
        tb = (top - c[:, axis]) / safe
        lo = np.where(nz, np.maximum(lo, np.minimum(ta, tb)), lo)
        hi = np.where(nz, np.minimum(hi, np.maximum(ta, tb)), hi)
        # a line parallel to this axis but outside the image has no samples
        out = ~nz & ((c[:, axis] < -0.5) | (c[:, axis] > top + 0.5))
        hi = np.where(out, lo - 1.0, hi)
    if reach is not None:
        r = 0.5 * length + np.asarray(reach, dtype=np.float64)
        lo = np.maximum(lo, -r)
        hi = np.minimum(hi, r)
    lo = np.floor(lo)
    n = np.maximum(np.floor(hi - lo).astype(np.int64) + 1, 0)
    total = int(n.sum())
    seg_id = np.repeat(np.arange(k), n)
    start = np.cumsum(n) - n
    t = np.arange(total, dtype=np.float64) + (lo - start)[seg_id]
    # nearest pixel (x + 0.5 floored), clamped to the image
    x = c[:, 0][seg_id] + 0.5 + t * u[:, 0][seg_id]
    y = c[:, 1][seg_id] + 0.5 + t * u[:, 1][seg_id]
    np.clip(x, 0.0, w - 0.5, out=x)
    np.clip(y, 0.0, h - 0.5, out=y)
    flat = (direction_bin(u) * (h * w))[seg_id] + y.astype(np.intp) * w + x.astype(np.intp)
    vals = edges.reshape(-1)[flat].astype(np.int32)
    # per-line cumulative sums with a leading zero: line k occupies off[k] .. off[k] + n[k]
    off = start + np.arange(k)
    cum = np.zeros(total + k, np.int32)
    cs = np.cumsum(vals)
    base = np.where(start > 0, cs[np.maximum(start - 1, 0)] if total else 0, 0)
    cum[np.arange(total) + seg_id + 1] = cs - base[seg_id]
    return LineProfiles(c=c, u=u, hl=0.5 * length, t0=lo, off=off, n=n, cum=cum, hits=vals)


def extend_segments(
    segs: np.ndarray, edges: np.ndarray, *, max_gap: int = 5, max_ratio: float = 4.0
) -> np.ndarray:
    """Grow each segment along its own line while oriented edge pixels continue.

    An end moves outwards up to the last edge sample before the first run of ``max_gap``
    samples without edge evidence, and by at most ``max_ratio`` times the segment's own length
    per side (a short, imprecise segment is not extrapolated across the image).  Segments never
    shrink.  Working frame; returns a new ``(K, 4)`` array in the same order.
    """
    segs = np.asarray(segs, dtype=np.float64).reshape(-1, 4)
    if len(segs) == 0:
        return segs.copy()
    length = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
    lp = line_profiles(segs, edges, reach=max_ratio * length)
    n, t0 = lp.n, lp.t0
    k = len(segs)
    total = int(n.sum())
    if total == 0:
        return segs.copy()
    seg_id = np.repeat(np.arange(k), n)
    start = np.cumsum(n) - n
    local = np.arange(total) - start[seg_id]
    # hits in the window [i, i + G) (right) and (i - G, i] (left), clipped to the line
    cum = lp.cum
    base = lp.off[seg_id]
    r_end = np.minimum(local + max_gap, n[seg_id])
    right_empty = (cum[base + r_end] - cum[base + local]) == 0
    l_beg = np.maximum(local + 1 - max_gap, 0)
    left_empty = (cum[base + local + 1] - cum[base + l_beg]) == 0
    pos = np.arange(total)
    # the line's ends act as gaps, so the scans never run into the neighbouring line
    nxt = np.where(right_empty, pos, np.where(local == n[seg_id] - 1, pos + 1, total + 1))
    nxt = np.minimum.accumulate(nxt[::-1])[::-1]
    prv = np.where(left_empty, pos, np.where(local == 0, pos - 1, -2))
    prv = np.maximum.accumulate(prv)
    hl = lp.hl
    ia = np.clip(np.rint(-hl - t0), 0, np.maximum(n - 1, 0)).astype(np.int64)
    ib = np.clip(np.rint(hl - t0), 0, np.maximum(n - 1, 0)).astype(np.int64)
    has = n > 0
    out_t1 = hl.copy()
    out_t0 = -hl.copy()
    e = nxt[np.where(has, start + ib, 0)] - start  # first empty window at or after ib
    s = prv[np.where(has, start + ia, 0)] - start  # last empty window at or before ia
    new_t1 = t0 + (e - 1)
    new_t0 = t0 + (s + 1)
    out_t1 = np.where(has, np.maximum(out_t1, new_t1), out_t1)
    out_t0 = np.where(has, np.minimum(out_t0, new_t0), out_t0)
    c, u = lp.c, lp.u
    return np.concatenate([c + out_t0[:, None] * u, c + out_t1[:, None] * u], axis=1)


def _lsd(gray: np.ndarray) -> np.ndarray:
    """Raw LSD segments ``(K, 4)`` float64 in the pixel-centre frame of ``gray``."""
    try:
        det = cv2.createLineSegmentDetector(cv2.LSD_REFINE_NONE, _LSD_SCALE)
        lines = det.detect(gray)[0]
    except cv2.error as exc:  # pragma: no cover - inputs are validated before
        raise ImfurnError(f"line segment detection failed: {exc}") from exc
    if lines is None or len(lines) == 0:
        return np.zeros((0, 4))
    return lines.reshape(-1, 4).astype(np.float64) + _LSD_OFFSET


def _collinear_pairs(
    segs: np.ndarray, angle_tol_deg: float, offset_tol: float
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
    segs: np.ndarray,
    *,
    angle_tol_deg: float = 2.5,
    offset_tol: float = 1.5,
    gap_abs: float = 4.0,
    gap_rel: float = 0.5,
    max_passes: int = 4,
) -> np.ndarray:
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
    segs: np.ndarray,
    *,
    angle_tol_deg: float = 2.0,
    offset_tol: float = 2.5,
    min_cover: float = 0.8,
) -> np.ndarray:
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
    segs: np.ndarray,
    *,
    angle_tol_deg: float = 1.5,
    offset_tol: float = 2.0,
    min_cover: float = 0.3,
) -> np.ndarray:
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
    segs: np.ndarray,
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

    def moment(i: int, j: int) -> np.ndarray:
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


def segments_work(
    wi: WorkImage, *, merge: bool = True, canny: tuple[float, float] | None = None
) -> tuple[np.ndarray, EdgeMaps]:
    """Segments of a working image and its edge maps (working frame).

    LSD on the grey copy plus probabilistic Hough on the (colour) Canny edges, collinear merging,
    growth along oriented edges, a second merge of the grown pieces, and long line hypotheses
    through collinear groups.  Returns ``(segments (K, 4), edges)``, longest first.
    """
    edges = oriented_edges(wi, canny)
    segs = _lsd(wi.gray)
    if merge:
        segs = np.concatenate([segs, hough_segments(edges)])
    if merge and len(segs):
        segs = merge_collinear(extend_segments(segs, edges.maps))
        long = collinear_lines(segs)
        if len(long):
            segs = np.concatenate([segs, long])
        order = np.argsort(-np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]))
        segs = drop_covered(segs[order])
    return segs, edges


def segments(
    image: np.ndarray,
    *,
    min_length: float = 0.0,
    merge: bool = True,
    work_size: int = WORK_SIZE,
) -> np.ndarray:
    """Straight line segments of an image.

    Parameters
    ----------
    image
        ``(H, W)`` grey or ``(H, W, 3)`` BGR (or BGRA) image, ``uint8`` or float in ``[0, 1]``.
    min_length
        Drop segments shorter than this (input pixels).
    merge
        Join collinear pieces and grow them along edges (see :func:`merge_collinear`,
        :func:`extend_segments`); ``False`` returns the raw LSD output.
    work_size
        The detector runs on a copy whose longer side is at most this many pixels.

    Returns
    -------
    np.ndarray
        ``(K, 4)`` float64 rows ``x1, y1, x2, y2`` in the input image's pixel frame (x right,
        y down, origin at the centre of the top-left pixel), longest first.  Empty ``(0, 4)`` for
        a blank or tiny (shorter side < 8 px) image.

    Raises
    ------
    InputError
        ``image`` is not an image array (wrong shape, dtype, or float values outside [0, 1]).
    """
    wi = work_image(image, work_size=work_size)
    if wi is None:
        return np.zeros((0, 4))
    segs, _ = segments_work(wi, merge=merge)
    if len(segs) == 0:
        return np.zeros((0, 4))
    segs = wi.to_input(segs)
    length = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
    order = np.argsort(-length, kind="stable")
    segs, length = segs[order], length[order]
    return segs[length >= min_length]
