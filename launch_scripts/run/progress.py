"""``picket run``'s progress line (the world writes progress.json about once a second)."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

from picket import runinfo


class RunProgress:
    """``picket run``'s progress line on stderr, about once a second (the world's progress.json):
    tick, simulated time and the real-time factor. Overwritten in place on a terminal."""

    def __init__(self, run_dir: Path, quiet: bool):
        self.run_dir, self.quiet = run_dir, quiet
        self.tty = sys.stderr.isatty()
        self.next = time.monotonic() + 1.0
        self.last: dict[str, Any] | None = None

    def poll(self) -> None:
        if self.quiet or time.monotonic() < self.next:
            return
        self.next += 1.0
        pr = runinfo.read_progress(self.run_dir)
        if not pr or pr == self.last:
            return
        self.last = pr
        of = f"/{pr['ticks']}" if pr.get("ticks") else ""
        rtf = pr["sim_s"] / pr["wall_s"] if pr.get("wall_s") else float("nan")
        line = f"picket: tick {pr['tick']}{of}, t = {pr['sim_s']:.1f} s simulated, {rtf:.2f}x real time"
        print(("\r" + line) if self.tty else line, end="" if self.tty else "\n", file=sys.stderr, flush=True)

    def end(self) -> None:
        if self.tty and self.last is not None and not self.quiet:
            print(file=sys.stderr)
