"""The virtual source/sink force field among moving, merging obstacles (Ch. 11): the law's numbers,
the obstacles' motion and merging, Theorem 11.1 measured, (11.2) reported, several robots."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from agents.nav.vff import PSI_RULES, VffParams, attraction, repulsion, sink_particles, vff_step
from launch_scripts.run.engine import run_inprocess
from launch_scripts.run.launcher import validate_file
from picket.obstacles import hit_points, scan
from picket.scenarios.load import resolve
from picket.scenarios.nav import FieldSpec, ObstacleSpec, random_field
from picket.scenarios.nav import resolve as nav_resolve
from tests.conftest import load_summary, only_run_dir
from world.nav.obstacle_motion import boundary_speed, init_states, make_field, shape_at

ROOT = Path(__file__).resolve().parents[3]
SCEN = ROOT / "scenarios"


# ---------------------------------------------------------------- the law, by hand
def test_repulsion_and_attraction_hand_computed():
    o = np.zeros(2)
    assert repulsion(o, np.array([[2.0, 0.0]])).tolist() == [-0.25, 0.0]  # (11.7): 1/d², point → robot
    assert attraction(o, np.array([[0.0, 2.0]])).tolist() == [0.0, 0.25]  # (11.8): 1/d², robot → particle
    f = repulsion(o, np.array([[1.0, 0.0], [0.0, -2.0]]))
    assert f.tolist() == pytest.approx([-1.0, 0.25])


def _two_walls() -> np.ndarray:
    h = np.full((16, 2), np.nan)
    h[13], h[14], h[15] = (3.0, -2.0), (3.0, -1.5), (3.0, -1.0)
    h[1], h[2], h[3] = (3.0, 1.0), (3.0, 1.5), (3.0, 2.0)
    return h


def test_sink_particles_along_the_gap():
    """(11.5): ℓ = |℘n^{j*} ℘1^{j**}| = 2, n = 4: particles at ℓ/4 steps between (3,−1) and (3,1);
    (11.3): none when the gap is narrower than 2√3·r."""
    h = _two_walls()
    o = np.zeros(2)
    parts, cl = sink_particles(h, VffParams(eps=0.1, r=0.2, n_particles=4), o)  # join 2√3·0.2 = 0.69 m
    assert len(cl) == 2
    assert sorted(map(tuple, np.round(parts, 12).tolist())) == [(3.0, -0.5), (3.0, 0.0), (3.0, 0.5)]
    # without the robot's position the wrap-around gap ((3,2) round the back to (3,−2)) counts too,
    # and its chord runs through the front gap: why a sweep of π or more gets no particles
    assert len(sink_particles(h, VffParams(eps=0.1, r=0.2, n_particles=4))[0]) == 6
    narrow, cl2 = sink_particles(h, VffParams(eps=0.1, r=0.6, n_particles=4), o)  # 2√3·0.6 = 2.08 m > 2 m
    assert len(cl2) == 2 and len(narrow) == 0


def test_vff_step_bounds_and_goal_term():
    h = np.full((8, 2), np.nan)
    h[0] = (1.0, 0.0)  # one point 1 m ahead: F = (−1, 0), |F| = 1 >= d/2 = 0.5
    p = VffParams(eps=0.2, r=0.1, psi_rule="half")
    st = vff_step(np.zeros(2), h, p)
    assert st.heading == pytest.approx(math.pi) and st.length == pytest.approx(0.5)  # min(|F|, d/2)
    assert st.d_min == 1.0 and not st.outside_11_12
    st = vff_step(np.zeros(2), h, dataclasses.replace(p, psi_rule="step"))
    assert st.length == pytest.approx(0.5 - 0.2)  # d/2 − ε
    st = vff_step(np.zeros(2), h, dataclasses.replace(p, psi_rule="literal"))
    assert st.psi == pytest.approx(0.3) and st.length == pytest.approx(0.3)  # ψ = d/2 − ε times |F| = 1
    st = vff_step(np.zeros(2), h, dataclasses.replace(p, psi_rule="bound"))
    assert st.length == pytest.approx(0.3)  # min(|F|, d/2 − ε)
    st = vff_step(np.zeros(2), h, dataclasses.replace(p, eps=0.6, psi_rule="step"))
    assert st.outside_11_12 and st.length == 0.0  # nearer than 2ε: (11.12) cannot hold
    far = np.full((8, 2), np.nan)
    far[0] = (10.0, 0.0)  # |F| = 0.01 < d/2: ψ = 1
    st = vff_step(np.zeros(2), far, p)
    assert st.psi == 1.0 and st.length == pytest.approx(0.01)
    # "bound" applies (11.12) below the switch too: d/2 − ε = 4.8 > |F|, so |F|; with ε = 4.999, 0.001
    assert vff_step(np.zeros(2), far, dataclasses.replace(p, psi_rule="bound")).length == pytest.approx(0.01)
    assert (vff_step(np.zeros(2), far, dataclasses.replace(p, eps=4.999, psi_rule="bound")).length
            == pytest.approx(0.001))
    # ψ0 scales the field: ψ0 = 3 m³, |F| = 0.03
    assert vff_step(np.zeros(2), far, dataclasses.replace(p, psi0=3.0)).length == pytest.approx(0.03)
    assert np.allclose(st.F_goal, 0.0)  # k_goal = 0: the thesis, no goal term
    st = vff_step(np.zeros(2), far, dataclasses.replace(p, k_goal=2.0), goal=np.array([0.0, 5.0]))
    assert st.F_goal.tolist() == pytest.approx([0.0, 2.0])


@pytest.mark.parametrize("rule", PSI_RULES)
def test_the_law_does_not_change_with_the_unit(rule):
    """A scan in m and the same scan in dm (every length × 10, ψ0 a length³: × 1000, k_goal a length:
    × 10): the same heading and ten times the displacement, for every reading but ``literal``,
    which multiplies a length by 1/length² (docs/vff.md)."""
    g = np.random.default_rng(11)
    th = np.linspace(0, 2 * math.pi, 90, endpoint=False)
    rad = np.where((th > 0.5) & (th < 2.0) | (th > 3.5) & (th < 5.0), 1.0 + 0.3 * g.random(90), np.nan)
    hits_m = np.c_[rad * np.cos(th), rad * np.sin(th)]
    robot, goal = np.array([0.05, -0.02]), np.array([3.0, 1.0])
    for psi0 in (0.002, 0.5):  # below and past the switch |F| = d/2 of (11.16)
        p_m = VffParams(eps=0.3, r=0.05, psi_rule=rule, psi0=psi0, k_goal=0.4)
        p_dm = VffParams(eps=3.0, r=0.5, psi_rule=rule, psi0=psi0 * 1000, k_goal=4.0)
        a = vff_step(robot, hits_m, p_m, goal)
        b = vff_step(10 * robot, 10 * hits_m, p_dm, 10 * goal)
        past = a.info["F_mag"] >= 0.5 * a.d_min
        assert past == (psi0 == 0.5) and a.length > 0
        assert b.heading == pytest.approx(a.heading, abs=1e-12)
        if rule == "literal" and past:
            assert b.length != pytest.approx(10 * a.length, rel=1e-3)
        else:
            assert b.length == pytest.approx(10 * a.length, rel=1e-12)


@pytest.mark.slow  # the full tier only;
@pytest.mark.timeout(300)
def test_a_scenario_in_dm_runs_as_the_same_scenario_in_m(tmp_path):
    """scenarios/vff_thesis.toml is in decimetres; the same set-up written in metres (every length
    / 10, speeds / 10, ψ0 = 10⁻³ m³) gives the same trajectory (digest) and clearance."""
    import tomllib

    import tomli_w

    d = tomllib.loads((SCEN / "vff_thesis.toml").read_text())
    d["unit"] = "m"
    d["sensor"]["R"] /= 10
    rb = d["robots"]
    rb["start"] = [[x / 10, y / 10, t] for x, y, t in rb["start"]]
    for k in ("v", "r_body", "eps", "goal_tol"):
        if k in rb:
            rb[k] /= 10
    rb["goal"] = [x / 10 for x in rb["goal"]]
    rb["psi0"] = rb.get("psi0", 1.0) * 1e-3
    d["arena"] = [[x / 10 for x in c] for c in d["arena"]]
    for o in d["obstacles"]:
        o["centre"] = [x / 10 for x in o["centre"]]
        o["velocity"] = [x / 10 for x in o.get("velocity", [0.0, 0.0])]
        if "axes" in o:
            o["axes"] = [x / 10 for x in o["axes"]]
        if "radius" in o:
            o["radius"] /= 10
    p = tmp_path / "vff_thesis_m.toml"
    p.write_text(tomli_w.dumps(d))
    sc_dm, r_dm = _run("vff_thesis.toml", psi_rule="half")
    sc_m = resolve(validate_file(p), None, tmp_path)
    sc_m = dataclasses.replace(sc_m, robots=dataclasses.replace(sc_m.robots, psi_rule="half"))
    r_m = run_inprocess(sc_m)
    assert sc_m.robots.psi0 == pytest.approx(sc_dm.robots.psi0, rel=1e-12)
    assert r_m["min_clearance"] == pytest.approx(r_dm["min_clearance"], abs=1e-9)
    assert r_m["robots"][0]["path_length"] == pytest.approx(r_dm["robots"][0]["path_length"], abs=1e-9)
    assert r_m["robots"][0]["final"] == pytest.approx(r_dm["robots"][0]["final"], abs=1e-9)


# ---------------------------------------------------------------- moving obstacles
def test_motion_translate_rotate_deform():
    e = ObstacleSpec("ellipse", (1.0, 2.0), axes=(2.0, 1.0), angle=0.0, velocity=(0.5, 0.0), omega=0.25,
                     deform=0.2, deform_period=4.0)
    st = init_states([e])[0]
    sh = shape_at(st, 1.0, 2.0)  # 2 s ahead of t = 1: centre + 2·v, angle 0.5, scale 1 + 0.2 sin(2π·3/4)
    assert (sh.cx, sh.cy) == pytest.approx((2.0, 2.0))
    assert sh.angle == pytest.approx(0.5)
    assert sh.a == pytest.approx(2.0 * 0.8) and sh.b == pytest.approx(0.8)
    # (11.2) bound: |v| + |ω|·ρ + ρ0·deform·2π/T·|cos| at t = 0: 0.5 + 0.25·2 + 2·0.2·π/2
    assert boundary_speed(st, 0.0) == pytest.approx(0.5 + 0.5 + 0.2 * math.pi)
    sq = ObstacleSpec("polygon", vertices=((1.0, -1.0), (1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0)), omega=math.pi / 2)
    s2 = init_states([sq])[0]
    p = shape_at(s2, 0.0, 0.5)  # a quarter... π/4 turn: the corner (1, 1) goes to (0, √2)
    assert any(np.allclose(v, (0.0, math.sqrt(2.0))) for v in p.vertices)


def test_touching_obstacles_merge_and_are_seen_as_one():
    """Remark 11.1: two circles that meet merge (an event), move on as one group with one velocity,
    and the robot's scan sees one obstacle: no sink particles between them."""
    a = ObstacleSpec("circle", (0.0, 1.0), radius=1.0, velocity=(0.45, 0.0))
    b = ObstacleSpec("circle", (3.0, 1.0), radius=1.0, velocity=(-0.45, 0.0))
    f = make_field([a, b], None, 1)
    ev = []
    t = 0.0
    for k in range(30):
        ev += f.advance(t, 0.05, k)
        t += 0.05
    assert [e["type"] for e in ev] == ["merge"] and ev[0]["obstacles"] == [0, 1]
    assert ev[0]["tick"] == 23  # the 1-m gap closes at 0.9 m/s: after 1.11 s, in the 23rd tick of 0.05 s
    assert f.states[0].group == f.states[1].group == 0
    assert f.states[0].vel.tolist() == f.states[1].vel.tolist() == [0.0, 0.0]
    shapes = f.shapes(t)
    r, _ = scan((1.5, -3.0), shapes, 6.0, 360)
    parts, cl = sink_particles(hit_points((1.5, -3.0), r), VffParams(eps=0.1, r=0.1))
    assert len(cl) == 1 and len(parts) == 0


