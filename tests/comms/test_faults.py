"""Comms fault models: deterministic under a seed, statistically right, exact where
they are geometric; and the whole chain in real processes."""

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import SCENARIOS, load_summary, only_run_dir, run_scenario, start_run, wait_gone

from comms.faults import FaultSpec, FaultTimeline, event_from_spec, spec_from_event
from comms.mavlink import mav
from launch_scripts.run.engine import run_inprocess
from launch_scripts.run.launcher import validate_file
from picket import nodes, stats
from picket.scenarios.load import resolve


def state(tick, x=0.0, y=0.0, i=1):
    return mav.MAVLink_neighbour_state_message(tick, i, 0, 0.0, x, y, 0.0, 0.0)


def losses(tl, n, sender="r1", receiver="r2"):
    return [not tl.verdict(sender, receiver, state(t), 0, t, (0.0, 0.0)).deliver for t in range(n)]


def test_bernoulli_rate_within_binomial_bounds_and_deterministic():
    tl = FaultTimeline(7, 0.05, [FaultSpec("drop", p=0.3)])
    a = losses(tl, 10_000)
    k = sum(a)
    # 99.99 % two-sided binomial bounds for n = 10k, p = 0.3: 3000 ± 3.89·sqrt(10k·0.21)
    assert abs(k - 3000) <= 3.89 * math.sqrt(10_000 * 0.3 * 0.7)
    assert a == losses(FaultTimeline(7, 0.05, [FaultSpec("drop", p=0.3)]), 10_000)
    assert a != losses(FaultTimeline(8, 0.05, [FaultSpec("drop", p=0.3)]), 10_000)
    # per link: only the named link loses
    tl2 = FaultTimeline(7, 0.05, [FaultSpec("drop", p=1.0, links=("r1->r2",))])
    assert all(losses(tl2, 50)) and not any(losses(tl2, 50, "r2", "r1"))
    tl3 = FaultTimeline(7, 0.05, [FaultSpec("drop", p=1.0, links=("r1-r2",))])
    assert all(losses(tl3, 50, "r2", "r1"))


def test_gilbert_elliott_rate_and_bursts():
    p_gb, p_bg = 0.05, 0.25
    tl = FaultTimeline(3, 0.05, [FaultSpec("burst", p_gb=p_gb, p_bg=p_bg, loss_good=0.0, loss_bad=1.0)])
    a = losses(tl, 40_000)
    pi_bad = p_gb / (p_gb + p_bg)  # stationary share of the bad state: 1/6
    assert abs(sum(a) / len(a) - pi_bad) < 0.02
    assert abs(np.mean(stats.bursts(a)) - 1 / p_bg) < 0.4  # mean burst 4 ticks: losses come in bursts
    g, b = stats.gilbert_fit(a)  # the estimator of docs/results/radio.md finds the chain it was drawn from
    assert abs(g - p_gb) < 0.006 and abs(b - p_bg) < 0.025
    # pure: asking about tick 20k again, out of order, gives the same answer
    assert tl.verdict("r1", "r2", state(20_000), 0, 20_000).deliver == (not a[20_000])


def test_latency_with_jitter():
    tl = FaultTimeline(1, 0.05, [FaultSpec("latency", ticks=2, jitter=3)])
    d = [tl.verdict("r1", "r2", state(t), 0, t).delay for t in range(2000)]
    assert set(d) == {2, 3, 4, 5}


def test_jam_cuts_exactly_the_robots_inside_during_the_window():
    tl = FaultTimeline(1, 0.1, [FaultSpec("jam", center=(10.0, 0.0), radius=2.0, start=1.0, end=2.0)])
    inside, outside = (11.5, 0.0), (15.0, 0.0)
    for t in range(40):
        during = 10 <= t < 20
        v_in = tl.verdict("r1", "r2", state(t, *inside), 0, t, outside)
        v_rx = tl.verdict("r1", "r2", state(t, *outside), 0, t, inside)
        v_out = tl.verdict("r1", "r2", state(t, *outside), 0, t, (16.0, 0.0))
        assert v_in.deliver != during and v_rx.deliver != during and v_out.deliver
        if during:
            assert v_in.reason == "jam"
    # a moving jam: the disk moves at 1 m/s along x from t = 0
    mv = FaultTimeline(1, 0.1, [FaultSpec("jam", center=(0.0, 0.0), radius=1.0, velocity=(1.0, 0.0))])
    assert not mv.verdict("r1", "r2", state(50, 5.0, 0.0), 0, 50, (20.0, 0.0)).deliver
    assert mv.verdict("r1", "r2", state(0, 5.0, 0.0), 0, 0, (20.0, 0.0)).deliver


