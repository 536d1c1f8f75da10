"""Conformance kit for furniture-kind plugins: subclass :class:`KindPluginSuite` in your tests.

In: a kind's name and its plugin module (class attributes ``kind`` and ``plugin``).  Out: pytest
tests run against the plugin registered alone and beside the other installed kinds, through the
entry points the core uses.  The kit needs pytest.
"""

from __future__ import annotations

from types import ModuleType
from typing import Any, ClassVar

import numpy as np
import pytest

from imfurn.geometry import angle_between, axis_angle_to
from imfurn.model.analysis import analyse_track
from imfurn.models import Articulation, BoardGeometry, KindInfo
from imfurn.plugin.registry import KindRegistry, get_plugin_manager
from imfurn.plugin.scoring import KindFit, Track
from imfurn.sim.synthetic import synthetic_track

#: Tolerances of the round trip on clean synthetic tracks (1 mm noise, no outliers).
DIRECTION_TOL_DEG = 2.0
POSITION_TOL = 0.02  # m
RADIUS_TOL = 0.02  # m


class KindPluginSuite:
    """Tests every kind plugin must pass.  Set ``kind`` and ``plugin`` in the subclass."""

    kind: ClassVar[str] = ""
    plugin: ClassVar[ModuleType | Any] = None
    #: random cases per round-trip test
    cases: ClassVar[int] = 5

    # ------------------------------------------------------------------ fixtures

    @pytest.fixture
    def registry(self) -> KindRegistry:
        """The plugin registered alone, strict: any fault fails the test."""
        reg = get_plugin_manager(strict=True, entrypoints=False)
        assert reg.register(self.plugin, f"conformance-{self.kind}")
        return reg

    @pytest.fixture
    def board(self, registry: KindRegistry) -> BoardGeometry:
        info = registry.kinds()[self.kind]
        return BoardGeometry(width=0.5, height=0.4, handle=(0.15, 0.0), variant=info.variants[0])

    # ------------------------------------------------------------------ description

    def test_declares_the_kind(self, registry: KindRegistry) -> None:
        kinds = registry.kinds()
        assert self.kind in kinds
        info = kinds[self.kind]
        assert isinstance(info, KindInfo)
        assert info.description and info.motion
        assert info.variants, "at least one variant"

    def test_kind_info_json_round_trip(self, registry: KindRegistry) -> None:
        info = registry.kinds()[self.kind]
        assert KindInfo.model_validate_json(info.model_dump_json()) == info

    # ------------------------------------------------------------------ foreign kinds

    def test_answers_none_for_foreign_kinds(self, board: BoardGeometry) -> None:
        foreign = "not_" + self.kind
        track = Track(
            np.zeros((5, 3)), np.array([0.0, 0.0, 1.0]), 0.01, 0.001, np.random.default_rng(0)
        )
        assert self.plugin.imfurn_fit(kind=foreign, track=track) is None
        assert self.plugin.imfurn_articulation_for_board(kind=foreign, board=board) is None
        art = self.plugin.imfurn_articulation_for_board(kind=self.kind, board=board)
        other = Articulation.model_validate(art).model_copy(update={"kind": foreign})
        assert self.plugin.imfurn_board_motion(articulation=other, q=0.1) is None

    # ------------------------------------------------------------------ board motion

    def test_board_motion_at_zero_is_identity(
        self, registry: KindRegistry, board: BoardGeometry
    ) -> None:
        for variant in registry.kinds()[self.kind].variants:
            art = registry.articulation_for_board(
                self.kind, board.model_copy(update={"variant": variant})
            )
            assert np.allclose(registry.board_motion(art, 0.0), np.eye(4), atol=1e-12)

    def test_board_motion_is_rigid_and_continuous(
        self, registry: KindRegistry, board: BoardGeometry
    ) -> None:
        art = registry.articulation_for_board(self.kind, board)
        lo, hi = art.q_range
        qs = np.linspace(lo, hi, 101)
        Ds = np.array([registry.board_motion(art, float(q)) for q in qs])
        R = Ds[:, :3, :3]
        assert np.allclose(R @ R.transpose(0, 2, 1), np.eye(3), atol=1e-9)
        assert np.allclose(np.linalg.det(R), 1.0, atol=1e-9)
        assert np.allclose(Ds[:, 3], [0, 0, 0, 1])
        # a corner of the board moves by a bounded amount per step: no jumps
        corner = np.array([0.0, board.width / 2, board.height / 2, 1.0])
        path = Ds @ corner
        steps = np.linalg.norm(np.diff(path[:, :3], axis=0), axis=1)
        assert steps.max() < 5 * max(np.median(steps), 1e-6)

    def test_board_opens_outward(self, registry: KindRegistry, board: BoardGeometry) -> None:
        """At a positive opening the grasp moves away from the closed board (x ≥ 0 side) or
        along it; it never enters the carcass (x < 0) by more than a few millimetres."""
        art = registry.articulation_for_board(self.kind, board)
        grasp = np.array([0.03, *board.handle, 1.0])
        for q in np.linspace(*art.q_range, 11)[1:]:
            p = registry.board_motion(art, float(q)) @ grasp
            assert p[0] > -0.005

    # ------------------------------------------------------------------ fitting

    def _round_trip(self, registry: KindRegistry, seed: int) -> tuple[Any, Articulation]:
        st = synthetic_track(
            self.kind,
            np.random.default_rng(seed),
            noise=0.001,
            outliers=0.0,
            free_motion=False,
            registry=registry,
        )
        art = analyse_track(
            st.positions, approach=st.approach, kind=self.kind, registry=registry
        ).articulation
        return st, art

    def test_fit_recovers_ground_truth(self, registry: KindRegistry) -> None:
        for seed in range(self.cases):
            st, art = self._round_trip(registry, seed)
            truth = st.truth
            assert art.kind == self.kind
            assert art.joint_type == truth.joint_type
            assert np.degrees(axis_angle_to(art.axis, truth.axis)) < DIRECTION_TOL_DEG
            if truth.joint_type == "revolute":
                assert np.degrees(angle_between(art.axis, truth.axis)) < DIRECTION_TOL_DEG
                d = art.origin - truth.origin
                d -= (d @ truth.axis) * truth.axis
                assert np.linalg.norm(d) < POSITION_TOL
                assert abs(float(art.radius) - float(st.radius)) < RADIUS_TOL
            else:
                # the taught motion's direction, sign included
                assert np.degrees(angle_between(art.axis, truth.axis)) < DIRECTION_TOL_DEG
            assert art.q_range[1] > 0.5 * truth.q_range[1]

    def test_fit_is_selected_among_all_installed_kinds(self) -> None:
        reg = get_plugin_manager()
        if self.kind not in reg.kinds():
            reg.register(self.plugin, f"conformance-{self.kind}")
        for seed in range(self.cases):
            st = synthetic_track(
                self.kind,
                np.random.default_rng(100 + seed),
                noise=0.002,
                outliers=0.0,
                free_motion=False,
                registry=reg,
            )
            art = analyse_track(st.positions, approach=st.approach, registry=reg).articulation
            assert art.kind == self.kind

    def test_fit_returns_a_kind_fit_with_every_sample(self, registry: KindRegistry) -> None:
        st = synthetic_track(
            self.kind,
            np.random.default_rng(7),
            noise=0.002,
            outliers=0.0,
            free_motion=False,
            registry=registry,
        )
        track = Track(
            st.positions,
            np.array([0.0, 0.0, 1.0]),
            0.01,
            0.002,
            np.random.default_rng(0),
            approach=st.approach,
            approach_confidence=1.0,
        )
        fit = self.plugin.imfurn_fit(kind=self.kind, track=track)
        assert isinstance(fit, KindFit)
        assert np.shape(fit.residuals) == (track.n,)
        assert np.shape(fit.q) == (track.n,)
        assert np.all(np.isfinite(fit.residuals)) and np.all(np.isfinite(fit.q))
        assert fit.reason is None, fit.reason

    def test_articulation_json_round_trip(self, registry: KindRegistry) -> None:
        _, art = self._round_trip(registry, 11)
        back = Articulation.model_validate_json(art.model_dump_json())
        assert back.kind == art.kind
        assert np.allclose(back.axis, art.axis) and np.allclose(back.origin, art.origin)
        assert back.q_range == pytest.approx(art.q_range)
