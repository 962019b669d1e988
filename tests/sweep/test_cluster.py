"""Sweeps and searches on a Dask distributed cluster (launch_scripts/sweep/cluster.py): the same
table as the local pool, rows retried when their worker is killed, failed after two deaths, a
resumed sweep with or without the cluster, rows placed by the procs they ask for, a worker of
another build refused, an address where nothing listens refused at once."""

from __future__ import annotations

import csv
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
from conftest import ROOT, wait_gone

from launch_scripts.sweep import remote
from launch_scripts.sweep.cluster import KILLED_REASON, PROCS_PER_CORE, demand, parse
from launch_scripts.sweep.rows import RowSpec
from picket.config import ConfigError

SMOKE = ROOT / "experiments" / "smoke.toml"
#: rows of ~1.8 s (in-process, 1200 ticks, the mission not stopped when done): long enough to
#: kill a worker mid-row
LONG = ["--engine", "inprocess", "--seeds", "4", "--set", "duration=60", "--set", "runtime.stop_when_done=false"]


def _table(sd: Path) -> str:
    return (sd / "results.csv").read_text()


def _env(tmp_path: Path, **extra: str) -> dict[str, str]:
    """The sweep's environment: its workers' scratch directories under tmp_path (so the test's
    clean-up finds every process of theirs by name)."""
    return dict(os.environ, TMPDIR=str(tmp_path), **extra)


def test_address_parsing_and_row_demand_are_exact():
    assert parse("local:3") == ("local", 3) and parse("tcp://10.0.0.2:8786") == ("tcp", ("10.0.0.2", 8786))
    for bad in ("local:0", "local:x", "tcp://host", "tcp://:8786", "udp://h:1", "h:8786", "tcp://h:70000"):
        with pytest.raises(ConfigError, match="--cluster"):
            parse(bad)
    ip, pr = RowSpec("intercept", "inprocess", 60.0), RowSpec("intercept", "processes", 60.0)
    assert demand(ip, 9, 16) == PROCS_PER_CORE
    assert demand(pr, 4, 16) == 6  # world + launcher + 4 robots and intruders
    assert demand(pr, 40, 16) == 16  # more than any worker offers: it runs alone on the largest
    assert demand(pr, 4, 0) == 6  # no worker declares procs: asked for as is (and not sent)


def test_a_packed_run_directory_unpacks_atomically_and_hostile_members_are_refused(tmp_path):
    import io
    import tarfile

    src = tmp_path / "src"
    (src / "sub").mkdir(parents=True)
    (src / "summary.json").write_text('{"status": "finished"}')
    (src / "sub" / "x.txt").write_bytes(b"\0\1")
    runs = tmp_path / "runs"
    runs.mkdir()
    (runs / "r1").mkdir()
    (runs / "r1" / "stale").write_text("old")
    remote.unpack(remote.pack(src), runs / "r1")
    assert sorted(p.name for p in (runs / "r1").rglob("*")) == ["sub", "summary.json", "x.txt"]
    assert (runs / "r1" / "sub" / "x.txt").read_bytes() == b"\0\1"
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as tf:
        info = tarfile.TarInfo("../escape")
        info.size = 1
        tf.addfile(info, io.BytesIO(b"x"))
    with pytest.raises(tarfile.TarError):
        remote.unpack(buf.getvalue(), runs / "r2")
    assert not (tmp_path / "escape").exists() and not (runs / "r2").exists()
    assert [p.name for p in runs.iterdir()] == ["r1"]  # nothing half-written left beside it


