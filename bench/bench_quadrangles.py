"""Benchmark of the quadrangle finder (issue 4): real photographs and simulator renders.

Real photographs: ``../shared/data/photos`` (RBO dataset, CC BY 4.0), fronts labelled by eye in
tests/data/photo_labels.json.  Simulated: the before image of ``simulate_session(kind, seed)``
with the true board projected by the true camera.

    python bench/bench_quadrangles.py [--n 20] [--seed 0]

Columns: fronts found (best IoU >= 0.8 among the candidates), median best IoU, median rank of the
best candidate, candidates per image, CPU time per image (process time, one thread).  Both
Canny settings are shown: the default of ``quadrangles()`` and the lower one ``front_board``
uses (``imfurn.perception.board.QUAD_CANNY``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import cv2
import numpy as np

from imfurn.camera import project
from imfurn.perception import detect_quadrangles, quad_iou
from imfurn.perception.board import QUAD_CANNY
from imfurn.perception.segments import CANNY_HIGH, CANNY_LOW

REPO = Path(__file__).resolve().parents[1]
PHOTOS = REPO.parent / "shared" / "data" / "photos"
KINDS = ("drawer", "sliding_door", "rotating_door")


def evaluate(items: list[tuple[np.ndarray, list[np.ndarray]]], canny: tuple[float, float]) -> dict:
    found, ious, ranks, counts, times = 0, [], [], [], []
    total = 0
    for img, fronts in items:
        t0 = time.process_time()
        res = detect_quadrangles(img, canny=canny)
        times.append(1000 * (time.process_time() - t0))
        counts.append(len(res))
        for q in fronts:
            total += 1
            iou = [quad_iou(q, c) for c in res.corners] or [0.0]
            k = int(np.argmax(iou))
            ious.append(iou[k])
            ranks.append(k)
            found += iou[k] >= 0.8
    return {
        "found": f"{found}/{total}",
        "iou": float(np.median(ious)) if ious else float("nan"),
        "min_iou": float(np.min(ious)) if ious else float("nan"),
        "rank": float(np.median(ranks)) if ranks else float("nan"),
        "max_rank": int(np.max(ranks)) if ranks else -1,
        "cands": float(np.median(counts)) if counts else float("nan"),
        "max_cands": int(np.max(counts)) if counts else 0,
        "ms": float(np.median(times)) if times else float("nan"),
    }


def real_items() -> list[tuple[np.ndarray, list[np.ndarray]]]:
    labels = json.loads((REPO / "tests" / "data" / "photo_labels.json").read_text())
    out = []
    for name, fronts in labels.items():
        if name.startswith("_"):
            continue
        img = cv2.imread(str(PHOTOS / name))
        if img is not None:
            out.append((img, [np.asarray(f, float) for f in fronts]))
    return out


def sim_items(kind: str, n: int, seed: int) -> list[tuple[np.ndarray, list[np.ndarray]]]:
    from imfurn.sim import simulate_session

    out = []
    for s in range(seed, seed + n):
        session, truth = simulate_session(kind, seed=s)
        Ti = np.linalg.inv(truth.T_world_camera["before"])
        C = truth.furniture.board_corners_world(0.0)
        out.append((session.before, [project(C @ Ti[:3, :3].T + Ti[:3, 3], session.camera.K)]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--n", type=int, default=20, help="simulated sessions per kind")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    cv2.setNumThreads(1)
    sets = []
    if PHOTOS.exists():
        sets.append(("real photos (6 images, 11 fronts)", real_items()))
    for kind in KINDS:
        sets.append((f"sim {kind} (n={args.n})", sim_items(kind, args.n, args.seed)))
    print(
        "| images | Canny | fronts found | median IoU (min) | median rank (max) "
        "| candidates median (max) | CPU ms/image |"
    )
    print("|---|---|---|---|---|---|---|")
    for name, items in sets:
        for canny in ((CANNY_LOW, CANNY_HIGH), QUAD_CANNY):
            r = evaluate(items, canny)
            print(
                f"| {name} | {canny[0]:.0f}/{canny[1]:.0f} | {r['found']} "
                f"| {r['iou']:.3f} ({r['min_iou']:.3f}) | {r['rank']:.0f} ({r['max_rank']}) "
                f"| {r['cands']:.0f} ({r['max_cands']}) | {r['ms']:.0f} |"
            )


if __name__ == "__main__":
    main()
