"""What moves is declared by the kind (``KindInfo.moves``, ``pulls_out_cavity``, ``handle``,
``handle_place``), never guessed by the core from the board motion or the variant names."""

from __future__ import annotations

import math

import numpy as np
import pytest
from imfurn_drawer import Drawer
from imfurn_rotating_door import RotatingDoor
from pydantic import ValidationError

from imfurn.geometry import fit_line
from imfurn.models import KindInfo
from imfurn.planning.task import TaskGeometry
from imfurn.plugin.hookspecs import KindHooks
from imfurn.plugin.registry import KindRegistry, default_registry
from imfurn.robot import MobileManipulator, bundled_robot_spec
from imfurn.sim.scenes import random_scene
from imfurn.sim.session import random_furniture
from imfurn.sim.synthetic import free_edge, random_board


class Pullout(Drawer):
    """A third-party drawer with variants: it slides out and pulls its box out."""

    name = "pullout"
    variants = ["narrow", "wide"]

    def articulation_for_board(self, board):
        return super().articulation_for_board(board).model_copy(update={"kind": self.name})


class Shelf(Pullout):
    """Slides out along its normal, but pulls no cavity with it (a board on runners)."""

    name = "shelf"
    pulls_out_cavity = False
    handle = "knob"


class ShortDoor(RotatingDoor):
    """A hinged door whose mechanism stops at 60 degrees."""

    name = "short_door"

    def articulation_for_board(self, board):
        art = super().articulation_for_board(board)
        return art.model_copy(update={"kind": self.name, "q_range": (0.0, math.radians(60.0))})


@pytest.fixture(scope="module")
def registry() -> KindRegistry:
    reg = KindRegistry()
    reg.load_entrypoints()
    hooks = KindHooks()
    for k in (Pullout(), Shelf(), ShortDoor()):
        hooks.add(k)
    assert reg.register(hooks, "test_kind_motion")
    return reg


@pytest.fixture(scope="module")
def robot() -> MobileManipulator:
    return MobileManipulator(bundled_robot_spec())


def _info(**kw) -> KindInfo:
    return KindInfo(name="k", description="d", motion="m", **kw)


def test_unset_fields_reproduce_the_old_behaviour() -> None:
    drawer = _info(joint_type="prismatic")
    assert (drawer.moves, drawer.pulls_out_cavity) == ("slides_out", True)
    assert (drawer.handle, drawer.handle_place) == ("horizontal_bar", "centred")
    slide = _info(joint_type="prismatic", variants=["left", "right"])
    assert (slide.moves, slide.pulls_out_cavity) == ("slides_across", False)
    assert (slide.handle, slide.handle_place) == ("vertical_bar", "free_edge")
    door = _info(joint_type="revolute", variants=["left", "right"])
    assert (door.moves, door.pulls_out_cavity, door.handle) == ("swings", False, "vertical_bar")


def test_declarations_must_agree_with_the_joint() -> None:
    with pytest.raises(ValidationError, match="moves"):
        _info(joint_type="prismatic", moves="swings")
    with pytest.raises(ValidationError, match="moves"):
        _info(joint_type="revolute", moves="slides_out")
    with pytest.raises(ValidationError, match="pulls_out_cavity"):
        _info(joint_type="prismatic", moves="slides_across", pulls_out_cavity=True)
    with pytest.raises(ValidationError):
        _info(joint_type="prismatic", handle="round")


def test_built_in_kinds_declare_what_moves() -> None:
    kinds = default_registry().kinds()
    got = {
        k: (i.moves, i.pulls_out_cavity, i.handle, i.handle_place)
        for k, i in kinds.items()
        if k in ("drawer", "sliding_door", "rotating_door")
    }
    assert got == {
        "drawer": ("slides_out", True, "horizontal_bar", "centred"),
        "sliding_door": ("slides_across", False, "vertical_bar", "free_edge"),
        "rotating_door": ("swings", False, "vertical_bar", "free_edge"),
    }


def test_the_declaration_survives_the_registry(registry: KindRegistry) -> None:
    info = registry.kinds()["pullout"]
    assert info.variants == ["narrow", "wide"]
    assert (info.moves, info.pulls_out_cavity) == ("slides_out", True)
    assert registry.kinds()["shelf"].pulls_out_cavity is False