def _running(driver: int, run_id: str | None, exclude: set[str]) -> tuple[int, str] | None:
    """(worker pid, run id) of a row running under the driver's workers, or None. A row is a
    child forked by a zygote (its command line is the zygote's), its stderr in its run directory."""
    try:
        kids = psutil.Process(driver).children(recursive=True)
    except psutil.NoSuchProcess:
        return None
    live = set()
    for k in kids:
        try:
            if k.status() != psutil.STATUS_ZOMBIE:
                live.add(k.pid)
        except psutil.NoSuchProcess:  # ended since it was listed
            pass
    for p in kids:
        try:
            zygote = p.parent()
            worker = zygote.parent()  # the Dask worker; once it is killed, its zygote's parent is another
            if "launch_scripts.run.zygote" not in " ".join(zygote.cmdline()) or worker is None \
                    or worker.pid not in live:
                continue  # not a run, or the dying run of a worker already killed
            rid = Path(os.readlink(f"/proc/{p.pid}/fd/2")).parent.name  # .../runs/<run id>/engine.stderr
            if (run_id is None or rid == run_id) and rid not in exclude:
                return worker.pid, rid
        except (psutil.NoSuchProcess, psutil.AccessDenied, OSError, AttributeError):
            continue
    return None


def _wait_running(driver: subprocess.Popen, run_id: str | None = None, exclude: set[str] = frozenset(),
                  timeout: float = 60.0, root: int | None = None) -> tuple[int, str]:
    """(worker pid, run id) of a row running under ``root`` (default: the driver's own workers)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert driver.poll() is None, driver.communicate()[1]
        hit = _running(root or driver.pid, run_id, set(exclude))
        if hit:
            return hit
        time.sleep(0.02)
    raise AssertionError(f"no row {run_id or ''} started on a worker within {timeout} s")


@pytest.mark.slow  # the full tier only; the cluster's pure parts and its refusals stay in the default tier
def test_local2_gives_the_local_table_retries_a_killed_row_and_fails_one_killed_twice(cli, tmp_path):
    base = ["sweep", str(SMOKE), *LONG]
    r = cli.run(*base, "--out", str(tmp_path / "pool"), "--jobs", "2", timeout=300)
    assert r.returncode == 0, r.stderr
    clean = _table(tmp_path / "pool" / "smoke")
    out = tmp_path / "cl"
    p = cli.start(*base, "--out", str(out), "--cluster", "local:2", env=_env(tmp_path, PICKET_PROGRESS_EVERY="0.5"))
    w1, twice = _wait_running(p)
    os.kill(w1, signal.SIGKILL)  # its row is run again elsewhere ...
    w2, _ = _wait_running(p, twice)
    os.kill(w2, signal.SIGKILL)  # ... and its second worker dies too: the row is failed
    w3, once = _wait_running(p, exclude={twice})
    os.kill(w3, signal.SIGKILL)  # another row's worker, once: that row is retried and finishes
    _, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    assert "picket: cluster local:2: 2 workers" in err and "dashboard http://127.0.0.1:" in err
    assert "rows per worker:" in err
    rows = list(csv.DictReader(open(out / "smoke" / "results.csv")))
    want = list(csv.DictReader(clean.splitlines()))
    assert [x["run_id"] for x in rows] == [x["run_id"] for x in want]  # every row once, in task order
    bad = [x for x in rows if x["status"] != "finished"]
    assert [(x["run_id"], x["reason"]) for x in bad] == [(twice, KILLED_REASON)]
    assert [x for x in rows if x["run_id"] != twice] == [x for x in want if x["run_id"] != twice]
    assert any(x["run_id"] == once and x["status"] == "finished" for x in rows)
    # resumed without --cluster: only the failed row runs, and the table is the clean one, byte for byte
    r = cli.run(*base, "--out", str(out), "--jobs", "2", timeout=300)
    assert r.returncode == 0, r.stderr
    assert _table(out / "smoke") == clean
    assert (out / "smoke" / "stats.csv").read_text() == (tmp_path / "pool" / "smoke" / "stats.csv").read_text()
    timed = list(csv.DictReader(open(out / "smoke" / "timings.csv")))
    assert [x["run_id"] for x in timed] == [twice]
    assert wait_gone(str(tmp_path), 10) == []


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_address_where_nothing_listens_is_one_line_and_exit_2_at_once(cli, tmp_path):
    t0 = time.monotonic()
    r = cli.run("sweep", str(SMOKE), "--out", str(tmp_path / "o"), "--cluster", f"tcp://127.0.0.1:{_free_port()}",
                timeout=60)
    assert r.returncode == 2 and time.monotonic() - t0 < 10
    assert r.stderr.strip().count("\n") == 0 and "no Dask scheduler at tcp://127.0.0.1:" in r.stderr, r.stderr
    assert not (tmp_path / "o").exists()
    r = cli.run("falsify", str(ROOT / "scenarios" / "eps_straight.toml"), "--over", "robots.start",
                "--cluster", "local:zero", "--out", str(tmp_path / "f"), timeout=60)
    assert r.returncode == 2 and "--cluster: local:N wants" in r.stderr and r.stderr.strip().count("\n") == 0


def _wait_rows(p: subprocess.Popen, csv_path: Path, n: int, timeout: float = 120.0) -> None:
    """Until the driver has written n rows (results.csv is rewritten atomically after each)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert p.poll() is None, p.communicate()[1]
        if csv_path.is_file() and len(list(csv.DictReader(open(csv_path)))) >= n:
            return
        time.sleep(0.02)
    raise AssertionError(f"fewer than {n} rows in {csv_path} after {timeout} s")


