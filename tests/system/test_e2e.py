"""End to end: real processes, real Zenoh sessions, MAVLink frames, one Rerun recording."""

import io
import json
import os
import signal
import time
from pathlib import Path

import pytest
from conftest import LONG, SCENARIOS, load_summary, only_run_dir, procs_mentioning, start_run, wait_gone

from comms import telemetry
from launch_scripts.bench import bench
from launch_scripts.run.engine import run_inprocess
from launch_scripts.run.launcher import validate_file
from picket import kinds
from picket.proc import wait_exited
from picket.scenarios.load import resolve


def events(run_dir: Path) -> list[dict]:
    return [json.loads(ln) for ln in (run_dir / "events.jsonl").read_text().splitlines()]


def test_default_scenario_multiprocess(cli, tmp_path):
    out = tmp_path / "runs"
    r = cli.run("run", "--out", str(out), timeout=120)
    assert r.returncode == 0, r.stderr
    run_dir = only_run_dir(out)
    s = load_summary(run_dir)
    assert s["status"] == "finished" and s["exit_code"] == 0
    # one OS process per node, distinct pids, all ended cleanly
    procs = {p["node"]: p for p in s["processes"]}
    assert sorted(procs) == ["r1", "r2", "r3", "r4", "r5", "world", "x1"]
    assert len({p["pid"] for p in procs.values()}) == 7
    assert all(p["exit_code"] == 0 for p in procs.values())
    # neighbour values reached each robot over Zenoh, from the neighbours themselves
    for i in range(1, 6):
        a = s["agents"][f"r{i}"]
        for j in (i - 1, i + 1):
            if 1 <= j <= 5:
                assert a["received"][f"r{j}"] >= s["ticks"]
                ln = s["links"][f"r{j}->r{i}"]
                assert ln["delivered"] == ln["sent"] == s["ticks"] and ln["lost"] == 0
        assert f"r{i + 2}->r{i}" not in s["links"]  # only neighbours are heard
    assert all(d["bad_frames"] == 0 for d in s["decode"].values())
    # outcome and theorem condition
    assert len(s["crossings"]) == 1 and s["crossings"][0]["intercepted"]
    assert s["condition_t0"][0]["equation"] == "3.7" and s["condition_t0"][0]["holds"]
    assert isinstance(s["W_rose"], bool)
    kinds = [e["type"] for e in events(run_dir)]
    assert kinds[0] == "run_start" and "crossing" in kinds and kinds[-1] == "run_end"
    # one recording holding the world's and every agent's entities
    rec = run_dir / "recording.rrd"
    ok, msg = telemetry.verify(rec)
    assert ok, msg
    assert telemetry.recording_ids(rec) == [s["run_id"]]
    ents = telemetry.read_entities(rec)
    for e in ["/world/robots", "/world/intruders", "/world/S", "/metrics/W/x1", "/metrics/margin/x1", "/events"]:
        assert ents.get(e, 0) > 0, e
    for i in range(1, 6):
        assert ents.get(f"/agents/r{i}/law", 0) >= s["ticks"]
        assert ents.get(f"/agents/r{i}/belief", 0) >= s["ticks"]
    assert procs_mentioning(str(tmp_path)) == []


def test_same_seed_same_events_and_trajectories(cli, tmp_path):
    """Two multi-process runs with one seed, and the in-process engine: identical."""
    path = SCENARIOS / "counterexample_prober.toml"
    dirs = []
    for k in range(2):
        out = tmp_path / f"runs{k}"
        r = cli.run("run", str(path), "--seed", "5", "--out", str(out), "--no-telemetry", timeout=120)
        assert r.returncode == 0, r.stderr
        dirs.append(only_run_dir(out))
    ev = [[e for e in events(d) if e["type"] != "run_start"] for d in dirs]
    assert ev[0] == ev[1]
    tr = [(d / "results" / "trajectory.json").read_text() for d in dirs]
    assert tr[0] == tr[1]
    s = [load_summary(d) for d in dirs]
    ref = run_inprocess(resolve(validate_file(path), 5))
    assert s[0]["trajectory_digest"] == s[1]["trajectory_digest"] == ref["digest"]
    assert s[0]["crossings"] == ref["crossings"]
    assert not s[0]["crossings"][0]["intercepted"]  # the pinned counter-example, multi-process


