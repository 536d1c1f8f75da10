"""Benchmark of simulated teaching sessions and of the IM-model recovered from them.

For each kind, N simulated sessions (random furniture, pose, lighting, teacher, noise; the
bundled robot unless ``--robot``) are modelled from what the robot recorded — joint angles,
odometry, gripper — never from ground-truth hand poses.  Seeded: the same command prints the
same table.

    python bench/bench_session.py [--n 100] [--seed 0] [--robot SPEC] [--base-scans]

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
  model ms      CPU time (time.process_time) to build the model (odometry fix, trajectory,
                segmentation, fit, board); run with OMP_NUM_THREADS=1 for one core
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from imfurn.errors import NoKindFits
from imfurn.geometry import axis_angle_to, invert
from imfurn.model.build import build_model
from imfurn.model.registration import corrected_odometry
from imfurn.model.uncertainty import _basis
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


CHI2_95 = {2: 5.991, 3: 7.815}


def _inside(err: np.ndarray, cov: np.ndarray) -> float:
    """1.0 when ``err`` lies in the 95 % region of ``cov``."""
    d2 = float(err @ np.linalg.solve(cov, err))
    return float(d2 <= CHI2_95[len(err)])


def one(
    kind: str, seed: int, robot: MobileManipulator, base_scans: bool = False
) -> dict[str, float]:
    """The figures of one session's model with the second scan's fix (keys as the columns),
    without it (the same keys prefixed ``raw_``) and, with ``base_scans``, with the base
    laser's scans during teaching (prefixed ``base_``; the second scan kept as the fallback)."""
    t0 = time.perf_counter()
    try:
        session, truth = simulate_session(kind, seed=seed, robot=robot, base_scans=base_scans)
    except Unreachable:
        return {"taught": 0.0}
    t_sim = time.perf_counter() - t0
    no_base = {"base_scans": None, "base_scan_ranges": None}
    bare = session.model_copy(update={"scan_after": None, "scan_after_points": None, **no_base})
    out = figures(kind, bare, truth, t_sim)
    fixed = figures(kind, session.model_copy(update=no_base), truth, t_sim)
    fixed.update({f"raw_{k}": v for k, v in out.items()})
    if base_scans:
        based = figures(kind, session, truth, t_sim)
        fixed.update({f"base_{k}": v for k, v in based.items()})
        exact = figures(kind, bare.with_odometry(true_odometry(truth)), truth, t_sim)
        fixed.update({f"true_{k}": v for k, v in exact.items()})
    return fixed


def true_odometry(truth: SimTruth) -> np.ndarray:
    """(N, 3) the true base poses ``(x, y, phi)`` in the teach frame: odometry without drift."""
    T_ow = invert(truth.teach.T_world_odom)
    poses = [T_ow @ T for T in truth.teach.T_world_base]
    return np.array([(T[0, 3], T[1, 3], np.arctan2(T[1, 0], T[0, 0])) for T in poses])


def heading_errors(session, truth: SimTruth) -> np.ndarray:
    """(N,) |corrected - true| heading (deg) at every sample, teach frame."""
    drift, _ = corrected_odometry(session)
    true = true_odometry(truth)[:, 2]
    return np.degrees(np.abs(np.angle(np.exp(1j * (drift.odometry[:, 2] - true)))))


