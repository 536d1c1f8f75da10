"""The conformance kit catches what matters to the other kinds (imfurn.testing.KindPluginSuite).

Fixture plugins (tests/kit_fixtures.py) are installed as real distributions with entry points;
the kit's test methods are run against them directly and must fail with a message that tells the
plugin's author what went wrong and what to do.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType

import pytest

from imfurn.models import BoardGeometry
from imfurn.plugin.registry import get_plugin_manager
from imfurn.testing import MAX_TAKEN, NEIGHBOUR_CASES, KindPluginSuite, kit_track

from .kit_fixtures import GREEDY, INWARD_SECOND_VARIANT, install_kit_fixture

BUILT_IN = ("drawer", "rotating_door", "sliding_door")


def _suite(kind: str, module: ModuleType) -> KindPluginSuite:
    """An instance of a kit subclass for ``kind``, as a plugin author would write one."""
    cls = type(f"Test_{kind}", (KindPluginSuite,), {"kind": kind, "plugin": module})
    return cls()


def _installed(site: Path, source: str, kind: str) -> ModuleType:
    module = f"imfurn_kit_{kind}"
    install_kit_fixture(site, source, kind, module)
    return importlib.import_module(module)


@pytest.fixture
def greedy(site: Path) -> KindPluginSuite:
    """The kit for a kind that accepts every motion with a big prior, installed beside the
    built-in kinds."""
    suite = _suite("greedy", _installed(site, GREEDY, "greedy"))
    assert set(BUILT_IN) | {"greedy"} <= set(get_plugin_manager().kinds())
    return suite


def test_a_kind_that_accepts_everything_fails_the_neighbourhood(greedy: KindPluginSuite) -> None:
    with pytest.raises(AssertionError) as info:
        greedy.test_leaves_the_other_kinds_tracks_alone()
    msg = str(info.value)
    # which kind's tracks it took, how many, and the allowance
    assert "kind 'greedy' takes the other kinds' furniture" in msg
    assert f"{NEIGHBOUR_CASES} of {NEIGHBOUR_CASES} 'drawer' tracks" in msg
    assert f"{NEIGHBOUR_CASES} of {NEIGHBOUR_CASES} 'sliding_door' tracks" in msg
    assert f"at most {MAX_TAKEN} of {NEIGHBOUR_CASES} allowed" in msg
    # a case to rebuild, the scores that decided it, and what to do
    assert "kit_track('drawer', 'default', 0, purpose='neighbour')" in msg
    assert "'greedy' scored" in msg and "'drawer' scored" in msg
    assert "KindFit.reason" in msg and "KindFit.log_prior" in msg


def test_a_kind_that_accepts_everything_still_recognises_its_own(
    greedy: KindPluginSuite,
) -> None:
    """The other way round is no test of greed: its own tracks stay its own (so the
    neighbourhood test above is what catches it)."""
    greedy.test_own_tracks_are_recognised_among_the_installed_kinds()


def test_the_neighbourhood_is_skipped_without_neighbours(
    greedy: KindPluginSuite, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("IMFURN_PLUGINS", "greedy")
    with pytest.raises(pytest.skip.Exception, match="no other kind is installed"):
        greedy.test_leaves_the_other_kinds_tracks_alone()


def test_every_variant_is_tested(site: Path) -> None:
    """A kind whose second variant opens into the carcass fails the board tests, which the
    first variant alone passes."""
    module = _installed(site, INWARD_SECOND_VARIANT, "inward")
    suite = _suite("inward", module)
    reg = get_plugin_manager(strict=True, entrypoints=False)
    assert reg.register(module, "conformance-inward")
    boards = [
        BoardGeometry(width=0.5, height=0.4, handle=(0.15, 0.0), variant=v)
        for v in ("outward", "inward")
    ]
    suite.test_board_opens_outward(reg, boards[:1])
    with pytest.raises(AssertionError, match="variant 'inward': at q=.* inside the carcass"):
        suite.test_board_opens_outward(reg, boards)


def test_kit_tracks_are_seeded_and_of_the_asked_variant() -> None:
    reg = get_plugin_manager()
    a = kit_track("rotating_door", "right", 3, registry=reg, purpose="neighbour")
    b = kit_track("rotating_door", "right", 3, registry=reg, purpose="neighbour")
    c = kit_track("rotating_door", "right", 3, registry=reg, purpose="whole")
    assert a.board.variant == "right" and a.truth.params["hinge_side"] == "right"
    assert (a.positions == b.positions).all()
    assert a.positions.shape != c.positions.shape or (a.positions != c.positions).any()
