"""The one place that opens Zenoh sessions.

Peer mode, multicast and gossip scouting off, explicit endpoints only, loopback by default.
Several hosts: give ``connect`` endpoints of a router (``picket router``, or ``zenohd``) and/or
``listen`` endpoints on a routable address; see docs/multihost.md.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from typing import Any

import zenoh

#: Default lease (ms) of every session: a frozen process is declared gone after about this long.
DEFAULT_LEASE_MS = 1000


@dataclass(frozen=True)
class ZenohEndpoints:
    """Endpoints of one session. Strings like ``tcp/127.0.0.1:7447``."""

    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    mode: str = "peer"
    lease_ms: int = DEFAULT_LEASE_MS
    #: ms to keep trying a connect endpoint; -1 forever (children start before their router
    #: listens). A refused client (wrong credentials) with -1 blocks in open for good.
    connect_timeout_ms: int = -1
    #: TLS (``tls/IP:PORT`` endpoints, docs/multihost.md), PEM file paths: the CA that signed the
    #: router's certificate (a client trusts only it), and a listening router's certificate and key
    tls_ca: str = ""
    tls_cert: str = ""
    tls_key: str = ""
    #: keep-alive messages per lease (0: Zenoh's own, 4); the radio plane's lossy links send
    #: many, so that only a long silence, not a few lost packets, ends a session
    keep_alive: int = 0

    @staticmethod
    def from_dict(d: dict[str, Any]) -> ZenohEndpoints:
        """The endpoints as runtime.json holds them (JSON lists for the tuples)."""
        kw: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
        return ZenohEndpoints(**kw)


#: The environment variable zenoh reads its runtime thread counts from (RON), once per process.
RUNTIME_ENV = "ZENOH_RUNTIME"


def widen_runtime(links: int) -> bool:
    """Give this process's Zenoh runtimes enough worker threads that ``links`` TCP links closing
    at once cannot stall it. Call before the process's first ``open_session``; a ``ZENOH_RUNTIME``
    already in the environment wins. Returns True if it set the variable.

    Why (measured with zenoh 1.10.2, tests/system/test_multihost.py, docs/multihost.md): zenoh sets
    SO_LINGER = 10 s on its TCP links, so closing a link whose peer became unreachable with data
    unacknowledged — a cut cable, once the lease expired — blocks the closing runtime thread in
    close(2) for up to 10 s. With the default thread counts (2 cores), a router that lost two
    clients this way stopped forwarding for ~10 s and healthy nodes' commands missed their
    deadline (10 of 12 runs without this, 0 of 13 with it). Zenoh reads the variable when the
    process's runtime starts, so a later call in the same process changes nothing."""
    if RUNTIME_ENV in os.environ:
        return False
    n = max(4, min(64, int(links) + 2))
    os.environ[RUNTIME_ENV] = "(" + ", ".join(f"{rt}: (worker_threads: {n})"
                                              for rt in ("app", "acc", "tx", "rx", "net")) + ")"
    return True


def make_config(ep: ZenohEndpoints) -> zenoh.Config:
    """A Zenoh config with no scouting and the given explicit endpoints."""
    if ep.mode not in ("peer", "client", "router"):
        raise ValueError(f"zenoh mode must be peer, client or router, not {ep.mode!r}")
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(ep.mode))
    c.insert_json5("listen/endpoints", json.dumps(list(ep.listen)))
    c.insert_json5("connect/endpoints", json.dumps(list(ep.connect)))
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("scouting/gossip/enabled", "false")
    c.insert_json5("transport/link/tx/lease", str(int(ep.lease_ms)))
    if ep.keep_alive:
        c.insert_json5("transport/link/tx/keep_alive", str(int(ep.keep_alive)))
    # Keep retrying a connect endpoint that is not up yet (children start before the hub listens).
    c.insert_json5("connect/timeout_ms", str(int(ep.connect_timeout_ms)))
    c.insert_json5("connect/exit_on_failure", "false")
    tls = {"root_ca_certificate": ep.tls_ca, "listen_certificate": ep.tls_cert, "listen_private_key": ep.tls_key}
    for k, v in tls.items():
        if v:
            c.insert_json5(f"transport/link/tls/{k}", json.dumps(v))
    return c


def open_session(ep: ZenohEndpoints, user: str = "", password: str = "") -> zenoh.Session:
    """Open a Zenoh session; ``user``/``password``: its usrpwd credentials for a router that
    authenticates (comms/access.py). Always close it (``with`` or ``close()``): see the
    hang-on-exit pitfall."""
    c = make_config(ep)
    if user:
        c.insert_json5("transport/auth/usrpwd/user", json.dumps(user))
        c.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    return zenoh.open(c)


def open_router(ep: ZenohEndpoints, dictionary: str, acl: dict[str, Any]) -> zenoh.Session:
    """Open a session in router mode that admits only the users of ``dictionary`` (usrpwd lines
    ``user:password``) and applies the access control ``acl`` (comms/access.py). Zenoh reads the
    dictionary from a file, and only while the session opens: it is written readable by the owner
    alone and removed as soon as the router is up."""
    if ep.mode != "router":
        raise ValueError("open_router needs mode = router")
    c = make_config(ep)
    fd, path = tempfile.mkstemp(prefix="picket-usrpwd-", suffix=".txt")  # mode 0600
    try:
        with os.fdopen(fd, "w") as f:
            f.write(dictionary)
        c.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(path))
        c.insert_json5("access_control", json.dumps(acl))
        return zenoh.open(c)
    finally:
        os.unlink(path)


def reaches_router(session: zenoh.Session) -> bool:
    """Whether this client session still reaches a router (Zenoh's own view of its links)."""
    try:
        return bool(list(session.info.routers_zid()))
    except Exception:
        return False


def subscribe(session: zenoh.Session, key: str, on_payload: Any) -> Any:
    """A subscriber on ``key`` calling ``on_payload(payload bytes, key)`` for each put; the caller
    undeclares it (``.undeclare()``)."""
    return session.declare_subscriber(key, lambda sample: on_payload(sample.payload.to_bytes(), str(sample.key_expr)))
