"""The agent process: a thin shell that moves one node's frames over Zenoh.

    python -m agents robot    --run-dir DIR --node r3
    python -m agents intruder --run-dir DIR --node x1

Start-up handshake: the node declares its subscriptions, then sends HEARTBEATs every 50 ms on its
command key (and, for robots, on its neighbour-state key). A robot reports ``MAV_STATE_STANDBY``
once it has heard every neighbour, i.e. once its own subscriptions carry traffic; the world starts
tick 0 when every node is on standby. Then, each tick: observation in -> (robots) state out,
neighbours' states in, with a deadline -> command out.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import traceback
from pathlib import Path
from typing import Any

from agents.dispatch import Stop, WorldLost, dispatch
from comms import access, keys
from comms.faults import FaultTimeline
from comms.link import Link, ZenohTransport
from comms.mavlink import mav
from comms.planes import Planes, radio_endpoints
from comms.session import ZenohEndpoints, open_session
from picket import kinds, nodes, rng, runinfo
from picket.contracts import AgentNode, TelemetryStream
from picket.proc import install_exit_handlers, usage
from picket.runinfo import RunInfo, write_json_atomic
from picket.scenarios.load import loads

#: Exit codes
EXIT_OK, EXIT_ERROR, EXIT_STARTUP, EXIT_WORLD_LOST = 0, 1, 3, 4
#: bytes of disk held for this node's results/<node>.json (runinfo.reserve; they are 1-2 KiB)
RESULT_RESERVE = 8 * 1024


def heartbeat(ready: bool) -> Any:
    return mav.MAVLink_heartbeat_message(
        mav.MAV_TYPE_GROUND_ROVER, mav.MAV_AUTOPILOT_INVALID, 0, 0,
        mav.MAV_STATE_STANDBY if ready else mav.MAV_STATE_BOOT, 3)


def run(role: str, run_dir: Path, node_name: str) -> int:
    """Run node ``node_name``, a ``role`` ("robot" or "intruder") of the run in ``run_dir``, until
    the world stops it; the process's exit code."""
    install_exit_handlers()
    info = RunInfo.read(run_dir)
    sc = loads((run_dir / runinfo.SCENARIO).read_text())
    runinfo.reserve(runinfo.reserve_path(run_dir / runinfo.RESULTS, node_name), RESULT_RESERVE, required=False)
    table = nodes.sysid_table(sc.n_robots, len(sc.intruders))
    idx = nodes.index_of(node_name)
    tel = kinds.telemetry_class(kinds.of(sc))(info.run_id, node_name, run_dir / runinfo.PARTS / f"{node_name}.rrd",
                                              info.grpc_url, info.telemetry and sc.telemetry.enabled)
    ep = ZenohEndpoints.from_dict(info.endpoints)
    session = open_session(ep, **access.credentials(info, run_dir, node_name))
    transport = _transport(session, info, run_dir, node_name, role, sc)
    node: AgentNode | None = None
    node_tel = tel if tel.enabled else None  # a node skips its telemetry work without one
    link: Link | None = None
    status = "error"
    stats: dict[str, Any] = {"neighbour_timeouts": 0, "ticks": 0}
    if isinstance(transport, Planes):
        stats["radio_lost"] = []  # [sender, tick] of every batch lost on the radio (PeerInbox.close_tick)
    code = EXIT_ERROR
    try:
        node = make_node(role, sc, info.run_id, idx, node_tel)
        fm = FaultTimeline(sc.seed, sc.dt, kinds.base_faults(sc)) if role == "robot" else None
        link = Link(transport, node_name, nodes.sysid_of(table, node_name), table, fm,
                    signing_key=info.key(run_dir))
        for key, faulty in node.subscriptions():
            link.subscribe(key, faulty)
        transport.declare_alive(keys.alive(info.run_id, node_name))
        link.watch_alive(keys.alive(info.run_id, nodes.WORLD))
        if not _handshake(role, node, link, sc, node_name, keys.cmd(info.run_id, node_name), len(table)):
            code = EXIT_STARTUP
            return code
        stats["cpu_start_s"] = usage()["cpu_s"]  # CPU of the start-up (imports, sessions, handshake)
        code = _lock_step(role, node, link, sc, node_name, stats)
        return code
    except Stop:
        status = "stopped"
        code = EXIT_OK
        return code
    except WorldLost:  # stop safely: a zero command, then the results and telemetry are flushed
        t_lost = time.time()
        if _stop_queued(link):  # the world ended normally and its STOP is already here
            status, code = "stopped", EXIT_OK
            return code
        status = "world_lost"
        code = EXIT_WORLD_LOST
        print(f"{node_name}: the world is gone (liveliness), stopping", file=sys.stderr)
        try:
            if link is not None and node is not None:
                link.send(keys.cmd(info.run_id, node_name), node.zero_command())
        except Exception:
            pass
        stats["world_lost_at"] = t_lost
        return code
    except SystemExit as e:
        status = "signalled"
        code = int(e.code) if isinstance(e.code, int) else EXIT_ERROR
        return code
    except Exception:
        traceback.print_exc()
        code = EXIT_ERROR
        return code
    finally:
        try:
            _write_result(run_dir, node_name, node, link, {"status": status, "exit_code": code, **stats})
        finally:
            tel.close()
            if status == "world_lost":
                # results and recording are on disk; the world (or the network to it) is gone, and
                # closing a session whose link died with data unacknowledged blocks for zenoh's
                # 10-s socket linger (docs/multihost.md): leave, the kernel closes the sockets
                os._exit(code)
            transport.close()
            session.close()


