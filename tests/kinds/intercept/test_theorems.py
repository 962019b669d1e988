"""Theorems 3.1/4.1 measured with the in-process engine (the same nodes, MAVLink frames and laws as
a multi-process run; tests/system/test_e2e.py checks the two give identical events)."""

import numpy as np
import pytest

from launch_scripts.run.engine import run_inprocess
from launch_scripts.studies.studies import condition_t0, configs, random_config
from picket.geometry import cell_condition
from picket.scenarios.intercept import IntruderSpec, RobotsSpec, Scenario
from picket.scenarios.load import resolve


@pytest.mark.parametrize("curve", ["straight", "curved"])
@pytest.mark.parametrize("k", [1, 2])
def test_necessity_dash_escapes_when_condition_fails(curve, k):
    """Thm 3.1/4.1, necessity: when (3.7)/(4.9) fails at t0, the optimal dash escapes. 25 seeded
    random configurations per case, all of them."""
    scs = configs(25, "fails", curve=curve, k=k, policy="dash")
    assert len(scs) == 25
    for sc in scs:
        w = condition_t0(sc)
        r = run_inprocess(sc)
        assert len(r["crossings"]) == 1, sc.seed
        cr = r["crossings"][0]
        assert not cr["intercepted"], (sc.seed, w, cr)
        # the margin is at least as bad as the condition predicts: ε − W(t0)
        assert cr["margin"] <= sc.robots.eps - w + 1e-6, (sc.seed, w, cr)


def _pinned_prober() -> Scenario:
    """Seed 16 of the reference study (5 robots, V_I = 4.2, V_R = 3, straight S of 20, ε = 0.5):
    (3.7) holds at t0 with W(t0) = −1.735, yet the greedy prober escapes at P1."""
    sc = random_config(16, policy="prober")
    return resolve(Scenario(name="pinned", curve=sc.curve, region=sc.region,
        robots=RobotsSpec(n=5, v_max=3.0, eps=0.5, law="eps_simplified", k=1,
                          start=(2.6761835701789383, 9.639462696919992, 14.199031688866144,
                                 17.91981949179043, 18.17778354107109)),
        intruders=(IntruderSpec(policy="prober", v_max=4.2, start=(13.63093289938249, 5.354393864631312)),),
        seed=16, dt=0.05, duration=30.0))


def test_sufficiency_counter_example_pinned():
    """The thesis's sufficiency claim fails: (3.7) holds at t0, the law (3.15) runs, W of (3.9) rises
    (contrary to (3.11)) and the prober crosses more than ε from every robot."""
    sc = _pinned_prober()
    w0 = condition_t0(sc)
    assert w0 == pytest.approx(-1.7354544, abs=1e-6) and w0 <= sc.robots.eps
    r = run_inprocess(sc)
    assert r["condition_t0"][0]["holds"] is True
    cr = r["crossings"][0]
    assert not cr["intercepted"] and cr["margin"] == pytest.approx(-0.553417573, abs=1e-6)
    assert cr["s"] == pytest.approx(0.0, abs=1e-6)
    assert r["W_rose"] and r["W"][0]["W_max"] > sc.robots.eps


def test_sufficiency_counter_example_k2_dash():
    """k = 2 on the curved S: (4.9) holds at t0 (W = 0.334 <= 0.5), robot 2 chatters between P1
    and its D^+ point, and even the optimal dash escapes."""
    from conftest import SCENARIOS

    from launch_scripts.run.launcher import validate_file

    sc = resolve(validate_file(SCENARIOS / "k2_curved.toml"))
    r = run_inprocess(sc)
    assert r["condition_t0"][0]["holds"] and r["condition_t0"][0]["W_t0"] == pytest.approx(0.33426499, abs=1e-6)
    assert not r["crossings"][0]["intercepted"]
    assert r["W_rose"]


def test_sufficiency_measured_escape_rates():
    """Over the first 40 seeded starts where (3.7) holds (the reference setting), the counts that
    docs/results/intercept.md reports: the dash escapes 4 times, and the prober escapes too."""
    from launch_scripts.studies.studies import escape_study

    dash = escape_study(configs(40, "holds", policy="dash"))
    assert (dash["runs"], dash["escapes"]) == (40, 4)
    assert dash["escaped_seeds"] == [6, 18, 33, 43]
    prober = escape_study(configs(40, "holds", policy="prober", duration=15.0))
    assert prober["escapes"] >= 1 and prober["W_rose_runs"] >= 30


@pytest.mark.parametrize("policy", ["dash", "prober", pytest.param("random_walk", marks=pytest.mark.slow)])
def test_cell_guard_restores_the_guarantee_under_condition_C(policy):
    """picket's cell-guard law: on 10 seeded configurations where condition (C) holds at t0
    (10 robots, straight S, dt = 0.02), no intruder of any policy escapes."""
    found = []
    seed = 0
    while len(found) < 10:
        sc = random_config(seed, n=10, dt=0.02, law="cell_guard", policy=policy, spread="jitter",
                           duration=10.0)
        cc = cell_condition(sc.build_curve(), np.asarray(sc.robots.start), np.asarray(sc.intruders[0].start),
                            3.0 / 4.2, 0.5, 3.0, 0.02)
        if cc["holds"]:
            found.append(sc)
        seed += 1
        assert seed < 3000
    for sc in found:
        r = run_inprocess(sc)
        assert r["condition_t0"][0]["C_holds"] is True and r["condition_t0"][0]["C_worst"] <= 0.5  # summary.json
        for cr in r["crossings"]:
            assert cr["intercepted"], (sc.seed, cr)


def test_summary_reports_condition_C_and_the_reference_team_misses_it():
    """summary.json's condition_t0[j].C_holds / C_worst (m): for the reference team (5 robots on
    20 m) (C) fails at t0 with (3.7) holding, as docs/results/intercept.md reports for 4,400 runs."""
    sc = configs(1, "holds", law="cell_guard")[0]
    c = run_inprocess(sc, max_ticks=1)["condition_t0"][0]
    assert c["holds"] is True and c["C_holds"] is False and c["C_worst"] > 0.5
