"""The fuzz suite's harness: valid seed files made once, the CLI run in-process under a time
limit, and an address-space cap so an unbounded allocation fails the test instead of the
machine."""

from __future__ import annotations

import contextlib
import io
import json
import resource
import shutil
import signal
import traceback
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import pytest

from imfurn.cli import main

#: the per-process address-space cap of the issue's "done when"
ADDRESS_SPACE_CAP = 8 * 1024**3


class Hang(Exception):
    """An input ran longer than its time limit."""


@dataclass
class Outcome:
    rc: int | None
    out: str
    err: str
    crash: str | None  # the traceback of an exception that escaped the CLI


def _alarm(signum: int, frame: object) -> None:
    raise Hang


def run_cli(argv: Sequence[str], timeout: float = 30.0) -> Outcome:
    """``imfurn ARGV`` in this process; an escaping exception (a hang included) is the crash."""
    out, err = io.StringIO(), io.StringIO()
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, timeout)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = main(list(argv))
        return Outcome(rc, out.getvalue(), err.getvalue(), None)
    except BaseException as exc:  # noqa: BLE001 - everything that escapes is the finding
        if isinstance(exc, KeyboardInterrupt):
            raise
        what = "hang" if isinstance(exc, Hang) else "".join(traceback.format_exception(exc))
        return Outcome(None, out.getvalue(), err.getvalue(), what)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def assert_clean(o: Outcome, what: str) -> None:
    """The CLI's contract under any input: exit code 0, 1 or 2, and a one-line ``imfurn:``
    message on stderr for 2 — never an exception, a hang or a traceback."""
    assert o.crash is None, f"{what}: {o.crash}"
    assert o.rc in (0, 1, 2), f"{what}: exit code {o.rc}"
    if o.rc == 2:
        assert "imfurn:" in o.err or "usage:" in o.err, f"{what}: exit 2 without a message"
    assert "Traceback" not in o.err, f"{what}: {o.err}"


@pytest.fixture(scope="session", autouse=True)
def _address_space_cap() -> Iterator[None]:
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    cap = ADDRESS_SPACE_CAP if hard == resource.RLIM_INFINITY else min(hard, ADDRESS_SPACE_CAP)
    new_soft = cap if soft == resource.RLIM_INFINITY else min(soft, cap)
    resource.setrlimit(resource.RLIMIT_AS, (new_soft, hard))
    yield
    resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


@dataclass
class Seeds:
    """Valid files of every format the CLI reads, made once per test session."""

    root: Path
    bundle: Path
    model: Path
    map: Path
    spec: Path
    track: Path

    def json(self, path: Path) -> object:
        return json.loads(path.read_text(encoding="utf-8"))


@pytest.fixture(scope="session")
def seeds(tmp_path_factory: pytest.TempPathFactory) -> Seeds:
    from imfurn.model.build import build_model
    from imfurn.planning.maps import Map2D
    from imfurn.robot import _PACKAGE_DIR, BUNDLED_SPEC
    from imfurn.sim import simulate_session

    root = tmp_path_factory.mktemp("fuzz-seeds")
    session, _ = simulate_session("drawer", seed=1)
    bundle = session.save(root / "bundle")
    model = build_model(session)
    mpath = root / "model.json"
    mpath.write_text(model.model_dump_json(indent=1) + "\n", encoding="utf-8")
    world = Map2D(
        polygons=[
            [[2.0, -1.0], [3.0, -1.0], [3.0, 1.0], [2.0, 1.0]],
            [[-0.5, 1.8], [0.5, 1.8], [0.5, 2.2], [-0.5, 2.2]],
        ],
        heights=[None, 0.8],
    )
    map_path = root / "map.json"
    world.save(map_path)
    spec_dir = root / "robot"
    shutil.copytree(_PACKAGE_DIR / "robots", spec_dir)
    track = root / "track.csv"
    import numpy as np

    from imfurn.sim.synthetic import synthetic_track

    P = synthetic_track("drawer", np.random.default_rng(0)).positions
    track.write_text("x,y,z\n" + "\n".join(f"{x:.6f},{y:.6f},{z:.6f}" for x, y, z in P) + "\n")
    return Seeds(root, Path(bundle), mpath, map_path, spec_dir / BUNDLED_SPEC, track)
