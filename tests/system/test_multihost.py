"""Several hosts: one run spread over three network namespaces joined by veth pairs.

W holds a bridge, the launcher (its Zenoh router listens on W's bridge address), the world and the
intruder; namespace A holds robots r1, r2, namespace B robots r3, r4 (``picket run --listen
--place``). A robot in A or B reaches nothing of W but the bridge address: every frame crosses a
veth. Needs root (``ip netns add``); skipped otherwise.

What is checked (docs/multihost.md, "What a cut looks like"):

* the spread run gives the single-host run's events and trajectory, bit for bit;
* a cut of A's veth shorter than the Zenoh lease (1 s) and the deadlines only pauses the
  lock-step (TCP retransmits, the lease does not expire): the result is the uncut run's;
* a permanent cut of A's veth is, to picket, the death of A's robots — the world (physics) is
  behind the same veth, so it is *not* the injected ``partition`` fault (which only cuts
  robot–robot links while the world still reaches everyone): ``node_lost`` for exactly r1, r2,
  and the same trajectory as a run where r1, r2 are ended by an injected ``kill`` fault at the tick
  the cut run lost them.

No sleep decides an outcome: the cuts are made when the run's events show it has reached a tick
(no-op ``drop`` faults, p = 0, serve as tick markers, in every run alike), every wait has a
deadline, every process group and namespace is removed in a ``finally``.
"""

from __future__ import annotations

import itertools
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import ROOT, kill_all, load_summary, only_run_dir

pytestmark = pytest.mark.root  # network namespaces: skipped without root

IP = shutil.which("ip")
PORT = 7447  # inside W's own namespace: no other listener can hold it
MARK_STILL, MARK_MOVING = 10, 100  # ticks of the two marker faults (before and after t0 = tick 80)
T0_TICK = 80

SCENARIO = """
name = "multihost"
seed = 4
dt = 0.05
duration = 10.0
[curve]
kind = "segment"
points = [[0.0, 0.0], [20.0, 0.0]]
[region]
kind = "polygon"
vertices = [[0.0, 0.0], [20.0, 0.0], [20.0, 15.0], [0.0, 15.0]]
[robots]
n = 4
v_max = 3.0
eps = 0.5
[sensing]
t0 = 4.0          # robots hold still (u = 0) before t0
[[intruders]]
policy = "waypoints"
v_max = 4.2
start = [10.0, 10.0]
params = { points = [[4.0, 6.0], [16.0, 6.0], [6.0, -1.0]] }   # crosses S at tick 140
[runtime]
real_time = 0.25          # 12.5 ms a tick: about 2 s of ticking
neighbour_deadline = 2.0  # > the lease: a lost teammate's value is waited for, then stale
command_deadline = 4.0    # > lease + neighbour_deadline: the world waits for the loss, never zeroes a command
startup_timeout = 20.0
[telemetry]
enabled = false
[[faults]]                # tick markers: no-op faults whose fault_start tells the test the tick
kind = "drop"
p = 0.0
start = 0.5
end = 0.55
[[faults]]
kind = "drop"
p = 0.0
start = 5.0
end = 5.05
"""


