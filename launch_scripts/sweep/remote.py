"""A sweep row run on a cluster worker (the worker's side; no Dask here: launch_scripts/sweep/cluster.py).

A worker runs a row as the local pool does (launch_scripts/sweep/rows.py: ``run_task``): an
in-process row is forked by a warm worker that imported the engine once per worker thread
(launch_scripts/run/zygote.py), a processes row is ``picket run`` on the worker's host. It runs in a
scratch directory of its own on the worker's disk, and what it returns is the row, its wall time and
the run's directory packed as a gzipped tar; the driver writes both (the driver's disk is the only
store, so workers need no shared file system). The scratch directory is removed whatever happens.

Every job carries the driver's build and dialect (launch_scripts/sweep/experiment.py: ``build_id``,
``dialect_id``); a worker that runs another refuses the row (:class:`Mismatch`).
"""

from __future__ import annotations

import io
import os
import shutil
import signal
import socket
import tarfile
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from launch_scripts.sweep.experiment import Task, build_id, dialect_id
from launch_scripts.sweep.rows import RowSpec, run_task
from launch_scripts.sweep.workers import Zygotes

#: Pretend this worker runs another build of picket (to test the refusal): the value replaces
#: what :func:`identity` reports for the build.
BUILD_OVERRIDE_ENV = "PICKET_WORKER_BUILD_ID"


class Mismatch(Exception):
    """The worker runs another picket or dialect than the driver: it refuses the row."""


@dataclass(frozen=True)
class RowJob:
    """One row for a worker: the task, how to run it, its scenario (the JSON of
    ``cfg/<cfg_key>.json``), the driver's (build, dialect) and the sweep's token (which rows
    a Ctrl-C on the driver stops)."""

    task: Task
    spec: RowSpec
    cfg_text: str
    expect: tuple[str, str]
    token: str


_ids: tuple[str, str] | None = None
_lock = threading.Lock()
_zygotes: Zygotes | None = None
_procs: dict[str, dict[int, Any]] = {}  # token -> task index -> the row's process (its group)
_stops: dict[str, threading.Event] = {}  # token -> set once the driver stopped that sweep


def identity() -> tuple[str, str]:
    """(picket build, dialect hash) of this worker, computed once per process."""
    global _ids
    if _ids is None:
        _ids = (os.environ.get(BUILD_OVERRIDE_ENV) or build_id(), dialect_id())
    return _ids


def mismatch(worker: str, theirs: tuple[str, str], expect: tuple[str, str]) -> str | None:
    """The one line refusing a worker that runs ``theirs`` (build, dialect) for a driver that
    runs ``expect``; None when they are the same."""
    if tuple(theirs) == tuple(expect):
        return None
    return (f"worker {worker} runs picket {theirs[0]} (dialect {theirs[1]}), the driver {expect[0]} "
            f"(dialect {expect[1]}): install the driver's commit on every worker (docs/cluster.md)")


def check(expect: tuple[str, str]) -> None:
    """Raise :class:`Mismatch` unless this worker runs ``expect``."""
    line = mismatch(socket.gethostname(), identity(), expect)
    if line:
        raise Mismatch(line)


def _state(token: str) -> tuple[dict[int, Any], threading.Event, Zygotes]:
    global _zygotes
    with _lock:
        if _zygotes is None:
            _zygotes = Zygotes(Path(tempfile.gettempdir()) / "picket-worker")
        return _procs.setdefault(token, {}), _stops.setdefault(token, threading.Event()), _zygotes


def run_row(job: RowJob) -> dict[str, Any]:
    """Run one row here: {"row", "wall" (s), "tar" (the run directory, tar.gz bytes), "host",
    "started"/"ended" (epoch s)}. Raises :class:`Mismatch`, or ``Stop`` when the driver stopped."""
    check(job.expect)
    procs, stopping, zygotes = _state(job.token)
    root = Path(tempfile.mkdtemp(prefix="picket-row-"))
    try:
        (root / "cfg").mkdir()
        (root / "runs").mkdir()
        (root / "cfg" / f"{job.task.cfg_key}.json").write_text(job.cfg_text)
        started = time.time()
        row, wall = run_task(job.task, job.spec, root, procs, stopping, zygotes)
        ended = time.time()
        return {"row": row, "wall": wall, "tar": pack(root / "runs" / job.task.run_id),
                "host": socket.gethostname(), "started": started, "ended": ended}
    finally:
        shutil.rmtree(root, ignore_errors=True)


def stop_rows(token: str) -> int:
    """The driver's Ctrl-C: no new row of this sweep starts here, and every running one is sent
    SIGINT (its process group), so it ends as a local run does. The number of rows signalled."""
    procs, stopping, _ = _state(token)
    stopping.set()
    n = 0
    for p in list(procs.values()):
        try:
            os.killpg(p.pid, signal.SIGINT)
            n += 1
        except ProcessLookupError:
            pass
    return n


def pack(run_dir: Path) -> bytes:
    """A run directory as a gzipped tar of its files, their names relative to it."""
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as tf:
        for p in sorted(run_dir.rglob("*")):
            if p.is_file():
                tf.add(p, arcname=str(p.relative_to(run_dir)), recursive=False)
    return buf.getvalue()


def unpack(data: bytes, run_dir: Path) -> None:
    """Write a packed run directory at ``run_dir`` atomically: unpacked beside it (tar's ``data``
    filter: no absolute paths, links or devices), then renamed over whatever was there."""
    tmp = Path(tempfile.mkdtemp(prefix=f".in-{run_dir.name}-", dir=run_dir.parent))
    try:
        with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tf:
            tf.extractall(tmp, filter="data")
        if run_dir.exists():
            shutil.rmtree(run_dir)
        os.rename(tmp, run_dir)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
