"""Plugin discovery, fault isolation, the environment switch and strict mode."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

import imfurn
from imfurn.errors import NoKindFits, PluginError, UnknownKind
from imfurn.plugin.registry import get_plugin_manager
from imfurn.sim.synthetic import synthetic_track

from .plugin_fixtures import (
    BAD_KINDS,
    CLASHING,
    GARBAGE_FIT,
    GOOD,
    IMPORT_ERROR,
    RAISING_FIT,
    RAISING_KINDS,
    install_fake,
)

BUILT_IN = {"drawer", "sliding_door", "rotating_door"}


def test_built_in_kinds_come_from_entry_points():
    reg = get_plugin_manager()
    assert BUILT_IN <= set(reg.kinds())
    for s in reg.statuses():
        if s.name in BUILT_IN:
            assert s.status == "ok" and s.version and s.distribution.startswith("imfurn-")


def test_core_never_imports_a_kind():
    code = (
        "import sys, imfurn, imfurn.model.analysis, imfurn.plugin.scoring, imfurn.plugin.registry;"
        "print([m for m in sys.modules if m.startswith('imfurn_')])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_environment_variable_restricts_plugins(monkeypatch):
    monkeypatch.setenv("IMFURN_PLUGINS", "drawer,rotating_door")
    reg = get_plugin_manager()
    assert set(reg.kinds()) == {"drawer", "rotating_door"}
    disabled = {s.name for s in reg.statuses() if s.status == "disabled"}
    # every other installed plugin is disabled too (a third-party kind may be installed)
    assert "sliding_door" in disabled and not disabled & {"drawer", "rotating_door"}
    monkeypatch.setenv("IMFURN_PLUGINS", "")
    assert get_plugin_manager().kinds() == {}


def test_no_plugins_means_no_kind_fits(monkeypatch):
    st = synthetic_track("drawer", np.random.default_rng(0), registry=get_plugin_manager())
    monkeypatch.setenv("IMFURN_PLUGINS", "")
    with pytest.raises(NoKindFits, match="no furniture kind"):
        imfurn.fit_track(st.positions)


def test_third_party_flap_kind_is_discovered_and_used(site):
    install_fake(site, "imfurn-flap", "flap", "imfurn_flap", None)
    reg = get_plugin_manager()
    assert "flap" in reg.kinds()
    st = synthetic_track(
        "flap",
        np.random.default_rng(3),
        registry=reg,
        free_motion=False,
        noise=0.002,
        outliers=0.05,
    )
    art = imfurn.fit_track(st.positions, orientations=st.orientations, registry=reg)
    assert art.kind == "flap"
    # the hinge is horizontal and found within a couple of centimetres
    assert abs(art.axis[2]) < 0.05
    d = art.origin - st.truth.origin
    d -= (d @ st.truth.axis) * st.truth.axis
    assert np.linalg.norm(d) < 0.03


def test_third_party_kind_in_the_cli(site, tmp_path):
    install_fake(site, "imfurn-flap", "flap", "imfurn_flap", None)
    env = {**os.environ, "PYTHONPATH": str(site)}
    env.pop("IMFURN_PLUGINS", None)
    out = subprocess.run(
        [sys.executable, "-m", "imfurn.cli", "plugins"],
        capture_output=True,
        text=True,
        env=env,
        check=True,
    )
    line = [ln for ln in out.stdout.splitlines() if ln.startswith("flap")]
    assert line and "ok" in line[0] and "0.1.0" in line[0]


@pytest.mark.parametrize(
    ("source", "reason"),
    [
        (IMPORT_ERROR, "import failed: ModuleNotFoundError"),
        (BAD_KINDS, "invalid KindInfo"),
        (RAISING_KINDS, "imfurn_kinds raised ValueError: cannot describe myself"),
        (CLASHING, "kind 'drawer' is already provided by 'drawer'"),
    ],
)
def test_broken_plugin_is_reported_and_skipped(site, source, reason):
    module = f"imfurn_broken_{abs(hash(reason)) % 10**8}"  # fresh module per case
    install_fake(site, "imfurn-broken", "zz_broken", module, source.replace("{name}", "zz"))
    reg = get_plugin_manager()
    status = {s.name: s for s in reg.statuses()}["zz_broken"]
    assert status.status == "broken"
    assert reason in status.reason
    assert BUILT_IN <= set(reg.kinds())  # the others still load
    with pytest.raises(PluginError, match="zz_broken"):
        get_plugin_manager(strict=True)


@pytest.mark.parametrize("source", [RAISING_FIT, GARBAGE_FIT])
def test_faulty_hook_is_isolated(site, source):
    module = f"imfurn_faulty_{abs(hash(source)) % 10**8}"
    install_fake(site, "imfurn-faulty", "zz_faulty", module, source.replace("{name}", "zz"))
    reg = get_plugin_manager()
    assert "zz" in reg.kinds()
    st = synthetic_track("drawer", np.random.default_rng(1), registry=reg)
    art = imfurn.fit_track(st.positions, orientations=st.orientations, registry=reg)
    assert art.kind == "drawer"
    status = {s.name: s for s in reg.statuses()}["zz_faulty"]
    assert "imfurn_fit failed" in status.reason
    strict = get_plugin_manager(strict=True)
    with pytest.raises(PluginError, match="imfurn_fit failed"):
        imfurn.fit_track(st.positions, orientations=st.orientations, registry=strict)


def test_good_minimal_plugin_loads(site):
    install_fake(site, "imfurn-minimal", "zz_min", "imfurn_min_mod", GOOD.replace("{name}", "zz"))
    reg = get_plugin_manager()
    assert reg.kinds()["zz"].joint_type == "prismatic"
    assert reg.owner("zz") == "zz_min"


def test_unknown_kind_is_a_clear_error():
    with pytest.raises(UnknownKind, match="unknown furniture kind 'wardrobe'.*drawer"):
        imfurn.fit_track(np.random.default_rng(0).normal(size=(10, 3)), kind="wardrobe")


def test_kinds_api_describes_each_kind():
    kinds = imfurn.kinds()
    assert kinds["rotating_door"].joint_type == "revolute"
    assert kinds["drawer"].priors["max_travel"] == 1.0
    assert "refrigerator" in kinds["rotating_door"].examples