class Net:
    """Namespaces W (bridge br0, 10.213.0.1), A (10.213.0.2), B (10.213.0.3); veth wa: W–A, wb: W–B."""

    ADDR = {"w": "10.213.0.1", "a": "10.213.0.2", "b": "10.213.0.3"}

    def __init__(self, tag: str):
        base = f"pk{os.getpid()}{tag}"
        self.ns = {k: base + k for k in "wab"}
        self.W, self.A, self.B = self.ns["w"], self.ns["a"], self.ns["b"]

    def ip(self, ns: str, *args: str) -> str:
        r = subprocess.run([IP, "-n", ns, *args], capture_output=True, text=True, timeout=10)
        assert r.returncode == 0, f"ip -n {ns} {' '.join(args)}: {r.stderr}"
        return r.stdout

    def up(self) -> None:
        for ns in self.ns.values():
            subprocess.run([IP, "netns", "add", ns], check=True, capture_output=True, timeout=10)
            self.ip(ns, "link", "set", "lo", "up")
        self.ip(self.W, "link", "add", "br0", "type", "bridge", "forward_delay", "0")
        self.ip(self.W, "addr", "add", f"{self.ADDR['w']}/24", "dev", "br0")
        self.ip(self.W, "link", "set", "br0", "up")
        for k in "ab":  # created inside W, the far end moved into A/B: no name in the root namespace
            self.ip(self.W, "link", "add", f"w{k}", "type", "veth", "peer", "name", "eth0", "netns", self.ns[k])
            self.ip(self.W, "link", "set", f"w{k}", "master", "br0")
            self.ip(self.W, "link", "set", f"w{k}", "up")
            self.ip(self.ns[k], "addr", "add", f"{self.ADDR[k]}/24", "dev", "eth0")
            self.ip(self.ns[k], "link", "set", "eth0", "up")
        # Permanent neighbour (ARP) entries: a carrier loss flushes an interface's dynamic entries,
        # and a resolution begun during the cut is retried only after retrans_time_ms (1 s), which
        # alone would stall every TCP stream across the veth for about 1 s — the Zenoh lease —
        # however short the cut (measured: 0.13 s and 0.3 s cuts both stalled 1.02–1.04 s).
        br = self._mac(self.W, "br0")
        for k in "ab":
            self.ip(self.ns[k], "neigh", "replace", self.ADDR["w"], "lladdr", br, "dev", "eth0", "nud", "permanent")
            self.ip(self.W, "neigh", "replace", self.ADDR[k], "lladdr", self._mac(self.ns[k], "eth0"),
                    "dev", "br0", "nud", "permanent")

    def _mac(self, ns: str, dev: str) -> str:
        return json.loads(self.ip(ns, "-j", "link", "show", "dev", dev))[0]["address"]

    def down(self) -> None:
        for ns in self.ns.values():  # deleting a namespace deletes the veth ends in it
            subprocess.run([IP, "netns", "del", ns], capture_output=True, timeout=10)

    def cut(self, k: str) -> None:
        self.ip(self.W, "link", "set", f"w{k}", "down")

    def mend(self, k: str) -> None:
        self.ip(self.W, "link", "set", f"w{k}", "up")

    def exec(self, k: str) -> list[str]:
        return [IP, "netns", "exec", self.ns[k]]

    def place_args(self) -> list[str]:
        return ["--listen", f"tcp/{self.ADDR['w']}:{PORT}",
                "--place", f"r1,r2=ip netns exec {self.A}", "--place", f"r3,r4=ip netns exec {self.B}"]

    def retransmits(self, k: str) -> int:
        """TCP segments retransmitted (total, over the live connections) in namespace k."""
        out = subprocess.run([IP, "netns", "exec", self.ns[k], "ss", "-tni"], capture_output=True,
                             text=True, timeout=10).stdout
        return sum(int(m) for m in re.findall(r"retrans:\d+/(\d+)", out))


_NETS = itertools.count()


@pytest.fixture(scope="module")
def netns_ok():
    from launch_scripts.studies.radiolab import netns_reason

    reason = netns_reason()
    if reason:
        pytest.skip(reason)


@pytest.fixture
def net(netns_ok):
    n = Net(str(next(_NETS)))
    try:
        n.up()
        yield n
    finally:
        n.down()
    assert not any(ns in subprocess.run([IP, "netns", "list"], capture_output=True, text=True).stdout
                   for ns in n.ns.values())


def run(tmp: Path, name: str, text: str, prefix: list[str] = (), extra: list[str] = (),
        during=None, timeout: float = 60.0) -> tuple[Path, dict, str]:
    """``picket run`` a scenario text (optionally under a prefix, e.g. inside W) to the end;
    ``during(out_dir)`` runs while it does. Returns the run dir, summary and stderr."""
    sc = tmp / f"{name}.toml"
    sc.write_text(text)
    out = tmp / name
    err = tmp / f"{name}.stderr"
    argv = [*prefix, sys.executable, "-m", "launch_scripts.cli", "run", str(sc), "--out", str(out),
            "--no-telemetry", *extra]
    with open(err, "w") as ef:
        p = subprocess.Popen(argv, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                             stderr=ef, start_new_session=True)
    try:
        if during is not None:
            during(p, out)
        p.wait(timeout)
        assert p.returncode == 0, err.read_text()
        run_dir = only_run_dir(out)
        return run_dir, load_summary(run_dir), err.read_text()
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(5)
        kill_all(str(out))


def events(run_dir: Path, drop: tuple[str, ...] = ("run_start",)) -> list[dict]:
    """The run's events without run_start (it carries the run id)."""
    ev = [json.loads(ln) for ln in (run_dir / "events.jsonl").read_text().splitlines()]
    return [e for e in ev if e["type"] not in drop]


def wait_mark(p: subprocess.Popen, out: Path, tick: int, deadline_s: float = 30.0) -> None:
    """Wait (with a deadline) until the run's events show the marker fault of ``tick`` started."""
    deadline = time.monotonic() + deadline_s
    while time.monotonic() < deadline:
        for f in out.glob("*/events.jsonl") if out.exists() else ():
            for ln in f.read_text().splitlines():
                e = json.loads(ln)
                if e["type"] == "fault_start" and e["tick"] == tick:
                    return
        assert p.poll() is None, f"the run ended before tick {tick}"
        time.sleep(0.005)
    raise AssertionError(f"the run did not reach tick {tick} in {deadline_s} s")


