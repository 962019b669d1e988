"""The run directory and the runtime description the launcher hands to every child process.

``<run_dir>/runtime.json`` (written by the launcher before any child starts)::

    {"run_id": ..., "endpoints": {...}, "telemetry": true, "grpc_url": null}

``<run_dir>/scenario.resolved.json``: the resolved scenario (concrete numbers, metres).
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

RUNTIME = "runtime.json"
SCENARIO = "scenario.resolved.json"
EVENTS = "events.jsonl"
SUMMARY = "summary.json"
RECORDING = "recording.rrd"
PARTS = "parts"
RESULTS = "results"
LOGS = "logs"


@dataclass(frozen=True)
class RunInfo:
    run_id: str
    endpoints: dict[str, Any]
    telemetry: bool = True
    grpc_url: str | None = None

    @staticmethod
    def read(run_dir: Path) -> "RunInfo":
        d = json.loads((run_dir / RUNTIME).read_text())
        return RunInfo(d["run_id"], d["endpoints"], bool(d.get("telemetry", True)), d.get("grpc_url"))

    def write(self, run_dir: Path) -> None:
        write_json_atomic(run_dir / RUNTIME, {"run_id": self.run_id, "endpoints": self.endpoints,
                                              "telemetry": self.telemetry, "grpc_url": self.grpc_url})


def write_json_atomic(path: Path, obj: Any) -> None:
    """Write JSON to a temporary file in the same directory, fsync, then rename over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(obj, f, indent=2, sort_keys=True, default=_default)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _default(o: Any) -> Any:
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, set):
        return sorted(o)
    raise TypeError(f"not JSON serialisable: {type(o)}")
