"""Shared test helpers: run the picket CLI as a real subprocess with a deadline, and make sure
every process it started is gone afterwards (whatever happens)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from picket.proc import procs_mentioning  # noqa: F401 - the tests import it from here

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"
PICKET = [sys.executable, "-m", "launch_scripts.cli"]


#: a 60-s intercept run of at least 15 s of wall time: still running when a test signals it
LONG = """
name = "long"
seed = 3
dt = 0.05
duration = 60.0
[curve]
kind = "segment"
points = [[0.0, 0.0], [20.0, 0.0]]
[region]
kind = "polygon"
vertices = [[0.0, 0.0], [20.0, 0.0], [20.0, 15.0], [0.0, 15.0]]
[robots]
n = 5
v_max = 3.0
eps = 0.5
[[intruders]]
policy = "waypoints"
v_max = 4.2
start = [10.0, 10.0]
[intruders.params]
points = [[4.0, 6.0], [16.0, 6.0], [4.0, 6.0], [16.0, 6.0], [4.0, 6.0], [16.0, 6.0], [4.0, 6.0], [16.0, 6.0],
          [4.0, 6.0]]
[runtime]
real_time = 0.25  # at least 15 s of wall time: still running when the test signals it, however fast the machine
"""


def kill_all(text: str) -> None:
    for pid in procs_mentioning(text):
        try:
            os.killpg(os.getpgid(pid), signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def wait_gone(text: str, timeout: float) -> list[int]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        left = procs_mentioning(text)
        if not left:
            return []
        time.sleep(0.05)
    return procs_mentioning(text)


class Cli:
    """Runs ``picket ...`` in its own process group; cleans up the group and every process that
    names the test's output directory."""

    def __init__(self, out: Path):
        self.out = out
        self.procs: list[subprocess.Popen] = []

    def start(self, *args: str, env: dict[str, str] | None = None) -> subprocess.Popen:
        p = subprocess.Popen([*PICKET, *args], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True, start_new_session=True, preexec_fn=_default_signals, env=env)
        self.procs.append(p)
        return p

    def run(self, *args: str, timeout: float = 120.0, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
        p = self.start(*args, env=env)
        try:
            out, err = p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.cleanup()
            raise
        return subprocess.CompletedProcess(p.args, p.returncode, out, err)

    def cleanup(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                p.wait(5)
        kill_all(str(self.out))


@pytest.fixture
def cli(tmp_path: Path):
    c = Cli(tmp_path)
    yield c
    c.cleanup()


def only_run_dir(out: Path) -> Path:
    dirs = [d for d in out.iterdir() if d.is_dir()]
    assert len(dirs) == 1, dirs
    return dirs[0]


def load_summary(run_dir: Path) -> dict:
    return json.loads((run_dir / "summary.json").read_text())


def write_trace(path: Path, lost, dt: float = 0.05) -> None:
    """An events.jsonl of ``radio_lost`` events (summary.py's format) for (tick, sender, receiver)
    robot indices ``lost``."""
    path.write_text("".join(json.dumps({"type": "radio_lost", "tick": t, "link": f"r{j}->r{r}", "start": t * dt,
                                        "end": (t + 1) * dt}) + "\n" for t, j, r in lost))


def replayed_in_process(scenario: Path, events: Path) -> str:
    """The trajectory digest of ``scenario`` with the faults of ``events`` replayed, in one
    process (launch_scripts/run/engine.py: the reference the processes are tested against)."""
    import dataclasses

    from launch_scripts.run import engine, fault_cli
    from picket.scenarios.load import read, resolve

    sc = read(scenario)
    sc = dataclasses.replace(sc, faults=sc.faults + fault_cli.replayed_faults(events))
    return engine.run_inprocess(resolve(sc, None, scenario.parent))["digest"]


def run_scenario(cli: Cli, tmp_path: Path, path: Path, timeout: float = 120.0) -> tuple[Path, dict]:
    """``picket run`` a scenario file as real processes (it must succeed): its run dir and summary."""
    out = tmp_path / "runs"
    r = cli.run("run", str(path), "--out", str(out), timeout=timeout)
    assert r.returncode == 0, r.stderr
    run_dir = only_run_dir(out)
    return run_dir, load_summary(run_dir)


def _default_signals() -> None:
    """In the child: SIGINT and SIGTERM as in a terminal, even when the test runner was started in
    the background (which ignores SIGINT, and Python then never raises KeyboardInterrupt)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def start_run(cli: Cli, tmp_path: Path, scenario_text: str, *extra: str) -> tuple[subprocess.Popen, Path]:
    """Start ``picket run`` on a scenario text and wait (deadline 60 s) for its run_start event."""
    sc = tmp_path / "long.toml"
    sc.write_text(scenario_text)
    out = tmp_path / "runs"
    p = cli.start("run", str(sc), "--out", str(out), *extra)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        dirs = list(out.glob("*/events.jsonl")) if out.exists() else []
        if dirs and "run_start" in dirs[0].read_text():
            return p, dirs[0].parent
        assert p.poll() is None, p.communicate()
        time.sleep(0.05)
    raise AssertionError("the run did not start")


#: the markers each test folder gives every test in it (the folders mirror the package: tests/core
#: the pure core, tests/comms, tests/kinds/<kind>, tests/sweep, tests/system the picket command as
#: a user runs it); a sub-folder's conftest.py would shadow this module's helpers, so the table is here
FOLDER_MARKERS = {"system": ("processes",)}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    here = Path(__file__).resolve().parent
    for item in items:
        rel = item.path.resolve().relative_to(here).parts
        for name in FOLDER_MARKERS.get(rel[0], ()) if len(rel) > 1 else ():
            item.add_marker(getattr(pytest.mark, name))