def test_partition_and_range():
    tl = FaultTimeline(1, 0.1, [FaultSpec("partition", groups=(("r1", "r2"), ("r3",)))])
    assert tl.verdict("r1", "r2", state(5), 0, 5).deliver
    v = tl.verdict("r2", "r3", state(5), 0, 5)
    assert not v.deliver and v.reason == "partition"
    assert not tl.verdict("r4", "r1", state(5), 0, 5).deliver  # unlisted nodes form their own group
    rg = FaultTimeline(1, 0.1, [FaultSpec("range", radius=3.0)])
    assert rg.verdict("r1", "r2", state(1, 0.0, 0.0), 0, 1, (2.9, 0.0)).deliver
    assert rg.verdict("r1", "r2", state(1, 0.0, 0.0), 0, 1, (3.1, 0.0)).reason == "range"


def test_fault_event_round_trip():
    table = nodes.sysid_table(5, 1)
    sysid_of = {v: k for k, v in table.items()}
    for spec in [FaultSpec("jam", center=(1.0, 2.0), radius=3.0, end=2.0),
                 FaultSpec("partition", groups=(("r1", "r2"), ("r3", "r4", "r5"))),
                 FaultSpec("kill", node="r3"), FaultSpec("drop", p=0.25),
                 FaultSpec("latency", ticks=3, jitter=2)]:
        m = event_from_spec(spec, 7, 0.1, sysid_of)
        back = spec_from_event(m, 7, 0.1, table)
        assert back.kind == spec.kind and back.start == pytest.approx(0.7)
        assert (back.center, back.radius, back.groups, back.node, back.p, back.ticks, back.jitter) == \
            (spec.center, spec.radius, spec.groups, spec.node, pytest.approx(spec.p), spec.ticks, spec.jitter)


@pytest.mark.parametrize("bad,field", [
    ({"kind": "drop", "p": 1.5}, "faults[0].p"),
    ({"kind": "jam", "center": [1, 1]}, "faults[0].radius"),
    ({"kind": "kill", "node": "r9"}, "faults[0].node"),
    ({"kind": "drop", "p": 0.1, "start": 2.0, "end": 1.0}, "faults[0].end"),
    ({"kind": "partition", "groups": [["r1"], ["r1", "r2"]]}, "faults[0].groups"),
    ({"kind": "teleport"}, "faults[0].kind"),
    ({"kind": "drop", "p": 0.1, "prob": 0.2}, "faults[0].prob"),
])
def test_bad_fault_spec_names_the_field(tmp_path, cli, bad, field):
    import tomllib

    d = (SCENARIOS / "eps_straight.toml").read_text()
    items = []
    for k, v in bad.items():
        items.append(f"{k} = {json.dumps(v)}")
    p = tmp_path / "bad.toml"
    p.write_text(d + "\n[[faults]]\n" + "\n".join(items) + "\n")
    tomllib.loads(p.read_text())
    r = cli.run("run", str(p), "--out", str(tmp_path / "o"), timeout=60)
    assert r.returncode == 2
    line = r.stderr.strip().splitlines()
    assert len(line) == 1 and field in line[0], r.stderr


