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
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from launch_scripts.sweep import table as T
from launch_scripts.sweep.experiment import Loaded, Task, build_id, dialect_id, read_experiment, tasks_of
from launch_scripts.sweep.select import Selector
from launch_scripts.sweep.workers import Stop, Zygotes, run_forked, run_spawned
from picket.config import to_dict
from picket.runinfo import write_json_atomic, write_text_atomic

IDENTITY = "identity.json"


def prepare(ld: Loaded, out: str | Path, record: bool, record_when: str | None, formats: tuple[str, ...],
            argv: list[str] | None) -> Path:
    """Make the sweep directory: the scenario files, the experiment as given, the manifest."""
    sd = Path(out) / ld.ex.name
    (sd / "cfg").mkdir(parents=True, exist_ok=True)
    (sd / "runs").mkdir(exist_ok=True)
    for t in tasks_of(ld):
        c = sd / "cfg" / f"{t.cfg_key}.json"
        if not c.exists():
            write_text_atomic(c, json.dumps(t.cfg(ld), indent=1, sort_keys=True))
    write_text_atomic(sd / "experiment.toml", ld.text)
    write_json_atomic(sd / "manifest.json", {
        "experiment": str(ld.path.resolve()), "experiment_text": ld.text, "effective": to_dict(ld.ex),
        "sets": ld.sets, "seeds": ld.seeds_override, "engine": ld.ex.engine, "engine_override": ld.engine_override,
        "kind": ld.kind, "picket": build_id(), "dialect": dialect_id(),
        "command": list(argv) if argv is not None else None, "cwd": os.getcwd(),
        "record": record, "record_when": record_when, "formats": list(formats),
        "points": [{"point": p, "cfg": f"cfg/{k}.json", "cfg_key": k} for p, k in ld.point_cfg]})
    return sd


def _finished(rd: Path, identity: str) -> dict[str, Any] | None:
    """The summary of a finished run of this identity in ``rd``, or None."""
    try:
        if json.loads((rd / IDENTITY).read_text()).get("identity") != identity:
            return None
        s = json.loads((rd / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    return s if s.get("status") == "finished" else None


def _argv(ld: Loaded, task: Task, cfg: Path, runs: Path, record: bool) -> list[str]:
    if ld.ex.engine == "inprocess":
        return [sys.executable, "-m", "launch_scripts.engine", str(cfg), "--seed", str(task.seed),
                "--out", str(runs), "--run-id", task.run_id]
    argv = [sys.executable, "-m", "launch_scripts.cli", "run", str(cfg), "--seed", str(task.seed),
            "--out", str(runs), "--run-id", task.run_id]
    return argv if record else argv + ["--no-telemetry"]


def run_task(task: Task, ld: Loaded, sd: Path, procs: dict[int, Any], stopping: Any = None,
             zygotes: Zygotes | None = None, record: bool = False) -> tuple[dict[str, Any], float]:
    """One task: its row, and its wall time (−1 when an identical finished run was reused)."""
    rd = sd / "runs" / task.run_id
    s = _finished(rd, task.identity)
    if s is not None:
        return T.row_from_summary(task, ld.kind, s, "finished", ""), -1.0
    if stopping is not None and stopping.is_set():
        raise Stop()
    if rd.exists():
        shutil.rmtree(rd)  # interrupted, failed, or another configuration's: run it again
    t0 = time.monotonic()
    argv = _argv(ld, task, sd / "cfg" / f"{task.cfg_key}.json", sd / "runs", record)
    if ld.ex.engine == "inprocess" and zygotes is not None:  # forked by a warm worker (same run)
        code, err = run_forked(zygotes.get(), argv[3:], rd, ld.ex.timeout, procs, task.index, stopping)
    else:
        code, err = run_spawned(argv, ld.ex.timeout, procs, task.index, stopping)
    wall = time.monotonic() - t0
    try:
        s = json.loads((rd / "summary.json").read_text())
    except (OSError, ValueError):
        s = None
    if code == 0 and s and s.get("status") == "finished":
        write_json_atomic(rd / IDENTITY, {"identity": task.identity, "engine": ld.ex.engine, "seed": task.seed,
                                          "point": task.point, "dt_factor": task.dt_factor, "picket": build_id()})
        return T.row_from_summary(task, ld.kind, s, "finished", ""), wall
    reason = (s or {}).get("reason") or (err or "").strip().splitlines()[-1:] or ["failed"]
    if isinstance(reason, list):
        reason = reason[0] if reason else "failed"
    if code in (-signal.SIGINT, 130) or (s or {}).get("status") == "interrupted":
        raise Stop()
    return T.row_from_summary(task, ld.kind, s, "failed", str(reason)), wall


#: s between progress lines of a sweep off a terminal (CI, nohup, a log file)
LINE_EVERY = float(os.environ.get("PICKET_PROGRESS_EVERY", "5"))


class _Lines:
    """A sweep's progress off a terminal: one line every LINE_EVERY s (done, failed, ETA) on
    stderr, from a timer thread, so a log shows the sweep alive even while every run is long."""

    def __init__(self, name: str, total: int):
        self.name, self.total = name, total
        self.done = self.failed = 0
        self.t0 = time.monotonic()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name="sweep-progress", daemon=True)

    def update(self, done: int, failed: int) -> None:
        self.done, self.failed = done, failed

    def line(self) -> str:
        el = time.monotonic() - self.t0
        eta = f"{el / self.done * (self.total - self.done):.0f} s" if self.done else "?"
        return (f"picket: sweep {self.name}: {self.done}/{self.total} runs done, {self.failed} failed, "
                f"{el:.0f} s elapsed, ETA {eta}")

    def _run(self) -> None:
        while not self.stop.wait(LINE_EVERY):
            print(self.line(), file=sys.stderr, flush=True)

    def __enter__(self) -> "_Lines":
        self.thread.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop.set()
        self.thread.join(1.0)
        print(self.line(), file=sys.stderr, flush=True)


class _Bar:
    """A sweep's progress on a terminal: rich's bar (done of total, failed, elapsed, ETA)."""

    def __init__(self, name: str, total: int):
        from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                                   TimeRemainingColumn)

        self.p = Progress(TextColumn(f"[bold]{name}"), BarColumn(), MofNCompleteColumn(),
                          TextColumn("{task.fields[info]}"), TimeElapsedColumn(), TextColumn("ETA"),
                          TimeRemainingColumn(), transient=False)
        self.task = self.p.add_task("runs", total=total, info="")

    def update(self, done: int, failed: int) -> None:
        self.p.update(self.task, completed=done, info=f"{failed} failed")

    def __enter__(self) -> "_Bar":
        self.p.__enter__()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.p.__exit__(*exc)