def _wait_no_runs(worker: int, timeout: float = 30.0) -> None:
    """Until no run is forked under the worker (its warm workers idle)."""
    def runs() -> bool:
        for c in psutil.Process(worker).children(recursive=True):
            try:
                if "launch_scripts.run.zygote" in " ".join(c.cmdline()) and c.children():
                    return True
            except psutil.NoSuchProcess:  # ended since it was listed
                continue
        return False

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not runs():
            return
        time.sleep(0.02)
    raise AssertionError("a row kept running on the worker after the driver's Ctrl-C")


class _Dask:
    """A scheduler and workers as separate processes (``dask scheduler``, ``dask worker``), on
    127.0.0.1, each in its own process group; ``close`` kills them all."""

    def __init__(self, tmp_path: Path):
        self.tmp, self.procs = tmp_path, []
        self.port = _free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self._start(["scheduler", "--host", "127.0.0.1", "--port", str(self.port), "--no-dashboard"],
                    DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES="0")
        deadline = time.monotonic() + 60
        while True:  # the scheduler is up when it accepts a connection
            try:
                socket.create_connection(("127.0.0.1", self.port), timeout=1).close()
                break
            except OSError:
                assert time.monotonic() < deadline and self.procs[0].poll() is None, "the scheduler did not start"
                time.sleep(0.05)

    def _start(self, args: list[str], **env: str) -> subprocess.Popen:
        log = open(self.tmp / f"dask-{len(self.procs)}.log", "wb")
        p = subprocess.Popen([str(Path(sys.executable).with_name("dask")), *args], stdout=log, stderr=subprocess.STDOUT,
                             start_new_session=True,
                             env=dict(os.environ, TMPDIR=str(self.tmp), **env))
        self.procs.append(p)
        return p

    def worker(self, nthreads: int, procs: int, **env: str) -> None:
        self._start(["worker", self.address, "--host", "127.0.0.1", "--nthreads", str(nthreads),
                     "--resources", f"procs={procs}", "--no-dashboard", "--name", f"w{len(self.procs)}"], **env)

    def wait_workers(self, n: int) -> None:
        from distributed import Client

        with Client(self.address, timeout=30) as c:
            c.wait_for_workers(n, timeout=60)

    def close(self) -> None:
        for p in self.procs:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            p.wait(10)


@pytest.fixture
def dask_cluster(tmp_path):
    d = _Dask(tmp_path)
    yield d
    d.close()