def _jam_expected(sc, res_traj, killed):
    """Count, from the truth trajectory alone, the ticks each neighbour link is jammed (a killed
    robot reports nothing, and nobody hears it from its kill on)."""
    spec = next(f for f in sc.faults if f.kind == "jam")
    curve = sc.build_curve()
    pos = {0: np.asarray(sc.robots.start)}
    for row in res_traj:
        pos[row["tick"]] = np.asarray(row["c"])
    exp = {}
    n = sc.robots.n
    for t in sorted(pos):
        if not spec.active(t, sc.dt):
            continue
        xy = curve.point(pos[t]).reshape(n, 2)
        c = spec.jam_center(t, sc.dt)
        inside = [math.hypot(*(xy[i] - c)) <= spec.radius for i in range(n)]
        for a in range(n):
            for b in range(n):
                if f"r{b + 1}" in killed or (f"r{a + 1}" in killed and t >= killed[f"r{a + 1}"]):
                    continue
                if abs(a - b) == 1 and (inside[a] or inside[b]):
                    key = f"r{a + 1}->r{b + 1}"
                    exp[key] = exp.get(key, 0) + 1
    return exp


def test_fault_timeline_multiprocess_jam_exact_kill_real(cli, tmp_path):
    """The shipped eps_faults scenario as real processes: the jam cuts exactly the links of the
    robots inside the disk during its window; r5's process is really ended and nobody hears it
    after; the run equals the in-process engine."""
    path = SCENARIOS / "eps_faults.toml"
    run_dir, s = run_scenario(cli, tmp_path, path)
    sc = resolve(validate_file(path))
    traj = json.loads((run_dir / "results" / "trajectory.json").read_text())
    exp = _jam_expected(sc, traj, s["killed"])
    got = {k: v["dropped"].get("jam", 0) for k, v in s["links"].items() if v["dropped"].get("jam")}
    assert got == exp and sum(exp.values()) > 0
    # the world's own view of the link model agrees with every receiver, fault by fault
    for k, v in s["links"].items():
        if k.startswith("r"):  # robot-to-robot links (world->r<i> is the simulator's own plumbing)
            assert {f: c for f, c in s["link_view"][k].items() if f not in ("up", "dead", "delayed")} == v["dropped"]
    # r5: killed at t = 1 s (tick 20), process ended by SIGKILL, no frame from it after
    assert s["killed"] == {"r5": 20}
    p5 = next(p for p in s["processes"] if p["node"] == "r5")
    assert p5["killed_by_fault"] and p5["exit_code"] == -9
    assert not Path(f"/proc/{p5['pid']}").exists() or "Z" in Path(f"/proc/{p5['pid']}/stat").read_text().split()[2]
    heard = s["agents"]["r4"]["received"]["r5"]
    assert heard <= 20 and s["links"]["r5->r4"]["sent"] == 20  # ticks 0..19
    ev = [json.loads(x) for x in (run_dir / "events.jsonl").read_text().splitlines()]
    assert {"type": "node_killed", "tick": 20, "node": "r5"} in ev
    ref = run_inprocess(sc)
    assert s["crossings"] == ref["crossings"] and s["trajectory_digest"] == ref["digest"]
    from comms import telemetry

    ents = telemetry.read_entities(run_dir / "recording.rrd")
    assert ents.get("/world/comms", 0) >= s["ticks"] and ents.get("/world/jams", 0) >= 20


LONG = (SCENARIOS / "eps_straight.toml").read_text().replace('policy = "dash"', 'policy = "waypoints"\n'
        'params = { points = [[4.0, 6.0], [16.0, 6.0], [4.0, 6.0], [16.0, 6.0], [4.0, 6.0], [16.0, 6.0]] }'
        ).replace("duration = 20.0", "duration = 30.0") + "\n[runtime]\nreal_time = 0.25\n"  # >= 7.5 s of wall time


def _wait_event(run_dir, typ, deadline_s=60):
    deadline = time.monotonic() + deadline_s
    while time.monotonic() < deadline:
        f = run_dir / "events.jsonl"
        if f.exists():
            for ln in f.read_text().splitlines():
                e = json.loads(ln)
                if e["type"] == typ:
                    return e
        time.sleep(0.05)
    raise AssertionError(f"no {typ} event")