def figures(kind: str, session, truth: SimTruth, t_sim: float) -> dict[str, float]:
    t0 = time.process_time()
    try:
        model = build_model(session)
    except NoKindFits:
        return {
            "taught": 1.0,
            "ok": 0.0,
            "phases": 0.0,
            "opened": truth.opening / truth.teach.requested_opening,
        }
    t_model = time.process_time() - t0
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
    fix = model.provenance.get("odometry_fix", {})
    if fix.get("source") == "base_scans":
        out["fix_ok"] = float(fix.get("status") == "applied")
        out["fix_err"] = float(heading_errors(session, truth).max())
    elif fix.get("status") != "no_second_scan":
        out["fix_ok"] = float(fix.get("status") == "applied")
        if fix.get("status") == "applied":
            k = len(truth.teach.T_world_base) - 1
            Tb = invert(truth.teach.T_world_odom) @ truth.teach.T_world_base[k]
            true_err = np.arctan2(Tb[1, 0], Tb[0, 0]) - session.odometry()[k, 2]
            out["fix_err"] = abs(fix["heading_deg"] - float(np.degrees(true_err)))
    art_w_true = truth.articulation_world
    art = model.articulation
    T_odom_f = model.T_teach_furniture
    T_world_f = truth.teach.T_world_odom @ T_odom_f
    hs = tp["handle"][0]
    T_wf_true = true_furniture_frame(truth, hs)
    true_f = art_w_true.transformed(invert(T_wf_true), "furniture")
    unc = model.uncertainty
    R_fw = T_world_f[:3, :3].T  # world -> model furniture axes
    g_true_f = R_fw @ (T_wf_true[:3, 3] - T_world_f[:3, 3])  # the model's grasp is at 0
    out["grasp_w"] = float(np.linalg.norm(g_true_f)) * 1000
    if unc is not None:
        out["cal_grasp"] = _inside(g_true_f[:2], unc.grasp[:2, :2])
    lo, hi = art.q_range
    t_lo, t_hi = art_w_true.q_range
    scale = 1000.0 if art.joint_type == "prismatic" else float(np.degrees(1.0))
    out["range"] = abs((hi - lo) - (t_hi - t_lo)) * scale
    if art.joint_type == "prismatic":
        # the axis in the world through the start odometry, and relative to the board
        out["dir"] = float(np.degrees(axis_angle_to(T_world_f[:3, :3] @ art.axis, art_w_true.axis)))
        out["dir_f"] = float(np.degrees(axis_angle_to(art.axis, true_f.axis)))
        if unc is not None and unc.axis is not None:
            u, w = _basis(art.axis, art.up)
            a_true = R_fw @ art_w_true.axis
            a_true = a_true if a_true @ art.axis > 0 else -a_true
            out["cal_axis"] = _inside(np.array([a_true @ u, a_true @ w]), unc.axis)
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
        if unc is not None and unc.hinge is not None:
            h_true_w = g_w + hinge_offset(art_w_true.origin, art_w_true.axis, g_w)
            h_true = R_fw @ (h_true_w - T_world_f[:3, 3])
            h_model = hinge_offset(art.origin, art.axis, np.zeros(3))
            h_err = h_true - h_model
            out["cal_hinge"] = _inside(unc.hinge_basis @ h_err, unc.hinge)
        out["dir"] = float(np.degrees(axis_angle_to(w_axis, art_w_true.axis)))
    return out


def median(rows: list[dict[str, float]], key: str) -> float:
    v = [r[key] for r in rows if key in r]
    return float(np.median(v)) if v else float("nan")


def fmt(x: float, spec: str = ".1f") -> str:
    return "-" if not np.isfinite(x) else format(x, spec)


def tail(rows: list[dict[str, float]], key: str, spec: str = ".1f") -> str:
    """``median / p95 / worst`` of ``key`` over the rows that have it."""
    v = np.array([r[key] for r in rows if key in r])
    if not len(v):
        return "-"
    return " / ".join(format(x, spec) for x in (np.median(v), np.percentile(v, 95), v.max()))


LIMITS = {"hinge_w": 1.0, "grasp_w": 1.0, "dir": 0.1}


def worse_rows(rows: list[dict[str, float]], pre: str = "") -> list[tuple[int, str]]:
    """``(row, what)`` of the sessions whose model with the fix (keys prefixed ``pre``) is
    worse than without (``raw_``) by more than 1 mm (hinge, grasp) or 0.1° (direction), of
    those modelled right both ways."""
    out = []
    for i, r in enumerate(rows):
        if not (r.get(f"{pre}ok") and r.get("raw_ok")):
            continue
        bad = [
            f"{k} {r[f'raw_{k}']:.2f} -> {r[pre + k]:.2f}"
            for k, lim in LIMITS.items()
            if pre + k in r and r[pre + k] > r[f"raw_{k}"] + lim
        ]
        if bad:
            out.append((i, ", ".join(bad)))
    return out


def worse(rows: list[dict[str, float]], pre: str = "") -> str:
    """How many sessions :func:`worse_rows` finds, of those modelled right both ways."""
    both = [r for r in rows if r.get(f"{pre}ok") and r.get("raw_ok")]
    return f"{len(worse_rows(rows, pre))}/{len(both)}"


