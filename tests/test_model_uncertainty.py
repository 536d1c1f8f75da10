"""The IM-model's covariances, their JSON, and P(x_h) of eq. (3) widened by them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from imfurn.model.build import build_model
from imfurn.models import IMModel, ModelUncertainty
from imfurn.planning.manipulability import ErrorModel
from imfurn.planning.model_error import model_error
from imfurn.sim import simulate_session


@pytest.fixture(scope="module")
def models() -> dict[str, IMModel]:
    return {
        k: build_model(simulate_session(k, seed=s)[0])
        for k, s in (("drawer", 10012), ("rotating_door", 20014))
    }


def test_each_joint_type_gets_its_covariances(models):
    drawer, door = models["drawer"].uncertainty, models["rotating_door"].uncertainty
    assert drawer.axis is not None and drawer.hinge is None
    assert door.hinge is not None and door.axis is None and door.radius > 0
    # plausible sizes: a tenth of a degree to a few degrees, a millimetre to a few centimetres
    assert 0.1 < math.degrees(drawer.sd("axis")[0]) < 5
    assert 0.5e-3 < door.sd("hinge").max() < 0.05
    for unc in (drawer, door):
        assert np.all(np.linalg.eigvalsh(unc.grasp) > 0)  # every direction has some doubt
    # the hinge basis is two orthonormal directions normal to the hinge (z, vertical)
    B = door.hinge_basis
    assert np.allclose(B @ B.T, np.eye(2), atol=1e-9) and np.allclose(B[:, 2], 0, atol=1e-9)


def test_the_uncertainty_round_trips_and_old_models_load(models):
    model = models["rotating_door"]
    again = IMModel.model_validate_json(model.model_dump_json())
    assert np.allclose(again.uncertainty.hinge, model.uncertainty.hinge)
    old = model.model_dump(mode="json")
    old.pop("uncertainty")
    old["schema_version"] = "1.0"
    assert IMModel.model_validate(old).uncertainty is None


def test_a_covariance_must_be_one():
    with pytest.raises(ValueError, match="symmetric"):
        ModelUncertainty(grasp=[[1, 2, 0], [0, 1, 0], [0, 0, 1]])
    with pytest.raises(ValueError, match="positive semi-definite"):
        ModelUncertainty(grasp=np.diag([1.0, -1.0, 1.0]))


def test_a_less_certain_model_widens_p_xh(models):
    base = ErrorModel()
    model = models["rotating_door"]
    widened = model_error(base, model)
    assert widened.sensing_xyz > base.sensing_xyz
    assert widened.base_xy == base.base_xy  # the robot's own slip is its own
    unsure = model.model_copy(deep=True)
    unsure.uncertainty = unsure.uncertainty.model_copy(
        update={"hinge": 16 * model.uncertainty.hinge, "grasp": 16 * model.uncertainty.grasp}
    )
    assert model_error(base, unsure).sensing_xyz > widened.sensing_xyz
    bare = model.model_copy(update={"uncertainty": None})
    assert model_error(base, bare) == base


def test_the_drift_left_widens_the_axis(models):
    """Without the second scan the heading over the handling is less certain, and so is the
    drawer's direction."""
    session, _ = simulate_session("drawer", seed=10012)
    bare = session.model_copy(update={"scan_after": None, "scan_after_points": None})
    raw = build_model(bare).uncertainty
    fixed = models["drawer"].uncertainty
    assert raw.heading_sd > fixed.heading_sd
    assert raw.axis[0, 0] > fixed.axis[0, 0]


def test_imfurn_model_prints_the_95_percent_widths(models):
    from imfurn.cli.session import uncertainty_lines

    lines = uncertainty_lines(models["rotating_door"])
    assert any(line.startswith("odometry    heading corrected") for line in lines)
    assert any("hinge ±" in line for line in lines) and any("grasp ±" in line for line in lines)
    assert not any("axis ±" in line for line in lines)


def test_the_taught_range_tolerates_the_models_own_doubt(models):
    """Within the taught range a mapped wall may overlap the model's board by its doubt."""
    from imfurn.planning.planner import _outline_doubt

    door = models["rotating_door"]
    edge = np.array([[0.0, 0.0, 0.0], [0.0, 0.5, 0.0]])
    doubt = _outline_doubt(door, 0.5, edge)
    assert doubt == pytest.approx(2 * np.sqrt(np.linalg.eigvalsh(door.uncertainty.hinge).max()))
    assert _outline_doubt(door.model_copy(update={"uncertainty": None}), 0.5, edge) == 0.0


def test_the_uncertainty_figure_is_drawn(models, tmp_path):
    from imfurn.report.uncertainty import uncertainty_figure

    for kind, model in models.items():
        out = uncertainty_figure(model, tmp_path / f"{kind}.png", model.articulation)
        assert out.stat().st_size > 10_000
