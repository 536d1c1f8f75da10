"""The demo: for each kind, teach, model, plan, open and store, and write a report.

In: kind names (default: every installed kind), a robot, a seed.  Out: one :class:`DemoResult`
per kind, and a report folder (``index.html``, ``summary.json``/``.md``; per kind the session
bundle, model, plan, execution check and URDF; a model store).  Errors are measured in the
world frame against the simulator's truth.
"""

from __future__ import annotations

import html
import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from imfurn._files import atomic_write_text
from imfurn.errors import ImfurnError, InputError, OutputError
from imfurn.geometry import axis_angle_to
from imfurn.robot import MobileManipulator, RobotSpec, bundled_robot_spec

__all__ = ["DemoResult", "demo_seed", "run_demo", "start_pose", "summary_table"]

Progress = Callable[[str], None]


@dataclass
class DemoResult:
    """The summary of one kind's run (SI units; errors against the simulator's truth)."""

    kind: str
    ok: bool = False
    stage: str = "simulate"
    reason: str | None = None
    fitted_kind: str | None = None
    fit_error: float | None = None  # prismatic: axis error (deg); revolute: hinge error (mm)
    fit_error_unit: str = ""
    board_error_mm: float | None = None  # max |width, height error|
    candidates: tuple[int, int] | None = None  # before -> after selection
    planning_s: float | None = None  # the whole plan: initial pose, approach, opening, store
    opening_s: float | None = None  # of which the eq. (1) loop of the opening
    opened: float | None = None  # reached / taught opening
    max_force: float | None = None  # N, the largest force through the grip while opening
    grip_force: float | None = None  # N, the grip's limit
    estimate_error: float | None = None  # the online estimate's final error (fit_error_unit)
    placed: bool = False  # a place pose inside the opening was planned
    store_touches: int = 0  # store-stream poses that touch the furniture (reported apart)
    files: dict[str, str] = field(default_factory=dict)


def start_pose(
    robot: MobileManipulator, q_taught: np.ndarray, world_map: Any, rng: np.random.Generator
) -> np.ndarray:
    """A start state away from where the robot was taught: 0.3–0.6 m back and to a side,
    turned by 20–50°, with its footprint clear of the map (the first of a few draws)."""
    q = np.asarray(q_taught, dtype=np.float64).copy()
    x, y, phi = q[:3]
    for _ in range(20):
        back, side = rng.uniform(0.3, 0.6), rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 0.6)
        turn = rng.choice([-1.0, 1.0]) * math.radians(rng.uniform(20.0, 50.0))
        c, s = math.cos(phi), math.sin(phi)
        cand = q.copy()
        cand[:3] = (x - back * c - side * s, y - back * s + side * c, phi + turn)
        free = (
            world_map is None
            or world_map.empty
            or float(world_map.signed_distance(cand[None, :2])[0])
            > robot.spec.footprint_radius + 0.1
        )
        if free:
            return cand
    return q


def _fit_error(model: Any, truth: Any) -> tuple[float, str]:
    """The model's joint against the truth, in the world through the teach frame: the axis
    error (degrees) of a prismatic joint, else the distance (mm) between the two hinge lines'
    points nearest the grasp."""
    T_world_furniture = truth.teach.T_world_odom @ model.T_teach_furniture
    art = model.articulation.transformed(T_world_furniture, "world")
    true = truth.articulation_world
    if art.joint_type == "prismatic" or true.joint_type == "prismatic":
        return float(np.degrees(axis_angle_to(art.axis, true.axis))), "°"
    grasp = T_world_furniture[:3, 3]

    def foot(origin: np.ndarray, axis: np.ndarray) -> np.ndarray:
        return origin + ((grasp - origin) @ axis) * axis

    return float(
        np.linalg.norm(foot(art.origin, art.axis) - foot(true.origin, true.axis)) * 1000
    ), "mm"