# the full tier only; runtime injection is also what test_a_run_with_runtime_faults_replays_exactly replays
@pytest.mark.slow
def test_runtime_injection_reaches_the_running_swarm(cli, tmp_path):
    p, run_dir = start_run(cli, tmp_path, LONG)
    out = run_dir.parent
    rid = run_dir.name
    r = cli.run("fault", rid, "jam", "--at", "10,0", "--radius", "3", "--for", "1", "--out", str(out), timeout=60)
    assert r.returncode == 0, r.stderr
    ev = _wait_event(run_dir, "fault_injected")
    assert ev["fault"]["kind"] == "jam" and ev["fault"]["radius"] == 3.0
    # the world acknowledged it, naming the tick from which it acts (the event's tick)
    assert f"applied to run {rid} from tick {ev['tick']} " in r.stderr, r.stderr
    r = cli.run("fault", str(run_dir), "burst", "--p-gb", "0.2", "--for", "1", timeout=60)  # by directory
    assert r.returncode == 0 and "burst applied" in r.stderr, r.stderr
    r = cli.run("fault", rid, "kill", "robot-3", "--out", str(out), timeout=60)
    assert r.returncode == 0, r.stderr
    kill = _wait_event(run_dir, "node_killed")
    assert kill["node"] == "r3"
    again = cli.run("fault", rid, "kill", "r3", "--out", str(out), timeout=60)  # the world rejects it
    assert again.returncode == 1 and "rejected the kill: kill: r3 is already dead" in again.stderr, again.stderr
    bad = cli.run("fault", rid, "kill", "robot-9", "--out", str(out), timeout=60)
    assert bad.returncode == 2 and "no robot 'r9'" in bad.stderr
    bad = cli.run("fault", rid, "kill", "x1", "--out", str(out), timeout=60)
    assert bad.returncode == 2 and "an intruder cannot be killed" in bad.stderr
    _, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    s = load_summary(run_dir)
    assert s["killed"] == {"r3": kill["tick"]}
    assert any(f["source"] == "runtime" and f["kind"] == "jam" for f in s["faults"])
    assert any(f["source"] == "runtime" and f["kind"] == "burst" and f["p_gb"] == pytest.approx(0.2)
               for f in s["faults"])
    jam_ticks = sum(v["dropped"].get("jam", 0) for v in s["links"].values())
    assert jam_ticks > 0
    # r2 and r4 stopped hearing r3 at the kill
    assert s["agents"]["r2"]["received"]["r3"] <= kill["tick"]
    from comms import telemetry

    ents = telemetry.read_entities(run_dir / "recording.rrd")
    assert ents.get("/world/jams", 0) > 0 and ents.get("/events", 0) >= 2
    assert wait_gone(str(tmp_path), 5) == []


def test_a_run_with_runtime_faults_replays_exactly(cli, tmp_path):
    """Runtime injections are recorded with their tick; --replay-faults reproduces the run."""
    # paced at half real time (6 s of wall time): the injections land inside the run on a loaded machine
    paced = LONG.replace("duration = 30.0", "duration = 12.0").replace("real_time = 0.25", "real_time = 0.5")
    p, run_dir = start_run(cli, tmp_path, paced, "--no-telemetry")
    out = run_dir.parent
    sc = tmp_path / "long.toml"
    assert cli.run("fault", run_dir.name, "drop", "--p", "0.7", "--for", "2", "--out", str(out),
                   timeout=60).returncode == 0
    _wait_event(run_dir, "fault_injected")
    assert cli.run("fault", run_dir.name, "kill", "r2", "--out", str(out), timeout=60).returncode == 0
    _, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    s1 = load_summary(run_dir)
    out2 = tmp_path / "replay"
    r = cli.run("run", str(sc), "--out", str(out2), "--no-telemetry", "--replay-faults",
                str(run_dir / "events.jsonl"), timeout=120)
    assert r.returncode == 0, r.stderr
    s2 = load_summary(only_run_dir(out2))
    assert s2["trajectory_digest"] == s1["trajectory_digest"]
    assert s2["killed"] == s1["killed"]
    assert {k: v["dropped"] for k, v in s2["links"].items()} == {k: v["dropped"] for k, v in s1["links"].items()}


def test_fault_kind_codes_are_the_dialects():
    """FaultKind's order is the dialect's PICKET_FAULT_KIND enum (comms/faults.py KIND_CODE)."""
    from comms.faults import KIND_CODE
    from comms.mavlink import mav

    assert {k: getattr(mav, f"PICKET_FAULT_{k.upper()}") for k in KIND_CODE} == KIND_CODE
