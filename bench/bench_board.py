"""Benchmark of the front-board model on simulated teaching sessions (issue 4, paper Fig. 10).

For each kind, ``--n`` sessions with random furniture, placement, lighting and teacher
(``simulate_session(kind, seed=s)``, seeds ``--seed`` .. ``--seed + n - 1``): the IM-model is
built (``build_model(session, board=False)``) and its front board modelled
(:func:`imfurn.perception.front_board`) -- what ``build_model`` does by default -- then compared
with the simulator's truth in the model's furniture frame.

    python bench/bench_board.py [--n 100] [--seed 0] [--kinds drawer,sliding_door,...]

Columns:
  in view %   the true board lies wholly inside the before image (else no quadrangle can be it)
  first %     the selected board (the best-scored kept candidate) is the true board:
              IoU >= 0.8 of the two rectangles in the true board's plane
  first, corners ≤ 2 cm %  stricter: every corner of the selected board within 2 cm of the truth
  kept %      a true board is among the kept candidates
  |dw| |dh|   median (90th percentile) width / height error of the selected board (mm)
  |dc|        median centre error (mm)
  cands       median candidates: quadrangles -> 3D candidates -> kept (paper: 81 -> 5)
  model ms    median wall time of build_model + front_board (whole IM-model), one thread
              (OpenCV / BLAS threads set to 1), p90 in brackets
  model CPU   median CPU time of the same (process time: what it costs one core even when
              the machine is shared)
  board ms    median wall time of front_board alone
  board CPU   median CPU time of front_board alone (the per-stage times below are CPU times too)
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from imfurn.camera import project  # noqa: E402
from imfurn.errors import ImfurnError  # noqa: E402
from imfurn.model.build import build_model  # noqa: E402
from imfurn.perception import front_board, quad_iou  # noqa: E402
from imfurn.sim import simulate_session  # noqa: E402

KINDS = ("drawer", "sliding_door", "rotating_door")


def board_truth(truth, model) -> np.ndarray:  # noqa: ANN001
    """(4, 3) true board corners (closed) in the model's furniture frame."""
    C = truth.furniture.board_corners_world(0.0)
    T = np.linalg.inv(truth.teach.T_world_odom @ model.T_teach_furniture)
    return C @ T[:3, :3].T + T[:3, 3]


def plane_iou(est: np.ndarray, true: np.ndarray) -> float:
    """IoU of two rectangles (4, 3) projected onto the true rectangle's plane."""
    o = true.mean(axis=0)
    h = true[1] - true[0]
    h /= np.linalg.norm(h)
    v = true[0] - true[3]
    v -= (v @ h) * h
    v /= np.linalg.norm(v)

    def uv(X: np.ndarray) -> np.ndarray:
        return 1000.0 * np.stack([(X - o) @ h, -(X - o) @ v], axis=1)  # mm: float32 inside

    return quad_iou(uv(est), uv(true))


def run(kind: str, n: int, seed: int, verbose: bool) -> dict[str, object]:
    rows = []
    for s in range(seed, seed + n):
        session, truth = simulate_session(kind, seed=s)
        t0 = time.perf_counter()
        c0 = time.process_time()
        try:
            model = build_model(session, board=False)
        except ImfurnError as exc:
            rows.append({"seed": s, "error": f"model: {exc}"})
            continue
        t1 = time.perf_counter()
        c1 = time.process_time()
        board = front_board(session, model)
        t2 = time.perf_counter()
        c2 = time.process_time()
        true = board_truth(truth, model)
        Ti = np.linalg.inv(truth.T_world_camera["before"])
        Cw = truth.furniture.board_corners_world(0.0)
        uv = project(Cw @ Ti[:3, :3].T + Ti[:3, 3], session.camera.K)
        k = session.camera
        in_view = bool(
            np.all((uv[:, 0] >= 0) & (uv[:, 0] <= k.width - 1))
            and np.all((uv[:, 1] >= 0) & (uv[:, 1] <= k.height - 1))
        )
        r = {
            "in_view": in_view,
            "seed": s,
            "t_model": 1000 * (t2 - t0),
            "cpu_model": 1000 * (c2 - c0),
            "t_board": 1000 * (t2 - t1),
            "cpu_board": 1000 * (c2 - c1),
            "n_quads": board.n_quadrangles,
            "n_cands": board.n_candidates,
            "n_kept": board.n_kept,
            "first": False,
            "kept": False,
            "in_cands": False,
            "stages": board.timings_ms,
        }
        ious = [plane_iou(c.corners, true) for c in board.candidates]
        r["in_cands"] = any(i >= 0.8 for i in ious)
        r["kept"] = any(i >= 0.8 and c.kept for i, c in zip(ious, board.candidates, strict=True))
        if board.corners is not None:
            r["first"] = plane_iou(board.corners, true) >= 0.8
            r["dw"] = abs(board.width - truth.board.width)
            r["dh"] = abs(board.height - truth.board.height)
            r["dc"] = float(np.linalg.norm(board.corners.mean(0) - true.mean(0)))
            r["strict"] = float(np.linalg.norm(board.corners - true, axis=1).max()) <= 0.02
        rows.append(r)
        if verbose and not r["first"]:
            print(
                f"  {kind} seed {s}: first={r['first']} kept={r['kept']} in_cands={r['in_cands']}"
                f" board_in_view={r['in_view']}"
                f" q={board.n_quadrangles} c={board.n_candidates} k={board.n_kept}"
                f" reason={board.reason}",
                file=sys.stderr,
            )
    return summarise(kind, rows)