def test_a_prismatic_kind_with_variants_is_not_a_sliding_door(
    registry: KindRegistry, robot: MobileManipulator
) -> None:
    for i in range(4):
        board = random_board("pullout", np.random.default_rng(i), registry)
        assert board.height <= 0.35  # a drawer's wide, low front
        assert abs(board.handle[0]) <= 0.05 * board.width  # centred
        sc = random_scene("pullout", np.random.default_rng([3, i]), robot, registry=registry)
        assert sc.furniture.spec.moving_body == "drawer_box"
        assert sc.furniture.spec.handle_orientation == "horizontal"
        assert sc.furniture.spec.board_protrusion == 0.0
        spec, _, _ = random_furniture("pullout", np.random.default_rng(i), registry=registry)
        assert spec.moving_body == "drawer_box"
        assert spec.handle_orientation == "horizontal"


def test_a_board_without_a_cavity_pulls_no_drawer_box(registry: KindRegistry) -> None:
    for i in range(3):
        spec, _, _ = random_furniture("shelf", np.random.default_rng(i), registry=registry)
        assert spec.moving_body == "board"
        assert spec.handle_type == "knob"


def _task_as(kind: str, registry: KindRegistry, robot: MobileManipulator) -> TaskGeometry:
    sc = random_scene("drawer", np.random.default_rng([7, 0]), robot)
    art = sc.model.articulation.model_copy(update={"kind": kind})
    model = sc.model.model_copy(update={"kind": kind, "articulation": art})
    return TaskGeometry(model, sc.T_world_furniture, registry)


def test_a_kind_declaring_a_cavity_gets_drawer_walls(
    registry: KindRegistry, robot: MobileManipulator
) -> None:
    walls = {"drawer_left", "drawer_right", "drawer_floor"}
    task = _task_as("pullout", registry, robot)
    hi = task.model.articulation.q_range[1]
    assert walls <= {b[0] for b in task.known_boxes(hi)}
    assert not walls & {b[0] for b in task.known_boxes(0.0)}
    # the same motion without a declared cavity: no walls, the footprint moves alone
    bare = _task_as("shelf", registry, robot)
    assert not walls & {b[0] for b in bare.known_boxes(hi)}
    np.testing.assert_allclose(bare.D(hi), task.D(hi))
    q_cav, q_bare = task.board_quads([hi])[0], bare.board_quads([hi])[0]
    np.testing.assert_allclose(q_cav[:2], q_bare[:2])
    assert not np.allclose(q_cav[2:], q_bare[2:])  # the cavity's footprint reaches back


def test_random_scene_of_a_door_stopping_short_of_90_degrees(
    registry: KindRegistry, robot: MobileManipulator
) -> None:
    for i in range(3):
        sc = random_scene("short_door", np.random.default_rng([5, i]), robot, registry=registry)
        q = sc.model.articulation.q_range[1]
        assert 0.8 * math.radians(60.0) - 1e-6 <= q <= math.radians(60.0) + 1e-6


def test_free_edge_follows_the_articulation(registry: KindRegistry) -> None:
    assert free_edge(registry, "rotating_door", "right") == (1, -1.0)
    assert free_edge(registry, "rotating_door", "left") == (1, 1.0)
    assert free_edge(registry, "sliding_door", "right") == (1, -1.0)
    assert free_edge(registry, "sliding_door", "left") == (1, 1.0)


@pytest.mark.parametrize("up", [None, np.array([0.0, 0.0, 1.0])])
def test_fit_line_on_coincident_points(up) -> None:
    P = np.tile([0.3, -0.2, 1.1], (12, 1))
    fit = fit_line(P, threshold=0.01, up=up)
    np.testing.assert_allclose(fit.point, P[0])
    assert np.linalg.norm(fit.direction) == pytest.approx(1.0)
    if up is not None:
        assert abs(fit.direction @ up) < 1e-12
    assert fit.inliers.all() and np.all(fit.residuals < 1e-12)
    with pytest.raises(ValueError, match="at least one point"):
        fit_line(np.zeros((0, 3)), threshold=0.01)
