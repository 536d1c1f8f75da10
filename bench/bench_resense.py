"""Benchmark of re-sensing the handle at the pre-grasp pose (issue: closed-loop opening).

For each kind, ``--n`` simulated sessions (``simulate_session(kind, seed=s)``, seeds ``--seed``
.. ``--seed + n - 1``), the IM-model built from each (``build_model``) and placed in the world
as the planner believes it (``scene_from_session``: through the teaching odometry, so its
drift shows).  The robot goes to a pre-grasp pose ``--standoff`` m in front of the predicted
grasp along the hand's approach (whole-body IK from where the teaching started); its camera
looks at the true, closed furniture there (:func:`imfurn.sim.look.camera_view`, sensor noise,
the session's lighting varied) and :func:`imfurn.perception.relocate.relocate_board` corrects
``T_world_furniture``, from the colour image alone (``image``), with the renderer's exact
depth image (``rgb-d``) and with that depth plus 1.5 mm of Gaussian noise per pixel
(``rgb-d noisy``).

    python bench/bench_resense.py [--n 30] [--seed 0] [--robot bundled|tiago] [--kinds ...]
                                  [--look pregrasp|start] [--standoff 0.12] [--others 2] [-v]

``--look start`` takes the image where the teaching started instead (the arm at rest, the base
facing the furniture): for a robot whose fixed camera does not see the board from the
pre-grasp pose (TIAGo's head is locked in its spec).

``--others k`` also shows each model, from the same pose, the ``k`` pieces of furniture of the
kind's previous sessions moved to where this one stands (their furniture frame on this one's:
another board, handle, size, colour and grain at the predicted place) and counts the wrong
boards accepted per mode.

Columns (grasp error: the model's grasp placed by T_world_furniture, its distance from the
true handle's grasp line as the execution check measures it, ``_close_on_handle``):
  sessions      sessions with a model of the kind taught, a board and a reachable pre-grasp
  before        median / p95 / worst grasp error with the prior (mm)
  after         the same with the relocation's T_world_furniture (a refusal keeps the prior)
  after (ok)    the same over the accepted relocations only
  refused       refusal rate (and the reasons, counted)
  ms            median (p95) wall time of one relocation
"""

from __future__ import annotations

import argparse
import collections
import os
import sys
import time
from dataclasses import dataclass, field

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
from bench_plan import load_robot  # noqa: E402  (the benches' one way to name a robot)

from imfurn.errors import ImfurnError  # noqa: E402
from imfurn.geometry import make_pose  # noqa: E402
from imfurn.model.build import build_model  # noqa: E402
from imfurn.perception.relocate import relocate_board  # noqa: E402
from imfurn.robot import MobileManipulator  # noqa: E402
from imfurn.sim import Furniture, Unreachable, simulate_session  # noqa: E402
from imfurn.sim.execute import _close_on_handle  # noqa: E402
from imfurn.sim.look import camera_view  # noqa: E402
from imfurn.sim.scenes import scene_from_session  # noqa: E402

cv2.setNumThreads(1)
KINDS = ("drawer", "sliding_door", "rotating_door")
MODES = ("image", "rgb-d", "rgb-d noisy")
DEPTH_NOISE = 0.0015  # m: per-pixel depth noise of the "rgb-d noisy" mode (seeded)


@dataclass
class Row:
    """One session: the grasp error before, after per mode, and the relocations."""

    seed: int
    before: float
    after: dict[str, float] = field(default_factory=dict)
    ok: dict[str, bool] = field(default_factory=dict)
    reason: dict[str, str | None] = field(default_factory=dict)
    ms: dict[str, float] = field(default_factory=dict)
    score: dict[str, float] = field(default_factory=dict)
    wrong: dict[str, int] = field(default_factory=dict)  # other furniture accepted, per mode
    shown: int = 0  # other furniture shown
    wrong_ecc: list[float] = field(default_factory=list)  # their patch ECC (colour image)


