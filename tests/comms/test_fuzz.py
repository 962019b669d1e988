"""Hostile input on the bus: 10,000 mutated batches through the frame decoder
and the link layer. Nothing raises, and every batch is accounted for: its frames are delivered (or
dropped / held by the fault model, counted per sender), or the batch is counted as bad (bad frame,
truncated, garbage, unknown message id, oversize, non-finite value, unsigned, forged, replayed)
or as from an unknown sender or on a key its sender does not own."""

from __future__ import annotations

import functools
import json
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from comms import mavlink as M
from comms.link import Link, MemoryBus, MemoryTransport
from comms.mavlink import mav
from picket import nodes

TABLE = nodes.sysid_table(5, 1)


KEY, OTHER = bytes(range(32)), bytes(range(100, 132))


def _frames(sysid: int, kinds: list[int], tick: int, key: bytes | None = None) -> bytes:
    e = M.Encoder(sysid, signing=M.new_signing(key) if key else None)
    msgs = []
    for k in kinds:
        if k == 0:
            msgs.append(mav.MAVLink_neighbour_state_message(tick, 1, 0, 0.0, 1.5, -2.0, 0.3, 0.0))
        elif k == 1:
            msgs.append(mav.MAVLink_unicycle_cmd_message(tick, 0.5, 0.1, 2))
        elif k == 2:
            msgs.append(mav.MAVLink_chain_waypoint_message(tick, 1, 3, 1.0, 2.0, 0.5, 0.7, 2, 0))
        elif k == 3:
            msgs.append(mav.MAVLink_range_scan_message(tick, 0, 180, 0.0, 0.0349, [1.0] * 32))
        else:
            msgs.append(mav.MAVLink_curve_cmd_message(tick, float("nan") if k == 5 else 1.0, 0))
    return e.batch(msgs)


