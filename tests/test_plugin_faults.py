"""A plugin's faults stay with its kind: whatever a hook raises or returns, every other kind
still works, the fault is the kind's reason for rejection, and strict mode raises."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import imfurn
from imfurn.errors import NoKindFits, PluginError
from imfurn.io.tracks import write_track
from imfurn.models import BoardGeometry
from imfurn.plugin.registry import get_plugin_manager
from imfurn.sim.synthetic import synthetic_track

from .plugin_fixtures import install_fake, misbehaving

BUILT_IN = ["drawer", "rotating_door", "sliding_door"]

FIT_FAULTS = {
    "fit:raise": "RuntimeError: boom in fit",
    "fit:exit": "SystemExit: 3",
    "fit:base": "NotAnException: not an Exception",
    "fit:sneaky": "Sneaky",
    "fit:unprintable": "Unprintable",
    "fit:recursion": "RecursionError",
    "fit:string": "str, not KindFit",
    "fit:joint_type": "joint_type must be 'prismatic' or 'revolute', got 'twisting'",
    "fit:declared_joint": "the kind is declared 'prismatic'",
    "fit:n_params": "n_params must be an integer, got str",
    "fit:n_params_huge": "n_params must be 0 to 64",
    "fit:params": "params must be a dict, got int",
    "fit:param_value": r"params\['x'\] must be a string, boolean, integer or finite float",
    "fit:log_prior": "log_prior must be a number, got str",
    "fit:log_prior_nan": r"log_prior must be a number within ±1e\+06",
    "fit:log_prior_huge": r"log_prior must be a number within ±1e\+06",
    "fit:radius": "radius must be a positive number",
    "fit:scale": "scale must be a positive number",
    "fit:axis": "axis must not be zero",
    "fit:residuals": r"residuals must have shape \(\d+,\)",
    "fit:negative": r"residuals must be distances",
    "fit:residuals_huge": r"residuals must be finite numbers within",
    "fit:param_key": "params keys must be strings",
    "fit:q": "q must be numbers, got str",
    "fit:reason": "reason must be a string or None, got int",
    "fit:at_bound": "at_bound must be a tuple",
    "fit:mutate": "read-only",
    "fit:none": "gave no answer for kind 'zz'",
}
BOARD_FAULTS = {
    "board:raise": "RuntimeError: boom in board",
    "board:exit": "SystemExit: 3",
    "board:base": "NotAnException",
    "board:3x3": r"expected a 4x4 pose, got shape \(3, 3\)",
    "board:nan": "the pose is not finite",
    "board:string": "expected a 4x4 pose, got str",
    "board:scaled": "not a rigid transform",
    "board:mirrored": "not a rigid transform",
    "board:none": "gave no answer for kind 'zz'",
}


def _install(site: Path, mode: str) -> None:
    module = "imfurn_misbehaving_" + mode.replace(":", "_")  # one module per misbehaviour
    install_fake(site, "imfurn-misbehaving", "zz_faulty", module, misbehaving(mode))


@pytest.fixture(scope="module")
def drawer_track():
    return synthetic_track("drawer", np.random.default_rng(1))


@pytest.fixture(scope="module")
def without_plugin(drawer_track):
    """The analysis of the drawer track with the built-in kinds alone."""
    reg = get_plugin_manager(only=BUILT_IN)
    return imfurn.analyse_track(
        drawer_track.positions, orientations=drawer_track.orientations, registry=reg
    )


def _check_isolated(drawer_track, without_plugin, mode: str, match: str) -> None:
    # the built-ins and the faulty plugin only: a third-party kind installed beside them
    # shares the scores' noise and turn scales, which is not what this test is about
    reg = get_plugin_manager(only=[*BUILT_IN, "zz_faulty"])
    assert "zz" in reg.kinds()
    P = drawer_track.positions.copy()
    an = imfurn.analyse_track(P, orientations=drawer_track.orientations, registry=reg)
    # every other kind works exactly as without the faulty plugin
    assert an.articulation.model_dump_json() == without_plugin.articulation.model_dump_json()
    assert [(c.kind, c.score, c.reason) for c in an.candidates] == [
        (c.kind, c.score, c.reason) for c in without_plugin.candidates
    ]
    np.testing.assert_array_equal(P, drawer_track.positions)
    # the fault is the kind's reason, naming the plugin
    assert set(an.failed) == {"zz"}
    assert "plugin 'zz_faulty'" in an.failed["zz"]
    assert len(an.failed["zz"].splitlines()) == 1
    assert re.search(match, an.failed["zz"]), an.failed["zz"]
    status = {s.name: s for s in reg.statuses()}["zz_faulty"]
    if not mode.endswith(":none"):
        assert status.status == "faulty" and re.search(match, status.reason)
        strict = get_plugin_manager(only=[*BUILT_IN, "zz_faulty"], strict=True)
        with pytest.raises(PluginError, match="zz_faulty"):
            imfurn.analyse_track(P, orientations=drawer_track.orientations, registry=strict)


@pytest.mark.parametrize(("mode", "match"), list(FIT_FAULTS.items()))
def test_a_faulty_fit_costs_only_its_kind(site, drawer_track, without_plugin, mode, match):
    _install(site, mode)
    _check_isolated(drawer_track, without_plugin, mode, match)


@pytest.mark.parametrize(("mode", "match"), list(BOARD_FAULTS.items()))
def test_a_faulty_board_motion_costs_only_its_kind(site, drawer_track, without_plugin, mode, match):
    _install(site, mode)
    _check_isolated(drawer_track, without_plugin, mode, match)


def test_a_faulty_kind_is_a_candidate_of_no_kind_fits(site):
    _install(site, "fit:joint_type")
    reg = get_plugin_manager(only=[*BUILT_IN, "zz_faulty"])
    rng = np.random.default_rng(1)
    walk = np.cumsum(rng.normal(0, 0.02, (80, 3)), axis=0) + [0.6, 0, 0.8]
    with pytest.raises(NoKindFits) as exc:
        imfurn.fit_track(walk, registry=reg)
    reasons = dict(exc.value.candidates)
    assert set(reasons) == {*BUILT_IN, "zz"}
    assert "twisting" in reasons["zz"]
    # asked for by name, the faulty kind is refused cleanly too
    with pytest.raises(NoKindFits, match="no kind plugin produced a fit") as exc:
        imfurn.fit_track(walk, kind="zz", registry=reg)
    assert [k for k, _ in exc.value.candidates] == ["zz"]


def test_a_real_keyboard_interrupt_is_not_swallowed(site, drawer_track):
    _install(site, "fit:interrupt")
    reg = get_plugin_manager()
    with pytest.raises(KeyboardInterrupt):
        imfurn.fit_track(drawer_track.positions, registry=reg)


@pytest.mark.parametrize(
    ("mode", "reason"),
    [
        ("import:exit", "import failed: SystemExit: 3"),
        ("import:base", "import failed: NotAnException"),
        ("kinds:exit", "imfurn_kinds raised SystemExit: 3"),
        ("kinds:sneaky", "imfurn_kinds raised Sneaky"),
    ],
)
def test_system_exit_while_loading_is_a_broken_plugin(site, mode, reason):
    _install(site, mode)
    reg = get_plugin_manager()
    status = {s.name: s for s in reg.statuses()}["zz_faulty"]
    assert status.status == "broken" and reason in status.reason
    assert set(BUILT_IN) <= set(reg.kinds()) and "zz" not in reg.kinds()
    with pytest.raises(PluginError, match="zz_faulty"):
        get_plugin_manager(strict=True)


@pytest.mark.parametrize(
    ("mode", "match"),
    [
        ("afb:raise", "RuntimeError: boom in afb"),
        ("afb:exit", "SystemExit"),
        ("afb:garbage", "invalid answer: .*Field required"),
        ("afb:other_kind", "an articulation of kind 'drawer', not 'zz'"),
        ("afb:none", "gave no answer"),
    ],
)
def test_a_faulty_ground_truth_is_a_plugin_error(site, mode, match):
    _install(site, mode)
    reg = get_plugin_manager()
    with pytest.raises(PluginError, match=match):
        reg.articulation_for_board("zz", BoardGeometry(width=0.5, height=0.3))
    assert reg.articulation_for_board("drawer", BoardGeometry(width=0.5, height=0.3))


def test_plugin_guard_keeps_the_loaded_plugin_when_a_name_is_taken():
    reg = get_plugin_manager(only=["drawer"])
    assert not reg.register(object(), "drawer")
    assert {s.name: s for s in reg.statuses()}["drawer"].status == "ok"
    assert "drawer" in reg.kinds()


# ----------------------------------------------------------------------------- the command


def _env(site: Path) -> dict[str, str]:
    env = {**os.environ, "PYTHONPATH": str(site)}
    env.pop("IMFURN_PLUGINS", None)
    return env


def test_fit_track_command_survives_a_faulty_board_motion(site, tmp_path, drawer_track):
    _install(site, "board:raise")
    csv = tmp_path / "drawer.csv"
    write_track(
        csv,
        drawer_track.positions,
        times=drawer_track.times,
        orientations=drawer_track.orientations,
    )
    out = subprocess.run(
        [sys.executable, "-m", "imfurn.cli", "fit-track", str(csv)],
        capture_output=True,
        text=True,
        env=_env(site),
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("kind        drawer")
    assert "not zz" in out.stdout and "boom in board" in out.stdout
    assert "Traceback" not in out.stderr


def test_plugins_command_lists_a_plugin_that_exits_at_import(site):
    _install(site, "import:exit")
    out = subprocess.run(
        [sys.executable, "-m", "imfurn.cli", "plugins"],
        capture_output=True,
        text=True,
        env=_env(site),
    )
    assert out.returncode == 0, out.stderr
    line = [ln for ln in out.stdout.splitlines() if ln.startswith("zz_faulty")]
    assert line and "broken: import failed: SystemExit: 3" in line[0]
    assert any(ln.startswith("drawer") and "ok" in ln for ln in out.stdout.splitlines())