class _KindRun:
    """One kind's run of the demo, stage by stage, filling in its :class:`DemoResult`; the files
    go to ``out/<kind>/``."""

    def __init__(
        self,
        res: DemoResult,
        robot: MobileManipulator,
        seed: int,
        out: Path,
        progress: Progress,
        store: Any,
    ) -> None:
        self.res, self.robot, self.seed, self.progress, self.store = (
            res,
            robot,
            seed,
            progress,
            store,
        )
        self.kind = res.kind
        self.dir = out / res.kind

    def run(self) -> DemoResult:
        """Teach, model and export; plan and execute when the teaching was modelled as the
        kind taught."""
        self.dir.mkdir(parents=True, exist_ok=True)
        session, truth = self.teach()
        model = self.model(session, truth)
        self.export(model, session)
        if model.kind != self.kind:
            self.res.reason = f"the teaching was modelled as a {model.kind}"
            return self.res
        plan, scene = self.plan(model, truth)
        if not plan.success and not plan.poses:
            self.res.reason = f"planning failed at {plan.stage}: {plan.reason}"
            return self.res
        self.execute(plan, scene)
        return self.res

    def _write(self, key: str, name: str, text: str) -> None:
        atomic_write_text(self.dir / name, text)
        self.res.files[key] = str(self.dir / name)

    def teach(self) -> tuple[Any, Any]:
        """A simulated teaching session, saved with its figure: (session, ground truth)."""
        from imfurn.report.teaching import teaching_figure
        from imfurn.sim import simulate_session

        self.progress(f"{self.kind}: simulating a teaching session (seed {self.seed})")
        session, truth = simulate_session(self.kind, seed=self.seed, robot=self.robot)
        session.save(self.dir / "session", overwrite=True)
        figure = teaching_figure(session, truth.teach.phases, self.dir / "teaching.png")
        self.res.files["teaching"] = str(figure)
        return session, truth

    def model(self, session: Any, truth: Any) -> Any:
        """The IM-model of the session, saved, with its errors against the truth."""
        from imfurn.model.build import build_model

        res = self.res
        res.stage = "model"
        self.progress(f"{self.kind}: building the IM-model (segmentation, fit, front board)")
        model = build_model(session, source=str(self.dir / "session"))
        self._write("model", "model.json", model.model_dump_json(indent=1) + "\n")
        res.fitted_kind = model.kind
        res.fit_error, res.fit_error_unit = _fit_error(model, truth)
        self._uncertainty(model, truth)
        board = model.board
        res.candidates = (board.n_candidates, board.n_kept)
        if board.width is not None and board.height is not None:
            res.board_error_mm = 1000 * max(
                abs(board.width - truth.board.width), abs(board.height - truth.board.height)
            )
        return model

    def _uncertainty(self, model: Any, truth: Any) -> None:
        """The model's 95 % regions over the true articulation (furniture frame)."""
        from imfurn.geometry import invert
        from imfurn.report.uncertainty import uncertainty_figure

        if model.kind != truth.kind:
            return
        T_world_f = truth.teach.T_world_odom @ model.T_teach_furniture
        true_f = truth.articulation_world.transformed(invert(T_world_f), "furniture")
        path = uncertainty_figure(model, self.dir / "uncertainty.png", true_f)
        self.res.files["uncertainty"] = str(path)

    def export(self, model: Any, session: Any) -> None:
        """The board figure, the model store's new version and the URDF (a figure or a URDF
        that cannot be made is reported, not fatal)."""
        from imfurn.model.urdf import to_urdf
        from imfurn.report.board import render_board_figure, write_png

        try:
            fig = render_board_figure(model, (session.before, session.after))
            self.res.files["board"] = str(write_png(self.dir / "board.png", fig, "board figure"))
        except ImfurnError as exc:
            self.progress(f"{self.kind}: no board figure ({exc})")
        key = f"demo/{self.kind}"
        version = self.store.put(key, model, note=f"demo seed {self.seed}")
        self.res.files["store"] = f"{self.store.path} ({key} v{version})"
        try:
            self._write("urdf", "furniture.urdf", to_urdf(model, name=f"{self.kind}_furniture"))
        except ImfurnError as exc:
            self.progress(f"{self.kind}: no URDF ({exc})")

    def plan(self, model: Any, truth: Any) -> tuple[Any, Any]:
        """The whole-body plan from a start pose away from the taught one, saved with its
        figure: (plan, scene)."""
        from imfurn.planning import Planner
        from imfurn.report.plan import plan_figure
        from imfurn.sim.execute import scene_from_session

        res = self.res
        res.stage = "plan"
        rng = np.random.default_rng([self.seed, 7])
        taught = scene_from_session(truth, model, self.robot)  # starts where the teaching did
        scene = replace(taught, q0=start_pose(self.robot, taught.q0, taught.world_map, rng))
        self.progress(f"{self.kind}: planning the whole-body motion from a new start pose")
        t = time.perf_counter()
        plan = Planner(self.robot, scene.world_map).plan(model, scene.T_world_furniture, scene.q0)
        res.planning_s = time.perf_counter() - t
        res.opening_s = plan.timings.get("opening")
        plan.save(self.dir / "plan.json")
        res.files["plan"] = str(self.dir / "plan.json")
        res.files["plan_figure"] = str(
            plan_figure(plan, model, self.dir / "plan.png", world_map=scene.world_map)
        )
        return plan, scene

    def execute(self, plan: Any, scene: Any) -> None:
        """The plan opened in the simulated world by the closed loop (the hand under impedance
        against the true mechanism, the articulation refit as it opens), with its figure;
        success as in the benchmarks."""
        from imfurn.report.execution import execution_figure
        from imfurn.sim.closed_loop import run_opening

        res = self.res
        res.stage = "execute"
        self.progress(f"{self.kind}: opening it in the simulated world (closed loop)")
        run = run_opening(
            plan, scene.model, scene.furniture, self.robot, scene.world_map, seed=self.seed
        )
        rep = run.report
        self._write("execution", "execution.json", rep.model_dump_json(indent=1) + "\n")
        try:
            res.files["execution_figure"] = str(execution_figure(run, self.dir / "execution.png"))
        except ImfurnError as exc:
            self.progress(f"{self.kind}: no execution figure ({exc})")
        res.opened = rep.reached_opening / rep.target_opening if rep.target_opening else None
        res.max_force, res.grip_force = rep.max_force, rep.grip_force
        res.estimate_error = rep.estimate_error
        res.placed = bool(plan.place_point is not None and plan.store)
        res.store_touches = int(rep.store_collisions)
        res.ok = bool(rep.success and plan.success)
        if not res.ok:
            why = rep.reasons or ([plan.reason] if plan.reason else [])
            res.reason = "; ".join(why) or "the execution check failed"
        res.stage = "done"


