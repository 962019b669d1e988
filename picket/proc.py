"""Process hygiene for picket's child processes (Linux)."""

from __future__ import annotations

import ctypes
import os
import signal
from typing import Any

PARENT_ENV = "PICKET_PARENT_PID"
_PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:
    """Ask the kernel to send SIGTERM when the launcher dies (even by SIGKILL), and exit now if it
    is already gone. The parent pid comes from $PICKET_PARENT_PID; nothing happens without it."""
    want = os.environ.get(PARENT_ENV)
    if want:
        die_with_parent_pid(int(want))


def die_with_parent_pid(parent: int) -> None:
    """:func:`die_with_parent` for a known parent pid (a child forked by a warm worker)."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    except OSError:
        pass
    if os.getppid() != int(parent):
        os._exit(1)


def procs_mentioning(text: str) -> list[int]:
    """Pids of live (not zombie) processes other than this one whose command line contains ``text``."""
    from pathlib import Path

    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            stat = (d / "stat").read_text()
        except OSError:
            continue
        if text in cmd and ") Z " not in stat:
            out.append(int(d.name))
    return out


def usage() -> dict[str, float]:
    """This process's resources so far (getrusage): ``cpu_s`` (user + system, s, every thread —
    Zenoh's too) and ``maxrss_kib`` (peak resident set, KiB)."""
    import resource

    ru = resource.getrusage(resource.RUSAGE_SELF)
    return {"cpu_s": round(ru.ru_utime + ru.ru_stime, 4), "maxrss_kib": int(ru.ru_maxrss)}


#: s an orphaned child (its launcher gone) gets to finish its ``finally`` blocks before it exits hard
ORPHAN_GRACE = 1.0


def install_exit_handlers() -> None:
    """SIGTERM/SIGINT -> SystemExit, so ``finally`` blocks run and file sinks get their footer.

    A child of the launcher ($PICKET_PARENT_PID) also gets a watchdog thread: once its parent is gone
    (the kernel's PR_SET_PDEATHSIG SIGTERM may find the main thread blocked, and closing the Zenoh
    session can block for good — the router lived in the launcher), it ends the process
    ORPHAN_GRACE s later whatever it is doing. Measured without it: children of a SIGKILLed
    launcher still alive 15 s later."""
    want = os.environ.get(PARENT_ENV)
    if want and want.isdigit():
        import threading
        import time

        def _watch() -> None:
            while os.getppid() == int(want):
                time.sleep(0.1)
            time.sleep(ORPHAN_GRACE)
            os._exit(128 + signal.SIGTERM)

        threading.Thread(target=_watch, name="orphan-watchdog", daemon=True).start()

    def _h(signum: int, _frame: Any) -> None:
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, _h)
    signal.signal(signal.SIGINT, _h)
