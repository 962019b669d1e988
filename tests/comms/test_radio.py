"""The radio plane (``runtime.radio``, docs/radio.md) on one host, no namespaces: the pure pieces
with exact values, and real runs on loopback whose separate radio (TCP and UDP) gives the shared
plane's trajectory and events. The lab with real loss and cuts is tests/system/test_radio_lab.py."""

from __future__ import annotations

import json
import struct
import subprocess
import sys

import pytest
from conftest import ROOT, load_summary, only_run_dir, replayed_in_process, write_trace

from comms import keys
from comms.faults import FaultTimeline
from comms.planes import Planes
from picket.config import ConfigError
from picket.faultspec import FaultSpec

IGD = (ROOT / "scenarios" / "igd_k1.toml").read_text().replace('name = "igd_k1"', 'name = "radio"') \
    .replace("duration = 120.0", "duration = 15.0")


def with_runtime(text: str, **rt: str) -> str:
    return text + "\n[runtime]\n" + "".join(f"{k} = {v}\n" for k, v in rt.items())


class _Rec:
    def __init__(self, name):
        self.name, self.calls = name, []

    def publish(self, key, payload):
        self.calls.append(("publish", key))

    def publish_droppable(self, key, payload):
        self.calls.append(("droppable", key))

    def subscribe(self, keyexpr, cb):
        self.calls.append(("subscribe", keyexpr))

    def matched(self, key):
        self.calls.append(("matched", key))
        return True

    def declare_alive(self, key):
        self.calls.append(("alive", key))

    def watch_alive(self, keyexpr, cb):
        self.calls.append(("watch", keyexpr))

    def close(self):
        self.calls.append(("close", ""))


def test_radio_keys_and_the_planes_route_each_key_to_its_plane():
    assert keys.on_radio(keys.nbr_idx("r", 3)) and keys.on_radio("picket/r/nbr/**")
    assert not any(keys.on_radio(k) for k in (keys.obs("r", "r1"), keys.cmd("r", "r1"), keys.ctl("r"),
                                               keys.alive("r", "r1"), "nbr/idx/1", "picket/r"))
    c, r = _Rec("control"), _Rec("radio")
    t = Planes(c, r)
    t.publish(keys.nbr_idx("r", 1), b"")
    t.publish_droppable(keys.nbr_idx("r", 1), b"")
    t.publish(keys.cmd("r", "r1"), b"")
    t.subscribe(keys.nbr_idx("r", 2), None)
    t.subscribe(keys.obs("r", "r1"), None)
    t.declare_alive(keys.alive("r", "r1"))
    t.watch_alive(keys.alive_all("r"), None)
    assert t.matched(keys.obs("r", "r1"))
    t.close()
    assert r.calls == [("publish", "picket/r/nbr/idx/1"), ("droppable", "picket/r/nbr/idx/1"),
                       ("subscribe", "picket/r/nbr/idx/2"), ("close", "")]
    assert c.calls == [("publish", "picket/r/cmd/r1"), ("subscribe", "picket/r/obs/r1"),
                       ("alive", "picket/r/alive/r1"), ("watch", "picket/r/alive/*"),
                       ("matched", "picket/r/obs/r1"), ("close", "")]


def test_a_mesh_peer_listens_on_its_own_endpoint_and_connects_to_the_robots_before_it():
    from comms.planes import radio_endpoints

    radio = {"mode": "peer", "peers": {"r1": "udp/10.0.0.2:7448", "r2": "udp/10.0.0.3:7448", "r3": "udp/10.0.0.4:7448"},
             "lease_ms": 10000, "keep_alive": 40}
    e3, e1 = radio_endpoints(radio, "r3"), radio_endpoints(radio, "r1")
    assert (e3.mode, e3.listen, e3.connect) == ("peer", ("udp/10.0.0.4:7448",),
                                                 ("udp/10.0.0.2:7448", "udp/10.0.0.3:7448"))
    assert (e1.listen, e1.connect, e1.lease_ms, e1.keep_alive) == (("udp/10.0.0.2:7448",), (), 10000, 40)
    star = radio_endpoints({"connect": ["udp/10.0.0.1:7448"], "listen": [], "mode": "client", "lease_ms": 10000,
                            "keep_alive": 40}, "r2")
    assert (star.mode, star.connect, star.listen) == ("client", ("udp/10.0.0.1:7448",), ())


