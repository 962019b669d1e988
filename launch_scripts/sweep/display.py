"""A sweep's progress: a bar on a terminal, a line every few seconds off one (CI, nohup, a log),
each with the rows done, failed, elapsed, the ETA and, on a cluster, the rows per worker."""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Mapping
from typing import Any


def _per_worker(counts: Mapping[str, int]) -> str:
    return ("; rows per worker: " + ", ".join(f"{w} {n}" for w, n in sorted(counts.items()))) if counts else ""


#: s between progress lines of a sweep off a terminal (CI, nohup, a log file)
LINE_EVERY = float(os.environ.get("PICKET_PROGRESS_EVERY", "5"))


class _Lines:
    """A sweep's progress off a terminal: one line every LINE_EVERY s (done, failed, ETA) on
    stderr, from a timer thread, so a log shows the sweep alive even while every run is long."""

    def __init__(self, name: str, total: int):
        self.name, self.total = name, total
        self.done = self.failed = 0
        self.per_worker: dict[str, int] = {}
        self.t0 = time.monotonic()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name="sweep-progress", daemon=True)

    def update(self, done: int, failed: int, per_worker: Mapping[str, int] | None = None) -> None:
        self.done, self.failed, self.per_worker = done, failed, dict(per_worker or {})

    def line(self) -> str:
        el = time.monotonic() - self.t0
        eta = f"{el / self.done * (self.total - self.done):.0f} s" if self.done else "?"
        return (f"picket: sweep {self.name}: {self.done}/{self.total} runs done, {self.failed} failed, "
                f"{el:.0f} s elapsed, ETA {eta}{_per_worker(self.per_worker)}")

    def _run(self) -> None:
        while not self.stop.wait(LINE_EVERY):
            print(self.line(), file=sys.stderr, flush=True)

    def __enter__(self) -> _Lines:
        self.thread.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop.set()
        self.thread.join(1.0)
        print(self.line(), file=sys.stderr, flush=True)


class _Bar:
    """A sweep's progress on a terminal: rich's bar (done of total, failed, elapsed, ETA)."""

    def __init__(self, name: str, total: int):
        from rich.progress import (  # noqa: PLC0415 - rich: only when a bar is drawn (--help stays fast)
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.p = Progress(TextColumn(f"[bold]{name}"), BarColumn(), MofNCompleteColumn(),
                          TextColumn("{task.fields[info]}"), TimeElapsedColumn(), TextColumn("ETA"),
                          TimeRemainingColumn(), transient=False)
        self.task = self.p.add_task("runs", total=total, info="")

    def update(self, done: int, failed: int, per_worker: Mapping[str, int] | None = None) -> None:
        self.p.update(self.task, completed=done, info=f"{failed} failed{_per_worker(per_worker or {})}")

    def __enter__(self) -> _Bar:
        self.p.__enter__()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.p.__exit__(*exc)


class _Silent:
    def update(self, done: int, failed: int, per_worker: Mapping[str, int] | None = None) -> None:
        pass

    def __enter__(self) -> _Silent:
        return self

    def __exit__(self, *exc: Any) -> None:
        pass


def progress(name: str, total: int, quiet: bool) -> Any:
    """The sweep's progress display: none (quiet), a bar (a terminal) or timed lines (otherwise)."""
    return _Silent() if quiet else _Bar(name, total) if sys.stderr.isatty() else _Lines(name, total)