@st.composite
def hostile(draw):
    """(signed receiver?, key published on, batch): real frames from a known or unknown system,
    signed with the run's key, another key or none, on the sender's own key or another's, then one
    mutation."""
    sysid = draw(st.sampled_from([2, 3, 4, 7, 200, 251]))  # 7 is intruder x1; 200, 251: not in the run
    kinds = draw(st.lists(st.integers(0, 5), min_size=1, max_size=4))
    signed_rx = draw(st.booleans())
    key = draw(st.sampled_from([None, KEY, KEY, OTHER]))
    own = TABLE.get(sysid, "")
    topic = draw(st.sampled_from([f"picket/t/nbr/idx/{own[1:]}" if own.startswith("r") else "picket/t/nbr/idx/2",
                                  "picket/t/nbr/idx/2", "picket/t/nbr/idx/3"]))
    data = bytearray(_frames(sysid, kinds, draw(st.integers(0, 50)), key))
    how = draw(st.sampled_from(["none", "flip", "truncate", "prepend", "append", "msgid", "len", "oversize",
                                "random", "empty_tail", "double"]))
    if how == "flip":
        for _ in range(draw(st.integers(1, 6))):
            i = draw(st.integers(0, len(data) - 1))
            data[i] ^= 1 << draw(st.integers(0, 7))
    elif how == "truncate":
        data = data[:draw(st.integers(0, len(data) - 1))]
    elif how == "prepend":
        data = bytearray(draw(st.binary(min_size=1, max_size=40))) + data
    elif how == "append":
        data += draw(st.binary(min_size=1, max_size=40))
    elif how == "msgid":  # an id nobody knows (MAVLink 2: bytes 7..9 of the first frame)
        if len(data) > 10 and data[0] == 0xFD:
            data[7:10] = draw(st.sampled_from([b"\x11\x22\x33", b"\xff\xff\xff", b"\x01\xcb\x00"]))
    elif how == "len":  # a payload length that lies
        if len(data) > 2:
            data[1] = draw(st.integers(0, 255))
    elif how == "oversize":
        data = data * (M.MAX_BATCH // max(1, len(data)) + 2)
    elif how == "random":
        data = bytearray(draw(st.binary(max_size=400)))
    elif how == "empty_tail":
        data += b"\xfd"
    elif how == "double":
        data = data + bytes(data)
    return signed_rx, key, topic, bytes(data)


_FUZZ = {"deadline": None, "derandomize": True, "database": None,
         "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large]}


@settings(max_examples=2_000, **_FUZZ)
@given(hostile())
def test_two_thousand_hostile_batches_never_crash_and_are_all_accounted_for(case):
    """The default tier's share of the fuzzing below: 2,000 derandomized cases of the same strategy."""
    _one_hostile_batch(case)


@pytest.mark.slow  # the full tier only; 10,000 cases take ~30 s
@settings(max_examples=10_000, **_FUZZ)
@given(hostile())
def test_ten_thousand_hostile_batches_never_crash_and_are_all_accounted_for(case):
    _one_hostile_batch(case)


def _one_hostile_batch(case: tuple) -> None:
    signed_rx, key, topic, payload = case
    bus = MemoryBus()
    rx = Link(MemoryTransport(bus), "r1", 2, TABLE, signing_key=KEY if signed_rx else None)
    rx.subscribe("picket/t/nbr/idx/*", faulty=True)
    st0 = rx.decode_stats
    before = (st0.frames_ok, st0.rejected, rx.unknown_sender + sum(rx.wrong_key.values()))
    bus.publish(topic, payload)
    arrivals = []
    while (a := rx.recv(0.0)) is not None:
        arrivals.append(a)
    arrivals += rx.advance(10_000, (0.0, 0.0))  # frames of future ticks, judged once the receiver is there
    ok = rx.decode_stats.frames_ok - before[0]
    bad = rx.decode_stats.rejected - before[1]
    unknown = rx.unknown_sender + sum(rx.wrong_key.values()) - before[2]
    if payload:
        assert ok + bad >= 1  # the decoder put it somewhere
    accounted = sum(len(a.delivered) + a.dropped + a.held for a in arrivals)
    if unknown:  # from outside the swarm, or on a key its sender does not own: reaches no one
        assert not arrivals and accounted == 0
    else:
        assert accounted == ok  # every good frame: delivered, dropped or held — counted per sender
    for a in arrivals:
        assert a.sender in TABLE.values()
    if signed_rx and key != KEY:  # unsigned or signed with another key: nothing gets through
        assert accounted == 0 and ok == 0


def test_atheris_coverage_guided_fuzzing_of_decoder_and_link(tmp_path):
    """20,000 libFuzzer inputs (atheris, fixed seed) grown from a corpus of real batches; the
    harness (tests/comms/fuzz_atheris.py) fails on any exception or unaccounted batch."""
    import re
    import subprocess
    import sys
    from pathlib import Path

    pytest.importorskip("atheris")
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    n = 0
    for sysid in (2, 3, 7, 200):
        for key in (None, KEY, OTHER):
            for kinds in ([0], [1], [2], [3], [4], [0, 2, 3], [5]):
                for head in (0, 1, 2, 3, 6, 7):
                    (corpus / f"seed{n}").write_bytes(bytes([head]) + _frames(sysid, kinds, 3, key))
                    n += 1
    harness = Path(__file__).with_name("fuzz_atheris.py")
    p = subprocess.run([sys.executable, str(harness), str(corpus), "-runs=20000", "-seed=1",
                        "-max_len=2048", "-rss_limit_mb=2048"],
                       capture_output=True, text=True, timeout=300, start_new_session=True)
    assert p.returncode == 0, p.stderr[-3000:]
    m = re.search(r"Done (\d+) runs", p.stderr)
    assert m and int(m.group(1)) >= 20000, p.stderr[-2000:]


# ---- hostile scenario and experiment files: one clear error (ConfigError), never a crash

_SC_DIR = Path(__file__).resolve().parents[2] / "scenarios"
_SCENARIO_TEXTS = sorted(p.read_text() for p in _SC_DIR.glob("*.toml"))
_VALUES = ["nan", "inf", "-inf", "1e400", "-1", "0", "1e308", '"x"', "[]", "{}", "true", "[[1, 2], 3]",
           '"' + "a" * 300 + '"', "99999999999999999999"]


@st.composite
def hostile_scenario(draw):
    text = draw(st.sampled_from(_SCENARIO_TEXTS))
    lines = text.splitlines()
    how = draw(st.sampled_from(["value", "value", "value", "drop", "dup", "truncate", "bytes", "key"]))
    if how == "value":  # an assignment gets a hostile value
        idx = [i for i, ln in enumerate(lines) if "=" in ln and not ln.lstrip().startswith("#")]
        if idx:
            i = draw(st.sampled_from(idx))
            lines[i] = lines[i].split("=", 1)[0] + "= " + draw(st.sampled_from(_VALUES))
    elif how == "drop" and lines:
        del lines[draw(st.integers(0, len(lines) - 1))]
    elif how == "dup" and lines:
        i = draw(st.integers(0, len(lines) - 1))
        lines.insert(i, lines[i])
    elif how == "key" and lines:
        lines.insert(draw(st.integers(0, len(lines))), draw(st.sampled_from(["unknown_key = 1", "[nowhere]",
                                                                              "[[intruders]]", "[robots]"])))
    data = "\n".join(lines).encode()
    if how == "truncate":
        data = data[:draw(st.integers(0, len(data)))]
    elif how == "bytes":
        b = bytearray(data)
        for _ in range(draw(st.integers(1, 8))):
            if b:
                b[draw(st.integers(0, len(b) - 1))] = draw(st.integers(0, 255))
        data = bytes(b)
    return data


@settings(max_examples=2000, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(hostile_scenario())
def test_a_hostile_scenario_file_gives_a_config_error_and_nothing_else(tmp_path_factory, data):
    from launch_scripts.run.launcher import validate_file
    from picket.config import ConfigError
    from picket.scenarios.load import resolve

    p = tmp_path_factory.getbasetemp() / "hostile.toml"
    p.write_bytes(data)
    try:
        sc = validate_file(p)
        resolve(sc, None, _SC_DIR)
    except ConfigError as e:
        assert str(e) and "\n" not in str(e)  # one line, naming the field


_EXP_DIR = _SC_DIR.parent / "experiments"
_EXPERIMENT_TEXTS = sorted(p.read_text().replace('"../scenarios/', f'"{_SC_DIR}/')
                           for p in _EXP_DIR.glob("*.toml"))


@st.composite
def hostile_experiment(draw):
    lines = draw(st.sampled_from(_EXPERIMENT_TEXTS)).splitlines()
    idx = [i for i, ln in enumerate(lines) if "=" in ln and not ln.lstrip().startswith("#")]
    i = draw(st.sampled_from(idx))
    lines[i] = lines[i].split("=", 1)[0] + "= " + draw(st.sampled_from(_VALUES + ['"../nowhere.toml"', "[nan]"]))
    data = "\n".join(lines).encode()
    if draw(st.booleans()):
        data = data[:draw(st.integers(0, len(data)))]
    return data


@settings(max_examples=400, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(hostile_experiment())
def test_a_hostile_experiment_file_gives_a_config_error_and_nothing_else(tmp_path_factory, data):
    from launch_scripts.sweep import read_experiment
    from picket.config import ConfigError

    p = tmp_path_factory.getbasetemp() / "hostile_experiment.toml"
    p.write_bytes(data)
    try:
        read_experiment(p)
    except ConfigError as e:
        assert str(e) and "\n" not in str(e)


@functools.cache
def _valid_mutants(k: int, seed: int = 19) -> list[tuple[str, str]]:
    """``k`` mutants of the shipped scenarios (one assignment given a hostile value, as in
    hostile_scenario) that ``validate`` accepts: (what changed, text). A fixed pseudo-random walk,
    so the sample is the same on every machine."""
    import random
    import tomllib

    from launch_scripts.run.launcher import validate_table
    from picket.config import ConfigError

    rnd, out, tries = random.Random(seed), [], 0
    while len(out) < k and tries < 5000:
        tries += 1
        text = rnd.choice(_SCENARIO_TEXTS)
        lines = text.splitlines()
        idx = [i for i, ln in enumerate(lines) if "=" in ln and not ln.lstrip().startswith("#")
               and ln.split("=", 1)[0].strip() not in ("plugin", "name", "description")]
        i = rnd.choice(idx)
        lines[i] = lines[i].split("=", 1)[0] + "= " + rnd.choice(_VALUES)
        mutant = "\n".join(lines)
        try:
            data = tomllib.loads(mutant)
            for it in data.get("intruders", []):
                if it.get("plugin"):
                    it["plugin"] = str(_SC_DIR / it["plugin"])
            validate_table(data)
        except (ConfigError, tomllib.TOMLDecodeError, ValueError, TypeError, KeyError, AttributeError):
            continue
        out.append((lines[i].strip(), mutant))
    return out


@pytest.mark.parametrize("k", [0, pytest.param(1, marks=pytest.mark.slow), pytest.param(2, marks=pytest.mark.slow)])
def test_a_hostile_scenario_that_validates_also_runs_or_fails_in_one_line(cli, tmp_path, k):
    """Issue #19: ``validate`` saying ok is a promise about ``picket run``. A sample of the mutants
    the fuzzer makes that validate is run as real processes (capped by --timeout): each ends with a
    summary (finished, failed or timed out) or exit 2 in one line; never a traceback, never a
    process left behind."""
    from conftest import wait_gone

    what, text = _valid_mutants(3)[k]
    (tmp_path / "plugins").symlink_to(_SC_DIR / "plugins")
    sc = tmp_path / "mutant.toml"
    sc.write_text(text)
    out = tmp_path / "runs"
    r = cli.run("run", str(sc), "--out", str(out), "--no-telemetry", "--timeout", "20", timeout=150)
    assert "Traceback" not in r.stderr, (what, r.stderr[-2000:])
    if r.returncode == 2:
        assert len([ln for ln in r.stderr.splitlines() if ln.strip()]) == 1, (what, r.stderr)
    else:
        assert r.returncode in (0, 1), (what, r.returncode, r.stderr[-2000:])
        s = json.loads(next(out.glob("*/summary.json")).read_text())
        assert s["status"] in ("finished", "failed", "timeout", "policy_errors"), (what, s["status"])
    assert wait_gone(str(tmp_path), 10) == []