def test_a_trace_entry_cuts_the_whole_batch_of_its_tick_and_nothing_else():
    dt = 0.05
    tr = FaultSpec(kind="drop", p=1.0, links=("r2->r1",), start=7 * dt, end=8 * dt, source="trace")
    ft = FaultTimeline(1, dt, [tr])
    assert ft.batch_lost("r2", "r1", 7)
    assert not ft.batch_lost("r2", "r1", 6) and not ft.batch_lost("r2", "r1", 8) and not ft.batch_lost("r1", "r2", 7)
    assert ft.verdict("r2", "r1", 0, 0, 7).deliver  # a frame's own verdict: the trace is the batch's
    assert ft.scanned() == [] and ft.specs == [tr]  # the world announces none of it
    plain = FaultSpec(kind="drop", p=1.0, links=("r2->r1",), start=7 * dt, end=8 * dt)
    assert FaultTimeline(1, dt, [plain]).scanned() == [plain]
    assert not FaultTimeline(1, dt, [plain]).verdict("r2", "r1", 0, 0, 7).deliver
    for bad in ({"p": 0.5}, {"links": ("r2-r1",)}, {"links": ()}, {"end": None}):
        with pytest.raises(ConfigError, match="source"):
            FaultSpec(**{"kind": "drop", "p": 1.0, "links": ("r2->r1",), "start": 0.35, "end": 0.4,
                         "source": "trace", **bad})


def test_replay_reads_radio_losses_as_trace_entries(tmp_path):
    from launch_scripts.run.fault_cli import replayed_faults

    ev = tmp_path / "events.jsonl"
    ev.write_text(json.dumps({"type": "run_start", "tick": 0}) + "\n"
                  + json.dumps({"type": "radio_lost", "tick": 12, "link": "r3->r1", "start": 0.6, "end": 0.65}) + "\n")
    (spec,) = replayed_faults(ev)
    assert (spec.kind, spec.p, spec.links, spec.source) == ("drop", 1.0, ("r3->r1",), "trace")
    assert FaultTimeline(0, 0.05, [spec]).batch_lost("r3", "r1", 12)
    ev.write_text(json.dumps({"type": "radio_lost", "tick": 1, "link": "r3->r1", "start": 0.05}) + "\n")
    with pytest.raises(ConfigError, match="source"):
        replayed_faults(ev)


def test_a_trace_replay_waits_for_every_batch_and_its_summary_says_whether_it_did():
    import dataclasses
    import tomllib

    from launch_scripts.run.fault_cli import waiting_for_every_batch
    from launch_scripts.run.summary import _replay
    from picket.scenarios.load import parse

    def loads(text):
        return parse(tomllib.loads(text))

    sc = loads(with_runtime(IGD, neighbour_deadline="0.1", command_deadline="3.0"))
    assert waiting_for_every_batch(sc).runtime.neighbour_deadline == 3.0
    assert waiting_for_every_batch(sc).runtime.command_deadline == 3.0
    slow = loads(with_runtime(IGD, neighbour_deadline="4.0", command_deadline="3.0"))
    assert waiting_for_every_batch(slow) == slow  # never shortened
    trace = FaultSpec(kind="drop", p=1.0, links=("r2->r1",), start=0.35, end=0.4, source="trace")
    assert _replay(sc, {"r1": {"neighbour_timeouts": 0}}) == {}  # no trace: not a replay
    sc = dataclasses.replace(sc, faults=(trace, trace))
    assert _replay(sc, {"r1": {"neighbour_timeouts": 0}, "r2": None}) == {"replay": {
        "trace_batches": 2, "neighbour_deadline": 0.1, "neighbour_timeouts": 0, "exact": True}}
    assert _replay(sc, {"r1": {"neighbour_timeouts": 2}, "r2": {"neighbour_timeouts": 1}})["replay"]["exact"] is False


