"""A hostile process for tests/system/test_reliability.py: it joins a live run's Zenoh router and tries to
move the robots.

    python tests/system/spoofer.py RUN_DIR SECONDS OUT.json [--as NODE]

It reads the run's endpoints and id from ``runtime.json`` (not its key), listens to the world's
observations to learn the current tick, and for SECONDS sends, every time it learns of a tick:

- ``unsigned``: a full-speed command for that tick from every robot, on each robot's own command
  key, with each robot's system id and no signature, plus a fake observation to every robot;
- ``forged``: the same signed with a key of its own;
- ``replay``: every genuine (signed) batch it overheard on the command and observation keys,
  published again;
- ``relay``: every genuine batch it overheard, published on the same kind of key of the next node
  (``obs/r1`` -> ``obs/r2``, ``cmd/r2`` -> ``cmd/r3``, ``nbr/idx/3`` -> ``nbr/idx/4``): the attack
  that turned an interception into an escape before frames were bound to their keys.

With ``--as NODE`` it connects with NODE's Zenoh credentials (a compromised node's: derived from
the run key, which the test hands it; it still signs nothing with it) and also holds the
liveliness token of every other robot; without, it connects with none, and a run whose router
authenticates refuses it at connect: OUT.json then says ``{"refused": "<zenoh's error>"}``.

It writes how many batches it sent of each kind to OUT.json. It goes through comms/ like every
picket process (so Zenoh stays behind one module).
"""

from __future__ import annotations

import json
import os
import queue
import sys
import time
from pathlib import Path

from comms import access, keys
from comms import mavlink as M
from comms.link import ZenohTransport
from comms.mavlink import mav
from comms.session import ZenohEndpoints, open_session
from picket import runinfo


def _next_node_key(key: str, n: int) -> str:
    """The same kind of key for the next robot (r_n -> r1; an intruder's -> r1)."""
    head, last = key.rsplit("/", 1)
    i = int(last.lstrip("rx")) if last.lstrip("rx").isdigit() else 0
    nxt = i % n + 1 if last.startswith("r") or last.isdigit() else 1
    return f"{head}/{'' if last.isdigit() else 'r'}{nxt}"


def main(run_dir: Path, seconds: float, out: Path, as_node: str = "") -> int:
    info = runinfo.RunInfo.read(run_dir)
    sc = json.loads((run_dir / runinfo.SCENARIO).read_text())
    n = int(sc["robots"]["n"])
    ep = ZenohEndpoints(connect=tuple(info.endpoints["connect"]), mode="client", connect_timeout_ms=3000)
    heard: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
    reader = M.Decoder()  # no key: it can read signed frames, it cannot make them
    sent = {"unsigned": 0, "forged": 0, "replay": 0, "relay": 0, "tokens": 0}
    creds = access.credentials(info, run_dir, as_node) if as_node else {}
    try:
        session = open_session(ep, **creds)
    except Exception as e:  # refused at connect (no or wrong credentials)
        out.write_text(json.dumps({"refused": str(e)}))
        return 0
    with session:
        s = ZenohTransport(session)
        if as_node:  # forge the liveliness of every other robot
            for i in range(1, n + 1):
                if f"r{i}" != as_node:
                    s.declare_alive(keys.alive(info.run_id, f"r{i}"))
                    sent["tokens"] += 1
            out.with_suffix(".ready").write_text("")
        for k in ("obs/*", "cmd/*", "nbr/idx/*") + ((f"obs/{as_node}",) if as_node else ()):
            s.subscribe(f"{keys.root(info.run_id)}/{k}", lambda key, payload: heard.put((key, payload)))
        own_key = M.new_signing(os.urandom(32))
        unsigned = {i: M.Encoder(1 + i) for i in range(1, n + 1)}
        forged = {i: M.Encoder(1 + i, signing=own_key) for i in range(1, n + 1)}
        fake_world, fake_world_forged = M.Encoder(1), M.Encoder(1, signing=M.new_signing(os.urandom(32)))
        last_tick = -1
        seen: set[bytes] = set()
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            try:
                key, payload = heard.get(timeout=0.05)
            except queue.Empty:
                continue
            if payload in seen:  # its own frames (a session hears itself), or replayed already
                continue
            seen.add(payload)
            s.publish(key, payload)  # the replay of a genuine batch
            sent["replay"] += 1
            s.publish(_next_node_key(key, n), payload)  # the relay onto another node's key
            sent["relay"] += 1
            msgs = reader.decode(payload)
            tick = next((int(m.tick) for m in msgs if m.get_type() == "PICKET_TICK"), None)
            if tick is None or tick <= last_tick:
                continue
            last_tick = tick
            for i in range(1, n + 1):
                cmd = mav.MAVLink_curve_cmd_message(tick, 3.0, mav.PICKET_CMD_COMPLIANT)
                obs = [mav.MAVLink_picket_tick_message(tick, 0, 1, 0),
                       mav.MAVLink_robot_obs_message(tick, i, mav.PICKET_NODE_ALIVE, 0.0, 0.0, 0.0, 0.0, 0.0)]
                for kind, cmd_enc, obs_enc in (("unsigned", unsigned[i], fake_world),
                                               ("forged", forged[i], fake_world_forged)):
                    for k, b in ((keys.cmd(info.run_id, f"r{i}"), cmd_enc.pack(cmd)),
                                 (keys.obs(info.run_id, f"r{i}"), obs_enc.batch(obs))):
                        seen.add(b)
                        s.publish(k, b)
                        sent[kind] += 1
        s.close()
    out.write_text(json.dumps(sent))
    return 0


if __name__ == "__main__":
    a = sys.argv[1:]
    sys.exit(main(Path(a[0]), float(a[1]), Path(a[2]), a[4] if a[3:4] == ["--as"] else ""))