def _transport(session: Any, info: RunInfo, run_dir: Path, node_name: str, role: str,
               sc: Any) -> ZenohTransport | Planes:
    """The node's transport: with a radio plane (``runtime.radio``: "separate", "mesh"), a robot's
    ``nbr`` keys go over a second session, to the radio router or its peers (comms/planes.py,
    which closes it); otherwise everything over ``session``."""
    control = ZenohTransport(session)
    if info.radio is None or role != "robot":
        return control
    mesh = "peers" in info.radio  # peers do not authenticate each other (launch_scripts/run/radio_plane.py)
    radio = open_session(radio_endpoints(info.radio, node_name),
                         **({} if mesh else access.credentials(info, run_dir, node_name)))
    return Planes(control, ZenohTransport(radio, best_effort=sc.runtime.radio_link == "udp"), radio)


def _write_result(run_dir: Path, node_name: str, node: AgentNode | None, link: Link | None,
                  fields: dict[str, Any]) -> None:
    """results/<node>.json: the node's own result, ``fields``, usage, draws and the link report,
    into the space held for it at start; a write that fails says so in one line."""
    res: dict[str, Any] = node.result() if node is not None else {"node": node_name}
    res.update({**fields, "usage": usage(), "draws": rng.drawn()})
    if link is not None:
        res["link"] = link.report()
    runinfo.release(runinfo.reserve_path(run_dir / runinfo.RESULTS, node_name))
    try:
        write_json_atomic(run_dir / runinfo.RESULTS / f"{node_name}.json", res)
    except OSError as e:
        print(f"{node_name}: cannot write results/{node_name}.json: {e.strerror}", file=sys.stderr)


def make_node(role: str, sc: Any, run_id: str, idx: int, node_tel: TelemetryStream | None) -> AgentNode:
    """The scenario kind's node of ``role`` ("robot" or "intruder"; picket/kinds.py)."""
    k = kinds.of(sc)
    cls = kinds.robot_class(k) if role == "robot" else kinds.intruder_class(k)
    return cls(sc, run_id, idx, node_tel)


