"""The hook mechanics as declared: owner-only dispatch, unknown hooks rejected at load, each kind
validated on its own, the declare-once :class:`~imfurn.plugin.Kind` pattern beside the plain
``@hookimpl`` style, a random generator per kind and demo seeds per kind."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

import imfurn
from imfurn.errors import PluginError
from imfurn.models import BoardGeometry
from imfurn.plugin import hookspecs
from imfurn.plugin.registry import get_plugin_manager, kind_rng, reset_default_registry
from imfurn.sim.synthetic import synthetic_track

from .plugin_fixtures import (
    GOOD,
    GREEDY,
    MISSPELLED_HOOK,
    NEW_STYLE,
    ONE_BAD_OF_TWO,
    install_fake,
    misbehaving,
)

BUILT_IN = {"drawer", "sliding_door", "rotating_door"}


def _status(reg, name):
    return {s.name: s for s in reg.statuses()}[name]


def test_no_hook_declares_a_dispatch_the_registry_does_not_do():
    reg = get_plugin_manager(entrypoints=False)
    for name in hookspecs.KIND_HOOKS:
        assert not getattr(reg.pm.hook, name).spec.opts["firstresult"], name


def test_a_misspelled_hook_is_reported_and_skipped(site):
    install_fake(site, "imfurn-typo", "zz_typo", "imfurn_typo_mod", MISSPELLED_HOOK)
    reg = get_plugin_manager()
    status = _status(reg, "zz_typo")
    assert status.status == "broken"
    assert "imfurn_fitt" in status.reason
    assert "zz" not in reg.kinds() and not reg.pm.has_plugin("zz_typo")
    assert BUILT_IN <= set(reg.kinds())
    with pytest.raises(PluginError, match="imfurn_fitt"):
        get_plugin_manager(strict=True)


@pytest.mark.parametrize("source", [ONE_BAD_OF_TWO, NEW_STYLE], ids=["hookimpl", "kind-class"])
def test_one_bad_kind_of_two_keeps_the_good_one(site, source):
    module = f"imfurn_two_{abs(hash(source)) % 10**8}"
    install_fake(site, "imfurn-two", "zz_two", module, source.replace("{name}", "zz"))
    reg = get_plugin_manager()
    assert "zz" in reg.kinds() and "zz_bad" not in reg.kinds()
    assert reg.owner("zz") == "zz_two"
    status = _status(reg, "zz_two")
    assert status.status == "partial" and status.kinds == ["zz"]
    assert "'zz_bad'" in status.reason and "joint_type" in status.reason
    with pytest.raises(PluginError, match="zz_bad"):
        get_plugin_manager(strict=True)


def test_a_kind_taken_by_another_plugin_costs_only_that_kind(site):
    source = ONE_BAD_OF_TWO.replace(
        '{"name": "{name}_bad", "joint_type": "twisting", "description": "bad"}',
        '{"name": "drawer", "joint_type": "prismatic", "description": "mine", "motion": "m"}',
    )
    install_fake(
        site, "imfurn-taker", "zz_taker", "imfurn_taker_mod", source.replace("{name}", "zz")
    )
    reg = get_plugin_manager()
    assert reg.owner("zz") == "zz_taker" and reg.owner("drawer") == "drawer"
    status = _status(reg, "zz_taker")
    assert status.status == "partial" and "'drawer' is already provided" in status.reason


def test_the_kind_class_pattern_works(site):
    install_fake(site, "imfurn-new", "zz_new", "imfurn_new_mod", NEW_STYLE.replace("{name}", "zz"))
    reg = get_plugin_manager()
    assert reg.kinds()["zz"].priors == {"max_travel": 1.0}
    mod = importlib.import_module("imfurn_new_mod")
    # the module's hooks answer None for a foreign kind, as the hookspecs ask
    assert mod.imfurn_fit(kind="drawer", track=None) is None
    board = BoardGeometry(width=0.5, height=0.3, handle=(0.1, 0.05))
    assert mod.imfurn_articulation_for_board(kind="drawer", board=board) is None
    art = reg.articulation_for_board("zz", board)
    assert art.kind == "zz" and np.allclose(reg.board_motion(art, 0.2)[:3, 3], [0.2, 0, 0])
    st = synthetic_track("drawer", np.random.default_rng(2), registry=reg)
    assert imfurn.fit_track(st.positions, registry=reg).kind == "drawer"  # zz loses
    forced = imfurn.fit_track(st.positions, kind="zz", registry=reg)
    assert forced.kind == "zz" and forced.joint_type == "prismatic"


def test_a_kind_class_and_own_hook_functions_do_not_mix():
    import types

    mod = types.ModuleType("imfurn_mixed_mod")
    exec("def imfurn_fit(kind, track):\n    return None\n", mod.__dict__)

    class Mixed(hookspecs.Kind):
        name = "mixed"

    Mixed.__module__ = mod.__name__
    import sys

    sys.modules[mod.__name__] = mod
    try:
        with pytest.raises(TypeError, match="imfurn_fit"):
            hookspecs.register_kind(Mixed)
    finally:
        del sys.modules[mod.__name__]


def test_old_style_plugins_still_work_beside_new_style_ones(site):
    install_fake(site, "imfurn-old", "zz_old", "imfurn_old_mod", misbehaving("none:none", "zz_o"))
    install_fake(
        site, "imfurn-new", "zz_new", "imfurn_new2_mod", NEW_STYLE.replace("{name}", "zz_n")
    )
    install_fake(site, "imfurn-min", "zz_min", "imfurn_min2_mod", GOOD.replace("{name}", "zz_m"))
    reg = get_plugin_manager()
    assert {"zz_o", "zz_n", "zz_m"} | BUILT_IN <= set(reg.kinds())
    assert _status(reg, "zz_old").status == _status(reg, "zz_min").status == "ok"
    st = synthetic_track("drawer", np.random.default_rng(4), registry=reg)
    for kind in ("zz_o", "zz_n", "drawer"):
        art = imfurn.fit_track(st.positions, kind=kind, registry=reg)
        assert art.kind == kind
        assert np.allclose(reg.board_motion(art, 0.0), np.eye(4))


def test_each_kind_has_its_own_generator():
    a = kind_rng(np.random.default_rng(5), "drawer").random(3)
    assert np.array_equal(a, kind_rng(5, "drawer").random(3))  # the seed's, not the state's
    assert not np.array_equal(a, kind_rng(5, "sliding_door").random(3))
    assert not np.array_equal(a, kind_rng(6, "drawer").random(3))


@pytest.mark.parametrize("mode", ["positions", "orientations"])
def test_a_kind_drawing_from_its_generator_changes_no_other_kind(site, mode):
    st = synthetic_track("drawer", np.random.default_rng(11), registry=get_plugin_manager())
    orientations = st.orientations if mode == "orientations" else None
    before = imfurn.fit_track(st.positions, orientations=orientations, seed=3)
    # "aa_greedy" sorts, loads and is fitted before every built-in kind
    install_fake(
        site, "imfurn-greedy", "aa_greedy", "imfurn_greedy_mod", GREEDY.replace("{name}", "aa")
    )
    reg = get_plugin_manager(strict=True)
    assert list(reg.kinds())[0] == "aa"
    after = imfurn.fit_track(st.positions, orientations=orientations, seed=3, registry=reg)
    assert after.kind == before.kind == "drawer"
    assert after.model_dump_json() == before.model_dump_json()


def test_demo_seeds_do_not_depend_on_the_other_kinds(site, tmp_path, monkeypatch):
    from imfurn.report import demo

    seeds: dict[str, int] = {}

    class Recorder:
        def __init__(self, res, robot, seed, out, progress, store):
            self.res = res
            seeds[res.kind] = seed

        def run(self):
            return self.res

    monkeypatch.setattr(demo, "_KindRun", Recorder)
    demo.run_demo(seed=4, out=tmp_path / "before")
    before = dict(seeds)
    assert BUILT_IN <= set(before)
    install_fake(site, "imfurn-first", "aa_first", "imfurn_first_mod", GOOD.replace("{name}", "aa"))
    reset_default_registry()
    seeds.clear()
    demo.run_demo(seed=4, out=tmp_path / "after")
    assert "aa" in seeds
    assert {k: seeds[k] for k in before} == before
    demo.run_demo(["rotating_door"], seed=4, out=tmp_path / "one")
    assert seeds["rotating_door"] == before["rotating_door"]
    assert len(set(before.values())) == len(before)  # the kinds' runs differ
