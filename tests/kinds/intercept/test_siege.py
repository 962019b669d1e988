"""The siege ring of Ch. 5–6 in the runtime: the groups stay on their
halves and in order; Theorem 5.1/5.2 necessity over many seeds; sufficiency measured, with pinned
counter-examples; for several intruders, the guarantee that holds and the one that does not."""

import numpy as np
import pytest
from conftest import SCENARIOS

from launch_scripts.run.engine import run_inprocess
from picket.scenarios import load as S

BASE = {"name": "s", "dt": 0.02, "duration": 10.0,
        "curve": {"kind": "circle", "center": [0.0, 0.0], "radius": 10.0, "theta0_deg": 0.0},
        "region": {"kind": "disk", "center": [0.0, 0.0], "radius": 10.0}}


def siege(seed, eta="nearest", start="random", intruders=(("dash", 4.5),), n=10, m1=5, eps=1.0, **over):
    d = {**BASE, "robots": {"n": n, "m1": m1, "v_max": 3.0, "eps": eps, "law": "siege_simplified", "eta": eta,
                            "start": start},
         "intruders": [{"policy": p, "v_max": v, "start": "random", "min_clearance": 3.0} for p, v in intruders]}
    d.update(over)
    return S.resolve(S.parse(d), seed)


def test_groups_never_change_order_nor_leave_their_half():
    """Every tick, robots 1..m1 are ordered inside S1 = [0, L] and the others inside S2 = [L, 2L],
    under a coordinated pair, three probers and link dropout."""
    from world.intercept.sim import WorldCore

    seen = []
    orig = WorldCore.step

    def step(self, *a, **k):
        out = orig(self, *a, **k)
        seen.append((self.sc.m1, self.ring.L, self.state.c.copy()))
        return out

    WorldCore.step = step
    try:
        run_inprocess(S.resolve(S.read(SCENARIOS / "siege_pair.toml")))
        run_inprocess(siege(3, eta="thesis", intruders=[("prober", 4.5)] * 3,
                            faults=[{"kind": "drop", "p": 0.3}]))
    finally:
        WorldCore.step = orig
    assert len(seen) > 100
    for m1, L, c in seen:
        assert np.all(np.diff(c[:m1]) >= -1e-12) and np.all(np.diff(c[m1:]) >= -1e-12)
        assert c[0] >= 0.0 and c[m1 - 1] <= L + 1e-9 and c[m1] >= L - 1e-9 and c[-1] <= 2 * L + 1e-9


def _siege_dict(eta):
    return {**BASE, "robots": {"n": 10, "m1": 5, "v_max": 3.0, "eps": 1.0, "law": "siege_simplified", "eta": eta},
            "intruders": [{"policy": "dash", "v_max": 4.5, "start": [1.0, 0.0]}]}


def test_the_config_refuses_an_unknown_eta_mode():
    from picket.config import ConfigError

    with pytest.raises(ConfigError, match="robots.eta"):
        S.parse(_siege_dict("mean"))


def test_the_config_takes_every_eta_mode():
    from picket.siege import ETA_MODES

    for mode in ETA_MODES:
        assert S.parse(_siege_dict(mode)).robots.eta == mode


def test_necessity_theorem_5_1_over_seeds():
    """When (5.10) fails at t0 (the closest robot of either half), the optimal dash escapes."""
    failing = 0
    for seed in range(24):
        r = run_inprocess(siege(seed, n=6, m1=3))
        cond = r["condition_t0"][0]
        if not cond["holds"]:
            failing += 1
            assert r["escapes"] == 1, (seed, cond, r["crossings"])
    assert failing >= 12


def test_sufficiency_holds_for_the_dash_but_not_for_the_prober():
    """With (5.22) holding at t0 (η = min α, one intruder: the Ch. 5 law), the optimal dash of the
    proof is intercepted; the greedy prober is not always (pinned: siege_counterexample_prober)."""
    held = 0
    for seed in range(12):
        r = run_inprocess(siege(seed, start="even"))
        if r["condition_t0"][0]["max_H_holds"]:
            held += 1
            assert r["escapes"] == 0, seed
    assert held >= 10
    r = run_inprocess(S.resolve(S.read(SCENARIOS / "siege_counterexample_prober.toml")))
    c = r["condition_t0"][0]
    assert c["max_H_holds"] and c["holds"] and c["max_H"] == pytest.approx(-0.021011913, abs=1e-6)
    assert r["escapes"] == 1 and r["crossings"][0]["margin"] == pytest.approx(-0.330109, abs=1e-5)


