"""Benchmark of simulated teaching sessions and of the IM-model recovered from them.

For each kind, N simulated sessions (random furniture, pose, lighting, teacher, noise; the
bundled robot unless ``--robot``) are modelled from what the robot recorded — joint angles,
odometry, gripper — never from ground-truth hand poses.  Seeded: the same command prints the
same table.

    python bench/bench_session.py [--n 100] [--seed 0] [--robot SPEC]

Columns
  taught        sessions the simulated teacher could teach (12 random furniture draws each)
  kind ok       the model's kind is the simulated one
  dir err       prismatic: angle between the fitted and true axis (deg), in the world through
                the start odometry (includes the odometry's heading drift)
  dir furn.     the same relative to the board, in the furniture frame
  hinge err     revolute: hinge-axis position error (mm) relative to the grasp point, in the
                furniture frame (what the model stores and the planner uses)
  hinge world   the same in the world, through the odometry's start pose (includes the
                odometry drift accumulated while the base moved)
  radius err    |fitted - true| grasp radius (mm)
  range err     |fitted - true| taught opening (mm or deg)
  phases ±1     all four phase boundaries within one sample of the truth
  opened        taught opening / requested opening (median)
  sim s         time to simulate one session (scan, two images, log)
  model ms      time to build the model (trajectory, segmentation, fit)
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from imfurn.errors import NoKindFits
from imfurn.geometry import axis_angle_to, invert
from imfurn.model.build import build_model
from imfurn.robot import MobileManipulator, RobotSpec
from imfurn.sim import simulate_session
from imfurn.sim.session import SimTruth
from imfurn.sim.teacher import Unreachable

KINDS = ("drawer", "sliding_door", "rotating_door")
BOUNDARIES = ("insert", "handle", "release", "return")


def true_furniture_frame(truth: SimTruth, handle_start: int) -> np.ndarray:
    """``T_world_furniture`` of the truth: at the handle with the furniture closed, x = the
    board's outward normal (the furniture's own x), z up."""
    T = truth.teach.T_world_handle[handle_start].copy()
    x = -T[:3, 2]  # the grasp frame's approach axis points into the board
    x[2] = 0.0
    x /= np.linalg.norm(x)
    z = np.array([0.0, 0.0, 1.0])
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    return T


def hinge_offset(art_origin: np.ndarray, art_axis: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """The point of the hinge axis closest to ``ref``, minus ``ref``."""
    d = ref - art_origin
    return art_origin + (d @ art_axis) * art_axis - ref


def one(kind: str, seed: int, robot: MobileManipulator) -> dict[str, float]:
    t0 = time.perf_counter()
    try:
        session, truth = simulate_session(kind, seed=seed, robot=robot)
    except Unreachable:
        return {"taught": 0.0}
    t_sim = time.perf_counter() - t0
    t0 = time.perf_counter()
    try:
        model = build_model(session)
    except NoKindFits:
        return {
            "taught": 1.0,
            "ok": 0.0,
            "phases": 0.0,
            "opened": truth.opening / truth.teach.requested_opening,
        }
    t_model = time.perf_counter() - t0
    out: dict[str, float] = {
        "taught": 1.0,
        "sim": t_sim,
        "model": t_model,
        "ok": float(model.kind == kind),
    }
    tp = truth.teach.phases.as_dict()
    mp = model.provenance["phases"]
    mp = {k if k != "return" else "ret": v for k, v in mp.items()}
    tp = {k if k != "return" else "ret": v for k, v in tp.items()}
    names = [b if b != "return" else "ret" for b in BOUNDARIES]
    out["phases"] = float(all(abs(mp[b][0] - tp[b][0]) <= 1 for b in names))
    out["opened"] = truth.opening / truth.teach.requested_opening
    if model.kind != kind:
        return out
    art_w_true = truth.articulation_world
    art = model.articulation
    T_odom_f = model.T_teach_furniture
    T_world_f = truth.teach.T_world_odom @ T_odom_f
    hs = tp["handle"][0]
    T_wf_true = true_furniture_frame(truth, hs)
    true_f = art_w_true.transformed(invert(T_wf_true), "furniture")
    lo, hi = art.q_range
    t_lo, t_hi = art_w_true.q_range
    scale = 1000.0 if art.joint_type == "prismatic" else float(np.degrees(1.0))
    out["range"] = abs((hi - lo) - (t_hi - t_lo)) * scale
    if art.joint_type == "prismatic":
        # the axis in the world through the start odometry, and relative to the board
        out["dir"] = float(np.degrees(axis_angle_to(T_world_f[:3, :3] @ art.axis, art_w_true.axis)))
        out["dir_f"] = float(np.degrees(axis_angle_to(art.axis, true_f.axis)))
    else:
        grasp = np.zeros(3)
        out["hinge"] = float(
            np.linalg.norm(
                hinge_offset(art.origin, art.axis, grasp)
                - hinge_offset(true_f.origin, true_f.axis, grasp)
            )
            * 1000
        )
        g_w = T_wf_true[:3, 3]
        w_origin = T_world_f[:3, :3] @ art.origin + T_world_f[:3, 3]
        w_axis = T_world_f[:3, :3] @ art.axis
        out["hinge_w"] = float(
            np.linalg.norm(
                hinge_offset(w_origin, w_axis, g_w)
                - hinge_offset(art_w_true.origin, art_w_true.axis, g_w)
            )
            * 1000
        )
        out["radius"] = abs(float(art.radius) - float(true_f.radius)) * 1000
        out["dir"] = float(np.degrees(axis_angle_to(w_axis, art_w_true.axis)))
    return out


def median(rows: list[dict[str, float]], key: str) -> float:
    v = [r[key] for r in rows if key in r]
    return float(np.median(v)) if v else float("nan")


def fmt(x: float, spec: str = ".1f") -> str:
    return "-" if not np.isfinite(x) else format(x, spec)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100, help="sessions per kind")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--robot", default=None, help="RobotSpec file (default: the bundled robot)")
    args = ap.parse_args()
    robot = (
        MobileManipulator(RobotSpec.load(args.robot)) if args.robot else MobileManipulator.bundled()
    )
    print(f"robot {robot.name}, {args.n} sessions per kind, seed {args.seed}\n")
    head = (
        "| kind | taught | kind ok | dir err ° (median / p95) | dir furn. ° | "
        "hinge err mm (median / p95) | hinge world mm | radius err mm | range err | phases ±1 | "
        "opened | sim s | "
        "model ms |"
    )
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for ki, kind in enumerate(KINDS):
        rows = [one(kind, args.seed * 100003 + ki * 10007 + i, robot) for i in range(args.n)]
        n_all = len(rows)
        rows = [r for r in rows if r["taught"]]
        ok = [r for r in rows if r["ok"]]
        d = [r["dir"] for r in ok if "dir" in r]
        h = [r["hinge"] for r in ok if "hinge" in r]
        dir_s = f"{np.median(d):.2f} / {np.percentile(d, 95):.2f}" if d else "-"
        hin_s = f"{np.median(h):.1f} / {np.percentile(h, 95):.1f}" if h else "-"
        unit = "mm" if kind != "rotating_door" else "°"
        print(
            f"| {kind} | {100 * len(rows) / n_all:.0f}% | {100 * len(ok) / len(rows):.0f}% | "
            f"{dir_s} | {fmt(median(ok, 'dir_f'), '.2f')} | {hin_s} | "
            f"{fmt(median(ok, 'hinge_w'))} | {fmt(median(ok, 'radius'))} | "
            f"{median(ok, 'range'):.1f} {unit} | "
            f"{100 * np.mean([r['phases'] for r in rows]):.0f}% | "
            f"{100 * median(rows, 'opened'):.0f}% | {median(rows, 'sim'):.2f} | "
            f"{1000 * median(rows, 'model'):.0f} |"
        )


if __name__ == "__main__":
    main()