def _handshake(role: str, node: Any, link: Link, sc: Any, node_name: str, cmd_key: str, n_nodes: int) -> bool:
    """Heartbeat (ready once every neighbour is heard) until the world's START; False when it
    does not come within ``runtime.startup_timeout`` s."""
    peers = {nodes.robot(j) for j in node.neighbours}
    heard: set[str] = set()
    deadline = time.monotonic() + sc.runtime.startup_timeout
    next_hb = 0.0
    # every node heartbeats until the world starts; with many nodes on few cores a 50-ms beat
    # from each swamps the world and the router (N = 100: 4,000 frames/s), so it slows with N
    hb_period = 0.05 * max(1.0, n_nodes / 12)
    while True:
        now = time.monotonic()
        if now > deadline:
            print(f"{node_name}: no start from the world within {sc.runtime.startup_timeout} s", file=sys.stderr)
            return False
        if now >= next_hb:
            ready = peers <= heard
            link.send(cmd_key, [heartbeat(ready)], droppable=True)
            if role == "robot":
                link.send(node.state_key(), [heartbeat(ready)], droppable=True)
            next_hb = now + hb_period
        arr = link.recv(max(0.0, next_hb - time.monotonic()))
        if arr is None:
            continue
        if "/nbr/" in arr.key:
            heard.add(arr.sender)
        if dispatch(node, link, arr):
            return True


def _lock_step(role: str, node: Any, link: Link, sc: Any, node_name: str, stats: dict[str, Any]) -> int:
    """Tick after tick: a robot waits for its neighbours (up to ``neighbour_deadline``), decides
    and sends; every node then waits for the world's next observation. Ends by Stop / WorldLost
    (raised from dispatch), or EXIT_WORLD_LOST when nothing comes to a robot from the world for
    long. An intruder has no such limit: the world stops observing one that has left (escaped,
    caught), and it then waits for the STOP or for the world's token to go, however long the run
    goes on (it used to give up after the limit, and fail a slow run: docs/radio.md)."""
    idle = max(sc.runtime.command_deadline, sc.runtime.neighbour_deadline) * 4 + 10.0 if role == "robot" else None
    while True:
        if role == "robot":
            wait_until = time.monotonic() + sc.runtime.neighbour_deadline
            while node.waiting_for():
                left = wait_until - time.monotonic()
                if left <= 0:
                    stats["neighbour_timeouts"] += 1
                    break
                a = link.recv(left)
                if a is not None:
                    dispatch(node, link, a)
            node.settle()  # the frames it has, in sender order (agents/peers.py)
            for key, msgs in node.decide():
                link.send(key, msgs)
            if "radio_lost" in stats:  # a radio plane: what did not come in time is lost
                _trace_radio(node, stats)
        stats["ticks"] += 1
        t_idle = None if idle is None else time.monotonic() + idle  # wait for the next observation
        while True:
            a = link.recv(None if t_idle is None else max(0.0, t_idle - time.monotonic()))
            if a is None:  # only with a limit: without, recv waits for the next batch
                print(f"{node_name}: nothing from the world for {idle:.0f} s, stopping", file=sys.stderr)
                return EXIT_WORLD_LOST
            if dispatch(node, link, a):
                break


def _trace_radio(node: Any, stats: dict[str, Any]) -> None:
    """A robot on a radio plane has decided: its neighbours' batches of the tick that did not come
    are lost (results: ``radio_lost``, [sender, tick]; the recording: ``radio/<node>/lost``)."""
    live, lost = node.close_tick()
    stats["radio_lost"].extend([j, node.tick] for j in lost)
    stats["radio_late"] = node.radio_late  # of the lost batches, those that came too late
    if node.tel is not None:
        node.tel.radio_trace(node.tick, live, lost)


def _stop_queued(link: Link | None) -> bool:
    """Whether a RUN_CONTROL STOP is among the frames already received (looked at for 0.1 s)."""
    if link is None:
        return False
    deadline = time.monotonic() + 0.1
    while (left := deadline - time.monotonic()) > 0:
        a = link.recv(left)
        if a is None:
            break
        if a.key.endswith("/ctl") and any(m.get_type() == "RUN_CONTROL" and m.command == 1 for m in a.delivered):
            return True
    return False


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m agents", description="Run one picket agent process.")
    ap.add_argument("role", choices=["robot", "intruder"])
    ap.add_argument("--run-dir", required=True, type=Path)
    ap.add_argument("--node", required=True, help="r<i> or x<j>")
    a = ap.parse_args(argv)
    return run(a.role, a.run_dir, a.node)
