"""picket falsify finds counter-examples to the theorem (premise holding), and pinned
counter-examples keep their sign as dt shrinks."""

import csv
import json

import pytest
from conftest import ROOT, load_summary, only_run_dir, wait_gone

from launch_scripts.falsify import evaluate
from picket.config import read_toml

SCEN = ROOT / "scenarios"


@pytest.mark.slow  # the full tier only; the default tier checks falsify's evaluations (below) and its bad input
def test_falsify_finds_a_premise_satisfying_start_that_law_3_15_fails_on_and_its_toml_runs(cli, tmp_path):
    args = ["falsify", str(SCEN / "eps_straight.toml"), "--over", "robots.start,intruders[0].start",
            "--budget", "60", "--premise", "--out", str(tmp_path / "a")]
    r = cli.run(*args, timeout=300)
    assert r.returncode == 0, r.stderr
    od = tmp_path / "a" / "eps_straight"
    res = json.loads((od / "result.json").read_text())
    b = res["best"]
    assert b["robustness"] < 0 and b["premise"] >= 0 and b["equation"] == "(3.7)"
    assert res["violations"] >= 1 and res["evals"] == 60
    c = res["confirm"]  # re-run at dt, dt/5, dt/25 and as real processes (same digest at dt)
    assert set(c["dt"]) == {"1", "5", "25"} and c["processes"]["same_digest"]
    assert c["dt"]["1"]["robustness"] == pytest.approx(b["robustness"], abs=1e-12)
    # the worst case as a scenario file that picket run accepts: an escape with (3.7) holding
    out = tmp_path / "run"
    r = cli.run("run", str(od / "worst.toml"), "--out", str(out), "--no-telemetry", timeout=120)
    assert r.returncode == 0, r.stderr
    s = load_summary(only_run_dir(out))
    assert s["escapes"] == 1 and s["condition_t0"][0]["holds"] is True
    assert s["crossings"][0]["margin"] == pytest.approx(b["robustness"], abs=1e-12)
    # deterministic for a seed: the same search again, its generations on a Dask LocalCluster of
    # two workers, gives the same evaluations and so the same worst case
    r = cli.run(*args[:-1], str(tmp_path / "b"), "--no-confirm", "--cluster", "local:2", timeout=300)
    assert r.returncode == 0, r.stderr
    h = [(x["f"], x["values"]) for x in csv.DictReader(open(od / "history.csv"))]
    assert h == [(x["f"], x["values"]) for x in csv.DictReader(open(tmp_path / "b" / "eps_straight" / "history.csv"))]
    assert json.loads((tmp_path / "b" / "eps_straight" / "result.json").read_text())["best"] == b
    assert wait_gone(str(tmp_path), 5) == []


def test_falsify_bad_input_is_one_line_and_exit_2(cli, tmp_path):
    for extra, want in [(["--over", "robots.nope"], "--over robots.nope"),
                        (["--over", "robots.v_max", "--bounds", "robots.v_max=3:1"], "LO < HI"),
                        (["--over", "robots.v_max", "--budget", "0"], "--budget")]:
        r = cli.run("falsify", str(SCEN / "eps_straight.toml"), *extra, "--out", str(tmp_path), timeout=60)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and want in r.stderr, r.stderr


@pytest.mark.parametrize("name,floor", [("counterexample_dash", -0.2), ("counterexample_prober", -0.2),
                                        ("siege_counterexample_prober", -0.3),
                                        ("k2_curved", -0.4), ("eps_plugin", -0.1),
                                        ("siege_counterexample_thesis", -0.35), ("nav_counterexample_pesa", -0.45),
                                        ("nav_counterexample_mpesa", -0.45), ("vff_counterexample", -0.9)])
@pytest.mark.parametrize("factors", [pytest.param((1, 5), id="dt,dt/5"),
                                     pytest.param((1, 5, 25), id="dt..dt/25", marks=pytest.mark.slow)])
def test_pinned_counterexamples_keep_their_sign_as_dt_shrinks(name, floor, factors):
    """The premise holds at t0 and the robustness stays below ``floor`` at dt, dt/5 and (the full
    tier) dt/25; there the dash's and modified PESA's have converged (dt/5 and dt/25 agree to
    1e-6 m), and the VFF collision converges at first order. dt/25 costs ~260 s of the ~300 s."""
    p = SCEN / f"{name}.toml"
    d = read_toml(p, "scenario")
    evs = {f: evaluate(d, p.parent, {}, int(d.get("seed", 0)), False, f) for f in factors}
    assert all(ev["premise"] >= 0 for ev in evs.values())
    assert all(ev["robustness"] < floor for ev in evs.values()), {f: ev["robustness"] for f, ev in evs.items()}
    if 25 not in evs:
        return
    if name in ("counterexample_dash", "nav_counterexample_pesa", "nav_counterexample_mpesa"):
        assert abs(evs[5]["robustness"] - evs[25]["robustness"]) < 1e-6
    if name == "vff_counterexample":  # first-order convergence: the dt/5 → dt/25 step is the smaller
        assert abs(evs[5]["robustness"] - evs[25]["robustness"]) < abs(evs[1]["robustness"] - evs[5]["robustness"]) / 3


def test_a_plugin_built_on_the_threat_point_helper_moves_as_the_builtin_prober(tmp_path):
    p = SCEN / "counterexample_prober.toml"
    d = read_toml(p, "scenario")
    plug = dict(d["intruders"][0], policy="plugin", plugin=str(SCEN / "plugins" / "retarget.py"),
                plugin_class="Retarget")
    a = evaluate(d, p.parent, {}, 1, False)
    b = evaluate(d, p.parent, {"intruders[0]": plug}, 1, False)
    assert a["digest"] == b["digest"] and a["robustness"] == b["robustness"]