def pre_grasp(robot: MobileManipulator, T_world_hand: np.ndarray, q0: np.ndarray, d: float):  # noqa: ANN201
    """A configuration with the hand ``d`` m back from ``T_world_hand`` along its approach
    (whole-body IK from ``q0``), or None."""
    for back in (d, d - 0.03, d + 0.03):
        target = T_world_hand @ make_pose(t=[0.0, 0.0, -back])
        q, ok, _ = robot.ik(target, q0, move_base=True)
        if ok:
            return q
    return None


def _depth(mode: str, depth: np.ndarray, seed: int) -> np.ndarray | None:
    """The depth image a mode uses (None: the image alone)."""
    if mode == "image":
        return None
    if mode == "rgb-d noisy":
        return depth + np.random.default_rng([seed, 9]).normal(0.0, DEPTH_NOISE, depth.shape)
    return depth


def _moved_here(other: Furniture, here: Furniture) -> Furniture:
    """``other`` with its furniture frame where ``here`` has its own (world)."""
    spec = other.spec.model_copy(
        update={
            "pose": here.spec.pose,
            "board_height_above_floor": here.spec.board_height_above_floor,
        }
    )
    return Furniture(spec, other.motion)


def one(
    kind: str,
    seed: int,
    robot: MobileManipulator,
    standoff: float,
    look: str,
    others: list[Furniture] | tuple[()] = (),
) -> tuple[Row, Furniture] | str:
    """The relocation of one session (and the true furniture), or why the session does not
    count; ``others``: furniture to show the model at this one's place instead."""
    try:
        session, truth = simulate_session(kind, seed=seed, robot=robot)
    except Unreachable:
        return "no teachable furniture"
    try:
        model = build_model(session)
    except ImfurnError as exc:
        return f"no model ({type(exc).__name__})"
    if model.kind != kind:
        return "modelled as another kind"
    if model.board.corners is None or model.board.appearance_png is None:
        return "no board in the model"
    scene = scene_from_session(truth, model, robot)
    T_fh = np.asarray(model.grasp.T_furniture_hand)
    T_wf = scene.T_world_furniture
    q = pre_grasp(robot, T_wf @ T_fh, scene.q0, standoff) if look == "pregrasp" else scene.q0
    if q is None:
        return "pre-grasp pose unreachable"
    light = truth.lighting.varied(np.random.default_rng([seed, 5]), 0.1)
    view = camera_view(robot, q, truth.furniture, lighting=light, rng=np.random.default_rng(seed))
    furn = truth.furniture
    row = Row(seed, _close_on_handle(furn, T_wf @ T_fh, None).offset)
    for mode in MODES:
        depth = _depth(mode, view.depth, seed)
        t = time.perf_counter()
        r = relocate_board(model, view.image, view.intrinsics, view.T_world_camera, T_wf, depth)
        row.ms[mode] = 1e3 * (time.perf_counter() - t)
        row.after[mode] = _close_on_handle(furn, r.T_world_furniture @ T_fh, None).offset
        row.ok[mode], row.reason[mode], row.score[mode] = r.ok, r.reason, r.score
    for k, other in enumerate(others):
        there = _moved_here(other, furn)
        rng = np.random.default_rng([seed, 11, k])
        v = camera_view(robot, q, there, lighting=light, rng=rng)
        row.shown += 1
        for mode in MODES:
            depth = _depth(mode, v.depth, seed)
            r = relocate_board(model, v.image, v.intrinsics, v.T_world_camera, T_wf, depth)
            row.wrong[mode] = row.wrong.get(mode, 0) + int(r.ok)
            if mode == "image":
                row.wrong_ecc.append(r.score)
    return row, furn


def _mm(v: list[float]) -> str:
    if not v:
        return "-"
    a = 1e3 * np.asarray(v)
    return f"{np.median(a):.1f} / {np.percentile(a, 95):.1f} / {a.max():.1f}"


def _spread(v: list[float]) -> str:
    """Median / 5th percentile / largest of the finite values (ECC)."""
    a = np.asarray([x for x in v if np.isfinite(x)])
    if a.size == 0:
        return "-"
    return f"{np.median(a):.2f} (p5 {np.percentile(a, 5):.2f}, max {a.max():.2f})"


