"""The picket CLI as Rerun's and a shell's users expect it: --version, completion, --save,
--router (and the deprecated --connect), a reused --run-id, progress lines, and live viewing
that never hangs: no display, a viewer address nobody listens on, and --serve's web viewer."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest
from conftest import PICKET, ROOT, SCENARIOS, load_summary, only_run_dir, wait_gone

from comms import telemetry

#: a run of at least 3 s of wall time (paced at real time): long enough for progress lines
PACED = (SCENARIOS / "eps_straight.toml").read_text() + "\n[runtime]\nreal_time = 1.0\n"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_version_and_completion(cli):
    r = cli.run("--version", timeout=30)
    assert r.returncode == 0 and re.match(r"picket \S+ \(rerun-sdk 0\.41\.0, eclipse-zenoh ", r.stdout), r.stdout
    r = cli.run("completion", "bash", timeout=30)
    assert r.returncode == 0 and "complete" in r.stdout and "picket" in r.stdout
    out = cli.out / "comp.txt"
    env = {**os.environ, "_ARGCOMPLETE": "1", "COMP_LINE": "picket fault x ", "COMP_POINT": "15",
           "_ARGCOMPLETE_STDOUT_FILENAME": str(out)}
    p = subprocess.run(PICKET, cwd=ROOT, env=env, capture_output=True, timeout=30)
    assert p.returncode == 0, p.stderr
    words = set(re.split(r"[\x0b\s]+", out.read_text()))
    assert {"burst", "kill", "--wait", "--p-gb"} <= words, words


@pytest.mark.slow  # the full tier only; a reused run id: test_hardening
def test_save_router_progress_and_run_id_reuse(cli, tmp_path):
    sc = tmp_path / "paced.toml"
    sc.write_text(PACED)
    port = _free_port()
    router = cli.start("router", "--listen", f"tcp/127.0.0.1:{port}")
    out, save = tmp_path / "runs", tmp_path / "saved" / "copy.rrd"
    r = cli.run("run", str(sc), "--out", str(out), "--run-id", "one", "--save", str(save),
                "--router", f"tcp/127.0.0.1:{port}", timeout=120)
    assert r.returncode == 0, r.stderr
    assert telemetry.recording_ids(save) == ["one"] and telemetry.verify(save)[0]
    assert load_summary(out / "one")["status"] == "finished"
    ticks = [int(m) for m in re.findall(r"picket: tick (\d+)/400, t = [\d.]+ s simulated, [\d.]+x real time",
                                         r.stderr)]
    assert ticks and ticks == sorted(ticks), r.stderr  # about once a second, increasing
    again = cli.run("run", str(sc), "--out", str(out), "--run-id", "one", timeout=60)
    assert again.returncode == 2 and "Traceback" not in again.stderr, again.stderr
    assert again.stderr.strip().splitlines() == [
        f"picket: error: --run-id: 'one' is taken: {out / 'one'} exists (choose another id, or remove it)"]
    old = cli.run("run", str(SCENARIOS / "eps_straight.toml"), "--out", str(out), "--run-id", "two",
                  "--no-telemetry", "--connect", f"tcp/127.0.0.1:{port}", timeout=120)
    assert old.returncode == 0 and "--connect is deprecated" in old.stderr and "use --router" in old.stderr
    bad = cli.run("run", str(sc), "--out", str(out), "--save", str(tmp_path / "x.txt"), timeout=60)
    assert bad.returncode == 2 and "--save" in bad.stderr
    router.send_signal(signal.SIGTERM)
    router.wait(10)


def _mute_listener() -> tuple[socket.socket, int]:
    """A port that accepts connections and never answers (a frozen viewer, or not a viewer)."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(16)
    return s, s.getsockname()[1]


@pytest.mark.slow  # the full tier only; live streaming to a viewer: test_e2e.py
def test_live_viewing_never_hangs(cli, tmp_path):
    """No display, a viewer address nobody listens on, or one that accepts and stays silent: one
    line, and the run records to its file and ends in the time it takes without a viewer."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET")}
    mute, mport = _mute_listener()
    for extra, said in ((["--viewer"], "live viewing off: no display"),
                        (["--viewer-url", f"rerun+http://127.0.0.1:{_free_port()}/proxy"], "no viewer listens at"),
                        (["--viewer-url", f"rerun+http://127.0.0.1:{mport}/proxy"], "live viewing off: ")):
        out = tmp_path / f"{extra[0].strip('-')}{extra[-1][-12:-6].strip(':')}"
        t0 = time.monotonic()
        p = subprocess.run([*PICKET, "run", "eps_straight", "--out", str(out), *extra], cwd=ROOT, env=env,
                           capture_output=True, text=True, timeout=90, start_new_session=True)
        assert p.returncode == 0, p.stderr
        assert said in p.stderr and "the viewer stays open" not in p.stderr, p.stderr
        assert time.monotonic() - t0 < 60
        rec = only_run_dir(out) / "recording.rrd"
        assert telemetry.verify(rec)[0]
    mute.close()
    assert wait_gone(str(tmp_path), 10) == []


STUCK = """
import socket, sys, time
from comms.telemetry import Telemetry, exit_if_stuck
s = socket.socket(); s.bind(("127.0.0.1", 0)); s.listen(4)
url = f"rerun+http://127.0.0.1:{s.getsockname()[1]}/proxy"
t = Telemetry("stuck", "world", sys.argv[1], grpc_url=url, flush_timeout=1.0)
for k in range(300):
    t.set_tick(k, 0.1)
    t.text("events", "x" * 2000)