def test_w_rises_on_siege_one_although_the_dash_is_intercepted():
    """(5.14) claims W never rises under the law. On scenarios/siege_one.toml (the optimal dash,
    intercepted) the world's W rises on 51 ticks and ends 2.36 m above its value at t0
    (−1.898 to +0.466); the proof's own W (5.12), per half with that half's robots (= max 𝓗), climbs
    2.30 m. The count of :func:`w_rises` over the W series is the world's running count."""
    from picket.siege import max_h, w_rises
    from world.intercept.sim import WorldCore

    world_w, proof_w = [], []
    orig = WorldCore.track_w

    def track_w(self):
        vals = orig(self)
        world_w.append(vals[0])
        st = self.state
        proof_w.append(max_h(self.ring, st.c, self.sc.m1, st.xi[st.active], 3.0 / 4.2, "nearest", 20.0)
                       if st.active.any() else float("nan"))
        return vals

    WorldCore.track_w = track_w
    try:
        r = run_inprocess(S.resolve(S.read(SCENARIOS / "siege_one.toml")))
    finally:
        WorldCore.track_w = orig
    assert r["escapes"] == 0 and r["condition_t0"][0]["max_H_holds"]
    wr = w_rises(world_w)
    assert wr.rises == r["W"][0]["rises"] == 51 and wr.largest == pytest.approx(r["W"][0]["max_rise"])
    assert wr.climb == pytest.approx(2.33234, abs=1e-4)  # the series starts one tick after t0
    assert r["W"][0]["climb"] == pytest.approx(wr.climb, abs=1e-9)  # the world's running figure
    assert r["W"][0]["W_max"] - r["condition_t0"][0]["W_t0"] == pytest.approx(2.36416, abs=1e-4)
    pr = w_rises(proof_w)
    assert pr.rises == 63 and pr.climb == pytest.approx(2.29977, abs=1e-4)


def test_several_intruders_the_guarantee_that_holds_and_the_one_that_does_not():
    """Necessity holds for several intruders whatever the law: if (5.10) fails at t0 for one of
    them (max_k W_k > ε), that one's dash escapes — in both modes. The thesis's η is not a safe
    reading: its (5.22) holds and a single dash still escapes (siege_counterexample_thesis)."""
    for eta in ("thesis", "nearest"):
        failing = 0
        for seed in range(10):
            r = run_inprocess(siege(seed, eta=eta, n=6, m1=3, intruders=[("dash", 4.5)] * 2))
            if not all(c["holds"] for c in r["condition_t0"]):
                failing += 1
                assert r["escapes"] >= 1, (eta, seed)
        assert failing >= 5
    r = run_inprocess(S.resolve(S.read(SCENARIOS / "siege_counterexample_thesis.toml")))
    c = r["condition_t0"][0]
    assert c["max_H_holds"] and c["holds"] and r["escapes"] == 1


def test_coordinated_pair_threatens_opposite_points_where_the_team_is_thinnest():
    from agents.intruders import pair_targets

    sc = S.resolve(S.read(SCENARIOS / "siege_pair.toml"))
    curve = sc.build_curve()
    a, b = pair_targets(curve, np.asarray(sc.robots.start))
    assert b - a == pytest.approx(curve.length / 2)
    r = run_inprocess(sc)
    cr = {c["intruder"]: c for c in r["crossings"]}
    assert set(cr) == {1, 2}
    d = abs(cr[1]["s"] - cr[2]["s"]) % curve.length
    assert min(d, curve.length - d) > 0.4 * curve.length  # two far-apart points at once
    assert abs(cr[1]["time"] - cr[2]["time"]) < 1.0