def test_obstacles_bounce_off_the_arena():
    f = make_field([ObstacleSpec("circle", (9.0, 0.0), radius=0.5, velocity=(1.0, 0.0))],
                   ((-10.0, -10.0), (10.0, 10.0)), 1)
    for k in range(40):
        f.advance(k * 0.05, 0.05, k)
    assert f.states[0].vel[0] < 0 and f.states[0].centre[0] < 9.6


def test_random_moving_field_keeps_11_2():
    fl = FieldSpec(n=8, bounds=((0.0, -5.0), (20.0, 5.0)), min_gap=1.0, speed_fraction=0.75, omega_max=0.5,
                   deform=0.2, deform_period=3.0, turn_every=2.0)
    specs = random_field(fl, 5, [(0.0, 0.0)], [], v_robot=1.0)
    sts = init_states(specs)
    for st in sts:
        assert math.hypot(*st.vel) == pytest.approx(0.75)
        assert max(boundary_speed(st, t) for t in np.linspace(0, 3, 61)) <= 1.0 + 1e-9


# ---------------------------------------------------------------- runs
def _run(name, seed=None, **robots):
    sc = resolve(validate_file(SCEN / name), seed, SCEN)
    if robots:
        sc = dataclasses.replace(sc, robots=dataclasses.replace(sc.robots, **robots))
    return sc, run_inprocess(sc)


