"""A run named on the command line: a run directory, or a run id under ``--out``."""

from __future__ import annotations

import time
from pathlib import Path

from picket import runinfo
from picket.config import ConfigError


def resolve(arg: str, out: str | Path = "runs", need: str = runinfo.RUNTIME, wait: float = 0.0) -> Path:
    """The run directory ``arg`` names: ``arg`` itself when it is a directory holding ``need``,
    else ``out/arg``; ``wait``: s to wait for it (a run that is starting). ConfigError (one line,
    exit 2) naming both places when neither is one."""
    deadline = time.monotonic() + wait
    while True:
        for d in (Path(arg), Path(out) / arg):
            if (d / need).exists():
                return d
        if time.monotonic() >= deadline:
            break
        time.sleep(0.05)
    raise ConfigError("run", f"no run {arg!r}: neither {arg} nor {Path(out) / arg} holds {need}")
