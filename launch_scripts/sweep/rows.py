"""One row of a sweep, as every executor runs it: here (launch_scripts/sweep/runner.py: the local
pool) or on a cluster worker (launch_scripts/sweep/remote.py, driven by launch_scripts/sweep/cluster.py).

A row is a task's run in ``<sweep>/runs/<run_id>`` from the scenario ``<sweep>/cfg/<cfg_key>.json``,
with ``identity.json`` once it finished; a finished run of the same identity is reused, never run
again.
"""

from __future__ import annotations

import json
import shutil
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from launch_scripts import exits
from launch_scripts.sweep import table as T
from launch_scripts.sweep.experiment import Loaded, Task, build_id
from launch_scripts.sweep.workers import Stop, Zygotes, run_forked, run_spawned
from picket.runinfo import write_json_atomic

IDENTITY = "identity.json"

def _finished(rd: Path, identity: str) -> dict[str, Any] | None:
    """The summary of a finished run of this identity in ``rd``, or None."""
    try:
        if json.loads((rd / IDENTITY).read_text()).get("identity") != identity:
            return None
        s = json.loads((rd / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    return s if s.get("status") == "finished" else None


@dataclass(frozen=True)
class RowSpec:
    """What running a row needs of its experiment: the kind (its row's columns), the engine
    (``inprocess`` or ``processes``), the timeout (s) and whether processes rows record."""

    kind: str
    engine: str
    timeout: float
    record: bool = False

    @staticmethod
    def of(ld: Loaded, record: bool) -> RowSpec:
        return RowSpec(ld.kind, ld.ex.engine, float(ld.ex.timeout), record and ld.ex.engine == "processes")


def _argv(spec: RowSpec, task: Task, cfg: Path, runs: Path) -> list[str]:
    if spec.engine == "inprocess":
        return [sys.executable, "-m", "launch_scripts.run.engine", str(cfg), "--seed", str(task.seed),
                "--out", str(runs), "--run-id", task.run_id]
    argv = [sys.executable, "-m", "launch_scripts.cli", "run", str(cfg), "--seed", str(task.seed),
            "--out", str(runs), "--run-id", task.run_id]
    return argv if spec.record else argv + ["--no-telemetry"]


def reused(task: Task, spec: RowSpec, sd: Path) -> dict[str, Any] | None:
    """The row of a finished run of this task's identity already in ``sd``, or None."""
    s = _finished(sd / "runs" / task.run_id, task.identity)
    return None if s is None else T.row_from_summary(task, spec.kind, s, "finished", "")


def run_task(task: Task, spec: RowSpec, sd: Path, procs: dict[int, Any], stopping: Any = None,
             zygotes: Zygotes | None = None) -> tuple[dict[str, Any], float]:
    """One task: its row, and its wall time (−1 when an identical finished run was reused).
    Runs into ``sd/runs/<run_id>`` from the scenario ``sd/cfg/<cfg_key>.json``."""
    rd = sd / "runs" / task.run_id
    row = reused(task, spec, sd)
    if row is not None:
        return row, -1.0
    if stopping is not None and stopping.is_set():
        raise Stop()
    if rd.exists():
        shutil.rmtree(rd)  # interrupted, failed, or another configuration's: run it again
    t0 = time.monotonic()
    argv = _argv(spec, task, sd / "cfg" / f"{task.cfg_key}.json", sd / "runs")
    if spec.engine == "inprocess" and zygotes is not None:  # forked by a warm worker (same run)
        code, err = run_forked(zygotes.get(), argv[3:], rd, spec.timeout, procs, task.index, stopping)
    else:
        code, err = run_spawned(argv, spec.timeout, procs, task.index, stopping)
    wall = time.monotonic() - t0
    try:
        s = json.loads((rd / "summary.json").read_text())
    except (OSError, ValueError):
        s = None
    if code == exits.OK and s and s.get("status") == "finished":
        write_json_atomic(rd / IDENTITY, {"identity": task.identity, "engine": spec.engine, "seed": task.seed,
                                          "point": task.point, "dt_factor": task.dt_factor, "picket": build_id()})
        return T.row_from_summary(task, spec.kind, s, "finished", ""), wall
    reason = (s or {}).get("reason") or (err or "").strip().splitlines()[-1:] or ["failed"]
    if isinstance(reason, list):
        reason = reason[0] if reason else "failed"
    if code in (-signal.SIGINT, exits.INTERRUPTED) or (s or {}).get("status") == "interrupted":
        raise Stop()
    return T.row_from_summary(task, spec.kind, s, "failed", str(reason)), wall


class Done(NamedTuple):
    """A row as an executor gives it: its task and row, its wall time (s; −1: not run now), the
    worker that ran it ("" here) and when (epoch s; 0 when not run now)."""

    task: Task
    row: dict[str, Any]
    wall: float
    worker: str
    started: float
    ended: float