#: Theorem 11.1 on scenarios/vff_random.toml, seeds 0..3 (obstacles at half the robot's speed,
#: (11.2) holding in every run): the runs that collide, per reading of (11.16). With ε kept
#: ("step", the default) a robot nearer than 2ε stands still and is run into; with ε dropped
#: ("half") none collides.
THM_11_1_COLLIDED = {"step": {0, 3}, "half": set()}


@pytest.mark.timeout(300)
@pytest.mark.parametrize("rule", sorted(THM_11_1_COLLIDED))
def test_theorem_11_1_measured_on_seeded_fields(rule):
    hit = set()
    for seed in range(4):
        sc, r = _run("vff_random.toml", seed, psi_rule=rule)
        assert r["moving"] and r["assumption_11_2"], f"seed {seed}: (11.2) should hold"
        if r["collisions"]:
            hit.add(seed)
            assert r["agents"]["r1"]["outside_11_12"] > 0  # it was nearer than 2ε before
    assert hit == THM_11_1_COLLIDED[rule]


@pytest.mark.timeout(300)
def test_pinned_counterexample_to_theorem_11_1():
    """scenarios/vff_counterexample.toml: (11.2) holds (obstacles at half the robot's speed, no
    boundary point faster), the robot turns within a tick and scans every 0.4 s, yet obstacle 1 runs
    into it at t = 19.45 s. Found by experiments/vff_sojourn.toml (sojourn 0.4 s); its dt
    convergence is tests/sweep/test_falsify.py's. Before it the robot was nearer than 2ε at some scans,
    where no ψ >= 0 meets (11.12): the law (11.11)/(11.16) does not keep the premise."""
    sc, r = _run("vff_counterexample.toml")
    assert r["assumption_11_2"] and r["obstacle_speed_ratio_max"] <= 1.0
    ev = [e for e in r["events"] if e["type"] == "collision"]
    assert [e["obstacle"] for e in ev] == [1] and ev[0]["tick"] == 389  # t = 19.45 s at dt = 0.05 s
    assert r["min_clearance"] == pytest.approx(-0.7237, abs=1e-4)
    assert r["agents"]["r1"]["outside_11_12"] > 0