t0 = time.monotonic()
t.close()
print(f"closed in {time.monotonic() - t0:.1f} s, stuck {type(t).exit_now}", flush=True)
sys.exit(exit_if_stuck(3))
"""


def test_a_viewer_that_stops_reading_costs_seconds_not_the_run(tmp_path):
    """A viewer that accepts and never reads (past the start-up check: it froze mid-run): closing
    the stream waits at most its timeout, the file sink is complete, and the process ends."""
    part = tmp_path / "world.rrd"
    p = subprocess.run([sys.executable, "-c", STUCK, str(part)], cwd=ROOT, capture_output=True, text=True,
                       timeout=60, start_new_session=True)
    assert p.returncode == 3, p.stderr
    assert re.search(r"closed in \d\.\d s, stuck True", p.stdout), p.stdout
    # parts have no footer (comms/telemetry/core.py: its manifest grows per chunk); every event
    # is in the part, and the merged recording verifies
    assert telemetry.read_entities(part).get("/events") == 300
    telemetry.merge([part], tmp_path / "merged.rrd")
    assert telemetry.verify(tmp_path / "merged.rrd")[0]


def test_serve_prints_a_web_viewer_that_answers(cli, tmp_path):
    sc = tmp_path / "paced.toml"
    sc.write_text(PACED)
    p = cli.start("run", str(sc), "--out", str(tmp_path / "runs"), "--serve")
    url, deadline, lines = None, time.monotonic() + 90, []
    while time.monotonic() < deadline:  # stderr line by line, to the "serving" line
        ln = p.stderr.readline()
        if not ln:
            break
        lines.append(ln)
        if "serving the run at" in ln:
            url = ln.split(" at ", 1)[1].split(" until")[0]
            break
    assert url and url.startswith("http://127.0.0.1:"), lines
    assert any("web viewer at http://127.0.0.1:" in ln for ln in lines), lines
    with urllib.request.urlopen(url, timeout=10) as resp:
        assert resp.status == 200
    p.send_signal(signal.SIGINT)
    assert p.wait(30) == 0
    assert wait_gone(str(tmp_path), 10) == []
    assert telemetry.verify(only_run_dir(tmp_path / "runs") / "recording.rrd")[0]


def test_review_opens_runs_side_by_side(cli, tmp_path):
    out = tmp_path / "runs"
    for rid, extra in (("clean", ""), ("faulted", '\n[[faults]]\nkind = "drop"\np = 0.5\n')):
        sc = tmp_path / f"{rid}.toml"
        sc.write_text((SCENARIOS / "eps_straight.toml").read_text() + extra)
        assert cli.run("run", str(sc), "--out", str(out), "--run-id", rid, timeout=120).returncode == 0
    r = cli.run("review", "clean", str(out / "faulted"), "--out", str(out), "--print", timeout=30)
    assert r.returncode == 0, r.stderr
    cmd = r.stdout.split()
    assert cmd[-2:] == [str(out / "clean" / "recording.rrd"), str(out / "faulted" / "recording.rrd")]
    assert Path(cmd[0]).name == "rerun"
    r = cli.run("review", "nope", "--out", str(out), "--print", timeout=30)
    assert r.returncode == 2 and "no run 'nope'" in r.stderr
    r = cli.run("review", str(tmp_path), timeout=30)
    assert r.returncode == 2 and f"no recording in {tmp_path}" in r.stderr
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    p = subprocess.run([*PICKET, "review", str(out / "clean")], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=30)
    assert p.returncode == 2 and "no display" in p.stderr and "--web" in p.stderr


@pytest.mark.slow  # the full tier only; review of runs side by side stays in the default tier
def test_review_a_sweep_row_records_it_first(cli, tmp_path):
    exp = ROOT / "experiments" / "smoke.toml"
    r = cli.run("sweep", str(exp), "--out", str(tmp_path / "sw"), "--seeds", "1", "--engine", "inprocess",
                timeout=300)
    assert r.returncode == 0, r.stderr
    assert re.search(r"picket: sweep smoke: \d+/\d+ runs done, 0 failed", r.stderr), r.stderr  # off a terminal
    sd = only_run_dir(tmp_path / "sw")
    rid = next(ln.split(",")[0] for ln in (sd / "results.csv").read_text().splitlines()[1:])
    r = cli.run("review", str(sd), "--run", rid, "--print", timeout=300)
    assert r.returncode == 0, r.stderr
    assert "kept no recording; re-running it with recording on" in r.stderr
    rec = Path(r.stdout.split()[-1])
    assert rec.is_file() and telemetry.recording_ids(rec) == [rid]
    r2 = cli.run("review", str(sd), "--run", rid, "--print", timeout=60)  # the second time: no re-run
    assert r2.returncode == 0 and "re-running" not in r2.stderr and r2.stdout == r.stdout
