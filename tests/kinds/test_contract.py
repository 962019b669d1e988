"""The contract every registered kind meets (as PettingZoo's ``api_test`` does for any environment),
run over every kind in picket/kinds.py and over the toy kind of docs/architecture.md ("Adding a
kind", tests/kinds/pursuit/), registered from outside through PICKET_KINDS.

Per kind, on its shortest shipped scenario cut to a few ticks: the scenario and nodes satisfy the
Protocols of picket/contracts.py; the same seed gives the same digest and events; every node's
zero command is accepted; summary.json has the kind's fields; a sweep row has the kind's columns
and every metric, shown metric and figure resolves. The blueprint of every built-in kind is checked
against a real recording in tests/system/test_review.py (which covers every kind); the toy kind's here.
"""

from __future__ import annotations

import json
import os
import sys
import tomllib
from pathlib import Path

import pytest
from conftest import SCENARIOS, load_summary, only_run_dir

from comms.telemetry import blueprint as bp
from comms.telemetry.core import TelemetryCore
from launch_scripts.outcomes import Outcomes
from launch_scripts.outcomes import of as outcomes
from launch_scripts.run.engine import _Bus, run_inprocess, run_to_dir
from launch_scripts.sweep import table as T
from picket import contracts, kinds

HERE = Path(__file__).parent
TOY = "pursuit"
MAX_TICKS = 30


def _shortest_scenario(kind: str) -> Path:
    if kind == TOY:
        return HERE / "pursuit.toml"
    found = []
    for p in sorted(SCENARIOS.glob("*.toml")):
        d = tomllib.loads(p.read_text())
        if d.get("kind", kinds.DEFAULT) == kind:
            found.append((float(d.get("duration", 1e9)), p.name, p))
    assert found, f"kind {kind!r} has no shipped scenario"
    return min(found)[2]


@pytest.fixture(scope="module")
def toy_registered():
    """The toy kind in this process's switchboard, as PICKET_KINDS would put it; gone after."""
    sys.path.insert(0, str(HERE))
    import pursuit  # noqa: F401  (importing it registers the kind)

    yield
    kinds.KINDS.remove(TOY)
    for m in [m for m in sys.modules if m == TOY or m.startswith(TOY + ".")]:
        del sys.modules[m]
    sys.path.remove(str(HERE))


@pytest.fixture(params=[*kinds.KINDS.names(), TOY])
def kind_sc(request, toy_registered, tmp_path):
    """(kind name, path of its short scenario as JSON, the resolved scenario)."""
    from launch_scripts.run.launcher import validate_file
    from launch_scripts.sweep import scenario_for
    from picket.scenarios.load import resolve

    src = _shortest_scenario(request.param)
    d = scenario_for(tomllib.loads(src.read_text()), {}, src.parent)
    d["duration"] = min(float(d.get("duration", 1e9)), MAX_TICKS * float(d.get("dt", 0.05)))
    path = tmp_path / f"{src.stem}.json"
    path.write_text(json.dumps(d))
    return request.param, path, resolve(validate_file(path), None, path.parent)


def test_the_scenario_and_nodes_satisfy_the_protocols(kind_sc):
    name, _, sc = kind_sc
    k = kinds.of(sc)
    assert k.name == name and isinstance(sc, contracts.ScenarioSpec)
    assert issubclass(kinds.telemetry_class(k), TelemetryCore)
    assert isinstance(outcomes(name), Outcomes)
    b = _Bus(sc, "contract", None)
    assert isinstance(b.world, contracts.WorldNode) and isinstance(b.world.core, contracts.WorldCore)
    assert b.robots and all(isinstance(r, contracts.RobotNode) for r in b.robots)
    assert all(isinstance(n, contracts.AgentNode) for n in b.by_name.values())
    assert len(b.robots) == sc.n_robots and len(b.by_name) == sc.n_robots + len(sc.intruders)


def test_the_same_seed_gives_the_same_digest_and_events(kind_sc):
    _, _, sc = kind_sc
    a, b = run_inprocess(sc, "a"), run_inprocess(sc, "b")
    assert a["ticks"] > 0 and a["digest"] == b["digest"] and a["events"] == b["events"]


def test_every_nodes_zero_command_is_accepted(kind_sc):
    _, _, sc = kind_sc
    b = _Bus(sc, "contract", None)
    b.world.observations()
    for name, node in b.by_name.items():
        assert b.world.on_command(name, node.zero_command()), name
        assert name not in b.world.expected(), name
    assert not getattr(b.world, "impossible_commands", {})


def test_summary_has_the_kinds_fields_and_a_sweep_row_its_columns(kind_sc, tmp_path):
    name, path, sc = kind_sc
    s = run_to_dir(str(path), None, str(tmp_path), "contract")
    assert s["kind"] == name and s["status"] == "finished"
    own = kinds.summary_fields(sc, {})
    assert own and all(key in s for key in own)
    oc = outcomes(name)
    task = type("Task", (), {"run_id": "contract", "point": {}, "seed": sc.seed, "identity": "x"})
    row = T.row_from_summary(task, name, json.loads(json.dumps(s)), "finished", "")
    assert set(T.columns(name)) == set(row) and set(oc.columns) <= set(row)
    cells = {k: "" if v is None else str(v) for k, v in row.items()}  # as results.csv holds them
    stats = T.point_stats(name, [], {}, [cells])
    names = {m.name for m in oc.metrics}
    assert all(m in stats for m in names) and set(oc.shown) <= names
    assert all(part in names for spec, *_ in oc.figures for part in spec.split("+"))
    assert oc.brief(s)


def test_the_toy_kind_runs_as_processes_with_a_recording_whose_views_show_data(cli, tmp_path):
    env = {**os.environ, kinds.PLUGIN_ENV: TOY,
           "PYTHONPATH": os.pathsep.join(filter(None, [str(HERE), os.environ.get("PYTHONPATH")]))}
    out = tmp_path / "runs"
    r = cli.run("run", str(HERE / "pursuit.toml"), "--out", str(out), timeout=120, env=env)
    assert r.returncode == 0, r.stderr
    assert "captured: True" in r.stderr
    rd = only_run_dir(out)
    s = load_summary(rd)
    assert s["kind"] == TOY and s["pursuit"]["captured"] is True and s["pursuit"]["capture_time"] > 0
    rec = rd / "recording.rrd"
    views, data = bp.read_views(rec), bp.archetypes(rec)
    assert views
    for v in views:
        assert any(bp.matches(v.contents, v.origin, e) and arch & set(bp.DRAWS[v.cls]) for e, arch in data.items()), v