@pytest.mark.timeout(300)
def test_a_field_breaking_11_2_is_reported_outside_the_theorem():
    from picket.scenarios.load import read

    sc0 = read(SCEN / "vff_random.toml")
    sc0 = dataclasses.replace(sc0, duration=5.0, field=dataclasses.replace(sc0.field, speed_fraction=1.5))
    sc = nav_resolve(sc0, 0, SCEN)
    r = run_inprocess(sc)
    assert not r["assumption_11_2"] and r["obstacle_speed_ratio_max"] >= 1.5 - 1e-9


@pytest.mark.timeout(300)
def test_thesis_scenario_min_clearance_and_the_psi_readings():
    """The Ch. 11 set-up (4 moving obstacles, sojourn 0.01 s, ε = 5 dm, ψ0 = 1 dm³): with ε dropped
    ("half") no collision, minimum clearance 4.66 dm (the thesis: 7.17 dm); the obstacles merge into
    one. With ε kept, the robot is nearer than 2ε from the start: "bound" never moves and is run
    into; "step" (the default) moves only while |F| < d/2, and is run into too."""
    sc, r = _run("vff_thesis.toml", psi_rule="half")
    assert r["assumption_11_2"] and r["moving"]
    assert r["collisions"] == 0
    assert r["min_clearance"] == pytest.approx(0.466054, abs=1e-5)
    assert len(r["merges"]) == 3 and r["obstacles_final"] == 1
    a = r["agents"]["r1"]
    assert a["scans"] == r["ticks"] - 1  # a scan every sojourn interval (0.01 s = one tick)
    sc2, r2 = _run("vff_thesis.toml", psi_rule="bound")
    assert r2["collisions"] >= 1 and r2["robots"][0]["path_length"] == 0.0
    assert r2["agents"]["r1"]["outside_11_12"] == r2["agents"]["r1"]["scans"]
    sc3, r3 = _run("vff_thesis.toml")
    assert r3["collisions"] >= 1 and 0.0 < r3["robots"][0]["path_length"] < r["robots"][0]["path_length"]


