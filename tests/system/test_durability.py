"""Issue #19: outputs that survive a full disk, a second signal, a signal during the merge and a
killed launcher (``picket repair``). Real processes; the ``cli`` fixture kills every process group
a test starts, and each wait has a deadline."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from conftest import LONG, load_summary, only_run_dir, procs_mentioning, start_run, wait_gone

from comms import telemetry


def _whole_outputs(run_dir: Path) -> dict:
    """Every output of the run is whole: summary.json, each results/*.json and every line of
    events.jsonl parse; no temporary file or reserve is left. Returns the summary."""
    s = load_summary(run_dir)
    for p in (run_dir / "results").glob("*.json"):
        json.loads(p.read_text())
    for ln in (run_dir / "events.jsonl").read_text().splitlines():
        json.loads(ln)
    left = [p.name for p in run_dir.rglob("*") if p.name.endswith((".tmp", ".reserve")) or p.name == "run.key"]
    assert left == [], left
    return s


@pytest.fixture
def small_disk(tmp_path):
    """Mount points of tmpfs file systems of a given size, unmounted at the end (needs root)."""
    mounts: list[Path] = []

    def make(size: str) -> Path:
        m = tmp_path / f"disk{len(mounts)}"
        m.mkdir()
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(m)],
                           capture_output=True, text=True)
        if r.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
        mounts.append(m)
        return m

    yield make
    for m in mounts:
        subprocess.run(["umount", "-l", str(m)], capture_output=True)


def test_append_whole_never_leaves_half_a_line_on_a_full_disk(small_disk):
    from picket import runinfo

    d = small_disk("64k")
    fd = os.open(d / "events.jsonl", os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    line = (json.dumps({"type": "x", "pad": "p" * 700}) + "\n").encode()
    n = 0
    with pytest.raises(OSError) as e:
        while n < 1000:
            runinfo.append_whole(fd, line)
            n += 1
    os.close(fd)
    assert e.value.errno in runinfo.DISK_FULL and 0 < n < 1000
    data = (d / "events.jsonl").read_bytes()
    assert data == line * n  # the last, cut-short write was taken back


def test_reserved_space_takes_the_output_on_a_full_disk(small_disk):
    from picket import runinfo

    d = small_disk("64k")
    r = runinfo.reserve_path(d, "summary.json")
    assert runinfo.reserve(r, 16 * 1024)
    with pytest.raises(OSError):
        with open(d / "filler", "wb", buffering=0) as f:
            while True:
                f.write(b"x" * 4096)
    runinfo.release(r)
    runinfo.write_json_atomic(d / "summary.json", {"pad": "p" * 8000})
    assert json.loads((d / "summary.json").read_text())["pad"] == "p" * 8000
    assert not runinfo.reserve(d / "again", 32 * 1024, required=False) and not (d / "again").exists()


def test_a_merge_that_fails_on_a_full_disk_leaves_no_tmp(small_disk, tmp_path):
    """The parts are fine, the output disk is too small: the merge fails, its .tmp is removed."""
    import rerun as rr

    part = tmp_path / "p.rrd"
    rec = rr.RecordingStream("picket-test", recording_id="merge-full")
    rec.save(str(part))
    rng = __import__("numpy").random.default_rng(1)
    for t in range(200):  # random floats: a part that does not compress below the disk's size
        rec.set_time("tick", sequence=t)
        rec.log("x", rr.Points2D(rng.random((100, 2))))
    rec.flush()
    rec.disconnect()
    assert part.stat().st_size > 100_000
    d = small_disk("16k")
    with pytest.raises(RuntimeError):
        telemetry.merge([part], d / "recording.rrd")
    assert list(d.iterdir()) == []


@pytest.mark.slow  # the full tier only; the reserve and whole-line writes on a full disk stay in the default tier
@pytest.mark.parametrize("size", ["300k"])
def test_a_full_disk_ends_the_run_with_whole_outputs_and_one_line(cli, tmp_path, small_disk, size):
    """A disk too small for the run: the recording stops while 2 MiB are still free (rerun's writer
    stalls its process on a full disk), the trajectory then fills it and the run stops, exit 1
    with one line naming the full disk; events.jsonl has no half line, results and summary.json
    are whole (their space was held from the start), and no .tmp of a failed merge is left."""
    sc = tmp_path / "long.toml"
    sc.write_text(LONG.replace("real_time = 0.25", "real_time = 0.0").replace("duration = 60.0", "duration = 1200.0"))
    out = small_disk(size)
    r = cli.run("run", str(sc), "--out", str(out), timeout=300)
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr
    assert [ln for ln in r.stderr.splitlines() if "disk is full" in ln], r.stderr
    run_dir = only_run_dir(out)
    s = _whole_outputs(run_dir)
    assert s["status"] == "disk_full" and 0 < s["ticks"] < 24000, (s["status"], s["ticks"])
    assert "recording stopped: the disk is nearly full" in (run_dir / "logs" / "world.log").read_text()
    assert wait_gone(str(out), 5) == []


def _ticking(run_dir: Path, timeout: float = 30.0) -> None:
    """Wait until the world's progress file shows a tick past 0 (it is written about once a second)."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            if json.loads((run_dir / "progress.json").read_text())["tick"] > 0:
                return
        except (OSError, ValueError):
            pass
        assert time.monotonic() < deadline, "the run did not tick"
        time.sleep(0.05)


def _merging(run_dir: Path) -> bool:
    return any("rrd" in Path(f"/proc/{p}/cmdline").read_bytes().decode(errors="replace")
               for p in procs_mentioning(str(run_dir / "parts")))


@pytest.mark.slow  # the full tier only; a signal mid-run: test_reliability
def test_signals_during_the_shutdown_and_the_merge_do_not_abort_it(cli, tmp_path):
    """SIGINT stops the run; then SIGINT and SIGTERM every 20 ms until the launcher exits — while
    it stops the processes, writes the summary and merges the recording. The shutdown finishes:
    exit 130, no traceback, a verified recording, a whole summary, no merge left behind."""
    p, run_dir = start_run(cli, tmp_path, LONG)
    _ticking(run_dir)
    os.kill(p.pid, signal.SIGINT)
    during_merge = 0
    deadline = time.monotonic() + 60
    k = 0
    while p.poll() is None:
        assert time.monotonic() < deadline, "the launcher did not finish its shutdown"
        merging = _merging(run_dir)
        try:
            os.kill(p.pid, (signal.SIGINT, signal.SIGTERM)[k % 2])
        except ProcessLookupError:
            break
        during_merge += merging
        k += 1
        time.sleep(0.02)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 130, err
    assert "Traceback" not in err and "finishing them first" in err, err
    assert during_merge > 0, "no signal arrived while the recording was merged"
    s = _whole_outputs(run_dir)
    assert s["status"] == "interrupted" and s["ticks"] > 0
    ok, msg = telemetry.verify(run_dir / "recording.rrd")
    assert ok, msg
    assert wait_gone(str(tmp_path), 5) == []


def test_repair_completes_a_run_whose_launcher_was_killed(cli, tmp_path):
    """kill -9 of the launcher mid-run: its children stop (they die with it) and write their
    results; ``picket repair`` then rebuilds summary.json from them and events.jsonl, merges the
    recording parts and removes the key and the reserves the launcher left."""
    p, run_dir = start_run(cli, tmp_path, LONG)
    _ticking(run_dir)
    os.kill(p.pid, signal.SIGKILL)
    p.communicate(timeout=30)
    assert wait_gone(str(run_dir), 30) == []
    assert (run_dir / "run.key").exists() and not (run_dir / "summary.json").exists()
    r = cli.run("repair", str(run_dir), timeout=120)
    assert r.returncode == 0, r.stderr
    assert "repaired" in r.stderr
    s = _whole_outputs(run_dir)
    assert s["repaired"]["removed"] and "run.key" in s["repaired"]["removed"]
    assert s["recording"] == "recording.rrd"
    # the orphaned world's watchdog may end it before its results on a loaded machine: then the
    # summary says which results are missing instead of counting ticks
    assert (s["ticks"] or 0) > 0 or "world" in s["repaired"]["missing_results"], s["repaired"]
    ok, msg = telemetry.verify(run_dir / "recording.rrd")
    assert ok, msg
    assert cli.run("repair", str(tmp_path), timeout=30).returncode == 2  # not a run directory