def test_the_loss_rule_compares_the_drawn_number_in_network_order():
    from launch_scripts.studies.radiolab import LOSS_MOD, loss_rule

    rule = loss_rule("rad0", 3000)
    names = [e[0]["attrs"][0][1] for e in rule]
    assert names == ["meta", "cmp", "numgen", "byteorder", "cmp", "counter", "immediate"]
    ng = dict(rule[2][0]["attrs"][1][1]["attrs"])
    assert ng == {"NFTA_NG_DREG": 1, "NFTA_NG_MODULUS": LOSS_MOD, "NFTA_NG_TYPE": 1, "NFTA_NG_OFFSET": 0}
    lt = dict(rule[4][0]["attrs"][1][1]["attrs"])
    assert lt["NFTA_CMP_OP"] == 2 and lt["NFTA_CMP_DATA"]["attrs"][0][1] == struct.pack(">I", 3000)
    name = dict(rule[1][0]["attrs"][1][1]["attrs"])["NFTA_CMP_DATA"]["attrs"][0][1]
    assert name == b"rad0" + b"\0" * 12


@pytest.mark.parametrize("runtime, args, msg", [
    ({"radio": '"wifi"'}, [], "radio: must be shared, separate or mesh, not 'wifi'"),
    ({"radio": '"separate"', "radio_link": '"quic"'}, [], "radio_link: must be tcp or udp, not 'quic'"),
    ({}, ["--radio-listen", "udp/127.0.0.1:7448"], '--radio-listen: needs runtime.radio = "separate" or "mesh"'),
    ({"radio": '"mesh"', "radio_link": '"udp"'}, ["--radio-listen", "r1=udp/127.0.0.1:7448"],
     "--radio-listen: a mesh wants one rI=udp/IP:PORT for each robot r1..r6"),
    ({"radio": '"separate"'}, ["--radio-listen", "udp/127.0.0.1:7448"],
     "--radio-listen: udp/127.0.0.1:7448 is not a tcp/"),
])
def test_a_bad_radio_is_one_line_and_exit_2(tmp_path, runtime, args, msg):
    sc = tmp_path / "s.toml"
    sc.write_text(with_runtime(IGD, **runtime))
    r = subprocess.run([sys.executable, "-m", "launch_scripts.cli", "run", str(sc), "--out", str(tmp_path / "runs"),
                        "--no-telemetry", *args], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and msg in r.stderr, r.stderr
    assert not list((tmp_path / "runs").glob("*"))


def _run(cli, tmp_path, name: str, text: str, *extra: str) -> tuple:
    sc = tmp_path / f"{name}.toml"
    sc.write_text(text)
    r = cli.run("run", str(sc), "--out", str(tmp_path / name), *extra, timeout=180)
    assert r.returncode == 0, r.stderr
    d = only_run_dir(tmp_path / name)
    ev = [json.loads(x) for x in (d / "events.jsonl").read_text().splitlines()]
    return d, load_summary(d), [e for e in ev if e["type"] != "run_start"]


@pytest.mark.parametrize("plane,link", [("separate", "tcp"), pytest.param("mesh", "udp", marks=pytest.mark.slow),
                                        pytest.param("separate", "udp", marks=pytest.mark.slow)])
def test_a_separate_radio_over_tcp_and_udp_gives_the_shared_planes_run(cli, tmp_path, plane, link):
    """One radio plane and link a case (the default tier: a separate plane over TCP, recorded; the
    full tier all three) gives the shared plane's trajectory and events."""
    _, ref, ref_ev = _run(cli, tmp_path, "shared", IGD, "--no-telemetry")
    assert ref["radio"] == {"plane": "shared"} and ref["ticks"] > 100
    record = (plane, link) != ("mesh", "udp")
    d, s, ev = _run(cli, tmp_path, f"{plane}_{link}", with_runtime(IGD, radio=f'"{plane}"', radio_link=f'"{link}"'),
                    *([] if record else ["--no-telemetry"]))
    assert s["status"] == "finished" and s["trajectory_digest"] == ref["trajectory_digest"]
    assert ev == ref_ev  # no loss on loopback: nothing traced, the same events
    radio = s["radio"]
    assert (radio["plane"], radio["link"], radio["lost"], radio["late"], radio["deterministic"]) == \
        (plane, link, 0, 0, False)
    assert set(radio["ticks_traced"]) == {f"r{i}" for i in range(1, 7)}
    rt = json.loads((d / "runtime.json").read_text())["radio"]
    eps = rt["connect"] if plane == "separate" else list(rt["peers"].values())
    assert all(e.startswith(f"{link}/127.0.0.1:") for e in eps) and rt["keep_alive"] == 40
    assert len(set(eps)) == (1 if plane == "separate" else 6)
    # the robots' neighbour frames went over the radio: counted by the receivers as before
    assert s["links"]["r2->r1"]["sent"] == ref["links"]["r2->r1"]["sent"] > 0
    if record:
        from comms.telemetry import read_entities

        ents = read_entities(d / "recording.rrd")
        assert "/radio/r1/lost/r2" in ents and "/radio/r6/lost/r5" in ents


def test_burst_lengths_and_the_fitted_gilbert_model_of_a_trace(tmp_path):
    from launch_scripts.studies.radio_study import loss_start
    from picket.stats import bursts, gilbert_fit

    assert bursts([0, 1, 1, 0, 1]) == [2, 1] and bursts([1, 1, 1]) == [3] and bursts([0, 0]) == []
    # pairs 01 10 01 11 10 00: from good 3 (one stays), from bad 3 (two leave)
    assert gilbert_fit([0, 1, 0, 1, 1, 0, 0]) == (2 / 3, 2 / 3)
    g, b = gilbert_fit([0, 0, 0])
    assert g == 0.0 and b != b  # never bad: P(bad -> good) is not defined
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "r1.json").write_text(json.dumps({"radio_lost": [["r2", 31], ["r3", 29]], "ticks": 50}))
    (tmp_path / "results" / "r2.json").write_text(json.dumps({"radio_lost": [], "ticks": 50}))
    assert loss_start(tmp_path) == 31


