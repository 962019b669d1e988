"""Rows per minute of a sweep on the local pool and on Dask clusters, back to back (a benchmark).

    picket bench-sweep [EXPERIMENT] [--seeds 3] [--configs pool:2,local:2,local:1] [--out DIR]

Each configuration runs the experiment's rows from scratch into its own directory (a temporary one,
or under ``--out``): ``pool:N`` is the local warm-worker pool with N jobs (``picket sweep --jobs N``),
``local:N`` a Dask LocalCluster of N workers (``--cluster local:N``), ``tcp://…`` a running
scheduler. Per configuration it prints:

- ``start_s``: connecting to the cluster (starting it, for ``local:N``) and checking its workers;
- ``rows_per_min``: rows over the row phase's wall time (from the first row submitted to the last
  row written on the driver; the statistics afterwards are not timed, they are the same work);
- ``overhead_ms``: per row, the row phase's slot time not spent inside a run,
  ``(wall × slots − Σ run walls) / rows``, where slots is the rows that can run at once;
- ``same_table``: results.csv byte-identical to the first configuration's;
- ``task_ms`` (clusters): the cost of one task that does nothing through the same path (submit,
  the worker's version check, the result back), over 400 such tasks;
- ``packed_bytes``, ``unpack_ms``: a row's run directory as a worker sends it, and the driver's
  time to write it into place (mean over the rows).

With ``--out DIR`` the figures are also written to DIR/bench_sweep.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from launch_scripts import exits
from launch_scripts.run.outdir import help_text, out_file
from launch_scripts.sweep import remote
from launch_scripts.sweep.cluster import Cluster
from launch_scripts.sweep.experiment import read_experiment, tasks_of
from launch_scripts.sweep.runner import prepare, run_tasks, write_tables

OUT_NAME = "bench_sweep.json"
TRIVIAL = 400  # tasks that do nothing, to time the cluster path's per-task cost
DEFAULT = Path(__file__).resolve().parents[2] / "experiments" / "igd_table71.toml"


def _writes(sd: Path) -> dict[str, float]:
    """What the driver writes per row on a cluster: the packed run directory (bytes, mean) and
    the time to unpack it into place (ms, mean), over this sweep's run directories."""
    sizes, times = [], []
    with tempfile.TemporaryDirectory(prefix="picket-bench-unpack-") as td:
        for i, rd in enumerate(sorted(p for p in (sd / "runs").iterdir() if p.is_dir())):
            data = remote.pack(rd)
            t = time.perf_counter()
            remote.unpack(data, Path(td) / f"r{i}")
            times.append(time.perf_counter() - t)
            sizes.append(len(data))
    n = max(1, len(sizes))
    return {"packed_bytes": round(sum(sizes) / n), "unpack_ms": round(1000 * sum(times) / n, 2)}


def measure(path: Path, seeds: int, config: str, out: Path) -> dict[str, Any]:
    """One configuration's figures (module docstring), its sweep written under ``out``."""
    ld = read_experiment(path, seeds)
    sd = prepare(ld, out, False, None, ("csv",), None)
    tasks = tasks_of(ld)
    t0 = time.monotonic()
    cl, jobs = None, 1
    if config.startswith("pool:"):
        jobs = int(config[len("pool:"):])
    else:
        cl = Cluster(config)
    t1 = time.monotonic()
    extra: dict[str, Any] = {}
    try:
        rows, made = run_tasks(ld, sd, tasks, jobs, True, False, None, cl)
        t2 = time.monotonic()
        if cl is not None:
            t = time.perf_counter()
            cl.map(abs, list(range(TRIVIAL)))  # the cluster path's cost of one task that does nothing
            extra["task_ms"] = round(1000 * (time.perf_counter() - t) / TRIVIAL, 2)
    finally:
        if cl is not None:
            cl.close()
    write_tables(sd, ld, tasks, rows)
    wall = t2 - t1
    slots = max((sum(1 for e in made if e.started <= d.started < e.ended) for d in made), default=1)
    extra.update(_writes(sd))
    return {"config": config, "rows": len(made), "slots": slots, "start_s": round(t1 - t0, 2),
            "row_phase_s": round(wall, 2), "rows_per_min": round(60 * len(made) / wall, 2),
            "mean_run_s": round(sum(d.wall for d in made) / max(1, len(made)), 3),
            "overhead_ms": round(1000 * (wall * slots - sum(d.wall for d in made)) / max(1, len(made)), 1),
            "failed": sum(1 for r in rows.values() if r["status"] != "finished"), **extra,
            "table": (sd / "results.csv").read_text()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="picket bench-sweep", description=__doc__.splitlines()[0])
    ap.add_argument("experiment", nargs="?", default=str(DEFAULT))
    ap.add_argument("--seeds", type=int, default=3, help="seeds per point (the IGD table: 8 points)")
    ap.add_argument("--configs", default="pool:2,local:2,local:1")
    ap.add_argument("--out", default=None, help=help_text(OUT_NAME))
    a = ap.parse_args(argv)
    res: list[dict[str, Any]] = []
    first = None
    with tempfile.TemporaryDirectory(prefix="picket-bench-sweep-") as td:
        for i, config in enumerate(c.strip() for c in a.configs.split(",") if c.strip()):
            name = f"{i}_{config.replace(':', '_').replace('/', '_')}"
            m = measure(Path(a.experiment), a.seeds, config, Path(a.out or td) / name)
            table = m.pop("table")
            first = table if first is None else first
            m["same_table"] = table == first
            res.append(m)
            print(json.dumps(m), flush=True)
    figures = {"experiment": str(a.experiment), "seeds": a.seeds, "cores": os.cpu_count(), "configs": res}
    dest = out_file(a.out, OUT_NAME) if a.out else None
    if dest is not None:
        dest.write_text(json.dumps(figures, indent=1))
    return exits.OK if all(m["same_table"] and not m["failed"] for m in res) else exits.FAILED


if __name__ == "__main__":
    sys.exit(main())