SCEN = sorted(p.name for p in SCENARIOS.glob("*.toml"))
#: the default tier's processes runs: every kind and law family, faults, a plug-in, several
#: intruders, moving obstacles; the full tier runs every shipped scenario as processes
AS_PROCESSES = {"eps_faults.toml", "siege_three.toml", "igd_plugin.toml", "pesa_chain_faults.toml",
                "trap_table101.toml", "vff_swarm.toml"}


MAX_TICKS = 200


def _first_ticks(name: str, tmp_path: Path) -> Path:
    """The shipped scenario ``name`` cut to its first MAX_TICKS ticks, as a file."""
    import tomllib

    from launch_scripts.sweep import scenario_for

    d = scenario_for(tomllib.loads((SCENARIOS / name).read_text()), {}, SCENARIOS)
    dt = float(d.get("dt", 0.05))
    d["duration"] = min(float(d.get("duration", 1e9)), MAX_TICKS * dt)
    path = tmp_path / (Path(name).stem + ".json")
    path.write_text(json.dumps(d))
    return path


def test_the_processes_set_covers_every_kind_and_exists():
    import tomllib

    assert AS_PROCESSES <= set(SCEN)
    got = {tomllib.loads((SCENARIOS / n).read_text()).get("kind", "intercept") for n in AS_PROCESSES}
    assert got == {"intercept", *kinds.KINDS.names()}


@pytest.mark.parametrize("name", SCEN)
def test_every_scenario_runs_in_the_engine(tmp_path, name):
    """Every shipped scenario's first MAX_TICKS ticks run in the engine, with the kind's fields in
    the result (the default tier's check of the scenarios that it does not run as processes;
    determinism: picket digests and test_same_seed_same_events_and_trajectories)."""
    path = _first_ticks(name, tmp_path)
    sc = resolve(validate_file(path), None, path.parent)
    res = run_inprocess(sc)
    assert len(res["digest"]) == 64 and kinds.summary_fields(sc, res)


@pytest.mark.processes
@pytest.mark.parametrize("name", [n if n in AS_PROCESSES else pytest.param(n, marks=pytest.mark.slow) for n in SCEN])
def test_every_scenario_runs_multiprocess(cli, tmp_path, name):
    """Every shipped scenario loads and runs as real processes, and gives the engine's events —
    for its first MAX_TICKS ticks (the whole of the short ones), to keep the suite's time. The
    default tier runs AS_PROCESSES, the full tier all of them."""
    path = _first_ticks(name, tmp_path)
    out = tmp_path / "runs"
    r = cli.run("run", str(path), "--out", str(out), "--no-telemetry", timeout=180)
    assert r.returncode == 0, r.stderr
    s = load_summary(only_run_dir(out))
    sc = resolve(validate_file(path), None, path.parent)
    ref = run_inprocess(sc)
    own = json.loads(json.dumps(kinds.summary_fields(sc, ref)))  # the kind's outcome, as JSON
    assert own and {k: s[k] for k in own} == own
    assert s["trajectory_digest"] == ref["digest"]
    assert not s["missing_commands"]




def _start_long(cli, tmp_path):
    return start_run(cli, tmp_path, LONG)


