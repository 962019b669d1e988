"""The house rules that a file can break: the README's two commands are what CI runs, the lock
files pin every dependency pyproject declares (at versions its ranges admit), and the run lock is
the test lock's subset. Pure file reads: no install, no network."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parent.parent
LOCKS = {"run": (), "test": ("test",), "dev": ("test", "dev", "bench", "hpc")}


def _pins(lock: str) -> dict[str, str]:
    text = (ROOT / "requirements" / f"{lock}.txt").read_text()
    return {_norm(n): v for n, v in re.findall(r"^([A-Za-z0-9_.\-]+)==([^\s;]+)", text, re.M)}


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _declared(extras: tuple[str, ...]) -> list[Requirement]:
    proj = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = [Requirement(r) for r in proj["dependencies"]]
    for e in extras:
        reqs += [Requirement(r) for r in proj["optional-dependencies"][e]]
    return [r for r in reqs if r.marker is None or r.marker.evaluate()]


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Two commands", 1)[1].split("\n## ", 1)[0]
    return [b.strip() for b in re.findall(r"```bash\n(.*?)```", section, re.S)]


def test_the_readme_shows_two_commands_and_ci_runs_the_second():
    cmds = _readme_commands()
    assert len(cmds) == 2 and all("\n" not in c for c in cmds), cmds
    run, test = cmds
    assert "requirements/run.txt" in run and run.endswith("picket run")
    assert "requirements/test.txt" in test and test.endswith("python -m pytest")
    ci = [ln for ln in (ROOT / ".ci" / "run").read_text().splitlines()
          if ln and not ln.startswith(("#", "set ", "cd "))]
    assert ci == [test]


@pytest.mark.parametrize("lock", sorted(LOCKS))
def test_the_lock_pins_every_declared_dependency_within_its_range(lock):
    pins = _pins(lock)
    for req in _declared(LOCKS[lock]):
        name = _norm(req.name)
        assert name in pins, f"requirements/{lock}.txt does not pin {req.name}: run pip-compile (CONTRIBUTING.md)"
        assert req.specifier.contains(pins[name], prereleases=True), (lock, req, pins[name])


def test_the_locks_agree_where_they_overlap():
    run, test, dev = _pins("run"), _pins("test"), _pins("dev")
    assert {k: test.get(k) for k in run} == run
    assert {k: dev.get(k) for k in test} == test


def test_the_license_is_the_one_pyproject_names():
    proj = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert proj["license"] == {"text": "MIT"}
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