def table(results: dict[str, list[Row]], skipped: dict[str, collections.Counter]) -> str:
    head = "| kind | mode | sessions | before mm | after mm | after (ok) mm | refused | ms |"
    lines = [head, "|---|---|---|---|---|---|---|---|"]
    for kind, rows in results.items():
        for mode in MODES:
            ok = [r for r in rows if r.ok[mode]]
            ms = np.array([r.ms[mode] for r in rows]) if rows else np.zeros(1)
            lines.append(
                f"| {kind} | {mode} | {len(rows)} | {_mm([r.before for r in rows])} | "
                f"{_mm([r.after[mode] for r in rows])} | {_mm([r.after[mode] for r in ok])} | "
                f"{1 - len(ok) / max(1, len(rows)):.0%} | "
                f"{np.median(ms):.0f} ({np.percentile(ms, 95):.0f}) |"
            )
    lines.append("")
    for kind, rows in results.items():
        for mode in MODES:
            why = collections.Counter(r.reason[mode] for r in rows if not r.ok[mode])
            if why:
                lines.append(
                    f"* {kind}, {mode}, refused: "
                    + "; ".join(f"{n}x {w}" for w, n in why.most_common())
                )
        if skipped[kind]:
            lines.append(
                f"* {kind}, not counted: "
                + "; ".join(f"{n}x {w}" for w, n in skipped[kind].most_common())
            )
        shown = sum(r.shown for r in rows)
        if shown:
            lines.append(
                f"* {kind}, other furniture at the predicted place, accepted of {shown}: "
                + ", ".join(f"{m} {sum(r.wrong.get(m, 0) for r in rows)}" for m in MODES)
                + f"; their ECC {_spread([e for r in rows for e in r.wrong_ecc])}, the true "
                f"board's {_spread([r.score['image'] for r in rows])}"
            )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=30, help="sessions per kind")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--robot", default="bundled", choices=("bundled", "tiago"))
    ap.add_argument("--kinds", default=",".join(KINDS))
    ap.add_argument("--standoff", type=float, default=0.12, help="pre-grasp distance (m)")
    ap.add_argument(
        "--look",
        default="pregrasp",
        choices=("pregrasp", "start"),
        help="where the camera looks from: the pre-grasp pose, or where the teaching started",
    )
    ap.add_argument(
        "--others",
        type=int,
        default=0,
        help="also show each model this many other pieces of furniture at its place",
    )
    ap.add_argument("-v", "--verbose", action="store_true", help="one line per session")
    args = ap.parse_args()
    robot = load_robot(args.robot)
    results: dict[str, list[Row]] = {}
    skipped: dict[str, collections.Counter] = {}
    for kind in args.kinds.split(","):
        results[kind], skipped[kind] = [], collections.Counter()
        seen: list[Furniture] = []  # the kind's true furniture so far
        for s in range(args.seed, args.seed + args.n):
            shown = seen[-args.others :] if args.others > 0 else []
            found = one(kind, s, robot, args.standoff, args.look, shown)
            if isinstance(found, str):
                skipped[kind][found] += 1
                continue
            got, furniture = found
            seen.append(furniture)
            results[kind].append(got)
            if args.verbose:
                print(
                    f"{kind} {s}: before {got.before * 1e3:.1f} mm; "
                    + "; ".join(
                        f"{m} {got.after[m] * 1e3:.1f} mm ok={got.ok[m]} ecc={got.score[m]:.2f}"
                        f" {got.reason[m] or ''}"
                        for m in MODES
                    )
                    + (
                        f"; other furniture accepted {got.wrong}, ECC "
                        + ", ".join(f"{e:.2f}" for e in got.wrong_ecc)
                        if got.shown
                        else ""
                    ),
                    file=sys.stderr,
                    flush=True,
                )
    print(f"## robot {robot.name}: {args.n} sessions per kind, seeds {args.seed}..")
    if args.look == "pregrasp":
        print(f"camera at the pre-grasp pose, {args.standoff:.2f} m before the predicted grasp\n")
    else:
        print("camera where the teaching started (arm at rest), facing the furniture\n")
    print(table(results, skipped))


if __name__ == "__main__":
    main()