def test_ctrl_c_stops_everything_and_keeps_outputs(cli, tmp_path):
    p, run_dir = _start_long(cli, tmp_path)
    time.sleep(0.5)  # let it tick; correctness does not depend on this
    os.kill(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "interrupted by SIGINT" in err
    s = load_summary(run_dir)
    assert s["status"] == "interrupted" and s["ticks"] > 0
    ok, msg = telemetry.verify(run_dir / "recording.rrd")
    assert ok, msg
    assert (run_dir / "events.jsonl").read_text().strip().splitlines()[-1].startswith('{"status": "interrupted"')
    assert wait_gone(str(tmp_path), 5) == []


def test_live_streaming_to_a_viewer(cli, tmp_path):
    """--viewer-url streams every process into a running gRPC hub as one recording. The hub is
    ``rerun --save`` (a viewer's gRPC server with no window, so no render context is needed): what
    it received is read back from its file."""
    import socket
    import subprocess
    import sys

    from comms import telemetry
    from launch_scripts.run.router import free_port

    port = free_port()
    rerun = Path(sys.executable).with_name("rerun")
    hub = tmp_path / "hub.rrd"
    v = subprocess.Popen([str(rerun), "--save", str(hub), "--bind", "127.0.0.1", "--port", str(port)],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 30
        while True:  # the hub listens
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
                break
            except OSError:
                assert time.monotonic() < deadline and v.poll() is None, "the hub did not come up"
                time.sleep(0.1)
        out = tmp_path / "runs"
        r = cli.run("run", "--out", str(out), "--viewer-url", f"rerun+http://127.0.0.1:{port}/proxy",
                    timeout=120)
        assert r.returncode == 0, r.stderr
        s = load_summary(only_run_dir(out))
        deadline = time.monotonic() + 20
        while True:  # everything the processes sent has reached the hub's file
            try:
                if telemetry.timeline_max(hub, "tick") == s["ticks"]:
                    break
            except Exception:
                pass
            assert time.monotonic() < deadline, "the hub never got the last tick"
            time.sleep(0.2)
        assert telemetry.recording_ids(hub) == [s["run_id"]]
    finally:
        os.killpg(v.pid, signal.SIGKILL)
        v.wait(5)


SLOW_PLUGIN = '''
import time

class Sleepy:
    """Answers tick 3 late (longer than the command deadline), every other tick at once."""
    def __init__(self, ctx):
        self.ctx = ctx
    def act(self, obs):
        if obs.tick == 3:
            time.sleep(1.0)
        return (0.0, -self.ctx.v_i)
'''


def test_missing_command_is_recorded_and_treated_as_zero(cli, tmp_path):
    (tmp_path / "sleepy.py").write_text(SLOW_PLUGIN)
    sc = (SCENARIOS / "eps_straight.toml").read_text()
    sc = sc.replace('policy = "dash"', 'policy = "plugin"\nplugin = "sleepy.py"\nplugin_class = "Sleepy"')
    sc += "\n[runtime]\ncommand_deadline = 0.3\n"
    (tmp_path / "slow.toml").write_text(sc)
    out = tmp_path / "runs"
    r = cli.run("run", str(tmp_path / "slow.toml"), "--out", str(out), "--no-telemetry", timeout=120)
    assert r.returncode == 0, r.stderr
    run_dir = only_run_dir(out)
    s = load_summary(run_dir)
    miss = [e for e in events(run_dir) if e["type"] == "command_missing"]
    ticks = [e["tick"] for e in miss]
    # it sleeps 1 s against a 0.3 s deadline: ticks 3, 4, 5 (and maybe 6 on a loaded machine)
    assert ticks[0] == 3 and ticks == list(range(3, 3 + len(ticks))) and 3 <= len(ticks) <= 4
    assert {e["node"] for e in miss} == {"x1"} and s["missing_commands"] == {"x1": len(ticks)}
    # zero was applied on the missed ticks: the intruder stood still, then moved on
    tr = json.loads((run_dir / "results" / "trajectory.json").read_text())
    y = {row["tick"]: row["xi"][0][1] for row in tr}  # row tick = tick after integration
    assert y[3] < y[2]
    for t in ticks:
        assert y[t + 1] == pytest.approx(y[t])
    assert y[ticks[-1] + 2] < y[ticks[-1] + 1]
    assert len(s["crossings"]) == 1


def test_sigkill_of_the_launcher_leaves_no_orphan(cli, tmp_path):
    """Issue #8: kill -9 of the launcher mid-run (it cannot clean up): every child of the run — world,
    robots, intruder — ends by itself (each gets SIGTERM from the kernel when its parent dies and,
    orphaned, exits at most ORPHAN_GRACE s later). Nobody here kills them: the test waits on each
    child's exit (a pidfd), with a hang guard of 60 s, not a wall-clock bound that load breaks."""
    p, run_dir = _start_long(cli, tmp_path)
    kids = procs_mentioning(str(run_dir))
    assert len(kids) == 1 + 5 + 1  # world, 5 robots, 1 intruder
    os.kill(p.pid, signal.SIGKILL)  # the launcher only, not its process group
    p.wait(10)
    assert wait_exited(kids, 60.0) == []
    assert procs_mentioning(str(run_dir)) == []  # and none started another


def test_bench_measures_every_figure_in_one_run(cli, tmp_path):
    """``picket bench`` (small: N = 3 and 6, 40 ticks, no IGD table) — its figures are for
    docs/performance.md, not asserted; what is asserted is that they are measured, in one run, by
    real processes: a second process answers every ping, each N runs N robots + an intruder + the
    world, the frames per tick grow with N, Rerun on leaves the trajectory alone and writes a
    recording, and nothing is left behind."""
    out = tmp_path / "bench.json"  # --out is the parent directory: picket bench writes DIR/bench.json
    # its scratch directory under tmp_path: every process it starts names tmp_path (the check at the end
    # sees this test's processes only, not another suite's on the same machine)
    env = {**os.environ, "TMPDIR": str(tmp_path)}
    r = cli.run("bench", "--sizes", "3,6", "--ticks", "40", "--repeat", "1", "--no-igd", "--pings", "50",
                "--frames", "300",
                "--out", str(tmp_path), "--json", timeout=300, env=env)
    assert r.returncode == 0, r.stderr
    res = json.loads(out.read_text())
    assert json.loads(r.stdout) == res  # --json: the same figures on stdout, for scripts
    c = res["comms"]
    assert c["pings"] == 50 and 0 < c["rtt_p50_us"] <= c["rtt_p99_us"] <= c["rtt_max_us"]
    assert c["frame_signed_bytes"] == c["frame_unsigned_bytes"] + 13  # the MAVLink 2 signature
    by_n = {x["n"]: x for x in res["scale"]}
    assert sorted(by_n) == [3, 6]
    for n, x in by_n.items():
        assert x["ticks"] == 40 and x["processes"] == n + 2 and x["ticks_per_s"] > 0
        assert set(x["cpu_ms_per_tick"]) == {"launcher", "world", "robot", "intruder"}
        assert x["peak_rss_kib"]["world"] > 10_000 and x["peak_rss_run_kib"] >= x["peak_rss_kib"]["world"]
        assert x["tick_over_rtt"] > 1  # a lock-step tick is more than one round trip
        # the null-protocol floor of the same N, measured in this invocation: the same process
        # count and kinds; picket's tick costs more CPU (MAVLink, laws, physics on the same exchange)
        fl = x["floor"]
        assert fl["n"] == n and fl["processes"] == n + 2 and fl["ticks"] == 40 and fl["ticks_per_s"] > 0
        assert set(fl["cpu_ms_per_tick"]) == set(x["cpu_ms_per_tick"])
        assert x["tick_over_floor"] == round(x["tick_ms"] / fl["tick_ms"], 3) and x["cpu_over_floor"] > 1
        # every run's record of what could make it differ from its repeats: nothing, here
        assert [(y["digest"], y["lost"], y["missing_commands"]) for y in x["runs"]] == [(x["digest"], [], {})]
    assert by_n[6]["frames_sent_per_tick"] > by_n[3]["frames_sent_per_tick"] > 0
    assert 0.5 < res["growth_exponent"]["frames_sent"] < 1.5
    rr = res["rerun"]
    assert rr["n"] == 3 and rr["same_digest"] and rr["recording_bytes"] > 0
    assert set(res["verdict"]) == set(bench.TARGETS)
    table = io.StringIO()
    bench.print_table(res, table)
    assert "growth exponents" in table.getvalue() and "null-protocol floor" in table.getvalue()
    # picket bench returns only once every process it started is gone: no waiting here
    assert procs_mentioning("bench_comms --pong") == [] and procs_mentioning(str(tmp_path)) == []
