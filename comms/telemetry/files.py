"""Recording files: merging the nodes' parts, verifying, and reading back (tests, reports, review)."""

from __future__ import annotations

import functools
import os
import shutil
import sys
from pathlib import Path

from picket.proc import die_with_parent_pid


def rerun_exe() -> str:
    """The rerun CLI of this environment (the venv's, else the one on PATH)."""
    exe = Path(sys.executable).with_name("rerun")
    return str(exe) if exe.exists() else (shutil.which("rerun") or "rerun")


def merge(parts: list[Path], out: Path, timeout: float = 120.0) -> None:
    """Merge part files into one recording with the ``rerun rrd merge`` CLI, into ``out.tmp`` and
    renamed over ``out``. On any failure — the CLI's, a full disk, a signal, ``timeout`` — the
    child is killed and the ``.tmp`` removed before the error goes on; the child also dies with
    this process (PR_SET_PDEATHSIG), so a killed launcher leaves no merge behind."""
    import subprocess  # noqa: PLC0415 - ~10 ms to import; every process imports comms.telemetry

    tmp = out.with_suffix(".rrd.tmp")
    p = subprocess.Popen([rerun_exe(), "rrd", "merge", *map(str, parts), "-o", str(tmp)],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True,
                         preexec_fn=functools.partial(die_with_parent_pid, os.getpid()))
    try:
        _, err = p.communicate(timeout=timeout)
        if p.returncode != 0:
            raise RuntimeError(f"rerun rrd merge exited with {p.returncode}: "
                               f"{err.decode(errors='replace').strip()[-300:]}")
        os.replace(tmp, out)
    except BaseException:
        if p.poll() is None:
            p.kill()
            p.wait()
        tmp.unlink(missing_ok=True)
        raise


def verify(path: Path) -> tuple[bool, str]:
    """``rerun rrd verify`` on a file: (ok, output)."""
    import subprocess  # noqa: PLC0415 - ~10 ms to import; every process imports comms.telemetry

    p = subprocess.run([rerun_exe(), "rrd", "verify", str(path)],
                       capture_output=True, text=True, timeout=120, start_new_session=True)
    return p.returncode == 0, (p.stdout + p.stderr).strip()


def read_entities(path: Path) -> dict[str, int]:
    """Entity path -> number of rows, read back with rerun's RrdReader (tests, reports)."""
    from rerun.chunk import RrdReader  # noqa: PLC0415 - rerun takes ~0.5 s to import; only a reader needs it

    r = RrdReader(str(path))
    out: dict[str, int] = {}
    for c in r.stream():
        out[c.entity_path] = out.get(c.entity_path, 0) + c.num_rows
    return out


def timeline_max(path: Path, timeline: str, recording_id: str | None = None) -> int | None:
    """The largest value of a sequence timeline over every chunk of a recording file (or of one
    recording in it), read with rerun's RrdReader; None if nothing was logged on it. Works on a
    file without a footer (a hub stopped by a signal)."""
    from rerun.chunk import RrdReader  # noqa: PLC0415 - rerun takes ~0.5 s to import; only a reader needs it

    best = None
    for c in RrdReader(str(path)).stream():
        if timeline not in c.timeline_names:
            continue
        col = c.to_record_batch().column(timeline).to_pylist()
        vals = [v for v in col if v is not None]
        if vals and (best is None or max(vals) > best):
            best = max(vals)
    return best


def recording_ids(path: Path) -> list[str]:
    from rerun.chunk import RrdReader  # noqa: PLC0415 - rerun takes ~0.5 s to import; only a reader needs it

    return [s.recording_id for s in RrdReader(str(path)).recordings()]
