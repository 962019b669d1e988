"""Obstacle navigation (Ch. 8–10), end to end: the thesis's claims measured on its scenarios and
on seeded random fields, the pinned counterexamples, the safety extension, a broken chain, the
energy count, and a multi-process run with its recording."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from comms.telemetry import read_entities
from launch_scripts.outcomes.nav import nav_row
from launch_scripts.run.engine import run_inprocess
from launch_scripts.run.launcher import validate_file
from picket.scenarios.load import resolve
from tests.conftest import load_summary, only_run_dir

ROOT = Path(__file__).resolve().parents[3]
SCEN = ROOT / "scenarios"


def _run(name: str, seed: int | None = None, **robots):
    sc = resolve(validate_file(SCEN / name), seed, SCEN)
    if robots:
        sc = dataclasses.replace(sc, robots=dataclasses.replace(sc.robots, **robots))
    return sc, run_inprocess(sc)


def _claim(sc, r) -> tuple[bool, float]:
    """(claim holds, the smallest per-step clearance of a scanning robot)."""
    nv = {k: r[k] for k in ("eps", "mu0", "collisions", "robots", "gap_condition", "reached_goal", "min_clearance")}
    row = nav_row(nv, r["agents"])
    seg = [sg["min_clearance"] for rb in r["robots"] if rb["scans"] for sg in rb["segments"]
           if sg["min_clearance"] is not None]
    return bool(row["claim_holds"]), min(seg)


@pytest.mark.timeout(240)
@pytest.mark.parametrize("name,readings", [("pesa_one.toml", {}), ("pesa_one.toml", {"pesa_points": "nearest"}),
                                           ("mpesa_three.toml", {}), ("trap_table101.toml", {"trap_I": "quarter"})])
def test_thesis_scenarios_keep_eps_minus_mu0(name, readings):
    """Prop. 8.1 / 9.1 / 10.1 on the thesis's set-ups: clearance >= ε − μ0 at every switching step of
    every planning robot, no collision (checked on the world's fine step), the goal reached. Table
    10.1 holds only with I = L1j''/4 (see the next test)."""
    sc, r = _run(name, **readings)
    assert r["gap_condition"]
    holds, low = _claim(sc, r)
    assert r["collisions"] == 0
    assert low >= sc.robots.eps - sc.mu0, f"{name}: a switching step at {low} m"
    assert holds
    assert r["reached_goal"]
    if name == "pesa_one.toml":  # (8.6)'s band ε ± μ0: every PESA step with the extreme points, 1 of 6 with the nearest
        nv = {k: r[k] for k in ("eps", "mu0", "collisions", "robots", "gap_condition", "reached_goal", "min_clearance")}
        row = nav_row(nv, r["agents"])
        assert (row["pesa_steps_in_band"], row["pesa_steps"]) == ((1, 6) if readings else (4, 4))
    # the followers drive only where the leader drove: never closer to an obstacle than it
    if sc.robots.law != "trap":
        assert min(rb["min_clearance"] for rb in r["robots"][1:]) >= r["robots"][0]["min_clearance"] - 1e-6
        assert all(a["scans"] == 0 for k, a in r["agents"].items() if k != "r1")


@pytest.mark.timeout(240)
def test_trap_with_I_the_leg_length_breaks_table_10_1():
    """Finding: with I_{1j''} = √((L1j''/4)² + ε²) (the default, the mirror of the j'-leg that the
    proof adds it to), the Table 10.1 set-up passes closer than ε − μ0 at a switching step, with no
    collision; I = L1j''/4 keeps it (previous test)."""
    sc, r = _run("trap_table101.toml")
    holds, low = _claim(sc, r)
    assert not holds and r["collisions"] == 0
    assert 0.0 < low < sc.robots.eps - sc.mu0


#: Seeds of scenarios/nav_random.toml (gap condition holds in every one) on which the thesis's
#: laws, as read in docs/nav.md, break the claim (a collision or a step below ε − μ0) — measured,
#: pinned so a change in the laws or the world shows here. Each law, seeds 0..3: PESA collides on
#: seed 3; modified PESA passes 0.35 and 0.42 m from an obstacle (ε − μ0 = 0.45 m) on seeds 2 and 3;
#: trapping 0.40 m on seed 2.
PINNED = {"pesa": set(), "mpesa": {2}, "trap": {2}}


@pytest.mark.timeout(480)
@pytest.mark.parametrize("law", ["pesa", pytest.param("mpesa", marks=pytest.mark.slow),
                                 pytest.param("trap", marks=pytest.mark.slow)])
def test_random_fields_claim_measured_and_safety_extension(law):
    """On seeded random fields where the gap condition holds: the seeds where the claim fails are
    exactly the pinned ones (reported in docs/results/obstacles.md); with the safety extension no
    run collides."""
    failed = set()
    for seed in range(4):
        sc, r = _run("nav_random.toml", seed, law=law)
        assert r["gap_condition"]
        holds, _ = _claim(sc, r)
        if not holds:
            failed.add(seed)
        sc2, r2 = _run("nav_random.toml", seed, law=law, safety="clearance")
        assert r2["collisions"] == 0, f"{law} seed {seed}: the safety extension collided"
    assert failed == PINNED[law]


@pytest.mark.timeout(240)
def test_pesa_in_a_multi_obstacle_field_collides_and_the_extension_prevents_it():
    """scenarios/nav_counterexample_pesa.toml: the PESA leader, rounding the ellipse that blocks its
    way (Prop. 8.1), steps into a circle it sees but the one-obstacle law ignores — outside Ch. 8's
    setting, reported as such; ``safety = "clearance"`` prevents it."""
    sc, r = _run("nav_counterexample_pesa.toml")
    assert r["gap_condition"]
    ev = [e for e in r["events"] if e["type"] == "collision"]
    assert ev and ev[0]["robot"] == 1 and ev[0]["obstacle"] == 1
    step = next(s for s in r["agents"]["r1"]["step_log"] if s["tick"] <= ev[0]["tick"] and s["rule"] == "pesa"
                and s["tick"] == max(x["tick"] for x in r["agents"]["r1"]["step_log"] if x["tick"] <= ev[0]["tick"]))
    assert step["clusters"] == 2  # it saw both obstacles
    sc2, r2 = _run("nav_counterexample_pesa.toml", safety="clearance")
    assert r2["collisions"] == 0
    assert sum(a["adjusted_steps"] for a in r2["agents"].values()) >= 1


@pytest.mark.timeout(240)
def test_modified_pesa_counterexample_to_prop_9_1():
    """scenarios/nav_counterexample_mpesa.toml: the gap condition holds, yet modified-PESA steps
    (9.12)–(9.15) — the thesis's rule, not our goal rule — take the leader into an ellipse: the
    gap's ends are 2° apart seen from the robot while α1 is 1.2 rad, so (9.16)'s bracket is empty
    and (9.14) fails. The safety extension prevents the collision."""
    sc, r = _run("nav_counterexample_mpesa.toml")
    assert r["gap_condition"]
    ev = [e for e in r["events"] if e["type"] == "collision"]
    assert ev and ev[0]["robot"] == 1 and ev[0]["obstacle"] == 5
    log = r["agents"]["r1"]["step_log"]
    st = max((s for s in log if s["tick"] <= ev[0]["tick"]), key=lambda s: s["tick"])
    assert st["rule"] == "mpesa"
    assert st["alpha1"] > st["delta"] - st["alpha2"]  # the bracket of (9.16) is empty
    sc2, r2 = _run("nav_counterexample_mpesa.toml", safety="clearance")
    assert r2["collisions"] == 0


@pytest.mark.timeout(300)
@pytest.mark.parametrize("name,obstacle,tick,rule", [("nav_counterexample_pesa_extreme", 1, 196, "pesa"),
                                                     ("nav_counterexample_mpesa_extreme", 2, 1026, "mpesa")])
def test_counterexamples_under_the_extreme_points_reading(name, obstacle, tick, rule):
    """The pinned collisions of the default reading of (8.2) (docs/results/obstacles.md): the gap
    condition holds, the leader's last step before the contact is the thesis's own rule and saw
    two obstacles; the safety extension prevents the collision."""
    sc, r = _run(f"{name}.toml")
    assert sc.robots.pesa_points == "extreme" and r["gap_condition"]
    ev = [e for e in r["events"] if e["type"] == "collision"]
    assert ev and (ev[0]["robot"], ev[0]["obstacle"], ev[0]["tick"]) == (1, obstacle, tick)
    st = max((s for s in r["agents"]["r1"]["step_log"] if s["tick"] <= tick), key=lambda s: s["tick"])
    assert st["rule"] == rule and st["clusters"] == 2
    if rule == "mpesa":  # (9.16)'s bracket is not empty here, unlike the nearest-point case
        assert st["alpha1"] < st["delta"] - st["alpha2"]
    sc2, r2 = _run(f"{name}.toml", safety="clearance")
    assert r2["collisions"] == 0 and sum(a["adjusted_steps"] for a in r2["agents"].values()) >= 1


@pytest.mark.timeout(240)
def test_broken_chain_holds_rejoins_and_never_collides():
    """scenarios/pesa_chain_faults.toml: a partition cuts r2 → r3 for 12 s, 30 % loss all along,
    r2 killed at 40 s. r3 holds, re-joins, then leads the rest; nothing touches an obstacle or
    another robot (bodies of 0.1 m)."""
    sc, r = _run("pesa_chain_faults.toml")
    a3 = r["agents"]["r3"]
    kinds = [e[1] for e in a3["chain_events"]]
    assert kinds[:3] == ["chain_lost", "chain_rejoined", "promoted"]
    lost, back = a3["chain_events"][0][0], a3["chain_events"][1][0]
    assert 8.0 / sc.dt <= lost <= (8.0 + sc.robots.chain_timeout) / sc.dt + 2
    assert back >= 20.0 / sc.dt
    assert a3["role"] == "leader" and a3["scans"] > 0
    assert r["collisions"] == 0 and r["robot_contacts"] == 0
    assert r["min_robot_separation"] > 2 * sc.robots.r_body
    assert r["reached_goal"]  # the leader
    # while r3 held, r4 and r5 (behind it) did not move past it either: all kept ε − μ0
    assert r["min_clearance"] >= sc.robots.eps - sc.mu0
    # without the safety extension the dead r2 is an obstacle PESA (one obstacle at a time) ignores
    # while it rounds the circle: the promoted r3 touches it
    _, r0 = _run("pesa_chain_faults.toml", safety="off")
    touch = [e for e in r0["events"] if e["type"] == "robot_contact"]
    assert touch and touch[0]["robots"] == [2, 3] and touch[0]["tick"] > a3["chain_events"][2][0]


@pytest.mark.timeout(240)
def test_follower_holds_when_its_predecessor_is_silent():
    """Every frame from r1 lost from t = 5 s on: r2 stops within chain_timeout and never moves again."""
    from picket.faultspec import FaultSpec

    sc = resolve(validate_file(SCEN / "pesa_one.toml"), None, SCEN)
    sc = dataclasses.replace(sc, duration=30.0,
                             faults=(FaultSpec("partition", groups=(("r1",), ("r2", "r3", "r4", "r5")), start=5.0),))
    r = run_inprocess(sc)
    a2 = r["agents"]["r2"]
    assert a2["chain_events"][0][1] == "chain_lost"
    assert a2["chain_events"][0][0] <= (5.0 + sc.robots.chain_timeout) / sc.dt + 2
    assert a2["chain_lost_ticks"] >= (30.0 - 5.0 - sc.robots.chain_timeout) / sc.dt - 2
    assert r["collisions"] == 0
    assert r["agents"]["r1"]["reached"] >= a2["reached"] + 3  # the leader went on alone


@pytest.mark.timeout(240)
def test_switching_sensing_uses_far_fewer_samples():
    """(10.21): robot 1 of the Table 10.1 set-up scans at its switching points only; against
    sampling every 100 ms over the same mission the count and the energy drop."""
    sc, r = _run("trap_table101.toml")
    rb = r["robots"][0]
    assert rb["arrived_at"] is not None
    assert rb["scans"] == r["agents"]["r1"]["law_evaluations"] + 0  # one law evaluation per scan
    assert rb["baseline_samples"] == int(rb["mission_s"] / sc.energy.baseline_period + 1e-9)
    assert rb["scans"] * 10 < rb["baseline_samples"]
    assert rb["sensing_energy_J"] < rb["baseline_sensing_energy_J"]
    # motion energy E_m = c_m0·t_moving + c_m1·path (J); every robot drove, and the total adds up
    e = sc.energy
    for rb in r["robots"]:
        assert 0.0 < rb["moving_s"] <= rb["mission_s"] + sc.dt
        assert rb["motion_energy_J"] == pytest.approx(e.c_m0 * rb["moving_s"] + e.c_m1 * rb["path_length"], abs=1e-6)
        assert rb["motion_energy_J"] >= e.c_m1 * rb["path_length"] > 0
        assert rb["total_energy_J"] == pytest.approx(rb["sensing_energy_J"] + rb["motion_energy_J"], abs=1e-6)


@pytest.mark.timeout(240)
def test_bad_commands_are_counted_not_applied():
    from comms.mavlink import mav
    from world.nav.node import NavWorldNode

    sc = resolve(validate_file(SCEN / "pesa_one.toml"), None, SCEN)
    w = NavWorldNode(sc, "t", lambda ev: None)
    w.observations()
    assert not w.on_command("r1", [mav.MAVLink_unicycle_cmd_message(0, float("nan"), 0.0, 0)])
    assert not w.on_command("x9", [mav.MAVLink_unicycle_cmd_message(0, 1.0, 0.0, 0)])
    assert w.bad_commands == 1
    assert w.on_command("r1", [mav.MAVLink_unicycle_cmd_message(0, 1e9, 0.0, 0)])  # clipped to v
    w.integrate(set(w.robots) - {"r1"})
    assert abs(w.core.pose[0, 0] - sc.robots.start[0][0]) <= sc.robots.v * sc.dt + 1e-12


@pytest.mark.slow  # the full tier only; nav as processes: test_e2e; its recording: test_review
@pytest.mark.timeout(240)
def test_nav_run_as_processes_with_recording(cli, tmp_path):
    """A real multi-process run: the same trajectory digest as the engine, and the recording has the
    rays, switching points, plans, chain messages and per-robot clearance series."""
    out = tmp_path / "runs"
    r = cli.run("run", str(SCEN / "mpesa_three.toml"), "--out", str(out), timeout=200)
    assert r.returncode == 0, r.stderr
    assert "collisions" in r.stderr
    rd = only_run_dir(out)
    s = load_summary(rd)
    _, ref = _run("mpesa_three.toml")
    assert s["trajectory_digest"] == ref["digest"]
    assert s["nav"]["collisions"] == 0 and s["nav"]["reached_goal"]
    ents = read_entities(rd / s["recording"])
    for e in ("/agents/r1/rays", "/agents/r1/switching_points", "/agents/r1/plan", "/agents/r1/construction",
              "/agents/r2/chain", "/metrics/clearance/r1", "/metrics/clearance/r5", "/metrics/min_clearance",
              "/world/obstacles", "/world/robots"):
        assert e in ents, e
    ev = [json.loads(x) for x in (rd / "events.jsonl").read_text().splitlines()]
    assert sum(1 for e in ev if e["type"] == "scan") == s["nav"]["robots"][0]["scans"]


@pytest.mark.timeout(240)
@pytest.mark.parametrize("fault", [{"kind": "latency", "ticks": 6, "jitter": 4},
                                   {"kind": "burst", "p_gb": 0.05, "p_bg": 0.1}])
def test_chain_under_latency_and_burst_loss_never_collides(fault):
    """Issue #3's faults on every chain link: late or lost switching positions never make a follower
    cut a corner (it only drives to points its predecessor has passed) or touch a teammate."""
    from picket.config import load
    from picket.faultspec import FaultSpec

    sc = resolve(validate_file(SCEN / "pesa_one.toml"), None, SCEN)
    sc = dataclasses.replace(sc, duration=60.0, faults=(load(FaultSpec, fault),),
                             robots=dataclasses.replace(sc.robots, r_body=0.1))
    r = run_inprocess(sc)
    assert r["collisions"] == 0 and r["robot_contacts"] == 0
    assert r["min_robot_separation"] > 0.2
    # every follower's path is a prefix of the leader's: never closer to the obstacle than it
    assert min(rb["min_clearance"] for rb in r["robots"][1:]) >= r["robots"][0]["min_clearance"] - 1e-6
    assert r["agents"]["r5"]["reached"] >= 3  # and the chain still moved


def test_a_stopped_teammate_is_an_obstacle_to_the_sensor():
    """Ch. 10: a failed robot within range is a static obstacle: it shows in the others' scans."""
    import numpy as np

    from world.nav.sim import DEAD_BODY, NavWorldCore

    sc = resolve(validate_file(SCEN / "trap_table101.toml"), None, SCEN)
    core = NavWorldCore(sc)
    core.pose[1, :2] = core.pose[0, :2] + (0.3, 0.0)  # r2 0.3 m east of r1 (ray 0 of r1)
    before, _ = core.take_scan(0)
    core.failed[1] = True
    after, who = core.take_scan(0)
    assert not np.isfinite(before[0]) or before[0] > 0.3
    assert after[0] == pytest.approx(0.3 - DEAD_BODY, abs=1e-9) and who[0] == core.m