def summarise(kind: str, rows: list[dict]) -> dict[str, object]:
    ok = [r for r in rows if "error" not in r]
    sel = [r for r in ok if "dw" in r]

    def med(key: str, rs: list[dict]) -> float:
        return float(np.median([r[key] for r in rs])) if rs else float("nan")

    stages: dict[str, list[float]] = {}
    for r in ok:
        for k, v in r["stages"].items():
            stages.setdefault(k, []).append(v)
    return {
        "stages": {k: float(np.median(v)) for k, v in stages.items()},
        "kind": kind,
        "n": len(rows),
        "errors": len(rows) - len(ok),
        "first": 100.0 * sum(r["first"] for r in ok) / max(1, len(rows)),
        "strict": 100.0 * sum(r.get("strict", False) for r in ok) / max(1, len(rows)),
        "dw90": 1000 * float(np.percentile([r["dw"] for r in sel], 90)) if sel else float("nan"),
        "dh90": 1000 * float(np.percentile([r["dh"] for r in sel], 90)) if sel else float("nan"),
        "kept": 100.0 * sum(r["kept"] for r in ok) / max(1, len(rows)),
        "in_cands": 100.0 * sum(r["in_cands"] for r in ok) / max(1, len(rows)),
        "in_view": 100.0 * sum(r["in_view"] for r in ok) / max(1, len(rows)),
        "dw": 1000 * med("dw", sel),
        "dh": 1000 * med("dh", sel),
        "dc": 1000 * med("dc", sel),
        "quads": med("n_quads", ok),
        "cands": med("n_cands", ok),
        "kept_n": med("n_kept", ok),
        "t_model": med("t_model", ok),
        "t_model90": float(np.percentile([r["t_model"] for r in ok], 90)) if ok else float("nan"),
        "t_board": med("t_board", ok),
        "cpu_model": med("cpu_model", ok),
        "cpu_board": med("cpu_board", ok),
    }


def table(results: list[dict]) -> str:
    head = (
        "| kind | n | board in view % | first % | first, corners ≤ 2 cm % | kept % | in cands % "
        "| median (p90) abs dw mm | median (p90) abs dh mm "
        "| median dc mm | cands: quads → 3D → kept | model ms (p90) | model CPU ms | board ms "
        "| board CPU ms |"
    )
    lines = [head, "|" + "---|" * 15]
    for r in results:
        lines.append(
            f"| {r['kind']} | {r['n']} | {r['in_view']:.0f} | {r['first']:.1f} | {r['strict']:.1f}"
            f" | {r['kept']:.1f} | {r['in_cands']:.1f}"
            f" | {r['dw']:.1f} ({r['dw90']:.0f}) | {r['dh']:.1f} ({r['dh90']:.0f}) | {r['dc']:.1f}"
            f" | {r['quads']:.0f} → {r['cands']:.0f} → {r['kept_n']:.0f}"
            f" | {r['t_model']:.0f} ({r['t_model90']:.0f}) | {r['cpu_model']:.0f}"
            f" | {r['t_board']:.0f} | {r['cpu_board']:.0f} |"
        )
    lines.append(
        "| paper (Fig. 10) | 1 | – | – | – | – | – | – | – | – | 81 → 5 | 4600 | – | – | – |"
    )
    lines.append("")
    lines.append("Median CPU time per stage of front_board (ms):")
    lines.append("")
    names = list(results[0]["stages"]) if results else []
    lines.append("| kind | " + " | ".join(names) + " |")
    lines.append("|" + "---|" * (len(names) + 1))
    for r in results:
        st = r["stages"]
        lines.append(f"| {r['kind']} | " + " | ".join(f"{st.get(k, 0):.1f}" for k in names) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--n", type=int, default=20, help="sessions per kind")
    ap.add_argument("--seed", type=int, default=0, help="first seed")
    ap.add_argument("--kinds", default=",".join(KINDS))
    ap.add_argument("--verbose", action="store_true", help="list the failures on stderr")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    results = [run(k, args.n, args.seed, args.verbose) for k in args.kinds.split(",")]
    print(table(results))


if __name__ == "__main__":
    main()
