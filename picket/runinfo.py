"""The run directory and the runtime description the launcher hands to every child process.

``<run_dir>/runtime.json`` (written by the launcher before any child starts)::

    {"run_id": ..., "endpoints": {...}, "telemetry": true, "grpc_url": null, "signed": true}

``<run_dir>/run.key`` (mode 0600, while the run lives): the run's 32-byte MAVLink 2 signing key,
made by the launcher with ``secrets.token_bytes``; children read it from here, never from their
command line or environment. The launcher deletes it when the run ends.

``<run_dir>/scenario.resolved.json``: the resolved scenario (concrete numbers, metres).
"""

from __future__ import annotations

import errno
import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

RUNTIME = "runtime.json"
SCENARIO = "scenario.resolved.json"
EVENTS = "events.jsonl"
PROGRESS = "progress.json"  # the world's tick and clocks, about once a second (picket run prints it)
SUMMARY = "summary.json"
RECORDING = "recording.rrd"
PARTS = "parts"
RESULTS = "results"
LOGS = "logs"
KEY = "run.key"


@dataclass(frozen=True)
class RunInfo:
    run_id: str
    endpoints: dict[str, Any]
    telemetry: bool = True
    grpc_url: str | None = None
    signed: bool = True
    auth: bool = False  # the run's router authenticates its nodes (comms/access.py)
    #: the radio plane's endpoints (``runtime.radio`` "separate" or "mesh": comms/planes.py), else None
    radio: dict[str, Any] | None = None

    @staticmethod
    def read(run_dir: Path) -> RunInfo:
        d = json.loads((run_dir / RUNTIME).read_text())
        return RunInfo(d["run_id"], d["endpoints"], bool(d.get("telemetry", True)), d.get("grpc_url"),
                       bool(d.get("signed", False)), bool(d.get("auth", False)), d.get("radio"))

    def write(self, run_dir: Path) -> None:
        write_json_atomic(run_dir / RUNTIME, {"run_id": self.run_id, "endpoints": self.endpoints,
                                              "telemetry": self.telemetry, "grpc_url": self.grpc_url,
                                              "signed": self.signed, "auth": self.auth, "radio": self.radio})

    def key(self, run_dir: Path) -> bytes | None:
        """The run's signing key (None for an unsigned run). Raises if a signed run has none."""
        return read_key(run_dir) if self.signed else None


def create_key(run_dir: Path) -> bytes:
    """Make the run's 32-byte signing key and store it in ``run.key``, readable by the owner only."""
    import secrets  # noqa: PLC0415 - only the launcher makes a key; every process imports runinfo

    key = secrets.token_bytes(32)
    fd = os.open(Path(run_dir) / KEY, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(key)
    return key


def read_key(run_dir: Path) -> bytes:
    key = (Path(run_dir) / KEY).read_bytes()
    if len(key) != 32:
        raise ValueError(f"{Path(run_dir) / KEY}: a signing key is 32 bytes, not {len(key)}")
    return key


def remove_key(run_dir: Path) -> None:
    try:
        os.unlink(Path(run_dir) / KEY)
    except FileNotFoundError:
        pass


#: errno values of a full disk (or quota): outputs say so in one line
DISK_FULL = (errno.ENOSPC, errno.EDQUOT)


def append_whole(fd: int, data: bytes) -> None:
    """Append ``data`` to the O_APPEND file ``fd`` whole or not at all: a write cut short (a full
    disk) is truncated back to where the file ended, then the OSError goes on. A reader, or a
    kill -9 at any moment, never sees half a line."""
    end = os.fstat(fd).st_size
    try:
        if os.write(fd, data) != len(data):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    except OSError:
        os.ftruncate(fd, end)
        raise


def reserve(path: Path, nbytes: int, required: bool = True) -> bool:
    """Hold ``nbytes`` of the disk at ``path`` (a ballast file, allocated now) for the outputs
    written at the end (results, summary.json): :func:`release` frees it just before they are
    written, so a disk that fills during the run still takes them. When the space is not there
    now: OSError if ``required``, else False (the node goes on without)."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    except OSError:
        if required:
            raise
        return False
    try:
        os.posix_fallocate(fd, 0, int(nbytes))
    except OSError:
        os.close(fd)
        os.unlink(path)
        if required:
            raise
        return False
    os.close(fd)
    return True


def release(path: Path) -> None:
    """Free the space :func:`reserve` held at ``path`` (nothing if there is none)."""
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


def reserve_path(run_dir: Path, name: str) -> Path:
    """Where the reserve for output ``name`` of a run is held."""
    return Path(run_dir) / f".{name}.reserve"


def write_json_atomic(path: Path, obj: object) -> None:
    """Write JSON to a temporary file in the same directory, fsync, then rename over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, json.dumps(obj, indent=2, sort_keys=True, default=_default) + "\n")


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to a temporary file beside ``path``, fsync it, rename it over ``path``: a
    reader (or a resumed sweep after kill -9) sees the old file or the new one, never a part. The
    file gets the mode a plain ``open`` would give it (0666 less the umask: 0644 by default), not
    mkstemp's 0600: results are for the group to read (the run key is written apart, 0600)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, FILE_MODE)
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _read_umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _read_umask()  # read once, at import: os.umask is process-wide and threads write files
#: The mode of an output file: what a plain ``open`` gives (0644 under the usual umask).
FILE_MODE = 0o666 & ~_UMASK


def _default(o: object) -> object:
    import numpy as np  # noqa: PLC0415 - numpy takes ~0.1 s to import; only non-JSON values need it

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, set):
        return sorted(o)
    raise TypeError(f"not JSON serialisable: {type(o)}")


def write_progress(run_dir: Path, tick: int, ticks: int | None, sim_s: float, wall_s: float) -> None:
    """The world's progress (tick of ``ticks``, simulated and wall s since tick 0), renamed into
    place (a reader sees a whole file) without an fsync: it is a display, not a result, so a
    write that fails is dropped."""
    tmp = Path(run_dir) / f".{PROGRESS}.tmp"
    try:
        tmp.write_text(json.dumps({"tick": tick, "ticks": ticks, "sim_s": sim_s, "wall_s": wall_s}))
        os.replace(tmp, Path(run_dir) / PROGRESS)
    except OSError:  # a full disk: a display is not worth stopping for (results are, elsewhere)
        tmp.unlink(missing_ok=True)


def read_progress(run_dir: Path) -> dict[str, Any] | None:
    try:
        return json.loads((Path(run_dir) / PROGRESS).read_text())
    except (OSError, ValueError):
        return None