@pytest.mark.slow  # the full tier only; siege_three as processes: test_e2e; its recording: test_review
def test_siege_multiprocess_run_records_the_ring(cli, tmp_path):
    """A real multi-process run of the Ch. 6 example: the engine's events, and the recording has
    the ring, both groups, P1/P2, each intruder's threat point and the escape attempts."""
    from conftest import run_scenario

    from comms import telemetry

    path = SCENARIOS / "siege_three.toml"
    run_dir, s = run_scenario(cli, tmp_path, path, timeout=240)
    ref = run_inprocess(S.resolve(S.read(path), None, SCENARIOS))
    assert s["trajectory_digest"] == ref["digest"] and len(s["crossings"]) == 3
    assert s["condition_t0"][0]["eta"] == "thesis" and "max_H" in s["condition_t0"][0]
    ents = telemetry.read_entities(run_dir / "recording.rrd")
    for e in ("/world/S", "/world/robots", "/world/ends", "/world/threat", "/world/crossings", "/metrics/W/x3"):
        assert ents.get(e, 0) > 0, e


def test_every_intruder_policy_runs_on_the_ring():
    """The registry's policies and the plug-in work on the closed S: dash, prober, random walk,
    scripted waypoints, a coordinated pair and the feint plug-in, together in one run — each
    intruder its own node, each crossing judged against the closest robot of either half."""
    plug = str(SCENARIOS / "plugins" / "feint.py")
    its = [{"policy": "dash", "v_max": 4.5, "start": [2.0, 1.0]},
           {"policy": "prober", "v_max": 4.5, "start": [-2.0, 1.0]},
           {"policy": "random_walk", "v_max": 4.5, "start": [0.0, -3.0]},
           {"policy": "waypoints", "v_max": 4.5, "start": [0.0, 0.0], "params": {"points": [[0.0, 5.0], [0.0, 11.0]]}},
           {"policy": "pair", "v_max": 4.5, "start": [1.0, -1.0], "params": {"role": 0}},
           {"policy": "pair", "v_max": 4.5, "start": [-1.0, -1.0], "params": {"role": 1}},
           {"policy": "plugin", "plugin": plug, "plugin_class": "Feint", "v_max": 4.5, "start": [0.0, 2.0],
            "params": {"feint_s": 10.0, "strike_s": 40.0}}]
    d = {**BASE, "duration": 20.0, "robots": {"n": 10, "m1": 5, "v_max": 3.0, "eps": 1.0,
                                              "law": "siege_simplified", "eta": "nearest"},
         "intruders": its}
    r = run_inprocess(S.resolve(S.parse(d), 4))
    assert sorted(c["intruder"] for c in r["crossings"]) == list(range(1, 8))
    way = next(c for c in r["crossings"] if c["intruder"] == 4)
    assert abs(way["x"]) < 1e-6 and way["y"] == pytest.approx(10.0)  # the waypoints' line, through S


def test_the_plugin_helper_finds_the_point_the_world_checks_the_ring_condition_at():
    """agents.intruders.siege_threat_point (docs/plugins.md), at t0 of
    scenarios/siege_counterexample_prober.toml: the value and arc length the world reports for
    (5.22) in summary.json (max 𝓗 = -0.0210 m); on an open S it refuses."""
    import dataclasses

    from agents.intruders import IntruderContext, IntruderObs, siege_threat_point
    from launch_scripts.run.launcher import validate_file

    sc = S.resolve(validate_file(SCENARIOS / "siege_counterexample_prober.toml"))
    spec = sc.intruders[0]
    ctx = IntruderContext(index=1, seed=sc.seed, curve=sc.build_curve(), v_i=spec.v_max, v_r=sc.robots.v_max,
                          eps=sc.robots.eps, k=sc.robots.k, dt=sc.dt, ring=sc.ring(), m1=sc.m1,
                          eta=sc.robots.eta, d_r=sc.robots.d_r)
    obs = IntruderObs(0, 0.0, np.asarray(spec.start, float), np.asarray(sc.robots.start, float),
                      np.zeros((sc.robots.n, 2)), True)
    world = run_inprocess(sc, max_ticks=1)["condition_t0"][0]
    p = siege_threat_point(ctx, obs)
    assert p.w == pytest.approx(world["max_H"], abs=1e-9)  # (5.22)'s max 𝓗, with the team's η
    assert 0.0 <= p.s < sc.build_curve().length and np.allclose(p.xy, sc.build_curve().point(p.s))
    with pytest.raises(ValueError, match="siege ring"):
        siege_threat_point(dataclasses.replace(ctx, ring=None), obs)
