"""Running a sweep: every task once, resumable, each row the run it claims to be.

Layout of ``<out>/<name>/``::

    manifest.json      the experiment as given, every override, the engine, picket's build,
                       the command line, the points and their scenario files
    experiment.toml    the experiment file as given
    cfg/<key>.json     each point's resolved scenario (``--set`` applied; dt factors too)
    runs/<run_id>/     each run's directory, with identity.json once it finished
    results.csv        a row per run of the table (dt factor 1), in task order, this
                       configuration's rows only; results.parquet with ``--format parquet``
    dt_results.csv     the rows at dt/f (``dt_factors``)
    recorded/<run_id>/ a recorded re-run (``--record`` of in-process rows, ``--record-when``)
    recordings.csv     each recorded re-run and whether its digest equals its row's
    timings.csv        wall time of every run made by this invocation
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import threading
import time
from collections import Counter
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from launch_scripts.sweep import table as T
from launch_scripts.sweep.cluster import connected
from launch_scripts.sweep.display import progress
from launch_scripts.sweep.experiment import Loaded, Task, build_id, dialect_id, read_experiment, tasks_of
from launch_scripts.sweep.report import write_stats
from launch_scripts.sweep.rerun import record_rows
from launch_scripts.sweep.rows import Done, RowSpec, run_task
from launch_scripts.sweep.select import Selector
from launch_scripts.sweep.workers import Stop, Zygotes
from picket.config import to_dict
from picket.runinfo import write_json_atomic, write_text_atomic
from picket.versions import stack as versions

#: timings.csv: each run this invocation made, its wall time (s), the worker that ran it ("" here)
#: and when (epoch s)
TIMINGS = ["run_id", "wall_s", "worker", "started", "ended"]


def prepare(ld: Loaded, out: str | Path, record: bool, record_when: str | None, formats: tuple[str, ...],
            argv: list[str] | None) -> Path:
    """Make the sweep directory: the scenario files, the experiment as given, the manifest."""
    sd = Path(out) / ld.ex.name
    (sd / "cfg").mkdir(parents=True, exist_ok=True)
    (sd / "runs").mkdir(exist_ok=True)
    for part in (sd / "runs").glob(".in-*"):  # a run directory a killed driver was unpacking
        shutil.rmtree(part, ignore_errors=True)
    for t in tasks_of(ld):
        c = sd / "cfg" / f"{t.cfg_key}.json"
        if not c.exists():
            write_text_atomic(c, json.dumps(t.cfg(ld), indent=1, sort_keys=True))
    write_text_atomic(sd / "experiment.toml", ld.text)
    write_json_atomic(sd / "manifest.json", {
        "experiment": str(ld.path.resolve()), "experiment_text": ld.text, "effective": to_dict(ld.ex),
        "sets": ld.sets, "seeds": ld.seeds_override, "engine": ld.ex.engine, "engine_override": ld.engine_override,
        "kind": ld.kind, "picket": build_id(), "dialect": dialect_id(), "versions": versions(),
        "command": list(argv) if argv is not None else None, "cwd": os.getcwd(),
        "record": record, "record_when": record_when, "formats": list(formats),
        "points": [{"point": p, "cfg": f"cfg/{k}.json", "cfg_key": k} for p, k in ld.point_cfg]})
    return sd


class LocalPool:
    """The rows on this host: ``jobs`` threads, each with a warm worker for in-process rows
    (launch_scripts/sweep/cluster.py: ``ClusterRows`` is the same three calls on a cluster)."""

    def __init__(self, spec: RowSpec, sd: Path, jobs: int):
        self.spec, self.sd = spec, sd
        self.procs: dict[int, Any] = {}
        self.stopping = threading.Event()
        self.interrupted = False
        self.pool = ThreadPoolExecutor(max_workers=max(1, jobs))
        self.zygotes = Zygotes(sd) if spec.engine == "inprocess" else None
        self.futs: dict[Any, Task] = {}

    def _one(self, t: Task) -> Done:
        t0 = time.time()
        row, wall = run_task(t, self.spec, self.sd, self.procs, self.stopping, self.zygotes)
        return Done(t, row, wall, "", t0 if wall >= 0 else 0.0, time.time() if wall >= 0 else 0.0)

    def run(self, tasks: list[Task]) -> Iterator[Done]:
        self.futs = {self.pool.submit(self._one, t): t for t in tasks}
        for f in as_completed(self.futs):
            try:
                yield f.result()
            except Stop:
                self.interrupted = True

    def stop(self) -> None:
        """Ctrl-C: nothing new starts, and every running run's group gets SIGINT."""
        self.stopping.set()
        for f in self.futs:
            f.cancel()
        for p in list(self.procs.values()):
            try:
                os.killpg(p.pid, signal.SIGINT)
            except ProcessLookupError:
                pass

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)
        if self.zygotes is not None:
            self.zygotes.close()


