"""The null protocol: picket's lock-step exchange with no MAVLink, no law and no physics.

The floor of the architecture (docs/performance.md): the same processes (a world, N robots, one
intruder), the same Zenoh sessions (comms/session.py, clients of the launcher's router), the same
publishers (comms/link.py: ZenohTransport, express, real-time priority, blocking), the same keys
and the same hand-off from Zenoh's threads to the main thread. Per tick:

- the world puts one ``OBS_BYTES`` payload on each ``obs/<node>``;
- robot i puts ``NBR_BYTES`` on ``nbr/idx/<i>``, waits for its index neighbours' payloads of the
  tick (i ± 1), then puts ``CMD_BYTES`` on ``cmd/<node>``; the intruder answers at once;
- the world waits for every command of the tick.

A payload is the tick (uint32, little-endian) padded with zeros. ``python -m comms.floor world|node
…`` is started by launch_scripts/bench/floor.py; each process writes ``<out>/<name>.json``: its CPU
(getrusage, every thread) over the lock-step.
"""

from __future__ import annotations

import argparse
import json
import queue
import sys
import time
from pathlib import Path
from typing import Any

from comms import keys
from comms.link import ZenohTransport
from comms.session import ZenohEndpoints, open_session
from picket.proc import usage

OBS_BYTES, NBR_BYTES, CMD_BYTES = 120, 60, 40
STOP = 0xFFFFFFFF
PING, HELLO, READY = b"ping", b"hello", b"ready:"


def payload(tick: int, size: int) -> bytes:
    return tick.to_bytes(4, "little") + bytes(size - 4)


def tick_of(p: bytes) -> int:
    return int.from_bytes(p[:4], "little")


def _write(out: Path, name: str, cpu_s: float, extra: dict[str, Any] | None = None) -> None:
    (out / f"{name}.json").write_text(json.dumps({"cpu_s": round(cpu_s, 4), **(extra or {})}))


def node(rid: str, name: str, index: int, n: int, ep: ZenohEndpoints, out: Path) -> None:
    """A robot (``index`` 1..n, neighbours index ± 1 within 1..n) or the intruder (``index`` 0:
    no neighbours). Answers the world's pings once it has heard a hello from every neighbour, so
    when every node is ready every subscription of the run has delivered."""
    s = open_session(ep)
    t = ZenohTransport(s)
    q: queue.SimpleQueue[tuple[int, bytes]] = queue.SimpleQueue()
    nbrs = [j for j in (index - 1, index + 1) if index and 1 <= j <= n]
    t.subscribe(keys.obs(rid, name), lambda k, p: q.put((-1, p)))
    for j in nbrs:
        def on_nbr(k: str, p: bytes, j: int = j) -> None:
            q.put((j, p))

        t.subscribe(keys.nbr_idx(rid, j), on_nbr)
    me_nbr, me_cmd = keys.nbr_idx(rid, index), keys.cmd(rid, name)
    hello: set[int] = set()
    heard: dict[int, int] = {}
    obs: set[int] = set()
    cpu0 = None
    try:
        while True:
            src, p = q.get()
            if p == PING:
                if nbrs:
                    t.publish(me_nbr, HELLO)
                if len(hello) == len(nbrs):
                    t.publish(me_cmd, READY + name.encode())
                continue
            if p == HELLO:
                hello.add(src)
                continue
            tk = tick_of(p)
            if src < 0:
                if tk == STOP:
                    break
                cpu0 = usage()["cpu_s"] if cpu0 is None else cpu0
                obs.add(tk)
                if nbrs:
                    t.publish(me_nbr, payload(tk, NBR_BYTES))
            else:
                heard[tk] = heard.get(tk, 0) + 1
            if tk in obs and heard.get(tk, 0) >= len(nbrs):
                t.publish(me_cmd, payload(tk, CMD_BYTES))
                obs.discard(tk)
                heard.pop(tk, None)
    finally:
        _write(out, name, usage()["cpu_s"] - (cpu0 or 0.0))
        s.close()


def world(rid: str, names: list[str], ticks: int, ep: ZenohEndpoints, out: Path, deadline: float) -> None:
    """Pings every node until it answers ready (its neighbours hear it), then runs
    ``ticks`` lock-step ticks; writes its loop time and CPU."""
    s = open_session(ep)
    t = ZenohTransport(s)
    q: queue.SimpleQueue[bytes] = queue.SimpleQueue()
    t.subscribe(keys.cmd_all(rid), lambda k, p: q.put(p))
    obs = {nm: keys.obs(rid, nm) for nm in names}
    waiting = set(names)
    end = time.monotonic() + deadline
    while waiting:  # ping the nodes not ready yet (a put before a subscriber is known is lost)
        if time.monotonic() > end:
            raise SystemExit(f"floor: {len(waiting)} of {len(names)} nodes not ready after {deadline} s")
        for nm in waiting:
            t.publish(obs[nm], PING)
        stop_at = time.monotonic() + 0.05
        while (left := stop_at - time.monotonic()) > 0:
            try:
                p = q.get(timeout=left)
            except queue.Empty:
                break
            if p.startswith(READY):
                waiting.discard(p[len(READY):].decode())
    while not all(t.matched(k) for k in obs.values()):
        time.sleep(0.01)
    obs_keys = list(obs.values())
    t0, c0 = time.perf_counter(), usage()["cpu_s"]
    for tk in range(ticks):
        b = payload(tk, OBS_BYTES)
        for k in obs_keys:
            t.publish(k, b)
        got = 0
        while got < len(names):  # a late answer to a ping is not a command of this tick
            p = q.get()
            got += tick_of(p) == tk and not p.startswith(READY)
    loop = time.perf_counter() - t0
    cpu = usage()["cpu_s"] - c0
    stop = payload(STOP, OBS_BYTES)
    for k in obs_keys:
        t.publish(k, stop)
    _write(out, "world", cpu, {"loop_s": round(loop, 4), "ticks": ticks})
    s.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m comms.floor")
    ap.add_argument("role", choices=("world", "node"))
    ap.add_argument("--run-id", required=True)
    ap.add_argument("--endpoints", required=True, help="the session's endpoints (JSON, as runtime.json)")
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--name", default="")
    ap.add_argument("--index", type=int, default=0)
    ap.add_argument("--n", type=int, default=0)
    ap.add_argument("--names", default="")
    ap.add_argument("--ticks", type=int, default=0)
    ap.add_argument("--deadline", type=float, default=120.0)
    a = ap.parse_args(argv)
    ep = ZenohEndpoints.from_dict(json.loads(a.endpoints))
    if a.role == "world":
        world(a.run_id, a.names.split(","), a.ticks, ep, a.out, a.deadline)
    else:
        node(a.run_id, a.name, a.index, a.n, ep, a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
