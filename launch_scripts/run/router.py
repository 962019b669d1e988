"""The run's Zenoh router as the launcher holds it: opened on loopback, on given endpoints (with
TLS and the run's access control) or as a client of an external router, and the world's kill
requests it hears on the ctl key. Zenoh itself is behind comms/session.py."""

from __future__ import annotations

import queue as _queue
import shutil
import socket
from pathlib import Path
from typing import Any

from comms import keys
from comms.session import ZenohEndpoints, open_session, subscribe, widen_runtime
from comms.session import open_router as zenoh_router
from picket import nodes
from picket.config import ConfigError


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def check_tls(listen: tuple[str, ...], tls: tuple[str, str, str] | None) -> None:
    """``tls/`` endpoints need (certificate, key, CA) files, and the files need a ``tls/`` endpoint."""
    wants = any(e.startswith("tls/") for e in listen)
    if tls is None:
        if wants:
            raise ConfigError("--listen", "a tls/ endpoint needs --tls-cert, --tls-key and --tls-ca")
        return
    if not wants:
        raise ConfigError("--tls-cert", "TLS files need a --listen tls/IP:PORT endpoint")
    for flag, f in zip(("--tls-cert", "--tls-key", "--tls-ca"), tls):
        try:
            ok = bool(f) and Path(f).is_file()
        except (OSError, ValueError):
            ok = False
        if not ok:
            raise ConfigError(flag, f"not a file: {f[:80]!r}")


def open_router(connect: tuple[str, ...], listen: tuple[str, ...], place: dict[str, list[str]],
                 lease_ms: int, run_dir: Path, auth: tuple[str, dict[str, Any]] | None = None,
                 tls: tuple[str, str, str] | None = None) -> tuple[Any, dict[str, Any], bool]:
    """The run's Zenoh session: a client of an external router (``connect``), a router on the
    ``listen`` endpoints, or a router on a free loopback port. Returns (session, the endpoints
    the children connect to, whether the runtime was widened for placed nodes). A ``listen``
    address this host cannot bind is bad input: ConfigError, and the run directory is removed.
    ``auth``: (usrpwd dictionary, access control) of the run's own router (comms/access.py);
    ``tls``: (certificate, key, CA) of a router on ``tls/`` endpoints."""
    def _router(ep: ZenohEndpoints) -> Any:
        return zenoh_router(ep, *auth) if auth is not None else open_session(ep)

    if connect:
        router = open_session(ZenohEndpoints(connect=tuple(connect), mode="client", lease_ms=lease_ms))
        return router, {"connect": list(connect), "listen": [], "mode": "client", "lease_ms": lease_ms}, False
    if listen:
        # placed nodes reach the router over a network that can be cut: see widen_runtime
        widened = widen_runtime(len(place)) if place else False
        try:
            cert, key, ca = tls or ("", "", "")
            router = _router(ZenohEndpoints(listen=tuple(listen), mode="router", lease_ms=lease_ms,
                                            tls_cert=str(Path(cert).resolve()) if cert else "",
                                            tls_key=str(Path(key).resolve()) if key else ""))
        except Exception as e:  # e.g. an address not on this host: bad input, nothing started
            shutil.rmtree(run_dir, ignore_errors=True)
            raise ConfigError("--listen", f"cannot listen on {', '.join(listen)}: "
                              f"{str(e).split(' at /')[0]}") from None
        return router, {"connect": list(listen), "listen": [], "mode": "client", "lease_ms": lease_ms,
                        **({"tls_ca": str(Path(tls[2]).resolve())} if tls else {})}, widened
    for _attempt in range(5):
        port = free_port()
        try:
            router = _router(ZenohEndpoints(listen=(f"tcp/127.0.0.1:{port}",), mode="router",
                                            lease_ms=lease_ms))
        except Exception:
            continue
        return router, {"connect": [f"tcp/127.0.0.1:{port}"], "listen": [], "mode": "client",
                        "lease_ms": lease_ms}, False
    raise RuntimeError("could not open the run's Zenoh router on loopback")


def watch_kills(router: Any, rid: str, run_key: bytes | None) -> tuple[Any, Any]:
    """A queue of the node numbers the world asks the launcher to end (NODE_STATUS KILLED on the
    ctl key, from the world's system id only), and its subscriber."""
    from comms.mavlink import Decoder, mav  # noqa: PLC0415 - pymavlink: when a run starts (--help stays fast)

    kills: _queue.SimpleQueue[int] = _queue.SimpleQueue()
    dec = Decoder(run_key, bound=True)

    def _on_ctl(payload: bytes, key: str) -> None:
        try:
            for m in dec.decode(payload, key):
                if m.get_type() == "NODE_STATUS" and m.status == mav.PICKET_NODE_KILLED \
                        and m.get_srcSystem() == nodes.WORLD_SYSID:
                    kills.put(int(m.node))
        except Exception:
            pass

    return kills, subscribe(router, keys.ctl(rid), _on_ctl)


def close(session: Any, ctl_sub: Any, radio: Any = None) -> None:
    """The kill watch undeclared (whatever state it is in), the session and the radio router's
    (if any) closed."""
    try:
        ctl_sub.undeclare()
    except Exception:
        pass
    for s in (session, radio):
        if s is not None:
            s.close()
