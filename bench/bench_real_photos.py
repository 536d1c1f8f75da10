"""Benchmark of the quadrangle finder on real photographs (issue 17).

Photographs: ``../shared/data/photos`` (relative to the repository root), never copied into the
project.  ``doordetect/``: 120 kitchen, cupboard and living-room photographs with YOLO boxes
(class 2, a drawer front or small door, is a front board); a front counts when both sides of its
box are at least 5 % of the image's shorter side.  The six RBO photographs at the top level: their
fronts labelled by eye in ``tests/data/photo_labels.json`` (quadrangles, compared through their
bounding boxes).

    python bench/bench_real_photos.py [--canny 20,50] [--max 200] [--draw DIR]

A front is *found* at IoU t when the axis-aligned bounding box of one of the first ``--max``
candidates has box IoU >= t with the label's box.  Columns: recall at IoU 0.5 / 0.6 / 0.7, the
rank (0 = best) of the first candidate at IoU >= 0.6 (median, p95, worst over the found fronts),
candidates per image and CPU time per image (process time with OpenCV on one thread; median,
p95, worst).  The DoorDetect images are split by name order into two halves (even, odd): rules
were developed on the even half, so the odd half is the held-out check.  ``--draw DIR`` writes
one picture per image with a miss: label boxes (green found, red missed) and the candidate
nearest each missed label (blue).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from imfurn.perception import detect_quadrangles  # noqa: E402
from imfurn.perception.quadrangles import PHOTO_CANNY  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
PHOTOS = REPO.parent / "shared" / "data" / "photos"
DOORDETECT = PHOTOS / "doordetect"
RBO_LABELS = REPO / "tests" / "data" / "photo_labels.json"
FRONT_CLASS = 2  # DoorDetect's "cabinet door": any drawer front or small door
MIN_BOX = 0.05  # both sides of a counted front's box >= this fraction of the shorter image side
THRESHOLDS = (0.5, 0.6, 0.7)
MATCH_IOU = 0.6  # the criterion; the rank is that of the first candidate at this IoU


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of boxes ``a`` ``(N, 4)`` against ``b`` ``(M, 4)`` (``x0, y0, x1, y1``) -> ``(N, M)``."""
    a = np.asarray(a, float).reshape(-1, 4)
    b = np.asarray(b, float).reshape(-1, 4)
    ix = np.clip(
        np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0]), 0, None
    )
    iy = np.clip(
        np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1]), 0, None
    )
    inter = ix * iy
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    return inter / np.maximum(area_a[:, None] + area_b[None, :] - inter, 1e-9)


def quad_boxes(corners: np.ndarray) -> np.ndarray:
    """Axis-aligned bounding boxes ``(N, 4)`` of quadrangles ``(N, 4, 2)``."""
    c = np.asarray(corners, float).reshape(-1, 4, 2)
    return np.concatenate([c.min(axis=1), c.max(axis=1)], axis=1)


def doordetect_boxes(label_file: Path, shape: tuple[int, int]) -> np.ndarray:
    """The counted front boxes ``(N, 4)`` (input pixels) of one DoorDetect label file."""
    h, w = shape
    rows = np.loadtxt(label_file, ndmin=2) if label_file.stat().st_size else np.zeros((0, 5))
    rows = rows[rows[:, 0] == FRONT_CLASS]
    cx, cy, bw, bh = rows[:, 1] * w, rows[:, 2] * h, rows[:, 3] * w, rows[:, 4] * h
    big = np.minimum(bw, bh) >= MIN_BOX * min(h, w)
    box = np.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], axis=1)
    return box[big]


@dataclass
class Tally:
    """Per-set accumulators."""

    best: list[float] = field(default_factory=list)  # best IoU per front
    ranks: list[int] = field(default_factory=list)  # first match rank per found front
    counts: list[int] = field(default_factory=list)
    ms: list[float] = field(default_factory=list)

    def add(self, labels: np.ndarray, cands: np.ndarray, ms: float) -> np.ndarray:
        """Record one image; returns each label's best IoU."""
        self.counts.append(len(cands))
        self.ms.append(ms)
        if len(labels) == 0:
            return np.zeros(0)
        iou = box_iou(labels, quad_boxes(cands)) if len(cands) else np.zeros((len(labels), 1))
        best = iou.max(axis=1)
        self.best.extend(best.tolist())
        for row in iou:
            hit = np.flatnonzero(row >= MATCH_IOU)
            if len(hit):
                self.ranks.append(int(hit[0]))
        return best

    def row(self, name: str) -> str:
        b = np.asarray(self.best)
        rec = [f"{100 * np.mean(b >= t):.1f}" if len(b) else "-" for t in THRESHOLDS]
        r = np.asarray(self.ranks) if self.ranks else np.zeros(1)
        c, t = np.asarray(self.counts), np.asarray(self.ms)
        return (
            f"| {name} | {len(self.counts)} | {len(b)} | {' | '.join(rec)} "
            f"| {np.median(r):.0f} / {np.percentile(r, 95):.0f} / {r.max():.0f} "
            f"| {np.median(c):.0f} / {c.max():.0f} "
            f"| {np.median(t):.0f} / {np.percentile(t, 95):.0f} / {t.max():.0f} |"
        )


