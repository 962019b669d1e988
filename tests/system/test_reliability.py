"""Issue #8 end to end: processes that die, a hostile process on the bus, signals at random moments.
Real processes and Zenoh sessions; every test has a deadline and its processes are killed by the
``cli`` fixture whatever happens."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from conftest import LONG, ROOT, load_summary, procs_mentioning, start_run, wait_gone

from comms import telemetry
from launch_scripts.run.engine import run_inprocess
from picket.scenarios.load import loads

#: The long intercept scenario of test_e2e.py, shortened: 200 ticks paced at 0.25 (>= 2.5 s of wall).
SHORT = LONG.replace("duration = 60.0", "duration = 10.0")
#: SHORT with its router open to any local client: the signing layer alone is under test
OPEN = SHORT.replace("real_time = 0.25", "real_time = 0.25\nauth = false")


def _node_pid(run_dir: Path, arg: str) -> int:
    pids = [p for p in procs_mentioning(str(run_dir))
            if arg in Path(f"/proc/{p}/cmdline").read_bytes().replace(b"\0", b" ").decode()]
    assert len(pids) == 1, pids
    return pids[0]


def _events(run_dir: Path) -> list[dict]:
    return [json.loads(ln) for ln in (run_dir / "events.jsonl").read_text().splitlines()]


def test_kill_9_of_a_robot_is_detected_within_a_second_and_the_run_completes(cli, tmp_path):
    p, run_dir = start_run(cli, tmp_path, SHORT)
    pid = _node_pid(run_dir, "--node r3")
    t_kill = time.time()
    os.kill(pid, signal.SIGKILL)
    _, err = p.communicate(timeout=90)
    assert p.returncode == 0, err
    assert "r3 died (exit -9); the run goes on without it" in err
    s = load_summary(run_dir)
    assert s["status"] == "finished" and s["ticks"] == 200
    lost = [e for e in _events(run_dir) if e["type"] == "node_lost"]
    assert [e["node"] for e in lost] == ["r3"]
    assert 0.0 <= lost[0]["wall_time"] - t_kill <= 1.0  # detected by the world within 1 s
    assert s["lost"] == {"r3": lost[0]["tick"]}
    procs = {q["node"]: q for q in s["processes"]}
    assert procs["r3"]["crashes"] == [-9]
    assert all(procs[n]["exit_code"] == 0 for n in procs if n != "r3")
    # teammates adapted: r2 and r4 stopped hearing r3 and were told it is dead, and no command of r3
    # was waited for after the detection (no command_missing for it)
    assert not [e for e in _events(run_dir) if e["type"] == "command_missing" and e.get("node") == "r3"]
    ok, msg = telemetry.verify(run_dir / "recording.rrd")
    assert ok, msg
    assert wait_gone(str(tmp_path), 5) == []


def test_a_robot_crash_fails_the_run_under_the_fail_policy(cli, tmp_path):
    p, run_dir = start_run(cli, tmp_path, LONG + 'on_robot_crash = "fail"\n')
    os.kill(_node_pid(run_dir, "--node r3"), signal.SIGKILL)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 1
    assert "r3 exited with code -9" in err
    s = load_summary(run_dir)
    assert s["status"] == "failed" and "r3" in s["reason"]
    ok, msg = telemetry.verify(run_dir / "recording.rrd")
    assert ok, msg
    assert wait_gone(str(tmp_path), 5) == []


# the full tier only; the restart as the teammates see it:
# test_a_lost_robot_is_failed_for_its_teammates_and_a_restarted_one_comes_back
@pytest.mark.slow
def test_a_restarted_robot_rejoins_the_run(cli, tmp_path):
    p, run_dir = start_run(cli, tmp_path, SHORT.replace("duration = 10.0", "duration = 15.0")
                           + 'on_robot_crash = "restart"\n')
    old = _node_pid(run_dir, "--node r3")
    os.kill(old, signal.SIGKILL)
    _, err = p.communicate(timeout=90)
    assert p.returncode == 0, err
    assert "r3 died (exit -9); restarting it (1/3)" in err
    s = load_summary(run_dir)
    assert s["status"] == "finished"
    ev = _events(run_dir)
    lost = [e for e in ev if e["type"] == "node_lost"]
    back = [e for e in ev if e["type"] == "node_rejoined"]
    assert [e["node"] for e in lost] == ["r3"] and [e["node"] for e in back] == ["r3"]
    assert back[0]["tick"] > lost[0]["tick"]
    procs = {q["node"]: q for q in s["processes"]}
    assert procs["r3"]["restarts"] == 1 and procs["r3"]["exit_code"] == 0 and procs["r3"]["pid"] != old
    # the new r3 took part again: it answered ticks after it re-joined
    r3 = s["agents"]["r3"]
    assert r3["status"] == "stopped" and r3["ticks"] >= s["ticks"] - back[0]["tick"] - 1 > 0
    assert s["rejoined"] == [{"node": "r3", "lost_tick": lost[0]["tick"], "tick": back[0]["tick"]}]
    assert wait_gone(str(tmp_path), 5) == []


def test_kill_9_of_the_world_stops_every_agent_within_two_seconds(cli, tmp_path):
    p, run_dir = start_run(cli, tmp_path, LONG)
    agents = [q for q in procs_mentioning(str(run_dir)) if q != _node_pid(run_dir, "-m world")]
    assert len(agents) == 6
    os.kill(_node_pid(run_dir, "-m world"), signal.SIGKILL)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 1 and "world exited with code -9" in err
    s = load_summary(run_dir)
    procs = {q["node"]: q for q in s["processes"]}
    for node in ("r1", "r2", "r3", "r4", "r5", "x1"):
        assert procs[node]["exit_code"] == 4, (node, procs[node])  # EXIT_WORLD_LOST: on its own
        assert 0.0 <= procs[node]["exit_after_world_s"] <= 2.0, (node, procs[node])
        assert s["agents"][node]["status"] == "world_lost"
    assert wait_gone(str(run_dir), 2.0) == []
    ok, msg = telemetry.verify(run_dir / "recording.rrd")
    assert ok, msg


def _spoof(cli: Any, run_dir: Path, seconds: float, out: Path, *extra: str) -> dict:
    spy = subprocess.Popen([sys.executable, str(ROOT / "tests" / "system" / "spoofer.py"), str(run_dir), str(seconds),
                            str(out), *extra], cwd=ROOT, start_new_session=True, stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT)
    cli.procs.append(spy)
    log, _ = spy.communicate(timeout=60)
    assert spy.returncode == 0, log
    return json.loads(out.read_text())


def test_a_client_without_credentials_is_refused_at_connect_and_the_run_is_the_clean_one(cli, tmp_path):
    """Issue #19: the run's router admits only the run's nodes (usrpwd). A local process that found
    its port is refused at connect, and the run's trajectories are the clean run's."""
    p, run_dir = start_run(cli, tmp_path, SHORT)
    t0 = time.monotonic()
    got = _spoof(cli, run_dir, 2.0, tmp_path / "spoofer.json")
    assert "refused" in got and time.monotonic() - t0 < 20, got
    _, err = p.communicate(timeout=90)
    assert p.returncode == 0, err
    s = load_summary(run_dir)
    ref = run_inprocess(loads((run_dir / "scenario.resolved.json").read_text()))
    assert s["trajectory_digest"] == ref["digest"]
    assert s["security"]["rejected_total"] == 0  # nothing of it got as far as a receiver


def test_a_compromised_nodes_credentials_reach_only_its_own_keys(cli, tmp_path):
    """A client with r1's router credentials (not its signing secrets) holds the liveliness tokens
    of r2..r5 and sends commands and observations in every robot's name. The access control drops
    every token and frame on a key r1 does not own (none reaches the world), so a kill -9 of r3 is
    still detected at once; only r1's own key carries frames to refuse, and they are refused."""
    p, run_dir = start_run(cli, tmp_path, SHORT)
    spy_out = tmp_path / "spoofer.json"
    spy = subprocess.Popen([sys.executable, str(ROOT / "tests" / "system" / "spoofer.py"), str(run_dir), "3.0",
                            str(spy_out), "--as", "r1"], cwd=ROOT, start_new_session=True,
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    cli.procs.append(spy)
    ready = spy_out.with_suffix(".ready")  # written once its forged tokens are declared
    deadline = time.monotonic() + 30
    while not ready.exists():
        assert time.monotonic() < deadline and spy.poll() is None, spy.communicate()
        time.sleep(0.05)
    pid = _node_pid(run_dir, "--node r3")
    t_kill = time.time()
    os.kill(pid, signal.SIGKILL)
    log, _ = spy.communicate(timeout=60)
    assert spy.returncode == 0, log
    sent = json.loads(spy_out.read_text())
    assert sent.get("tokens") == 4 and sent["unsigned"] > 0, sent
    _, err = p.communicate(timeout=90)
    assert p.returncode == 0, err
    lost = [e for e in _events(run_dir) if e["type"] == "node_lost"]
    assert [e["node"] for e in lost] == ["r3"] and 0.0 <= lost[0]["wall_time"] - t_kill <= 1.0
    by = load_summary(run_dir)["security"]["by_sender"]
    assert by["r1"]["unsigned"] > 0  # r1's own command key: past the ACL, refused by signing
    for r in ("r2", "r3", "r4", "r5"):  # every other robot's keys: dropped by the router
        assert "unsigned" not in by.get(r, {}) and "bad_signature" not in by.get(r, {}), (r, by.get(r))
    assert "unsigned" not in by.get("world", {})  # fake observations never left the router


def test_a_spoofing_process_cannot_move_any_robot_and_is_counted(cli, tmp_path):
    """A process on the run's router (open: ``auth = false``, the signing layer alone is under
    test) without the key sends unsigned and forged commands and observations for every robot each
    tick, replays every genuine batch it overhears and relays each onto another node's key. The
    run's trajectories are the clean run's (same seed, the in-process engine), and the refusals are
    counted per claimed sender."""
    p, run_dir = start_run(cli, tmp_path, OPEN)
    spy_out = tmp_path / "spoofer.json"
    _spoof(cli, run_dir, 2.0, spy_out)
    _, err = p.communicate(timeout=90)
    assert p.returncode == 0, err
    sent = json.loads(spy_out.read_text())
    assert sent["unsigned"] > 0 and sent["forged"] > 0 and sent["replay"] > 0 and sent["relay"] > 0, sent
    s = load_summary(run_dir)
    ref = run_inprocess(loads((run_dir / "scenario.resolved.json").read_text()))
    assert s["trajectory_digest"] == ref["digest"]  # nobody moved: the clean run, bit for bit
    sec = s["security"]
    assert sec["signed"] is True
    by = sec["by_sender"]
    for r in ("r1", "r2", "r3", "r4", "r5"):  # the world refused the commands sent in their names
        assert by[r]["unsigned"] > 0 and by[r]["bad_signature"] > 0 and by[r]["replay"] > 0, (r, by.get(r))
    assert by["world"]["unsigned"] > 0 and by["world"]["bad_signature"] > 0 and by["world"]["replay"] > 0
    assert by["world"]["wrong_key"] > 0  # the world's observations relayed to another robot
    assert sum(by[r].get("wrong_key", 0) for r in ("r1", "r2", "r3", "r4", "r5")) > 0  # cmd and nbr relays
    # every forged or unsigned batch that reached a receiver was refused: none was accepted, since
    # the digest is the clean one; and each robot refused the fake observations in its own name
    for r in ("r1", "r2", "r3", "r4", "r5"):
        assert sec["by_receiver"][r] > 0
    assert not (run_dir / "run.key").exists()  # the key is gone with the run
    assert wait_gone(str(tmp_path), 5) == []


@pytest.mark.parametrize("sig", [signal.SIGINT, pytest.param(signal.SIGTERM, marks=pytest.mark.slow)])
def test_a_signal_at_a_random_moment_leaves_a_verified_recording_and_a_summary(cli, tmp_path, sig):
    """Two runs per signal, each signalled at a moment drawn (seeded) in the first 2.5 s of ticking."""
    rng = random.Random(8 + int(sig))
    for k in range(2):
        sub = tmp_path / f"{sig.name}{k}"
        sub.mkdir()
        p, run_dir = start_run(cli, sub, LONG)
        time.sleep(rng.uniform(0.0, 2.5))  # the moment is the test's input, not a wait for correctness
        os.kill(p.pid, sig)
        _, err = p.communicate(timeout=60)
        assert p.returncode == 130, err
        s = load_summary(run_dir)  # parses
        assert s["status"] == "interrupted" and f"interrupted by {sig.name}" in s["reason"]
        ok, msg = telemetry.verify(run_dir / "recording.rrd")
        assert ok, msg
        ev = _events(run_dir)  # every line parses
        assert ev[0]["type"] == "run_start" and ev[-1]["type"] == "run_end"
        assert wait_gone(str(sub), 5) == []


@pytest.mark.parametrize("name,msg", [
    ("eps_straight", lambda t: __import__("comms.mavlink", fromlist=["mav"]).mav.MAVLink_curve_cmd_message(t, 1e3, 0)),
    ("igd_k1", lambda t: __import__("comms.mavlink", fromlist=["mav"]).mav.MAVLink_velocity_cmd_message(t, 300.0, 0.0)),
    ("pesa_one",
     lambda t: __import__("comms.mavlink", fromlist=["mav"]).mav.MAVLink_unicycle_cmd_message(t, 0.1, 1e4, 0)),
])
def test_an_impossible_speed_is_counted_and_dropped_by_the_world(name, msg):
    """A command past the robot's limits (a broken or hostile sender) answers the tick as a zero
    command and is counted per sender; a command within the limits is taken."""
    from launch_scripts.run.launcher import validate_file
    from picket import kinds
    from picket.scenarios.load import resolve

    sc = resolve(validate_file(ROOT / "scenarios" / f"{name}.toml"), None, ROOT / "scenarios")
    w = kinds.world_class(kinds.of(sc))(sc, "t", lambda e: None)
    w.observations()
    t = w.core.tick if hasattr(w.core, "tick") else w.core.state.tick
    assert w.on_command("r1", [msg(t)])
    assert w.impossible_commands == {"r1": 1}
    assert "r1" not in w.expected()  # answered: the world does not wait for it
    ok = msg(t)
    for f in ("u", "vx", "omega"):  # the same command within the limits: taken, not counted
        if hasattr(ok, f):
            setattr(ok, f, 0.0)
    assert w.on_command("r2", [ok]) and w.impossible_commands == {"r1": 1}


@pytest.mark.slow  # the full tier only; a stopped run's whole outputs: test_e2e's Ctrl-C and the signal test
def test_a_run_past_its_deadline_ends_with_a_verified_recording_and_a_summary(cli, tmp_path):
    paced = LONG.replace("real_time = 0.25", "real_time = 1.0")  # 60 s of wall time
    p, run_dir = start_run(cli, tmp_path, paced, "--timeout", "15")  # room for start-up on a loaded machine
    _, err = p.communicate(timeout=90)
    assert p.returncode == 1 and "run exceeded --timeout 15" in err
    s = load_summary(run_dir)
    assert s["status"] == "timeout" and s["ticks"] > 0
    ok, msg = telemetry.verify(run_dir / "recording.rrd")
    assert ok, msg
    assert _events(run_dir)[-1]["type"] == "run_end"
    assert wait_gone(str(tmp_path), 5) == []


@pytest.mark.parametrize("name", ["eps_straight", "igd_k1", "trap_table101"])
def test_a_lost_robot_is_failed_for_its_teammates_and_a_restarted_one_comes_back(name):
    """The world's side of liveliness, in-process: after on_node_lost("r2") its command is not
    awaited, from the next tick it gets no observation, every teammate gets NODE_STATUS KILLED for
    it (what IGD's Alg. 7.2 and the Ch. 10 laws act on), and the world treats it as failed (a nav
    robot's sensor sees it as a static body); on_node_back re-admits it a tick later."""
    from comms.mavlink import mav
    from launch_scripts.run.launcher import validate_file
    from picket import kinds
    from picket.scenarios.load import resolve

    sc = resolve(validate_file(ROOT / "scenarios" / f"{name}.toml"), None, ROOT / "scenarios")
    events: list[dict] = []
    w = kinds.world_class(kinds.of(sc))(sc, "t", events.append)
    failed = (lambda: w.core.failed) if hasattr(w.core, "failed") else (lambda: w.core.state.failed)
    sysid = {v: k for k, v in w.table.items()}["r2"]

    def status_frames(out):
        return {key.rsplit("/", 1)[-1]: [(m.node, m.status) for m in msgs if m.get_type() == "NODE_STATUS"]
                for key, msgs in out}

    w.observations()
    assert w.on_node_lost("r2", 123.0) and not w.on_node_lost("r2", 124.0)  # once
    assert "r2" in w.lost and [e["type"] for e in events if e["type"] == "node_lost"] == ["node_lost"]
    w.integrate(w.expected() - set(w.lost))
    out = w.observations()
    st = status_frames(out)
    assert "r2" not in st  # no observation for the lost robot
    robots = [r for r in st if r.startswith("r")]
    assert robots and all((sysid, mav.PICKET_NODE_KILLED) in st[r] for r in robots)
    assert bool(failed()[1]) and "r2" not in w.expected()
    assert w.on_node_back("r2", 125.0)
    w.integrate(w.expected())
    st = status_frames(w.observations())
    assert "r2" in st and not bool(failed()[1]) and "r2" in w.expected()
    assert all((sysid, mav.PICKET_NODE_ALIVE) in st[r] for r in st if r.startswith("r") and r != "r2")
    assert [e["type"] for e in events if e["type"] == "node_rejoined"] == ["node_rejoined"]


def test_a_robot_back_and_gone_again_within_a_tick_stays_lost():
    """A network cut longer than the lease (tests/system/test_multihost.py): the robot's token goes, comes
    back when its session reconnects, and goes again when the robot, having seen the world's token
    go, exits — all before the world's next tick. It must stay lost; re-admitting it would make the
    world wait a command deadline every tick for a process that is gone."""
    from launch_scripts.run.launcher import validate_file
    from picket.scenarios.load import resolve
    from world.intercept.node import WorldNode

    sc = resolve(validate_file(ROOT / "scenarios" / "eps_straight.toml"), None, ROOT / "scenarios")
    events: list[dict] = []
    w = WorldNode(sc, "t", events.append)
    w.observations()
    assert w.on_node_lost("r2", 1.0)
    assert w.on_node_back("r2", 1.1)
    w.on_node_lost("r2", 1.2)
    w.integrate(w.expected() - set(w.lost))
    w.observations()
    assert "r2" in w.lost and "r2" not in w.expected() and bool(w.core.state.failed[1])
    assert [e["type"] for e in events if e["type"].startswith("node_")] == ["node_lost"]


@pytest.mark.slow  # the full tier only; a 20-s slow run
def test_an_intruder_that_has_left_waits_for_the_end_of_a_slow_run(cli, tmp_path):
    """The world stops observing an intruder once it has crossed. With the whole mission run at
    real time (as on a lossy radio, docs/radio.md), that is ~14 s before the end, past the 12-s
    limit a robot gives a silent world (4 × 0.5-s deadlines + 10): the intruder must wait for the
    STOP, and the run finish (it used to exit 4 and fail the run)."""
    text = (ROOT / "scenarios" / "eps_straight.toml").read_text().replace("duration = 20.0", "duration = 16.0") + \
        "\n[runtime]\nstop_when_done = false\nreal_time = 1.0\ncommand_deadline = 0.5\nneighbour_deadline = 0.5\n"
    sc = tmp_path / "slow.toml"
    sc.write_text(text)
    r = cli.run("run", str(sc), "--out", str(tmp_path / "out"), "--no-telemetry", timeout=120)
    assert r.returncode == 0, r.stderr
    run_dir = next((tmp_path / "out").iterdir())
    s = load_summary(run_dir)
    procs = {q["node"]: q for q in s["processes"]}
    assert s["status"] == "finished" and s["ticks"] == 320 and procs["x1"]["exit_code"] == 0
    x1 = json.loads((run_dir / "results" / "x1.json").read_text())
    assert x1["status"] == "stopped" and x1["ticks"] < 100  # it had left long before the end
