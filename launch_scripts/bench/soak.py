"""The soak benchmark: a long multi-process run with its memory watched.

    picket soak [--ticks 100000] [--robots 10] [--telemetry] [--out DIR]

It writes a 10-robot intercept scenario that lasts ``ticks`` ticks (dt = 0.05 s, one intruder
walking waypoints inside the region, so the run never ends early), runs it with ``picket run`` as
real processes, and samples the resident set size (VmRSS, /proc/<pid>/status) of every process of
the run (launcher, world, robots, intruder) once a second. Growth per process =
(mean RSS over the last 10 % of its samples) / (mean RSS over the samples from 10 % to 20 % of
the run) − 1: the first 10 % are warm-up (imports, Zenoh routing tables, caches). The target is
growth < 5 % for every process and for the sum. Prints a table and, with ``--out DIR``, writes the
JSON as ``DIR/soak.json`` (``DIR`` created if missing). A benchmark, not a test: it takes minutes.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from launch_scripts import exits
from launch_scripts.run.outdir import help_text, out_file

#: the file ``--out DIR`` writes: DIR/soak.json
OUT_NAME = "soak.json"

SCENARIO = """
name = "soak"
seed = 1
dt = 0.05
duration = {duration}
[curve]
kind = "segment"
points = [[0.0, 0.0], [40.0, 0.0]]
[region]
kind = "polygon"
vertices = [[0.0, 0.0], [40.0, 0.0], [40.0, 20.0], [0.0, 20.0]]
[robots]
n = {robots}
v_max = 3.0
eps = 0.5
[[intruders]]
policy = "waypoints"
v_max = 3.5
start = [20.0, 15.0]
params = {{ points = {points} }}
[runtime]
stop_when_done = false
"""


def _rss_kib(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def _node_of(pid: int, launcher: int) -> str | None:
    if pid == launcher:
        return "launcher"
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return None
    a = [x.decode(errors="replace") for x in argv]
    if "world" in a and "--run-dir" in a:
        return "world"
    if "--node" in a:
        return a[a.index("--node") + 1]
    return None


def _children(root: int) -> list[int]:
    """Every live descendant of ``root`` (from /proc/*/stat's ppid)."""
    parent: dict[int, int] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                st = (d / "stat").read_text()
                parent[int(d.name)] = int(st.rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                pass
    out, todo = [], [root]
    while todo:
        p = todo.pop()
        kids = [c for c, pp in parent.items() if pp == p]
        out += kids
        todo += kids
    return out


def growth(samples: list[int]) -> float | None:
    """RSS growth of one process: mean of the last 10 % of samples over the mean of 10–20 %, − 1."""
    n = len(samples)
    if n < 10:
        return None
    ref = samples[n // 10: max(n // 10 + 1, n // 5)]
    end = samples[n - max(1, n // 10):]
    return (sum(end) / len(end)) / (sum(ref) / len(ref)) - 1.0


def soak(ticks: int, robots: int, telemetry: bool, out: Path | None, period: float = 1.0) -> dict[str, Any]:
    dt = 0.05
    pts = [[4.0, 4.0], [36.0, 4.0], [36.0, 16.0], [4.0, 16.0]] * 300
    text = SCENARIO.format(duration=ticks * dt, robots=robots, points=json.dumps(pts))
    with tempfile.TemporaryDirectory(prefix="picket-soak-") as td:
        sc = Path(td) / "soak.toml"
        sc.write_text(text)
        argv = [sys.executable, "-m", "launch_scripts.cli", "run", str(sc), "--out", str(Path(td) / "runs")] \
            + ([] if telemetry else ["--no-telemetry"])
        t0 = time.monotonic()
        err_log = Path(td) / "stderr.log"  # a file, not a pipe: the run prints a progress line a
        # second, and a pipe nobody reads while the RSS is sampled fills (64 KiB: ~15 min) and
        # blocks the launcher
        p = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=open(err_log, "w"), text=True,
                             start_new_session=True)
        series: dict[str, list[int]] = {}
        totals: list[int] = []
        try:
            while p.poll() is None:
                pids = [p.pid] + _children(p.pid)
                tot = 0
                seen = {}
                for pid in pids:
                    node = _node_of(pid, p.pid)
                    kib = _rss_kib(pid) if node else None
                    if node and kib is not None:
                        seen[node] = kib
                        tot += kib
                if len(seen) >= robots + 3:  # every process is up
                    for k, v in seen.items():
                        series.setdefault(k, []).append(v)
                    totals.append(tot)
                time.sleep(period)
            p.wait()
            err = err_log.read_text(errors="replace")
        finally:
            if p.poll() is None:
                os.killpg(p.pid, 9)
                p.wait()
        wall = time.monotonic() - t0
        runs = list((Path(td) / "runs").glob("*/summary.json"))
        summ = json.loads(runs[0].read_text()) if runs else {}
    per = {k: {"start_kib": v[len(v) // 10] if v else None, "end_kib": v[-1] if v else None,
               "peak_kib": max(v) if v else None, "samples": len(v), "growth": growth(v)}
           for k, v in sorted(series.items())}
    res: dict[str, Any] = {
        "benchmark": "soak", "ticks_requested": ticks, "robots": robots, "telemetry": telemetry,
        "status": summ.get("status"), "ticks": summ.get("ticks"), "tick_rate_hz": summ.get("tick_rate_hz"),
        "wall_s": round(wall, 1), "sample_period_s": period, "samples": len(totals),
        "total_growth": growth(totals), "total_start_kib": totals[len(totals) // 10] if totals else None,
        "total_end_kib": totals[-1] if totals else None, "per_process": per,
        "max_process_growth": max((d["growth"] for d in per.values() if d["growth"] is not None), default=None),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "platform": platform.platform()},
        "exit_code": p.returncode, "stderr_tail": (err or "").strip().splitlines()[-3:],
    }
    res["target_met"] = (res["status"] == "finished" and res["max_process_growth"] is not None
                         and res["max_process_growth"] < 0.05 and (res["total_growth"] or 1) < 0.05)
    if out is not None:
        out.write_text(json.dumps(res, indent=1))
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="picket soak", description=__doc__.split("\n\n")[0])
    ap.add_argument("--ticks", type=int, default=100_000)
    ap.add_argument("--robots", type=int, default=10)
    ap.add_argument("--telemetry", action="store_true", help="record the run to Rerun too (large)")
    ap.add_argument("--period", type=float, default=1.0, help="RSS sampling period, s")
    ap.add_argument("--out", metavar="DIR", default=None, help=help_text(OUT_NAME))
    a = ap.parse_args(argv)
    r = soak(a.ticks, a.robots, a.telemetry, out_file(a.out, OUT_NAME), a.period)
    print(f"soak: {r['ticks']} ticks of {r['robots']} robots ({r['status']}), {r['wall_s']} s, "
          f"{r['tick_rate_hz'] or 0:.0f} ticks/s, {r['samples']} RSS samples every {r['sample_period_s']} s")
    print(f"{'process':10s} {'RSS@10% MiB':>12s} {'RSS end MiB':>12s} {'peak MiB':>9s} {'growth':>8s}")
    for k, d in r["per_process"].items():
        g = "–" if d["growth"] is None else f"{100 * d['growth']:+.2f} %"
        print(f"{k:10s} {d['start_kib'] / 1024:12.1f} {d['end_kib'] / 1024:12.1f} {d['peak_kib'] / 1024:9.1f} {g:>8s}")
    tg = "–" if r["total_growth"] is None else f"{100 * r['total_growth']:+.2f} %"
    print(f"{'all':10s} {r['total_start_kib'] / 1024 if r['total_start_kib'] else 0:12.1f} "
          f"{(r['total_end_kib'] or 0) / 1024:12.1f} {'':9s} {tg:>8s}")
    print(f"target (every process and the sum < +5 %): {'met' if r['target_met'] else 'NOT met'}")
    return exits.OK if r["status"] == "finished" else exits.FAILED


if __name__ == "__main__":
    sys.exit(main())
