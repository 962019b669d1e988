"""The radio lab (launch_scripts/studies/radiolab.py, docs/radio.md): one network namespace per robot, the
control plane and the radio plane on separate veths, real impairment on the radio only. Needs
root (``ip netns add``); skipped otherwise.

What is checked:

* a separate radio plane in the lab with no impairment gives the shared plane's run, bit for bit;
* real random loss p = 0.3 (nftables ``numgen``, from tick MARK on) loses each directed link's
  batches at a rate within the binomial interval of 0.3;
* the traced run replays (``--replay-faults``, on the shared plane on loopback) to its digest;
* a cut of two robots' radio veths partitions the radio only: nothing is lost on the control plane
  (no robot is lost), the traced losses are exactly the cut robots' links, and the injected
  ``partition`` of the same groups over the same ticks gives the same run.

No sleep decides an outcome: impairment starts when the run's events show a marker tick (no-op
``drop`` faults, in every run alike), every wait has a deadline, and every process group and
namespace is removed in a ``finally``.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import ROOT, kill_all, load_summary, only_run_dir, replayed_in_process

pytestmark = pytest.mark.root  # network namespaces: skipped without root

MARK, MEND = 20, 60  # ticks of the two marker faults
P = 0.3

SCENARIO = (ROOT / "scenarios" / "igd_k1.toml").read_text().replace('name = "igd_k1"', 'name = "lab"') \
    .replace("duration = 120.0", "duration = 20.0") + f"""