@pytest.mark.slow  # the full tier only; a local:2 cluster's table in the default tier
def test_a_running_scheduler_resumes_after_ctrl_c_places_rows_by_procs_and_refuses_another_build(cli, tmp_path,
                                                                                                 dask_cluster):
    d = dask_cluster
    d.worker(nthreads=3, procs=2 * PROCS_PER_CORE)  # three threads, two cores' worth: two rows at once
    d.wait_workers(1)
    base = ["sweep", str(SMOKE), "--engine", "inprocess", "--seeds", "4", "--set", "duration=30",
            "--set", "runtime.stop_when_done=false"]
    r = cli.run(*base, "--out", str(tmp_path / "pool"), "--jobs", "2", timeout=300)
    assert r.returncode == 0, r.stderr
    # Ctrl-C stops the rows running on the worker: rows of ~36 s are gone within 10 s
    p = cli.start(*base[:-3], "duration=1200", *base[-2:], "--out", str(tmp_path / "long"), "--cluster", d.address,
                  env=_env(tmp_path))
    _, first = _wait_running(p, root=d.procs[1].pid)
    _wait_running(p, exclude={first}, root=d.procs[1].pid)  # two rows at once
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130 and "interrupted" in err, err
    _wait_no_runs(d.procs[1].pid, timeout=10)
    # interrupted, then resumed on the cluster: the local pool's table
    out = tmp_path / "cl"
    p = cli.start(*base, "--out", str(out), "--cluster", d.address, env=_env(tmp_path))
    _wait_rows(p, out / "smoke" / "results.csv", 3)
    p.send_signal(signal.SIGINT)  # Ctrl-C: the rows running on the worker are stopped too
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130 and "interrupted" in err, err
    _wait_no_runs(d.procs[1].pid)
    r = cli.run(*base, "--out", str(out), "--cluster", d.address, env=_env(tmp_path), timeout=300)
    assert r.returncode == 0, r.stderr
    assert "note:" not in r.stderr  # the scheduler leaves retries to the driver
    assert _table(out / "smoke") == _table(tmp_path / "pool" / "smoke")
    t = [(float(x["started"]), float(x["ended"])) for x in csv.DictReader(open(out / "smoke" / "timings.csv"))]
    at_once = max(sum(1 for s, e in t if s <= s0 < e) for s0, _ in t)
    assert at_once == 2, t
    # a processes row runs `picket run` on the worker: the in-process row's digest
    r = cli.run("sweep", str(SMOKE), "--seeds", "1", "--out", str(tmp_path / "pr"), "--cluster", d.address,
                env=_env(tmp_path), timeout=300)
    assert r.returncode == 0, r.stderr
    r = cli.run("sweep", str(SMOKE), "--seeds", "1", "--engine", "inprocess", "--out", str(tmp_path / "ip"),
                timeout=300)
    pr = {(x["point"], x["seed"]): x for x in csv.DictReader(open(tmp_path / "pr" / "smoke" / "results.csv"))}
    ip = {(x["point"], x["seed"]): x for x in csv.DictReader(open(tmp_path / "ip" / "smoke" / "results.csv"))}
    assert pr.keys() == ip.keys() and all(pr[k]["engine"] == "processes" for k in pr)
    assert all(pr[k]["digest"] == ip[k]["digest"] and pr[k]["status"] == "finished" for k in pr)
    assert (tmp_path / "pr" / "smoke" / "runs" / pr[next(iter(pr))]["run_id"] / "summary.json").is_file()
    # a worker of another build joins: the driver refuses to run, in one line
    d.worker(nthreads=1, procs=PROCS_PER_CORE, **{remote.BUILD_OVERRIDE_ENV: "0.0.0+other"})
    d.wait_workers(2)
    r = cli.run(*base, "--out", str(tmp_path / "mm"), "--cluster", d.address, env=_env(tmp_path), timeout=120)
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().count("\n") == 0 and "runs picket 0.0.0+other" in r.stderr, r.stderr
    assert not (tmp_path / "mm").exists()
    d.close()
    assert wait_gone(str(tmp_path), 10) == []  # the workers' warm workers and runs went with them


@pytest.mark.parametrize("system,header",
                         [("slurm", "#SBATCH --cpus-per-task=32"), ("pbs", "#PBS -l select=1:ncpus=32")])
def test_the_hpc_example_asks_the_batch_system_for_workers_with_their_procs(system, header):
    r = subprocess.run([sys.executable, str(ROOT / "docs" / "examples" / "hpc_cluster.py"), "--system", system,
                        "--cores", "32", "--dry-run", "--host", "127.0.0.1"], cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert header in r.stdout and "export TMPDIR=" in r.stdout
    assert f"{sys.executable} -m distributed.cli.dask_worker tcp://127.0.0.1:" in r.stdout
    assert "--nthreads 32 " in r.stdout and f"--resources procs={32 * PROCS_PER_CORE}" in r.stdout