_COLUMNS = (
    "kind",
    "fit error",
    "board size error",
    "candidates",
    "planning",
    "opened",
    "grip force",
    "placed",
    "result",
)

#: what each column measures, and its unit (printed under the table)
COLUMN_NOTES = {
    "fit error": "the IM-model's hinge (mm from the true hinge line, at the grasp's height) or "
    "axis (deg) error against the simulator's truth, then the online estimate's at the end "
    "of the opening",
    "board size error": "largest error of the front board's width or height (mm)",
    "candidates": "front-board candidates before and after the selection",
    "planning": "time to plan the whole motion, of which the opening's eq. (1) loop",
    "opened": "the opening reached in the simulated world, as a share of the taught one",
    "grip force": "the largest force through the grip while opening, and the grip's limit (N)",
    "placed": "a place pose inside the opening was planned (store poses that touch the "
    "furniture are counted)",
    "result": "ok, or failed: the stage and why",
}


def _cells(r: DemoResult) -> list[str]:
    """The summary row of one result, one plain-text cell per :data:`_COLUMNS`."""
    fe = "-" if r.fit_error is None else f"{r.fit_error:.2f} {r.fit_error_unit}"
    if r.fit_error is not None and r.estimate_error is not None:
        fe += f" → {r.estimate_error:.2f}"
    be = "-" if r.board_error_mm is None else f"{r.board_error_mm:.1f} mm"
    cand = "-" if r.candidates is None else f"{r.candidates[0]} → {r.candidates[1]}"
    pt = "-" if r.planning_s is None else f"{r.planning_s * 1000:.0f} ms"
    if r.opening_s is not None:
        pt += f" (opening {r.opening_s * 1000:.0f} ms)"
    op = "-" if r.opened is None else f"{100 * r.opened:.0f}%"
    gf = "-" if r.max_force is None else f"{r.max_force:.1f} of {r.grip_force:.0f} N"
    ok = "ok" if r.ok else f"failed: {r.stage}: {r.reason}"
    placed = (
        "no"
        if not r.placed
        else ("yes" if not r.store_touches else f"yes, {r.store_touches} poses touch")
    )
    return [r.kind, fe, be, cand, pt, op, gf, placed, ok]


def _md_cell(text: str) -> str:
    # a reason may hold '|' or line breaks (a plugin's, an exception's): keep one row
    return " ".join(text.split()).replace("|", "\\|")


def _table(results: Sequence[DemoResult], notes: bool = True) -> str:
    rows = ["| " + " | ".join(_COLUMNS) + " |", "|" + "---|" * len(_COLUMNS)]
    for r in results:
        rows.append("| " + " | ".join(_md_cell(c) for c in _cells(r)) + " |")
    if notes:
        rows.append("")
        rows += [f"- {k}: {v}" for k, v in COLUMN_NOTES.items()]
    return "\n".join(rows)


def _e(text: object) -> str:
    """Text for HTML, quotes included (everything from a model, a plugin or a file)."""
    return html.escape(str(text), quote=True)