def test_a_replayed_trace_waits_for_every_batch_it_keeps_however_slow(cli, tmp_path):
    """A replay must use every batch the trace does not drop: with the scenario's short neighbour
    deadline (0.1 s), a router descheduled for 0.3 s made robots decide without a batch the real
    run had used, and use it a tick late. The replay raises the deadline to command_deadline, so
    five 0.3-s stops of the launcher (and its router) cost no batch, and the replay is the
    in-process engine's run of the same trace."""
    import hashlib
    import os
    import signal
    import time

    mark = 20
    sc = tmp_path / "replay.toml"
    sc.write_text(with_runtime(IGD.replace("duration = 15.0", "duration = 8.0"), neighbour_deadline="0.1")
                  + f'[[faults]]\nkind = "drop"\np = 0.0\nstart = {mark * 0.05}\nend = {mark * 0.05 + 0.05}\n')
    ev = tmp_path / "trace.jsonl"
    lost = [(t, j, r) for t in range(mark + 2, 160) for r in range(1, 7) for j in range(1, 7)
            if j != r and hashlib.sha256(f"{t} {j} {r}".encode()).digest()[0] < 77]  # 30 %
    write_trace(ev, lost)
    p = cli.start("run", str(sc), "--out", str(tmp_path / "runs"), "--no-telemetry", "--replay-faults", str(ev))
    deadline = time.monotonic() + 60
    while not any('"fault_start"' in ln and f'"tick": {mark}' in ln
                  for f in (tmp_path / "runs").glob("*/events.jsonl") for ln in f.read_text().splitlines()):
        assert p.poll() is None and time.monotonic() < deadline, "the replay did not reach the marker tick"
        time.sleep(0.01)
    for _ in range(5):  # the stimulus: the router stops answering for 0.3 s, five times
        os.kill(p.pid, signal.SIGSTOP)
        time.sleep(0.3)
        os.kill(p.pid, signal.SIGCONT)
        time.sleep(0.1)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    s = load_summary(only_run_dir(tmp_path / "runs"))
    assert s["radio"]["replay"] == {"trace_batches": len(lost), "neighbour_deadline": 5.0, "neighbour_timeouts": 0,
                                    "exact": True}
    assert s["trajectory_digest"] == replayed_in_process(sc, ev)