class _Silent:
    def update(self, done: int, failed: int) -> None:
        pass

    def __enter__(self) -> "_Silent":
        return self

    def __exit__(self, *exc: Any) -> None:
        pass


def _progress(name: str, total: int, quiet: bool) -> Any:
    """The sweep's progress display: none (quiet), a bar (a terminal) or timed lines (otherwise)."""
    return _Silent() if quiet else _Bar(name, total) if sys.stderr.isatty() else _Lines(name, total)


def run_tasks(ld: Loaded, sd: Path, tasks: list[Task], jobs: int, quiet: bool, record: bool,
              on_row: Any = None) -> tuple[dict[int, dict[str, Any]], dict[int, float]]:
    """Run ``tasks`` on ``jobs`` threads (each a warm worker for in-process runs). Rows by task
    index and wall times of the runs made. ``on_row(rows)`` after each row (the table on disk).
    Raises KeyboardInterrupt after Ctrl-C, with every running run's group stopped."""
    rows: dict[int, dict[str, Any]] = {}
    walls: dict[int, float] = {}
    procs: dict[int, Any] = {}
    stopping = threading.Event()
    interrupted = False
    prog = _progress(ld.ex.name, len(tasks), quiet)
    with prog:
        pool = ThreadPoolExecutor(max_workers=max(1, jobs))
        zygotes = Zygotes(sd) if ld.ex.engine == "inprocess" else None
        futs = {pool.submit(run_task, t, ld, sd, procs, stopping, zygotes, record): t for t in tasks}
        try:
            for f in as_completed(futs):
                t = futs[f]
                try:
                    row, wall = f.result()
                except Stop:
                    interrupted = True
                    continue
                rows[t.index] = row
                if wall >= 0:
                    walls[t.index] = wall
                prog.update(len(rows), sum(1 for r in rows.values() if r["status"] != "finished"))
                if on_row is not None:
                    on_row(rows)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            if interrupted:
                stopping.set()
                for f in futs:
                    f.cancel()
                for p in list(procs.values()):
                    try:
                        os.killpg(p.pid, signal.SIGINT)
                    except ProcessLookupError:
                        pass
            pool.shutdown(wait=True, cancel_futures=True)
            if zygotes is not None:
                zygotes.close()
    if interrupted:
        raise KeyboardInterrupt
    return rows, walls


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
          argv: list[str] | None = None) -> Path:
    """Run an experiment (resuming what an earlier run of the same configuration finished) and
    write its tables and statistics. ``record``: a recording of every row (default: the
    experiment's ``telemetry``, or ``--set telemetry.enabled``); ``record_when``: of the rows an
    expression selects (launch_scripts/sweep/select.py), re-run with recording after the table."""
    ld = read_experiment(path, seeds, sets, engine)
    selector = Selector(record_when, ld.kind) if record_when else None
    if record is None:
        record = _record_asked(ld.ex, sets)
    sd = prepare(ld, out, record, record_when, formats, argv)
    tasks = tasks_of(ld)

    def on_row(rows: dict[int, dict[str, Any]]) -> None:
        write_tables(sd, ld, tasks, rows)

    rows, walls = run_tasks(ld, sd, tasks, jobs, quiet, record and ld.ex.engine == "processes", on_row)
    write_tables(sd, ld, tasks, rows, formats)
    T.write_csv(sd / "timings.csv", [{"run_id": tasks[i].run_id, "wall_s": f"{w:.3f}"} for i, w in sorted(walls.items())],
                ["run_id", "wall_s"])
    main = [(t, rows[t.index]) for t in tasks if t.dt_factor == 1 and t.index in rows]
    want = [(t, r) for t, r in main if r["status"] == "finished" and (record or (selector and selector(r)))]
    from launch_scripts.sweep.rerun import record_rows

    record_rows(sd, ld, want, rows, jobs, quiet)
    write_tables(sd, ld, tasks, rows, formats)
    from launch_scripts.sweep.report import write_stats

    write_stats(sd)
    return sd
