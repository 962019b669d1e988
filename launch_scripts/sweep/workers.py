"""How a sweep starts its runs: forked from a warm worker per job (in-process runs,
launch_scripts/run/zygote.py), or spawned as a new process (``picket run``), each in its own session
(process group) with the sweep's timeout, and ended as a group."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any


class Stop(Exception):
    """The sweep is being interrupted: the run is redone on resume."""


class Zygote:
    """A warm worker (launch_scripts/run/zygote.py) that forks each in-process run: one per sweep
    thread, started on its first run, replaced if it dies."""

    def __init__(self, sd: Path):
        env = dict(os.environ, PICKET_PARENT_PID=str(os.getpid()))  # it dies with the sweep
        self.p = subprocess.Popen([sys.executable, "-m", "launch_scripts.run.zygote", "--sweep", str(sd)],
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, start_new_session=True, env=env)
        self._buf = b""

    def _line(self, deadline: float | None) -> dict[str, Any] | None:
        """The next reply, or None at the deadline. EOFError when the zygote is gone."""
        assert self.p.stdout is not None
        fd = self.p.stdout.fileno()
        while b"\n" not in self._buf:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            ready, _, _ = select.select([fd], [], [], left)
            if not ready:
                return None
            chunk = os.read(fd, 4096)
            if not chunk:
                raise EOFError("the warm worker died")
            self._buf += chunk
        line, _, self._buf = self._buf.partition(b"\n")
        return json.loads(line)

    def start(self, argv: list[str], stderr: Path) -> int:
        """Fork a run of ``python -m launch_scripts.run.engine ARGV``; its pid (a session leader)."""
        assert self.p.stdin is not None
        self.p.stdin.write((json.dumps({"argv": argv, "stderr": str(stderr)}) + "\n").encode())
        self.p.stdin.flush()
        r = self._line(time.monotonic() + 60.0)
        if r is None or "pid" not in r:
            raise EOFError("the warm worker did not start the run")
        return int(r["pid"])

    def wait(self, timeout: float | None) -> int | None:
        """The run's exit code (negative: killed by that signal), or None after ``timeout`` s."""
        r = self._line(None if timeout is None else time.monotonic() + timeout)
        return None if r is None else int(r["exit"])

    def close(self) -> None:
        try:
            if self.p.stdin is not None:
                self.p.stdin.close()
            self.p.wait(5)
        except (OSError, subprocess.TimeoutExpired):
            self.p.kill()
            self.p.wait(5)


class Zygotes:
    """This sweep's warm workers, one per thread."""

    def __init__(self, sd: Path):
        self.sd, self._local = sd, threading.local()
        self._all: list[Zygote] = []
        self._lock = threading.Lock()

    def get(self) -> Zygote:
        z = getattr(self._local, "z", None)
        if z is None or z.p.poll() is not None:
            z = self._local.z = Zygote(self.sd)
            with self._lock:
                self._all.append(z)
        return z

    def close(self) -> None:
        for z in self._all:
            z.close()


class Forked:
    """What ``procs`` keeps of a forked run: its pid (its process group)."""

    def __init__(self, pid: int):
        self.pid = pid


def run_forked(z: Zygote, argv: list[str], rd: Path, timeout: float, procs: dict[int, Any], index: int,
               stopping: Any) -> tuple[int | None, str]:
    """One in-process run forked by a warm worker, with the spawned run's timeout and stop rules:
    its exit code (None if the worker died) and its stderr."""
    rd.mkdir(parents=True)
    errf = rd / "engine.stderr"
    try:
        pid = z.start(argv, errf)
    except (EOFError, OSError, ValueError) as e:
        return None, str(e)
    procs[index] = Forked(pid)
    err = None
    try:
        if stopping is not None and stopping.is_set():
            os.killpg(pid, signal.SIGINT)
        code = z.wait(timeout)
        if code is None:
            err = f"timeout after {timeout} s"
            code = end_group(pid, z.wait)
            if code is None:  # the worker still owes this run's exit: replace it, or its next reply is stale
                z.p.kill()
    except (EOFError, OSError, ValueError) as e:
        code, err = None, str(e)
    finally:
        procs.pop(index, None)
    if err is None:
        try:
            err = errf.read_text()
        except OSError:
            err = ""
    return code, err


def end_group(pid: int, wait: Any) -> int | None:
    """A run past its timeout: SIGTERM its process group, 15 s, then SIGKILL, 5 s. ``wait(s)``
    gives its exit code, or None if it has not ended within s; returns the last of those."""
    for sig, grace in ((signal.SIGTERM, 15.0), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(pid, sig)
        except ProcessLookupError:
            pass
        code = wait(grace)
        if code is not None:
            return code
    return None


def run_spawned(argv: list[str], timeout: float, procs: dict[int, Any], index: int,
                stopping: Any) -> tuple[int | None, str]:
    """One run as a new process (``picket run``, or the engine without a warm worker): its exit
    code and its stderr."""
    env = dict(os.environ, PICKET_PARENT_PID=str(os.getpid()))  # the run dies with the sweep
    p = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                         start_new_session=True, env=env)
    procs[index] = p
    if stopping is not None and stopping.is_set():  # the sweep stopped while this one started
        os.killpg(p.pid, signal.SIGINT)
    try:
        _, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        def wait(s: float) -> int | None:
            try:
                return p.wait(s)
            except subprocess.TimeoutExpired:
                return None

        end_group(p.pid, wait)
        err = f"timeout after {timeout} s"
    finally:
        procs.pop(index, None)
    return p.returncode, err