@pytest.mark.slow  # the full tier only; vff_swarm as processes: test_e2e; its recording: test_review
@pytest.mark.timeout(300)
def test_several_robots_as_processes_with_recording(cli, tmp_path):
    """Experiment 3: 4 robots, each its own process, sensing each other as moving obstacles; the same
    digest as the engine; the recording has the forces, sinks and clearance series."""
    text = (SCEN / "vff_swarm.toml").read_text().replace("duration = 40.0", "duration = 8.0")
    p = tmp_path / "vff_swarm_short.toml"
    p.write_text(text)
    out = tmp_path / "runs"
    r = cli.run("run", str(p), "--out", str(out), timeout=240)
    assert r.returncode == 0, r.stderr
    rd = only_run_dir(out)
    s = load_summary(rd)
    ref = run_inprocess(resolve(validate_file(p), None, tmp_path))
    assert s["trajectory_digest"] == ref["digest"]
    assert len(s["processes"]) == 5
    from comms.telemetry import read_entities

    ents = read_entities(rd / s["recording"])
    for e in ("/agents/r1/forces", "/agents/r1/point_forces", "/agents/r1/sinks", "/agents/r4/plan", "/agents/r2/d_min",
              "/world/obstacles", "/metrics/clearance/r3", "/metrics/min_clearance"):
        assert e in ents, e


@pytest.mark.timeout(300)
def test_swarm_robots_see_each_other():
    sc, r = _run("vff_swarm.toml")
    assert r["robot_contacts"] == 0 and r["collisions"] == 0
    assert r["min_robot_separation"] > 2 * sc.robots.r_body
    assert sum(1 for rb in r["robots"] if rb["arrived_at"] is not None) >= 3
    sc2, r2 = _run("vff_swarm.toml", sense_robots=False)
    assert r2["min_robot_separation"] < r["min_robot_separation"]  # blind to each other, they pass closer
