"""Shared test fixtures: where the real data lives, and a fresh plugin registry."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from imfurn.planning.collision import RobotCollisionModel
from imfurn.plugin.registry import reset_default_registry
from imfurn.robot import MobileManipulator, bundled_robot_spec, example_robot_data_dir

REPO = Path(__file__).resolve().parents[1]
#: Real data is never copied into the repository: it is read from beside the checkout.
SHARED_DATA = REPO.parent / "shared" / "data"


def shared_data(*parts: str) -> Path:
    """Path into the shared real-data folder; skips the test when it is absent."""
    path = SHARED_DATA.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"real data not available: {path.relative_to(REPO.parent)} is absent")
    return path


@pytest.fixture(autouse=True)
def _fresh_registry(monkeypatch: pytest.MonkeyPatch):
    """Every test starts with a registry built from the installed entry points."""
    monkeypatch.delenv("IMFURN_PLUGINS", raising=False)
    reset_default_registry()
    yield
    reset_default_registry()


@pytest.fixture(scope="module")
def robot() -> MobileManipulator:
    """The bundled robot (a test module may define its own ``robot``)."""
    return MobileManipulator(bundled_robot_spec())


@pytest.fixture(scope="module")
def col(robot: MobileManipulator) -> RobotCollisionModel:
    """The collision shapes of ``robot``."""
    return RobotCollisionModel(robot)


@pytest.fixture
def site(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A folder on ``sys.path`` where a test writes plugin modules and their entry points."""
    path = tmp_path / "site"
    path.mkdir()
    monkeypatch.syspath_prepend(str(path))
    return path


@pytest.fixture
def copy(bundle: Path, tmp_path: Path) -> Path:
    """A fresh copy of the test module's ``bundle`` fixture, to break."""
    out = tmp_path / "copy"
    shutil.copytree(bundle, out)
    return out


# --------------------------------------------------------------------------------------------
# the model store's back ends (tests/postgres_fixture.py)
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="session")
def postgres():
    """A PostgreSQL server for the store tests: ``IMFURN_TEST_POSTGRES``, else a throwaway
    one started here; the test is skipped, with the reason, when there is neither."""
    from .postgres_fixture import postgres_server

    server, why = postgres_server()
    if server is None:
        pytest.skip(why)
    yield server
    server.stop()


@pytest.fixture(params=["sqlite", "postgresql"])
def store_url(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    """The location of a new, empty model store on each back end."""
    if request.param == "sqlite":
        return str(tmp_path / "models.db")
    return request.getfixturevalue("postgres").fresh_url()


@pytest.fixture(scope="session")
def tiago() -> MobileManipulator:
    """TIAGo from ``robots/tiago.json`` (skipped without example-robot-data)."""
    if example_robot_data_dir() is None:
        pytest.skip("example-robot-data is not installed")
    return MobileManipulator.from_file(
        Path(__file__).resolve().parents[1] / "robots" / "tiago.json"
    )
