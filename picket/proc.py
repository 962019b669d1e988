"""Process hygiene for picket's child processes (Linux)."""

from __future__ import annotations

import ctypes
import os
import resource
import select
import signal
import threading
import time
from pathlib import Path
from types import FrameType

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
        def _watch() -> None:
            while os.getppid() == int(want):
                time.sleep(0.1)
            time.sleep(ORPHAN_GRACE)
            os._exit(128 + signal.SIGTERM)

        threading.Thread(target=_watch, name="orphan-watchdog", daemon=True).start()

    def _h(signum: int, _frame: FrameType | None) -> None:
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, _h)
    signal.signal(signal.SIGINT, _h)


def group_members(pgid: int) -> list[int]:
    """Pids of the live (not zombie) processes of process group ``pgid`` (from /proc)."""
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                stat = f.read()
        except OSError:
            continue
        # the fields after the command's ")": state, ppid, pgrp, ...
        fields = stat.rsplit(")", 1)[1].split()
        if fields[0] != "Z" and int(fields[2]) == pgid:
            out.append(int(d))
    return out


def wait_exited(pids: list[int], timeout: float) -> list[int]:
    """Wait until every process of ``pids`` has exited (a pidfd is readable once its process has
    ended: an event, not a poll), at most ``timeout`` s; the pids still alive then."""
    fds: dict[int, int] = {}
    for pid in pids:
        try:
            fds[os.pidfd_open(pid)] = pid
        except ProcessLookupError:
            pass
    end = time.monotonic() + timeout
    try:
        while fds and (left := end - time.monotonic()) > 0:
            ready, _, _ = select.select(list(fds), [], [], left)
            for fd in ready:
                os.close(fd)
                del fds[fd]
        return sorted(fds.values())
    finally:
        for fd in fds:
            os.close(fd)


def end_group(pgid: int, timeout: float = 30.0) -> list[int]:
    """SIGKILL every process left in group ``pgid`` (a command's children that outlived it) and wait
    for each to exit; the pids still alive after ``timeout`` s (none, unless the kernel is stuck)."""
    left = group_members(pgid)
    try:
        os.killpg(pgid, signal.SIGKILL)
    except ProcessLookupError:
        return []
    return wait_exited(left, timeout)