def _html(results: Sequence[DemoResult], out: Path, robot: str, seed: int) -> str:
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>imfurn demo</title>",
        "<style>body{font-family:sans-serif;max-width:1200px;margin:auto}"
        "table{border-collapse:collapse}td,th{border:1px solid #999;padding:4px 8px}"
        "img{max-width:100%;border:1px solid #ccc}</style></head><body>",
        f"<h1>imfurn demo</h1><p>robot <b>{_e(robot)}</b>, seed {_e(seed)}. Teach, model, "
        "plan from a new start pose, open in the simulated world, place an object inside.</p>",
        "<table><tr>" + "".join(f"<th>{_e(c)}</th>" for c in _COLUMNS) + "</tr>",
    ]
    for r in results:
        parts.append("<tr>" + "".join(f"<td>{_e(c)}</td>" for c in _cells(r)) + "</tr>")
    parts.append("</table><ul>")
    parts += [f"<li><b>{_e(k)}</b>: {_e(v)}</li>" for k, v in COLUMN_NOTES.items()]
    parts.append("</ul>")
    captions = {
        "teaching": "Teaching session (Fig. 5): base path, hand phases, the two images",
        "uncertainty": "How sure the IM-model is: its hinge or axis and grasp with their 95 % "
        "regions, over the true ones (furniture frame, top view)",
        "board": "Front board (Fig. 10): candidates, predicted contours, the selection",
        "plan_figure": "Plan: base path, furniture at several openings, clearance and C",
        "execution_figure": "Opening (closed loop): the force through the grip and the "
        "torque about it against the grip's limits, the commanded hand's distance from the "
        "true path, and the joint: true, IM-model and online estimate",
    }
    for r in results:
        parts.append(f"<h2>{_e(r.kind)}</h2>")
        if r.reason:
            parts.append(f"<p><b>{_e(r.stage)}</b>: {_e(r.reason)}</p>")
        for key, cap in captions.items():
            if key in r.files:
                parts.append(
                    f"<figure><img src='{_href(r.files[key], out)}'><figcaption>"
                    f"{_e(cap)}</figcaption></figure>"
                )
        links = [(k, v) for k, v in r.files.items() if k not in captions and k != "store"]
        parts.append(
            "<p>" + " · ".join(f"<a href='{_href(v, out)}'>{_e(k)}</a>" for k, v in links) + "</p>"
        )
    parts.append("</body></html>")
    return "\n".join(parts)


def _href(path: str, out: Path) -> str:
    """A relative link to ``path`` from the report folder, percent-encoded and escaped."""
    from urllib.parse import quote

    return _e(quote(Path(os.path.relpath(path, out)).as_posix()))


def demo_seed(seed: int, kind: str) -> int:
    """The seed of ``kind``'s run under the demo's ``seed``: from ``seed`` and the kind's name
    only (:func:`~imfurn.plugin.registry.kind_seed`), so that installing, removing or choosing
    other kinds changes nothing of this kind's run."""
    from imfurn.plugin.registry import kind_seed

    return int(kind_seed(int(seed), kind).generate_state(1)[0])


def run_demo(
    kinds: Sequence[str] | None = None,
    *,
    robot: RobotSpec | str | Path | None = None,
    seed: int = 0,
    out: str | Path = "imfurn-demo",
    progress: Progress | None = None,
) -> list[DemoResult]:
    """Run the demo for ``kinds`` (default: every installed kind) and write the report to
    ``out``; returns one :class:`DemoResult` per kind (a kind that fails does not stop the
    others)."""
    from imfurn.plugin.registry import default_registry
    from imfurn.store import ModelStore

    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"must be a non-negative integer, got {seed!r}", field="seed")
    reg = default_registry()
    known = reg.kinds()
    todo = list(kinds) if kinds else sorted(known)
    for k in todo:
        reg.owner(k)  # UnknownKind, listing the known ones
    spec = (
        robot
        if isinstance(robot, RobotSpec)
        else (RobotSpec.load(robot) if robot is not None else bundled_robot_spec())
    )
    model = MobileManipulator(spec)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError("exists and is not a folder", source=str(out))
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # under a regular file, read-only, name too long
        raise OutputError(
            f"cannot make the report folder {str(out)!r}: {exc.strerror or exc}"
        ) from exc
    say = progress or (lambda _m: None)
    store = ModelStore(out / "models.db")
    results = []
    for kind in todo:
        res = DemoResult(kind=kind)
        try:
            _KindRun(res, model, demo_seed(seed, kind), out, say, store).run()
        except ImfurnError as exc:  # reported in the table, at the stage it happened
            res.ok, res.reason = False, str(exc)
        results.append(res)
    summary = json.dumps([asdict(r) for r in results], indent=1)
    atomic_write_text(out / "summary.json", summary + "\n")
    atomic_write_text(out / "summary.md", _table(results) + "\n")
    atomic_write_text(out / "index.html", _html(results, out, spec.name, seed))
    return results


def summary_table(results: Sequence[DemoResult]) -> str:
    """The printed summary (Markdown)."""
    return _table(results)
