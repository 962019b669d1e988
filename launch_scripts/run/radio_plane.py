"""The radio plane as the launcher makes it (``runtime.radio``, docs/radio.md; the robots' side is
comms/planes.py):

- ``"separate"``: a second router, the radio router, which the launcher hosts beside the run's
  router, on ``--radio-listen`` endpoints or a free loopback port of ``runtime.radio_link``; every
  robot is a client of it, with the control plane's users and access control.
- ``"mesh"``: no router; each robot is a Zenoh peer listening on its own endpoint
  (``--radio-listen rI=udp/IP:PORT`` for each robot, or a free loopback port) and connected to
  every other robot's, so that a network cut between two groups of robots is exactly a partition
  of those groups (a peer forwards nothing for others). Peers do not authenticate each other;
  every frame is still signed, and a receiver checks that its sender owns its key.

Either way ``runtime.json`` → ``radio`` holds what a robot needs to open its radio session
(comms/planes.py: ``radio_endpoints``).
"""

from __future__ import annotations

import shutil
import socket
from pathlib import Path
from typing import Any

from comms import access
from comms.session import ZenohEndpoints, open_router, open_session
from launch_scripts.run.router import free_port
from picket import nodes
from picket.config import ConfigError

#: the radio plane's sessions: lease = this × the run's lease, with RADIO_KEEP_ALIVE keep-alives
#: a lease, so a session survives 39 lost packets in a row (at loss 0.5: once in 5·10^11)
RADIO_LEASE_FACTOR = 10
RADIO_KEEP_ALIVE = 40


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _free(link: str) -> str:
    return f"{link}/127.0.0.1:{free_udp_port() if link == 'udp' else free_port()}"


def _named(listen: tuple[str, ...]) -> dict[str, str]:
    """A mesh's ``--radio-listen rI=ENDPOINT`` values as robot -> endpoint."""
    return dict(e.partition("=")[::2] for e in listen)


def check_radio(listen: tuple[str, ...], runtime: Any, n_robots: int) -> None:
    """``--radio-listen`` needs a radio plane and endpoints of its link; with a mesh, one
    ``rI=ENDPOINT`` for each robot."""
    if listen and runtime.radio == "shared":
        raise ConfigError("--radio-listen", 'needs runtime.radio = "separate" or "mesh"')
    link = runtime.radio_link
    if runtime.radio == "mesh" and listen:
        named = _named(listen)
        want = {nodes.robot(i) for i in range(1, n_robots + 1)}
        if set(named) != want or len(named) != len(listen):
            raise ConfigError("--radio-listen", f"a mesh wants one rI={link}/IP:PORT for each robot r1..r{n_robots}")
        listen = tuple(named.values())
    bad = [e for e in listen if not e.startswith(f"{link}/")]
    if bad:
        raise ConfigError("--radio-listen", f"{bad[0]} is not a {link}/ endpoint (runtime.radio_link = {link!r})")


def open_radio(listen: tuple[str, ...], link: str, lease_ms: int, run_dir: Path,
               auth: tuple[str, dict[str, Any]] | None = None) -> tuple[Any, dict[str, Any]]:
    """The radio router: on ``listen``, else on a free loopback port of ``link``. Returns (session,
    the endpoints the robots connect to). ``auth`` as router.open_router's."""
    lease = lease_ms * RADIO_LEASE_FACTOR
    for _attempt in range(5):
        here = listen or (_free(link),)
        ep = ZenohEndpoints(listen=tuple(here), mode="router", lease_ms=lease, keep_alive=RADIO_KEEP_ALIVE)
        try:
            s = open_router(ep, *auth) if auth is not None else open_session(ep)
        except Exception as e:
            if listen:
                shutil.rmtree(run_dir, ignore_errors=True)
                raise ConfigError("--radio-listen", f"cannot listen on {', '.join(listen)}: "
                                  f"{str(e).split(' at /')[0]}") from None
            continue
        return s, {"connect": list(here), "listen": [], "mode": "client", "lease_ms": lease,
                   "keep_alive": RADIO_KEEP_ALIVE}
    raise RuntimeError("could not open the radio plane's Zenoh router on loopback")


def mesh(listen: tuple[str, ...], link: str, n_robots: int, lease_ms: int) -> dict[str, Any]:
    """A mesh's ``runtime.json`` entry: each robot's own endpoint (``peers``)."""
    named = _named(listen)
    peers = {nodes.robot(i): named.get(nodes.robot(i)) or _free(link) for i in range(1, n_robots + 1)}
    return {"mode": "peer", "peers": peers, "lease_ms": lease_ms * RADIO_LEASE_FACTOR, "keep_alive": RADIO_KEEP_ALIVE}


def open_radio_plane(sc: Any, rid: str, listen: tuple[str, ...], lease_ms: int, run_dir: Path, run_key: bytes | None,
                     control: Any) -> tuple[Any, dict[str, Any] | None]:
    """What the launcher holds of the radio plane (its router, or None) and ``runtime.json`` →
    ``radio`` (None for a shared plane); the radio router's users are the robots, with the
    control plane's access control."""
    rt = sc.runtime
    if rt.radio == "shared":
        return None, None
    if rt.radio == "mesh":
        return None, mesh(listen, rt.radio_link, sc.n_robots, lease_ms)

    robots = [nodes.robot(i) for i in range(1, sc.n_robots + 1)]
    auth = (access.dictionary(run_key, robots), access.acl(rid, robots)) if run_key is not None else None
    try:
        return open_radio(listen, rt.radio_link, lease_ms, run_dir, auth)
    except BaseException:
        control.close()
        raise