def share(rows: list[dict[str, float]], key: str) -> str:
    v = [r[key] for r in rows if key in r]
    return f"{100 * np.mean(v):.0f}%" if v else "-"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100, help="sessions per kind")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--robot", default=None, help="RobotSpec file (default: the bundled robot)")
    ap.add_argument(
        "--base-scans",
        action="store_true",
        help="simulate the base laser's level scans during teaching and model with them too",
    )
    ap.add_argument("--kinds", default=",".join(KINDS), help="comma-separated kinds")
    args = ap.parse_args()
    robot = (
        MobileManipulator(RobotSpec.load(args.robot)) if args.robot else MobileManipulator.bundled()
    )
    kinds = [k for k in args.kinds.split(",") if k]
    print(f"robot {robot.name}, {args.n} sessions per kind, seed {args.seed}\n")
    results = {}
    for kind in kinds:
        ki = KINDS.index(kind)
        seeds = [args.seed * 100003 + ki * 10007 + i for i in range(args.n)]
        rows = [one(kind, sd, robot, args.base_scans) | {"seed": sd} for sd in seeds]
        results[kind] = (len(rows), [r for r in rows if r["taught"]])
    head = (
        "| kind | taught | kind ok | phases ±1 | opened | range err | radius err mm | "
        "dir furn. ° | hinge furn. mm | sim s | model ms (median / p95 / worst) |"
    )
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for kind, (n_all, rows) in results.items():
        ok = [r for r in rows if r.get("ok")]
        unit = "mm" if kind != "rotating_door" else "°"
        print(
            f"| {kind} | {100 * len(rows) / n_all:.0f}% | {share(rows, 'ok')} | "
            f"{share(rows, 'phases')} | {100 * median(rows, 'opened'):.0f}% | "
            f"{fmt(median(ok, 'range'))} {unit} | {fmt(median(ok, 'radius'))} | "
            f"{fmt(median(ok, 'dir_f'), '.2f')} | {fmt(median(ok, 'hinge'))} | "
            f"{median(rows, 'sim'):.2f} | {tail(rows, 'model', '.3f')} |"
        )
    print("\nWhat the robot uses to open, in the world (median / p95 / worst), as recorded, with")
    print("the second scan's heading fix and (--base-scans) with the base laser's scans;")
    print("calibration = share of sessions whose truth lies in the model's 95 % region (axis or")
    print("hinge; grasp: horizontal position); fix err: the second scan's heading error, or the")
    print("base scans' worst corrected heading over the samples (deg).\n")
    head = (
        "| kind | odometry | dir err ° | hinge world mm | grasp world mm | "
        "in 95 % (axis / hinge) | in 95 % (grasp) | fix used | fix err ° | worse | model ms |"
    )
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    modes = [("as recorded", "raw_"), ("fixed by 2nd scan", "")]
    if args.base_scans:
        modes += [("base scans", "base_"), ("true base poses", "true_")]
    prefixes = ("raw_", "base_", "true_")
    for kind, (_, rows) in results.items():
        for label, pre in modes:
            if pre:
                ok = [{k[len(pre) :]: v for k, v in r.items() if k.startswith(pre)} for r in rows]
            else:
                ok = [{k: v for k, v in r.items() if not k.startswith(prefixes)} for r in rows]
            ok = [r for r in ok if r.get("ok")]
            cal = "cal_axis" if kind != "rotating_door" else "cal_hinge"
            dirs = tail(ok, "dir", ".2f") if kind != "rotating_door" else "-"
            fixed = pre in ("", "base_")
            in_ms = [{**r, "model": 1000.0 * r["model"]} for r in ok if "model" in r]
            print(
                f"| {kind} | {label} | {dirs} | "
                f"{tail(ok, 'hinge_w')} | {tail(ok, 'grasp_w')} | {share(ok, cal)} | "
                f"{share(ok, 'cal_grasp')} | {share(ok, 'fix_ok') if fixed else '-'} | "
                f"{tail(ok, 'fix_err', '.3f') if fixed else '-'} | "
                f"{worse(rows, pre) if fixed else '-'} | {tail(in_ms, 'model', '.0f')} |"
            )
    print("\nSessions made worse by more than 1 mm / 0.1° (seed: figure as recorded -> fixed):\n")
    for kind, (_, rows) in results.items():
        for label, pre in modes[1:3]:
            for i, what in worse_rows(rows, pre):
                r = rows[i]
                exact = ""
                if "true_ok" in r:
                    exact = (
                        " (true base poses: "
                        + ", ".join(f"{k} {r['true_' + k]:.2f}" for k in LIMITS if "true_" + k in r)
                        + ")"
                    )
                print(f"- {kind}, {label}, seed {int(r['seed'])}: {what}{exact}")


if __name__ == "__main__":
    main()
