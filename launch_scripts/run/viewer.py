"""Live viewing of a run: a native Rerun viewer (``--viewer``), a web viewer (``--serve``) or a
viewer the user runs (``--viewer-url``). Each is checked before the run streams to it, so a
machine with no display or an address no viewer listens on costs a one-line note and a few
seconds, and the run goes on recording to its file. Everything listens on 127.0.0.1."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlparse

from comms.telemetry import rerun_exe
from launch_scripts.run.router import free_port

#: s a started viewer or server gets to accept connections
START_TIMEOUT = 8.0
#: s a connection attempt to --viewer-url may take
PROBE_TIMEOUT = 2.0


@dataclass
class Live:
    """A live sink of a run: the gRPC url the nodes stream to, the process we started (if any),
    the web viewer's address (--serve) and, when live viewing is off, the one-line reason."""

    grpc_url: str | None = None
    proc: subprocess.Popen[bytes] | None = None
    web_url: str | None = None
    note: str | None = None

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGTERM)
                self.proc.wait(5)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                try:
                    os.killpg(self.proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass


def display() -> str | None:
    """Why a native window cannot open here (no DISPLAY / WAYLAND_DISPLAY), or None."""
    if os.environ.get("WAYLAND_DISPLAY") or os.environ.get("WAYLAND_SOCKET"):
        return None
    d = os.environ.get("DISPLAY", "")
    if not d:
        return "no display (DISPLAY and WAYLAND_DISPLAY are unset)"
    if d.startswith(":"):  # a local X server: its socket must exist
        num = d[1:].split(".")[0]
        if num.isdigit() and not Path(f"/tmp/.X11-unix/X{num}").exists():
            return f"no X server on display {d}"
    return None


#: the HTTP/2 connection preface; a gRPC server (a Rerun viewer) answers it with a SETTINGS frame
_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n"


def probe(url: str, timeout: float = PROBE_TIMEOUT) -> str | None:
    """Why no viewer answers at a rerun+http:// url, or None when one does: something must accept
    the connection and answer the HTTP/2 preface with a SETTINGS frame (a port that accepts and
    stays silent would make every node's gRPC sink wait for ever)."""
    u = urlparse(url)
    if not u.hostname or not u.port:
        return f"{url!r} is not a viewer address like rerun+http://127.0.0.1:9876/proxy"
    try:
        with socket.create_connection((u.hostname, u.port), timeout=timeout) as s:
            s.settimeout(timeout)
            s.sendall(_PREFACE)
            head = s.recv(9)
    except OSError as e:
        return f"no viewer listens at {url} ({e.strerror or e})"
    if len(head) < 4 or head[3] != 0x04:
        return f"what listens at {url} is not a Rerun viewer (no HTTP/2 answer)"
    return None


def _wait_port(proc: subprocess.Popen[bytes], port: int, timeout: float) -> str | None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            return f"the viewer exited at once (code {proc.returncode})"
        if probe(f"rerun+http://127.0.0.1:{port}/proxy", 0.2) is None:
            return None
        time.sleep(0.1)
    return f"the viewer did not listen on port {port} within {timeout:g} s"


def _start(args: list[str], port: int, log: Path | None) -> tuple[subprocess.Popen[bytes] | None, str | None]:
    out = open(log, "ab") if log is not None else subprocess.DEVNULL
    try:
        p = subprocess.Popen([rerun_exe(), "--bind", "127.0.0.1", "--port", str(port), *args],
                             stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    except OSError as e:
        return None, f"cannot start the viewer ({e})"
    finally:
        if not isinstance(out, int):  # a log file, not DEVNULL
            out.close()
    why = _wait_port(p, port, START_TIMEOUT)
    if why is not None:
        Live(proc=p).stop()
        return None, why + (f"; see {log}" if log is not None else "")
    return p, None


def open_live(viewer: bool, serve: bool, viewer_url: str | None, log: Path | None = None) -> Live:
    """The run's live sink, checked: a Live with grpc_url None and a note when it cannot be had."""
    if viewer_url:
        why = probe(viewer_url)
        return Live(note=why) if why else Live(grpc_url=viewer_url)

    if serve:
        port, web = free_port(), free_port()
        p, why = _start(["--serve-web", "--web-viewer-port", str(web)], port, log)
        if p is None:
            return Live(note=why)
        grpc = f"rerun+http://127.0.0.1:{port}/proxy"
        return Live(grpc, p, f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{port}%2Fproxy")
    if viewer:
        why = display()
        if why:
            return Live(note=why)
        port = free_port()
        p, why = _start([], port, log)
        return Live(note=why) if p is None else Live(f"rerun+http://127.0.0.1:{port}/proxy", p)
    return Live()
