"""The exact detection probability over the appearance time agrees with the engine run by run."""

import json
import tomllib

import pytest
from conftest import ROOT

from launch_scripts.outcomes import igd_exact as exact_igd
from launch_scripts.run.engine import run_inprocess
from launch_scripts.run.launcher import validate_file
from launch_scripts.sweep.experiment import merge, scenario_for
from picket.scenarios.load import resolve

SCEN = ROOT / "scenarios"


@pytest.mark.parametrize("point", [
    {"intruders[0].kind": "crosser"},
    pytest.param({"intruders[0].kind": "hider", "corridor.k": 1}, marks=pytest.mark.slow),
    pytest.param({"intruders[0].kind": "crosser", "robots.policy": "sweep"}, marks=pytest.mark.slow),
    {"intruders[0].kind": "crosser", "faults": [{"kind": "kill", "node": "r2", "start": 5.0}]},
])
def test_exact_outcome_of_every_appearance_tick_matches_the_engine(tmp_path, point):
    base = merge(tomllib.loads((SCEN / "igd_k0.toml").read_text()), {"runtime": {"stop_when_done": False},
                                                                    "duration": 40.0})
    cfg = scenario_for(base, point, SCEN)
    e = exact_igd.exact_detection(cfg, SCEN)
    assert e["exact"] and abs(e["weight"] - 1.0) < 1e-9 and 0.0 <= e["p_detect"] <= 1.0
    assert e["ticks_evaluated"] > 300 and set(e["outcomes"]) <= {"0", "1", "-"}
    f = tmp_path / "c.json"
    f.write_text(json.dumps(cfg))
    for seed in range(10):
        sc = resolve(validate_file(f), seed, SCEN)
        r = run_inprocess(sc)
        a = exact_igd.appear_tick(sc.intruders[0].appear, sc.dt)
        assert (r["intruders"][0]["status"] == "detected") == (e["outcomes"][a - e["a_lo"]] == "1"), (seed, a)


def test_not_exact_when_the_seed_drives_more_than_the_appearance_time():
    base = tomllib.loads((SCEN / "igd_k0.toml").read_text())
    cfg = scenario_for(base, {"faults": [{"kind": "drop", "p": 0.5}], "duration": 20.0}, SCEN)
    with pytest.raises(exact_igd.NotExact, match="Bernoulli dropout"):
        exact_igd.exact_detection(cfg, SCEN)


@pytest.mark.slow  # the full tier only; a killed robot in the exact replay: the kill point of the test above
def test_killed_robots_detect_nothing_in_the_exact_replay(tmp_path):
    """experiments/igd_killed.toml's sweeping arm with r2 killed at 10 s: a killed robot stays where
    it stood but detects nothing, in the engine and in the replay (the replay once let it detect:
    55 % exact against 6 of 50 sampled). 12.3 %, 12.9 % before the least-risk tie rule of issue #17
    (picket/corridor.py: RISK_TIE): the line of sweeping robots leaves mathematically tied entries."""
    base = merge(tomllib.loads((SCEN / "igd_k0.toml").read_text()), {"runtime": {"stop_when_done": False}})
    cfg = scenario_for(base, {"robots.policy": "sweep", "faults": [{"kind": "kill", "node": "r2", "start": 10.0}]},
                       SCEN)
    e = exact_igd.exact_detection(cfg, SCEN)
    assert e["p_detect"] == pytest.approx(0.1225, abs=0.002)
    f = tmp_path / "c.json"
    f.write_text(json.dumps(cfg))
    for seed in range(8):
        sc = resolve(validate_file(f), seed, SCEN)
        a = exact_igd.appear_tick(sc.intruders[0].appear, sc.dt)
        r = run_inprocess(sc)
        assert (r["intruders"][0]["status"] == "detected") == (e["outcomes"][a - e["a_lo"]] == "1"), (seed, a)
