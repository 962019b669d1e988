"""The benchmark suite: every figure from one invocation on this machine.

    picket bench [--sizes 5,10,30,100] [--ticks 400] [--repeat 3] [--igd-seeds 100] [--no-igd]
                 [--no-rerun] [--json] [--out DIR]

1. **Comms floor** — the Zenoh round trip between two processes through a loopback router and
   MAVLink encode/decode µs per frame (``launch_scripts/bench/bench_comms.py``).
2. **Lock-step scale** — ``--repeat`` runs per N (each N's figures are its median run's) of the
   intercept scenario (Ch. 3–4: one robot per 4 m of a straight boundary,
   a 16-m deep region, one intruder walking waypoints so the run never ends early) at fixed
   density for each N: ``picket run`` as real processes (world + N robots + 1 intruder),
   telemetry off, dt = 0.05 s, ``--ticks`` ticks. Per N: ticks/s of the lock-step loop (the
   world's, start-up excluded), the real-time factor (ticks/s · dt), tick time / round trip,
   MAVLink frames and Zenoh batches sent and frames received per tick (every node's link
   counters), CPU ms per tick of each kind of process (getrusage of each process, the launcher's
   including the Zenoh router's threads), the peak RSS of each process (ru_maxrss) and of the
   whole run (the sum of VmRSS of every process, sampled every 0.2 s). The growth exponent of
   frames per tick against N is the least-squares slope of log(frames/tick) on log N. Each run is
   followed by its **null-protocol floor** (launch_scripts/bench/floor.py, comms/floor.py): the same
   processes, router, session config and lease exchanging bare payloads with no MAVLink, law or
   physics; ``tick / floor`` and ``CPU / floor`` are the median runs' ratios.
3. **Rerun** — the N = 10 run again with telemetry on (every process logs to its part file,
   merged into one recording): the overhead on the tick rate, and the recording's bytes per
   robot-tick.
4. **IGD table** — the wall time of ``picket sweep experiments/igd_table71.toml --jobs 2``
   (Table 7.1: IGD against sweeping, 8 grid points × ``--igd-seeds`` seeds, in-process engine).

Prints a table and, with ``--out DIR``, writes the JSON as ``DIR/bench.json`` (``DIR`` created if
missing; ``picket bench --out docs/results`` reproduces docs/results/bench.json). A benchmark, not a
test: minutes.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from launch_scripts import exits
from launch_scripts.bench import bench_comms
from launch_scripts.bench.soak import _children, _rss_kib
from launch_scripts.run.outdir import help_text, out_file
from launch_scripts.sweep import sweep
from picket.proc import end_group

DT = 0.05
#: the file ``--out DIR`` writes: DIR/bench.json
OUT_NAME = "bench.json"
SPACING = 4.0  # m of boundary per robot: fixed density

SCENARIO = """
name = "bench_n{n}"
seed = 1
dt = {dt}
duration = {duration}
[curve]
kind = "segment"
points = [[0.0, 0.0], [{L}, 0.0]]
[region]
kind = "polygon"
vertices = [[0.0, 0.0], [{L}, 0.0], [{L}, 16.0], [0.0, 16.0]]
[robots]
n = {n}
v_max = 3.0
eps = 0.5
[[intruders]]
policy = "waypoints"
v_max = 3.5
start = [{xs}, 12.0]
params = {{ points = {points} }}
[runtime]
stop_when_done = false
startup_timeout = {startup}
command_deadline = 30.0
neighbour_deadline = 30.0
lease = {lease}
"""

#: issue #22: ratios to the null-protocol floor measured in the same invocation, not absolutes
TARGETS = {"tick_over_floor_at_10": 1.5, "tick_over_floor_at_30": 1.5, "rtf_at_100": 1.0,
           "rerun_overhead": 0.15, "igd_table_s": 300.0}
#: targets met from above (the rest are bounds from below)
AT_LEAST = ("rtf_at_100",)


def scenario_text(n: int, ticks: int) -> str:
    """The fixed-density intercept scenario for ``n`` robots lasting ``ticks`` ticks."""
    L = SPACING * n
    pts = [[2.0, 4.0], [L - 2.0, 12.0], [L - 2.0, 4.0], [2.0, 12.0]] * 50
    return SCENARIO.format(n=n, dt=DT, duration=round(ticks * DT, 6), L=L, xs=L / 2,
                           points=json.dumps(pts), startup=max(60.0, 3.0 * n),
                           # 100 processes starting on 2 cores starve some for over a second: with
                           # the default 1-s lease the world's token lapsed and the robots left
                           lease=lease_of(n))


class _RssSampler(threading.Thread):
    """Samples the sum of VmRSS over a process tree every ``period`` s; keeps the peak."""

    def __init__(self, root: int, period: float = 0.2):
        super().__init__(daemon=True)
        self.root, self.period = root, period
        self.peak_kib = 0
        self.peak_procs = 0
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.is_set():
            pids = [self.root] + _children(self.root)
            tot = sum(v for v in (_rss_kib(p) for p in pids) if v)
            if tot > self.peak_kib:
                self.peak_kib, self.peak_procs = tot, len(pids)
            self.stop.wait(self.period)


def _kind(node: str) -> str:
    return node if node in ("launcher", "world") else ("robot" if node.startswith("r") else "intruder")


def run_scale(n: int, ticks: int, telemetry: bool, workdir: Path) -> dict[str, Any]:
    """One multi-process run of the fixed-density scenario; its figures."""
    d = workdir / f"n{n}{'_tel' if telemetry else ''}"
    d.mkdir(parents=True)
    sc = d / "scenario.toml"
    sc.write_text(scenario_text(n, ticks))
    argv = [sys.executable, "-m", "launch_scripts.cli", "run", str(sc), "--out", str(d / "runs")]
    if not telemetry:
        argv.append("--no-telemetry")
    t0 = time.monotonic()
    p = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    sampler = _RssSampler(p.pid)
    sampler.start()
    try:
        _, err = p.communicate(timeout=1800)
    finally:
        sampler.stop.set()
        if p.poll() is None:
            os.killpg(p.pid, 9)
            p.wait()
        end_group(p.pid)  # a child that outlived the run: bench returns only once it is gone
    wall = time.monotonic() - t0
    run_dirs = list((d / "runs").glob("*/summary.json"))
    if not run_dirs or p.returncode != exits.OK:
        raise RuntimeError(f"bench run N={n} failed (exit {p.returncode}): {(err or '').strip()[-400:]}")
    run_dir = run_dirs[0].parent
    s = json.loads(run_dirs[0].read_text())
    world = json.loads((run_dir / "results" / "world.json").read_text())
    t_ticks = s["ticks"]
    sent = batches = received = 0
    for f in (run_dir / "results").glob("*.json"):
        if f.name in ("trajectory.json",):
            continue
        r = json.loads(f.read_text())
        lk = r.get("link") or {}
        sent += sum((lk.get("published") or {}).values())
        batches += lk.get("batches_sent", 0)
        received += (lk.get("decode") or {}).get("frames_ok", 0)
    cpu: dict[str, list[float]] = {}
    rss: dict[str, int] = {}
    starts = {"world": world["timing"].get("cpu_start_s") or 0.0,
              "launcher": ((s.get("usage") or {}).get("launcher") or {}).get("cpu_start_s") or 0.0,
              **{k: (v or {}).get("cpu_start_s") or 0.0 for k, v in (s.get("agents") or {}).items()}}
    for node, u in (s.get("usage") or {}).items():
        if not u:
            continue
        k = _kind(node)
        # the lock-step's CPU: the start-up's (imports, sessions) taken off; the launcher's from the
        # moment its children were spawned (its router's threads)
        cpu.setdefault(k, []).append(u["cpu_s"] - starts.get(node, 0.0))
        rss[node] = u["maxrss_kib"]
    loop_s = world["timing"]["loop_s"]
    rate = t_ticks / loop_s
    rec = run_dir / "recording.rrd"
    out = {
        "n": n, "telemetry": telemetry, "ticks": t_ticks, "processes": n + 2, "wall_s": round(wall, 2),
        "startup_s": round(world["timing"]["startup_s"], 2), "loop_s": round(loop_s, 3),
        "ticks_per_s": round(rate, 2), "tick_ms": round(1e3 / rate, 3), "rtf": round(rate * DT, 3),
        # frames sent/received and batches (Zenoh puts) per tick, start-up handshake included
        "frames_sent_per_tick": round(sent / t_ticks, 2), "frames_received_per_tick": round(received / t_ticks, 2),
        "batches_per_tick": round(batches / t_ticks, 2),
        # CPU per tick of each kind of process in the lock-step (start-up excluded; the launcher's
        # from the spawn of its children on: the Zenoh router's threads, the supervision loop)
        "cpu_ms_per_tick": {k: round(1e3 * sum(v) / t_ticks, 3) for k, v in sorted(cpu.items())},
        "cpu_ms_per_tick_per_robot": round(1e3 * sum(cpu.get("robot", [0])) / max(1, n) / t_ticks, 3),
        "peak_rss_kib": {"launcher": rss.get("launcher"), "world": rss.get("world"),
                         "robot_max": max((v for k, v in rss.items() if k.startswith("r")), default=None),
                         "intruder": rss.get("x1")},
        "peak_rss_run_kib": sampler.peak_kib,
        "recording_bytes": rec.stat().st_size if rec.exists() else None,
        "digest": s.get("trajectory_digest"),
        # what makes a run's trajectory differ from its repeats': a robot lost (its liveliness
        # lapsed) or a command later than runtime.command_deadline — both timing, under overload
        "lost": sorted(s.get("lost") or {}),
        "missing_commands": s.get("missing_commands") or {},
    }
    if out["recording_bytes"]:
        out["recording_bytes_per_robot_tick"] = round(out["recording_bytes"] / (n * t_ticks), 1)
    return out


def lease_of(n: int) -> float:
    """s, the bench scenario's ``runtime.lease`` for ``n`` robots (and so the floor's)."""
    return max(1.0, n / 25)


def run_floor(n: int, ticks: int, workdir: Path) -> dict[str, Any]:
    """One null-protocol run (launch_scripts/bench/floor.py) with the bench run's process count, router,
    session config and lease; its figures."""
    d = workdir / f"floor_n{n}"
    argv = [sys.executable, "-m", "launch_scripts.bench.floor", str(n), str(ticks), "--out", str(d),
            "--lease", str(lease_of(n))]
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        out, err = p.communicate(timeout=900)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, 9)
            p.wait()
        end_group(p.pid)  # a floor node that outlived the floor's parent
    if p.returncode != exits.OK:
        raise RuntimeError(f"floor run N={n} failed (exit {p.returncode}): {(err or '').strip()[-400:]}")
    return json.loads(out.strip().splitlines()[-1])


def growth_exponent(ns: list[int], ys: list[float]) -> float | None:
    """Least-squares slope of log y on log n (the exponent of y ∝ n^k)."""
    pts = [(math.log(n), math.log(y)) for n, y in zip(ns, ys) if y > 0]
    if len(pts) < 2:
        return None
    mx = sum(x for x, _ in pts) / len(pts)
    my = sum(y for _, y in pts) / len(pts)
    sxx = sum((x - mx) ** 2 for x, _ in pts)
    return sum((x - mx) * (y - my) for x, y in pts) / sxx if sxx else None


def igd_table(seeds: int, jobs: int, workdir: Path) -> dict[str, Any]:
    exp = Path(__file__).resolve().parents[2] / "experiments" / "igd_table71.toml"
    t0 = time.monotonic()
    sd = sweep(exp, out=workdir / "igd", jobs=jobs, quiet=True, seeds=seeds)
    wall = time.monotonic() - t0
    rows = list(csv.DictReader(open(sd / "results.csv", newline="")))
    out = {"experiment": "igd_table71", "seeds": seeds, "jobs": jobs, "runs": len(rows),
           "finished": sum(r["status"] == "finished" for r in rows),
           "wall_s": round(wall, 1), "s_per_run": round(wall * jobs / max(1, len(rows)), 3)}
    # the table kept in docs/results: every run of this sweep must give the same trajectory digest
    ref = exp.parent.parent / "docs" / "results" / "igd_table71_results.csv"
    if ref.exists():  # rows matched by point and seed (a run id names its resolved scenario)
        want = {(r["point"], r["seed"]): r["digest"] for r in csv.DictReader(open(ref, newline=""))}
        common = [r for r in rows if (r["point"], r["seed"]) in want]
        out["compared_with_docs_results"] = len(common)
        out["same_digest_as_docs_results"] = sum(r["digest"] == want[(r["point"], r["seed"])] for r in common)
    return out


def _median_run(label: str, repeat: int, run: Any, log: Any) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """``run(k)`` for k < ``repeat``: the median run by tick rate, and every run by tick rate."""
    runs = []
    for k in range(repeat):
        print(f"{label}, run {k + 1}/{repeat} …", file=log, flush=True)
        runs.append(run(k))
    return _median(runs)


def _scale_pair(n: int, ticks: int, repeat: int, w: Path, log: Any) -> dict[str, Any]:
    """``repeat`` picket runs of N robots, each followed by a null-protocol floor run (so both
    see the machine in the same state): picket's median run by tick rate, carrying the floor's
    median run (``floor``) and the ratios."""
    pk, fl = [], []
    for k in range(repeat):
        print(f"lock-step, N = {n}, run {k + 1}/{repeat}, then its null-protocol floor …", file=log, flush=True)
        pk.append(run_scale(n, ticks, False, w / f"rep{k}"))
        fl.append(run_floor(n, ticks, w / f"rep{k}"))
    (r, runs), (f, fruns) = _median(pk), _median(fl)
    r["ticks_per_s_runs"] = [x["ticks_per_s"] for x in runs]
    r["same_digest_all_runs"] = len({x["digest"] for x in runs}) == 1
    r["runs"] = [{k: x[k] for k in ("ticks_per_s", "digest", "lost", "missing_commands")} for x in runs]
    f["ticks_per_s_runs"] = [x["ticks_per_s"] for x in fruns]
    r["floor"] = f
    r["tick_over_floor"] = round(r["tick_ms"] / f["tick_ms"], 3)
    r["cpu_over_floor"] = round(sum(r["cpu_ms_per_tick"].values()) / sum(f["cpu_ms_per_tick"].values()), 3)
    return r


def _median(runs: list[dict[str, Any]]) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The median run by tick rate, and every run by tick rate."""
    runs = sorted(runs, key=lambda x: x["ticks_per_s"])
    return runs[len(runs) // 2], runs


def bench(sizes: list[int], ticks: int, igd_seeds: int, jobs: int, pings: int, frames: int,
          do_igd: bool, do_rerun: bool, repeat: int = 3, log: Any = sys.stderr) -> dict[str, Any]:
    res: dict[str, Any] = {
        "benchmark": "picket bench", "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                    "platform": platform.platform(), "processor": platform.processor() or platform.machine()},
        "dt": DT, "ticks": ticks, "repeat": repeat, "targets": TARGETS,
    }
    print("comms floor …", file=log, flush=True)
    res["comms"] = {**bench_comms._rtt(pings), **bench_comms._frame_costs(frames)}
    rtt_ms = res["comms"]["rtt_p50_us"] / 1e3
    with tempfile.TemporaryDirectory(prefix="picket-bench-") as td:
        w = Path(td)
        scale = []
        for n in sizes:
            r = _scale_pair(n, ticks, repeat, w, log)
            r["tick_over_rtt"] = round(r["tick_ms"] / rtt_ms, 2)
            scale.append(r)
        res["scale"] = scale
        ns = [r["n"] for r in scale]
        res["growth_exponent"] = {
            "frames_sent": growth_exponent(ns, [r["frames_sent_per_tick"] for r in scale]),
            "frames_received": growth_exponent(ns, [r["frames_received_per_tick"] for r in scale]),
            "batches": growth_exponent(ns, [r["batches_per_tick"] for r in scale]),
            "cpu_per_tick": growth_exponent(ns, [sum(r["cpu_ms_per_tick"].values()) for r in scale]),
        }
        if do_rerun:
            n_r = 10 if 10 in sizes else sizes[0]
            on, ons = _median_run(f"Rerun on, N = {n_r}", repeat,  # medians against medians
                                  lambda k: run_scale(n_r, ticks, True, w / f"rerun{k}"), log)
            off = next(r for r in scale if r["n"] == n_r)
            res["rerun"] = {"n": n_r, "ticks_per_s_off": off["ticks_per_s"], "ticks_per_s_on": on["ticks_per_s"],
                            "overhead": round(off["ticks_per_s"] / on["ticks_per_s"] - 1.0, 4),
                            "recording_bytes": on["recording_bytes"],
                            "recording_bytes_per_robot_tick": on.get("recording_bytes_per_robot_tick"),
                            "ticks_per_s_on_runs": [x["ticks_per_s"] for x in ons],
                            "ticks_per_s_off_runs": off.get("ticks_per_s_runs"),
                            "peak_rss_run_kib": on["peak_rss_run_kib"],
                            "same_digest": all(x["digest"] == off["digest"] for x in ons),
                            "cpu_ms_per_tick": on["cpu_ms_per_tick"]}
        if do_igd:
            print(f"IGD table, {igd_seeds} seeds, --jobs {jobs} …", file=log, flush=True)
            res["igd_table"] = igd_table(igd_seeds, jobs, w)
    res["verdict"] = verdict(res)
    return res


def verdict(res: dict[str, Any]) -> dict[str, Any]:
    """Each target: the measured figure and met / missed (None when not measured in this run)."""
    by_n = {r["n"]: r for r in res.get("scale", [])}
    v: dict[str, Any] = {}
    v["tick_over_floor_at_10"] = by_n[10]["tick_over_floor"] if 10 in by_n else None
    v["tick_over_floor_at_30"] = by_n[30]["tick_over_floor"] if 30 in by_n else None
    v["rtf_at_100"] = by_n[100]["rtf"] if 100 in by_n else None
    v["rerun_overhead"] = res.get("rerun", {}).get("overhead")
    v["igd_table_s"] = res.get("igd_table", {}).get("wall_s")
    out = {}
    for k, x in v.items():
        t = TARGETS[k]
        met = None if x is None else (x >= t if k in AT_LEAST else x <= t)
        out[k] = {"measured": x, "target": t, "met": met}
    return out


def print_table(res: dict[str, Any], f: Any = sys.stdout) -> None:
    c = res["comms"]
    m = res["machine"]
    print(f"machine: {m['cpus']} cpus, {m['platform']}, Python {m['python']}", file=f)
    print(f"comms floor: Zenoh round trip p50 {c['rtt_p50_us']:.0f} µs (p90 {c['rtt_p90_us']:.0f}, "
          f"p99 {c['rtt_p99_us']:.0f}); NEIGHBOUR_STATE signed encode {c['encode_signed_us']:.1f} µs, "
          f"decode {c['decode_signed_us']:.1f} µs", file=f)
    hdr = (f"{'N':>4} {'procs':>5} {'ticks/s':>8} {'RTF':>6} {'tick ms':>8} {'/floor':>7} {'frames/tick':>11} "
           f"{'recv/tick':>9} {'puts/tick':>9} {'CPU ms/tick':>11} {'robot CPU':>9} {'world CPU':>9} "
           f"{'launcher CPU':>12} {'RSS/robot':>9} {'RSS run':>8} {'start s':>7}  ticks/s of each run")
    print(hdr, file=f)
    for r in res["scale"]:
        cp = r["cpu_ms_per_tick"]
        print(f"{r['n']:>4} {r['processes']:>5} {r['ticks_per_s']:>8.1f} {r['rtf']:>6.2f} {r['tick_ms']:>8.2f} "
              f"{r['tick_over_floor']:>7.2f} {r['frames_sent_per_tick']:>11.1f} {r['frames_received_per_tick']:>9.1f} "
              f"{r['batches_per_tick']:>9.1f} {sum(cp.values()):>11.2f} {r['cpu_ms_per_tick_per_robot']:>9.3f} "
              f"{cp.get('world', 0):>9.3f} {cp.get('launcher', 0):>12.3f} "
              f"{(r['peak_rss_kib']['robot_max'] or 0) / 1024:>7.1f}Mi {r['peak_rss_run_kib'] / 1024:>6.0f}Mi "
              f"{r['startup_s']:>7.1f}  {'/'.join(f'{x:.0f}' for x in r.get('ticks_per_s_runs', []))}", file=f)
    print_floor(res, f)
    for r in res["scale"]:
        if not r.get("same_digest_all_runs", True):
            why = "; ".join(f"{x['ticks_per_s']:.0f} ticks/s: digest {(x['digest'] or '')[:8]}, "
                            f"lost {x['lost'] or 'none'}, commands missing {sum(x['missing_commands'].values())}"
                            for x in r.get("runs", []))
            print(f"N = {r['n']}: the runs' trajectories differ ({why})", file=f)
    g = res["growth_exponent"]
    fmt: Callable[[float | None], str] = lambda x: "–" if x is None else f"{x:.2f}"  # noqa: E731
    print(f"growth exponents vs N: frames sent {fmt(g['frames_sent'])}, received {fmt(g['frames_received'])}, "
          f"puts {fmt(g['batches'])}, CPU per tick {fmt(g['cpu_per_tick'])}", file=f)
    if "rerun" in res:
        r = res["rerun"]
        print(f"Rerun at N = {r['n']}: {r['ticks_per_s_off']:.1f} → {r['ticks_per_s_on']:.1f} ticks/s "
              f"(overhead {100 * r['overhead']:+.1f} %), recording {r['recording_bytes'] / 1e6:.2f} MB = "
              f"{r['recording_bytes_per_robot_tick']:.0f} B per robot-tick", file=f)
    if "igd_table" in res:
        t = res["igd_table"]
        print(f"IGD table (igd_table71, {t['runs']} runs, --jobs {t['jobs']}): {t['wall_s']:.0f} s "
              f"({t['s_per_run']:.2f} s per run per worker); trajectory digests equal to "
              f"docs/results/igd_table71_results.csv: {t.get('same_digest_as_docs_results')} of "
              f"{t.get('compared_with_docs_results')}", file=f)
    print("targets:", file=f)
    for k, d in res["verdict"].items():
        m = "not measured" if d["met"] is None else ("met" if d["met"] else "MISSED")
        print(f"  {k:22s} measured {d['measured']!s:>10}  target {d['target']:>6}  {m}", file=f)


def print_floor(res: dict[str, Any], f: Any = sys.stdout) -> None:
    """Per N: picket against its null-protocol floor (tick and CPU ms per tick by process kind)."""
    kinds = ("robot", "world", "launcher", "intruder")
    print("against the null-protocol floor (same processes, router, sessions and lease; median runs):", file=f)
    print(f"{'N':>4} {'floor t/s':>9} {'picket t/s':>10} {'tick/floor':>10} {'CPU/floor':>9}  "
          + "  ".join(f"{k + ' CPU ms/tick':>24}" for k in kinds) + "  floor ticks/s of each run", file=f)
    for r in res["scale"]:
        fl = r["floor"]
        cells = "  ".join(f"{fl['cpu_ms_per_tick'].get(k, 0):>10.3f} → {r['cpu_ms_per_tick'].get(k, 0):>11.3f}"
                          for k in kinds)
        print(f"{r['n']:>4} {fl['ticks_per_s']:>9.1f} {r['ticks_per_s']:>10.1f} {r['tick_over_floor']:>10.2f} "
              f"{r['cpu_over_floor']:>9.2f}  {cells}  {'/'.join(f'{x:.0f}' for x in fl['ticks_per_s_runs'])}", file=f)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="picket bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="5,10,30,100", help="robot counts N (comma list)")
    ap.add_argument("--ticks", type=int, default=400, help="ticks per lock-step run")
    ap.add_argument("--repeat", type=int, default=3,
                    help="runs per N; the figures of each N are those of its median run (by tick rate)")
    ap.add_argument("--igd-seeds", type=int, default=100)
    ap.add_argument("--jobs", type=int, default=2, help="workers of the IGD table's sweep")
    ap.add_argument("--no-igd", action="store_true", help="skip the IGD table")
    ap.add_argument("--no-rerun", action="store_true", help="skip the Rerun on/off run")
    ap.add_argument("--pings", type=int, default=2000)
    ap.add_argument("--frames", type=int, default=20000)
    ap.add_argument("--out", metavar="DIR", default=None, help=help_text(OUT_NAME))
    ap.add_argument("--json", action="store_true", help="print the JSON on stdout instead of the table")
    a = ap.parse_args(argv)
    out = out_file(a.out, OUT_NAME)
    try:
        sizes = sorted({int(x) for x in a.sizes.split(",") if x.strip()})
    except ValueError:
        print(f"picket bench: error: --sizes must be a comma list of integers, not {a.sizes!r}", file=sys.stderr)
        return exits.BAD_INPUT
    if not sizes or min(sizes) < 3 or a.ticks < 1 or a.repeat < 1:
        print("picket bench: error: --sizes must be >= 3 (k = 1 < N/2), --ticks and --repeat >= 1", file=sys.stderr)
        return exits.BAD_INPUT
    res = bench(sizes, a.ticks, a.igd_seeds, a.jobs, a.pings, a.frames, not a.no_igd, not a.no_rerun, a.repeat)
    if a.json:
        print(json.dumps(res, indent=1))
    else:
        print_table(res)
    if out is not None:
        out.write_text(json.dumps(res, indent=1))
    return exits.OK


if __name__ == "__main__":
    sys.exit(main())