[runtime]
stop_when_done = false
neighbour_deadline = 0.1   # a lost batch costs this much wall time, once per tick
{{radio}}
[[faults]]                 # tick markers: no-op faults whose fault_start tells the test the tick
kind = "drop"
p = 0.0
start = {MARK * 0.05}
end = {MARK * 0.05 + 0.05}
[[faults]]
kind = "drop"
p = 0.0
start = {MEND * 0.05}
end = {MEND * 0.05 + 0.05}
"""
SHARED = SCENARIO.replace("{radio}", "")
RADIO = SCENARIO.replace("{radio}", 'radio = "separate"\nradio_link = "udp"')


@pytest.fixture(scope="module")
def lab_ok():
    from launch_scripts.studies.radiolab import reason_unavailable

    why = reason_unavailable()
    if why:
        pytest.skip(why)


@pytest.fixture
def lab(lab_ok):
    from launch_scripts.studies.radiolab import Lab

    lb = Lab(6)
    try:
        lb.up()
        yield lb
    finally:
        lb.down()
    assert lb.exists() == []


def run(tmp: Path, name: str, text: str, prefix: list[str] = (), extra: list[str] = (), during=None,
        timeout: float = 240.0) -> tuple[Path, dict]:
    """``picket run`` a scenario text to its end (under ``prefix``, e.g. in the lab's hub);
    ``during(p, out)`` runs while it does."""
    sc = tmp / f"{name}.toml"
    sc.write_text(text)
    out, err = tmp / name, tmp / f"{name}.stderr"
    argv = [*prefix, sys.executable, "-m", "launch_scripts.cli", "run", str(sc), "--out", str(out), "--no-telemetry",
            *extra]
    with open(err, "w") as ef:
        p = subprocess.Popen(argv, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=ef,
                             start_new_session=True)
    try:
        if during is not None:
            during(p, out)
        p.wait(timeout)
        assert p.returncode == 0, err.read_text()
        d = only_run_dir(out)
        return d, load_summary(d)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(5)
        kill_all(str(out))


def wait_mark(p: subprocess.Popen, out: Path, tick: int, deadline_s: float = 60.0) -> None:
    deadline = time.monotonic() + deadline_s
    while time.monotonic() < deadline:
        for f in out.glob("*/events.jsonl") if out.exists() else ():
            if any(json.loads(ln).get("type") == "fault_start" and json.loads(ln)["tick"] == tick
                   for ln in f.read_text().splitlines() if '"fault_start"' in ln):
                return
        assert p.poll() is None, f"the run ended before tick {tick}"
        time.sleep(0.005)
    raise AssertionError(f"the run did not reach tick {tick} in {deadline_s} s")


def trace(d: Path) -> tuple[dict[str, set], dict[str, set], dict[str, int]]:
    """Per robot: the (sender, tick) it lost, those of them that came late, and its ticks."""
    lost, late, ticks = {}, {}, {}
    for f in sorted((d / "results").glob("r*.json")):
        r = json.loads(f.read_text())
        lost[f.stem] = {(j, int(t)) for j, t in r["radio_lost"]}
        late[f.stem] = {(j, int(t)) for j, t in r["radio_late"]}
        ticks[f.stem] = int(r["ticks"])
    return lost, late, ticks


@pytest.fixture(scope="module")
def reference(lab_ok, tmp_path_factory):
    """The shared plane on loopback: the run every lab run without impairment must give."""
    return run(tmp_path_factory.mktemp("ref"), "shared", SHARED)


@pytest.mark.slow  # the full tier only; the radio planes' runs on loopback: test_radio.py
def test_a_separate_radio_in_the_lab_gives_the_shared_run(lab, tmp_path, reference):
    _, ref = reference
    d, s = run(tmp_path, "lab", RADIO, lab.exec(lab.hub), lab.run_args("udp"))
    assert s["trajectory_digest"] == ref["trajectory_digest"] and s["ticks"] == ref["ticks"] == 400
    assert s["radio"]["lost"] == 0 and not s["lost"]
    rt = json.loads((d / "runtime.json").read_text())
    assert rt["radio"]["connect"] == ["udp/10.216.0.1:7448"] and rt["endpoints"]["connect"] == ["tcp/10.215.0.1:7447"]


@pytest.mark.slow  # the full tier only; a trace's replay in the default tier: test_radio.py
def test_real_loss_is_binomial_per_link_and_its_trace_replays_exactly(lab, tmp_path):
    from scipy.stats import binom

    from launch_scripts.studies.radio_study import loss_start

    d, s = run(tmp_path, "lossy", RADIO, lab.exec(lab.hub), lab.run_args("udp"),
               lambda p, out: (wait_mark(p, out, MARK), lab.loss(P)))
    lost, late, ticks = trace(d)
    start = loss_start(d)  # two ticks after the first lost batch: the rules are set after the marker,
    assert MARK < start <= MARK + 100  # ms later unloaded, 31 ticks later once with the 2 cores busy
    links = [(j, r) for r in lost for j in lost if j != r]
    assert len(links) == 30
    level = 1 - 0.001 / len(links)  # Bonferroni: a 0.1 % chance that any link of a correct lab fails
    rates = {}
    for j, r in links:
        n = ticks[r] - start
        k = len({t for jj, t in lost[r] - late[r] if jj == j and t >= start})
        lo, hi = binom.interval(level, n, P)
        rates[f"{j}->{r}"] = k / n
        assert lo <= k <= hi, f"{j}->{r}: {k} of {n} lost, outside [{lo}, {hi}] for p = {P}"
    assert not s["lost"] and s["radio"]["lost"] > 0.2 * 30 * (400 - start)  # the control plane lost nothing
    assert s["radio"]["deterministic"] is False
    # the trace replays on the shared plane, on loopback, and in the in-process engine: the same
    # trajectory; the replay waited out no deadline (every batch the trace keeps was used)
    _, rs = run(tmp_path, "replay", SHARED, extra=["--replay-faults", str(d / "events.jsonl")])
    assert rs["radio"]["replay"]["exact"] and rs["radio"]["replay"]["neighbour_deadline"] == 5.0
    digests = {"real": s["trajectory_digest"], "replayed": rs["trajectory_digest"],
               "in-process": replayed_in_process(tmp_path / "replay.toml", d / "events.jsonl")}
    assert len(set(digests.values())) == 1, digests
    assert rs["links"]["r2->r1"]["dropped"].get("trace", 0) > 0


KSC = (ROOT / "scenarios" / "k2_straight.toml").read_text().replace('name = "k2_straight"', 'name = "labk"') \
    .replace("duration = 20.0", "duration = 8.0") + SCENARIO[SCENARIO.index("[runtime]"):]


@pytest.mark.slow  # the full tier only; the injected partition: test_igd.py
@pytest.mark.parametrize("plane", ["mesh", "separate"])
def test_a_radio_cut_is_the_injected_partition_of_the_same_groups(lab_ok, tmp_path, plane):
    """k = 2 intercepting (5 robots, index neighbours), whose frames all carry their own tick (IGD
    relays frames of older ticks, which an injected fault judges at their own tick).

    mesh: the robots peer to peer, the radio bridge of {r1, r2} and that of {r3, r4, r5} joined by a
    trunk veth; cutting the trunk is the partition [[r1, r2], [r3, r4, r5]]. separate: every robot
    reaches the others through the radio router, so cutting r1's and r2's radio veths leaves each
    alone: the partition [[r1], [r2], [r3, r4, r5]]."""
    from launch_scripts.studies.radiolab import Lab

    mesh = plane == "mesh"
    lab = Lab(5, groups=[[1, 2], [3, 4, 5]] if mesh else None)
    groups = [["r1", "r2"], ["r3", "r4", "r5"]] if mesh else [["r1"], ["r2"], ["r3", "r4", "r5"]]

    def during(p, out):
        wait_mark(p, out, MARK)
        lab.cut_groups() if mesh else lab.cut([1, 2])
        wait_mark(p, out, MEND)
        lab.mend_groups() if mesh else lab.mend([1, 2])

    try:
        lab.up()
        d, s = run(tmp_path, "cut", KSC.replace("{radio}", f'radio = "{plane}"\nradio_link = "udp"'),
                   lab.exec(lab.hub), lab.run_args("udp", mesh), during)
    finally:
        lab.down()
    assert lab.exists() == []
    assert not s["lost"] and not s["killed"] and s["ticks"] == 160  # the world reached every robot all along
    lost, late, _ = trace(d)
    pairs = {(j, r, t) for r, ls in lost.items() for j, t in ls - late[r]}
    side = {n: k for k, g in enumerate(groups) for n in g}
    neighbours = {(f"r{i}", f"r{j}") for i in range(1, 6) for j in range(1, 6) if 0 < abs(i - j) <= 2}
    every = {(j, r) for j, r in neighbours if side[j] != side[r]}
    assert pairs and all((j, r) in every for j, r, _ in pairs)  # only links across the groups
    ticks = sorted({t for _, _, t in pairs})
    a, b = ticks[0], ticks[-1]
    assert MARK <= a < b <= MEND + 20
    assert all({(j, r) for j, r, tt in pairs if tt == t} == every for t in range(a + 1, b))
    # the injected partition of the same groups over the whole ticks, and the cut's partial first
    # and last ticks as a replayed trace: the same run
    edge = tmp_path / "edge.jsonl"
    edge.write_text("".join(json.dumps({"type": "radio_lost", "tick": t, "link": f"{j}->{r}", "start": t * 0.05,
                                        "end": (t + 1) * 0.05}) + "\n" for j, r, t in sorted(pairs) if t in (a, b)))
    part = KSC.replace("{radio}", "") + (f'\n[[faults]]\nkind = "partition"\ngroups = {json.dumps(groups)}\n'
                                         f'start = {(a + 1) * 0.05}\nend = {b * 0.05}\n')
    _, ps = run(tmp_path, "partition", part, extra=["--replay-faults", str(edge)])
    assert ps["trajectory_digest"] == s["trajectory_digest"]


@pytest.mark.slow  # the full tier only; (root, namespaces)
def test_a_rate_limit_on_the_radio_loses_batches_the_trace_replays(lab_ok, tmp_path):
    """``tc tbf`` at 16 kbit/s on every radio link (hub -> robot) from the marker on: more than the
    k = 2 robots' exchange, so the bucket drops packets — real losses of the radio only."""
    from launch_scripts.studies.radiolab import Lab

    lab = Lab(5)
    try:
        lab.up()
        d, s = run(tmp_path, "rate", KSC.replace("{radio}", 'radio = "separate"\nradio_link = "udp"'),
                   lab.exec(lab.hub), lab.run_args("udp"), lambda p, out: (wait_mark(p, out, MARK), lab.rate(16_000)))
    finally:
        lab.down()
    lost, late, _ = trace(d)
    assert sum(len(v - late[r]) for r, v in lost.items()) > 0 and not s["lost"] and s["ticks"] == 160
    assert all(t >= MARK for v in lost.values() for _, t in v)
    _, rs = run(tmp_path, "replay", KSC.replace("{radio}", ""), extra=["--replay-faults", str(d / "events.jsonl")])
    assert rs["trajectory_digest"] == s["trajectory_digest"]