def run_tasks(ld: Loaded, sd: Path, tasks: list[Task], jobs: int, quiet: bool, record: bool,
              on_row: Any = None, cluster: Any = None) -> tuple[dict[int, dict[str, Any]], list[Done]]:
    """Run ``tasks`` on ``jobs`` threads here, or on ``cluster`` (launch_scripts/sweep/cluster.py).
    Rows by task index, and the runs made (each a :class:`Done`). ``on_row(rows)`` after each row
    (the table on disk). Raises KeyboardInterrupt after Ctrl-C, with every running run stopped."""
    spec = RowSpec.of(ld, record)
    rows: dict[int, dict[str, Any]] = {}
    made: list[Done] = []
    ex = LocalPool(spec, sd, jobs) if cluster is None else cluster.rows(spec, sd)
    interrupted = False
    with progress(ld.ex.name, len(tasks), quiet) as prog:
        try:
            for d in ex.run(tasks):
                rows[d.task.index] = d.row
                if d.wall >= 0:
                    made.append(d)
                prog.update(len(rows), sum(1 for r in rows.values() if r["status"] != "finished"),
                            Counter(d.worker for d in made if d.worker))
                if on_row is not None:
                    on_row(rows)
        except KeyboardInterrupt:
            interrupted = True
        except BaseException:
            ex.stop()
            raise
        finally:
            if interrupted or ex.interrupted:
                ex.stop()
            ex.close()
    if interrupted or ex.interrupted:
        raise KeyboardInterrupt
    return rows, made


def write_tables(sd: Path, ld: Loaded, tasks: list[Task], rows: dict[int, dict[str, Any]],
                 formats: tuple[str, ...] = ("csv",)) -> None:
    """results.csv (dt factor 1) and dt_results.csv (the others), in task order."""
    cols = T.columns(ld.kind)
    main = [rows[t.index] for t in tasks if t.index in rows and t.dt_factor == 1]
    T.write_csv(sd / "results.csv", main, cols)
    if "parquet" in formats:
        T.write_parquet(sd / "results.parquet", main, cols)
    dt_rows = [{**rows[t.index], "dt_factor": t.dt_factor} for t in tasks if t.index in rows and t.dt_factor > 1]
    if dt_rows or ld.ex.dt_factors:
        T.write_csv(sd / "dt_results.csv", dt_rows, cols + ["dt_factor"])


def _record_asked(ex: Any, sets: dict[str, Any] | None) -> bool:
    """Whether every row records: ``--set telemetry.enabled=…`` (or ``--set telemetry={enabled=…}``)
    first, then the experiment's ``[base] telemetry.enabled``, then its ``telemetry`` key."""
    tables = [{"telemetry": {"enabled": v}} if k == "telemetry.enabled" else {k: v} for k, v in (sets or {}).items()]
    for t in [*reversed(tables), ex.base]:
        tel = t.get("telemetry") if isinstance(t, dict) else None
        if isinstance(tel, dict) and "enabled" in tel:
            return bool(tel["enabled"])
    return bool(ex.telemetry)


def sweep(path: str | Path, out: str | Path = "sweeps", jobs: int = 1, quiet: bool = False,
          seeds: int | None = None, sets: dict[str, Any] | None = None, engine: str | None = None,
          record: bool | None = None, record_when: str | None = None, formats: tuple[str, ...] = ("csv",),
          argv: list[str] | None = None, cluster: str | None = None) -> Path:
    """Run an experiment (resuming what an earlier run of the same configuration finished) and
    write its tables and statistics. ``record``: a recording of every row (default: the
    experiment's ``telemetry``, or ``--set telemetry.enabled``); ``record_when``: of the rows an
    expression selects (launch_scripts/sweep/select.py), re-run with recording after the table.
    ``cluster``: run the rows on a Dask cluster (launch_scripts/sweep/cluster.py: its address);
    the re-runs with recording run here."""
    ld = read_experiment(path, seeds, sets, engine)
    selector = Selector(record_when, ld.kind) if record_when else None
    if record is None:
        record = _record_asked(ld.ex, sets)
    with connected(cluster, quiet) as cl:
        sd = prepare(ld, out, record, record_when, formats, argv)
        tasks = tasks_of(ld)

        def on_row(rows: dict[int, dict[str, Any]]) -> None:
            write_tables(sd, ld, tasks, rows)

        rows, made = run_tasks(ld, sd, tasks, jobs, quiet, record, on_row, cl)
    write_tables(sd, ld, tasks, rows, formats)
    T.write_csv(sd / "timings.csv", [{"run_id": d.task.run_id, "wall_s": f"{d.wall:.3f}", "worker": d.worker,
                                      "started": f"{d.started:.3f}", "ended": f"{d.ended:.3f}"}
                                     for d in sorted(made, key=lambda d: d.task.index)], TIMINGS)
    main = [(t, rows[t.index]) for t in tasks if t.dt_factor == 1 and t.index in rows]
    want = [(t, r) for t, r in main if r["status"] == "finished" and (record or (selector and selector(r)))]
    record_rows(sd, ld, want, rows, jobs, quiet)
    write_tables(sd, ld, tasks, rows, formats)
    write_stats(sd, jobs)
    return sd