def _run(img: np.ndarray, canny: tuple[float, float], max_c: int) -> tuple[np.ndarray, float]:
    t0 = time.process_time()
    res = detect_quadrangles(img, max_candidates=max_c, canny=canny)
    return res.corners, 1000.0 * (time.process_time() - t0)


def _draw(
    path: Path, img: np.ndarray, labels: np.ndarray, best: np.ndarray, cands: np.ndarray
) -> None:
    out = img.copy()
    cb = quad_boxes(cands) if len(cands) else np.zeros((0, 4))
    for box, b in zip(labels, best, strict=True):
        x0, y0, x1, y1 = (int(round(v)) for v in box)
        ok = b >= MATCH_IOU
        cv2.rectangle(out, (x0, y0), (x1, y1), (0, 200, 0) if ok else (0, 0, 255), 2)
        if not ok and len(cb):
            k = int(np.argmax(box_iou(box[None], cb)[0]))
            cv2.polylines(out, [np.rint(cands[k]).astype(np.int32)], True, (255, 80, 0), 1)
            cv2.putText(out, f"{b:.2f}", (x0 + 3, y0 + 14), 0, 0.5, (0, 0, 255), 1)
    cv2.imwrite(str(path), out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument(
        "--canny", default=f"{PHOTO_CANNY[0]:.0f},{PHOTO_CANNY[1]:.0f}", help="low,high"
    )
    ap.add_argument("--max", type=int, default=200, help="candidates per image")
    ap.add_argument("--draw", type=Path, default=None, help="folder for pictures of the misses")
    ap.add_argument("--limit", type=int, default=0, help="only the first N DoorDetect images")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    canny = tuple(float(v) for v in args.canny.split(","))
    if not DOORDETECT.exists():
        raise SystemExit(f"photographs not found: {PHOTOS}")
    if args.draw:
        args.draw.mkdir(parents=True, exist_ok=True)
    halves = (Tally(), Tally())
    names = sorted(p.stem for p in (DOORDETECT / "images").glob("*.jpg"))
    if args.limit:
        names = names[: args.limit]
    for i, name in enumerate(names):
        img = cv2.imread(str(DOORDETECT / "images" / f"{name}.jpg"))
        labels = doordetect_boxes(DOORDETECT / "labels" / f"{name}.txt", img.shape[:2])
        cands, ms = _run(img, canny, args.max)
        best = halves[i % 2].add(labels, cands, ms)
        if args.draw and np.any(best < MATCH_IOU):
            _draw(args.draw / f"{name}.jpg", img, labels, best, cands)
    rbo = Tally()
    for name, fronts in json.loads(RBO_LABELS.read_text()).items():
        img = None if name.startswith("_") else cv2.imread(str(PHOTOS / name))
        if img is None:
            continue
        labels = quad_boxes(np.asarray(fronts, float))
        cands, ms = _run(img, canny, args.max)
        best = rbo.add(labels, cands, ms)
        if args.draw and np.any(best < MATCH_IOU):
            _draw(args.draw / f"rbo-{name}", img, labels, best, cands)
    both = Tally(
        *(sum((getattr(h, f) for h in halves), []) for f in ("best", "ranks", "counts", "ms"))
    )
    print(f"Canny {canny[0]:.0f}/{canny[1]:.0f}, at most {args.max} candidates per image\n")
    print(
        "| photos | images | fronts | recall IoU≥0.5 % | ≥0.6 % | ≥0.7 % "
        "| first-match rank median / p95 / worst | candidates median / max "
        "| CPU ms median / p95 / worst |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    print(halves[0].row("DoorDetect, even half (development)"))
    print(halves[1].row("DoorDetect, odd half (held out)"))
    print(both.row("DoorDetect, all"))
    print(rbo.row("RBO (labelled by eye)"))


if __name__ == "__main__":
    main()
