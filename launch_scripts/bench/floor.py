"""The null-protocol floor of a lock-step run, with the launcher's topology (comms/floor.py).

    python -m launch_scripts.bench.floor N TICKS --out DIR [--lease S]

This process plays the launcher: it opens the run's Zenoh router on a free loopback port with
the launcher's own function (launch_scripts/run/router.py) and lease, and starts the world, N robots
and one intruder as child processes, clients of that router — the process count of ``picket
run`` on the bench scenario. Writes ``DIR/floor.json``: ticks/s of the world's loop, and CPU per
tick of each kind of process (the launcher's from the spawn of its children on: the router's
threads). Used by ``picket bench``; a benchmark, not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from launch_scripts import exits
from launch_scripts.run import router
from picket.proc import usage

OUT_NAME = "floor.json"


def _spawn(argv: list[str], log: Path) -> subprocess.Popen[bytes]:
    with open(log, "wb") as lf:
        return subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=lf, stderr=subprocess.STDOUT)


def run(n: int, ticks: int, out: Path, lease_s: float, timeout: float = 600.0) -> dict[str, Any]:
    """One floor run of ``n`` robots for ``ticks`` ticks; its figures (also in ``out/floor.json``)."""
    out.mkdir(parents=True, exist_ok=True)
    rid = f"floor{os.getpid()}"
    lease_ms = int(round(lease_s * 1000))
    rsession, endpoints, _ = router.open_router((), (), {}, lease_ms, out)
    ep = json.dumps(endpoints)
    names = [f"r{i}" for i in range(1, n + 1)] + ["x1"]
    base = [sys.executable, "-m", "comms.floor"]
    common = ["--run-id", rid, "--endpoints", ep, "--out", str(out)]
    cpu_spawn = usage()["cpu_s"]
    kids: dict[str, subprocess.Popen[bytes]] = {}
    try:  # a failed spawn too ends the children already started
        kids["world"] = _spawn(base + ["world", *common, "--names", ",".join(names), "--ticks", str(ticks),
                                       "--deadline", str(max(60.0, 3.0 * n))], out / "world.log")
        for i, nm in enumerate(names, start=1):
            idx = i if nm.startswith("r") else 0
            kids[nm] = _spawn(base + ["node", *common, "--name", nm, "--index", str(idx), "--n", str(n)],
                              out / f"{nm}.log")
        end = time.monotonic() + timeout
        for nm, p in kids.items():
            p.wait(timeout=max(1.0, end - time.monotonic()))
            if p.returncode != 0:
                raise RuntimeError(f"floor: {nm} exited {p.returncode}: {(out / f'{nm}.log').read_text()[-300:]}")
    finally:
        for p in kids.values():
            if p.poll() is None:
                p.send_signal(signal.SIGKILL)
                p.wait()
        cpu_launcher = usage()["cpu_s"] - cpu_spawn
        router.close(rsession, None)
    return _figures(n, ticks, out, cpu_launcher)


def _figures(n: int, ticks: int, out: Path, cpu_launcher: float) -> dict[str, Any]:
    per = {f.stem: json.loads(f.read_text()) for f in out.glob("*.json") if f.name != OUT_NAME}
    cpu: dict[str, float] = {"launcher": cpu_launcher}
    for nm, r in per.items():
        k = "robot" if nm.startswith("r") else "intruder" if nm.startswith("x") else nm
        cpu[k] = cpu.get(k, 0.0) + r["cpu_s"]
    rate = ticks / per["world"]["loop_s"]
    res = {"n": n, "ticks": ticks, "processes": n + 2, "ticks_per_s": round(rate, 2),
           "tick_ms": round(1e3 / rate, 3),
           "cpu_ms_per_tick": {k: round(1e3 * v / ticks, 3) for k, v in sorted(cpu.items())},
           "cpu_ms_per_tick_per_robot": round(1e3 * cpu.get("robot", 0.0) / n / ticks, 3)}
    (out / OUT_NAME).write_text(json.dumps(res, indent=1))
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m launch_scripts.bench.floor", description=__doc__.split("\n\n")[0])
    ap.add_argument("n", type=int)
    ap.add_argument("ticks", type=int)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--lease", type=float, default=1.0, help="s, the sessions' lease (the scenario's runtime.lease)")
    a = ap.parse_args(argv)
    print(json.dumps(run(a.n, a.ticks, a.out, a.lease)))
    return exits.OK


if __name__ == "__main__":
    sys.exit(main())