def in_netns(pid: int, ns: str) -> bool:
    return os.stat(f"/proc/{pid}/ns/net").st_ino == os.stat(f"/run/netns/{ns}").st_ino


@pytest.fixture(scope="module")
def single_host(netns_ok, tmp_path_factory):
    """The reference: the same scenario and seed on one host (loopback router, no placement)."""
    tmp = tmp_path_factory.mktemp("single")
    return run(tmp, "single", SCENARIO)


@pytest.mark.parametrize("args, msg", [
    (["--place", "r9=env"], "--place: no node 'r9' in this scenario (nodes are world, r1..r4, x1)"),
    (["--place", "r1,r2=env", "--place", "r2=nice"], "--place: node 'r2' placed twice"),
    (["--place", "r1"], "--place: wants NODES=PREFIX"),
    (["--place", "r1= "], "--place: 'r1= ': empty command prefix"),
    (["--listen", "tcp/127.0.0.1:7447", "--router", "tcp/127.0.0.1:7448"], "--listen cannot be used with --router"),
    (["--listen", "tcp/10.213.99.99:7447"], "--listen: cannot listen on tcp/10.213.99.99:7447"),  # not ours
])
def test_bad_placement_is_one_line_and_exit_2_before_anything_starts(tmp_path, args, msg):
    """No namespace needed: the launcher refuses before it makes a run directory or a process."""
    sc = tmp_path / "s.toml"
    sc.write_text(SCENARIO)
    r = subprocess.run([sys.executable, "-m", "launch_scripts.cli", "run", str(sc), "--out",
                        str(tmp_path / "runs"), *args], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and r.stderr.startswith(f"picket: error: {msg}"), r.stderr
    assert not list((tmp_path / "runs").glob("*"))  # no run directory left


def test_spread_run_gives_the_single_host_events(net, tmp_path, single_host):
    ref_dir, ref, _ = single_host
    where: dict[str, str] = {}

    def during(p, out):  # while it runs: each process is in the namespace it was placed in
        wait_mark(p, out, MARK_STILL)
        for pid in [int(d.name) for d in Path("/proc").iterdir() if d.name.isdigit()]:
            try:
                cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            if str(out).encode() in b" ".join(cmd) and b"--run-dir" in cmd:
                node = cmd[cmd.index(b"--node") + 1].decode() if b"--node" in cmd else "world"
                where[node] = next((k for k, ns in net.ns.items() if in_netns(pid, ns)), "?")

    run_dir, s, _ = run(tmp_path, "spread", SCENARIO, net.exec("w"), net.place_args(), during)
    assert where == {"world": "w", "x1": "w", "r1": "a", "r2": "a", "r3": "b", "r4": "b"}
    procs = {p["node"]: p for p in s["processes"]}
    assert procs["r1"]["place"] == ["ip", "netns", "exec", net.A] and "place" not in procs["world"]
    assert s["status"] == "finished" and all(p["exit_code"] == 0 for p in procs.values())
    assert s["ticks"] == ref["ticks"] == 140 and s["crossings"] == ref["crossings"]
    assert s["trajectory_digest"] == ref["trajectory_digest"]
    assert (run_dir / "results/trajectory.json").read_text() == (ref_dir / "results/trajectory.json").read_text()
    assert events(run_dir) == events(ref_dir)
    assert not s["missing_commands"] and not s["lost"]


@pytest.mark.slow  # the full tier only; the spread run stays in the default tier
def test_a_cut_shorter_than_the_lease_only_pauses_the_run(net, tmp_path, single_host):
    """A's veth down for 0.3 s while the robots move: TCP retransmits after the link is back
    (Linux's RTO: 0.2 s, then 0.4 s more), inside the 1 s lease and the deadlines, so no token goes
    and no value is stale — the lock-step waited, the result is the uncut run's."""
    ref_dir, ref, _ = single_host
    seen = {}

    def during(p, out):
        wait_mark(p, out, MARK_MOVING)
        before = net.retransmits("a") + net.retransmits("w")
        net.cut("a")
        try:
            time.sleep(0.3)  # the length of the cut (the outcome must not depend on it: see above)
        finally:
            net.mend("a")
        deadline = time.monotonic() + 5  # the retransmissions prove traffic was cut mid-run
        while time.monotonic() < deadline and p.poll() is None:
            seen["retrans"] = net.retransmits("a") + net.retransmits("w") - before
            if seen["retrans"] > 0:
                break
            time.sleep(0.02)

    run_dir, s, _ = run(tmp_path, "short_cut", SCENARIO, net.exec("w"), net.place_args(), during)
    assert seen.get("retrans", 0) > 0, "no TCP retransmission: the cut did not interrupt the run"
    assert s["status"] == "finished" and not s["lost"] and not s["missing_commands"]
    assert all(a["neighbour_timeouts"] == 0 for a in s["agents"].values() if "neighbour_timeouts" in a)
    assert s["trajectory_digest"] == ref["trajectory_digest"]
    assert events(run_dir) == events(ref_dir)


@pytest.mark.slow  # the full tier only; a lost robot's failure: test_reliability.py
def test_a_permanent_cut_is_the_loss_of_the_cut_robots(net, tmp_path, single_host):
    """A's veth down for good at tick 10, while every robot holds still (before t0).

    The world's router sees no frame from r1, r2 for the lease (1 s) and drops their liveliness
    tokens: ``node_lost`` for exactly r1, r2, each in the tick the world was waiting in (its
    command deadline is longer than the lease, so it waits for the loss instead of zeroing a
    command). r3 keeps r2's last value (after waiting out its neighbour deadline if the cut fell
    before r2's state of that tick got through); r1, r2 see the world's token go and exit on their
    own (code 4).

    The equivalent injected fault is ``kill`` of r1, r2 at that tick, not ``partition``: here the
    world — observations and commands — is behind the cut veth too. The trajectories are equal bit
    for bit because the robots hold still before t0: a cut robot's missing command is zero and its
    real one is zero, and r3's stale value of r2 is r2's value. A permanent cut while the robots
    move is not bit-equal in general: the frames of the tick in flight at the moment of the cut
    (which got through, which did not) are a race, and a lost robot's command of its last tick
    counts as zero where a killed robot's is never computed (docs/multihost.md)."""
    _ref_dir, ref, _ = single_host
    cut_at = {}

    def during(p, out):
        wait_mark(p, out, MARK_STILL)
        cut_at["t"] = time.time()
        net.cut("a")

    run_dir, s, _ = run(tmp_path, "perm_cut", SCENARIO, net.exec("w"), net.place_args(), during)
    lost = [e for e in events(run_dir) if e["type"] == "node_lost"]
    ticks = {e["node"]: e["tick"] for e in lost}
    assert sorted(e["node"] for e in lost) == ["r1", "r2"]
    # The tick a robot is lost in is the one the world was waiting in; the cut is made at the start
    # of tick 10, so it races with that tick's exchange and r1, r2 may be lost a tick apart.
    assert all(MARK_STILL <= t < T0_TICK for t in ticks.values()), ticks
    latency = [e["wall_time"] - cut_at["t"] for e in lost]
    assert all(0.9 <= x <= 2.5 for x in latency), latency  # the 1 s lease, not the TCP timeout
    print(f"\nnode_lost at ticks {ticks}, {', '.join(f'{x:.3f}' for x in latency)} s after the cut")
    assert s["status"] == "finished" and not s["missing_commands"]  # no healthy node was stalled
    assert s["lost"] == ticks
    # they saw the world's token go and stopped on their own (result written; they leave without
    # closing the session, which would block on the dead link for zenoh's 10-s linger)
    assert s["agents"]["r1"]["status"] == s["agents"]["r2"]["status"] == "world_lost"
    # (whether r3 waited out its neighbour deadline for r2 depends on where in the tick the cut
    # fell — before or after r2's state of that tick got through: not asserted; the digest is)
    assert s["trajectory_digest"] != ref["trajectory_digest"]  # the cut changed the run

    # the same run with r1, r2 killed by the injected fault at those ticks (placed as well: the
    # kill goes to the pid `ip netns exec` kept)
    net.mend("a")
    kill = "".join(f'\n[[faults]]\nkind = "kill"\nnode = "{n}"\nstart = {t * 0.05!r}\n' for n, t in ticks.items())
    k_dir, k, _ = run(tmp_path, "kill", SCENARIO + kill, net.exec("w"), net.place_args())
    assert k["killed"] == ticks
    kp = {p["node"]: p for p in k["processes"]}
    assert kp["r1"]["killed_by_fault"] and kp["r1"]["exit_code"] == -signal.SIGKILL
    assert s["trajectory_digest"] == k["trajectory_digest"]
    assert s["crossings"] == k["crossings"] and s["ticks"] == k["ticks"]
    only = ("run_start", "node_lost", "node_killed")  # how each run records the loss
    assert events(run_dir, only) == events(k_dir, only)
