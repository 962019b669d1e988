"""The world process: a thin shell that runs :class:`WorldNode`'s lock-step over Zenoh.

    python -m world --run-dir DIR

It waits until every node reports standby (see agents/process.py), then ticks: observations
out, commands in (deadline ``runtime.command_deadline``; a missing command is an event and is
treated as zero), integrate. It writes ``events.jsonl`` line by line (one append write per whole
line) and ``results/world.json`` atomically at the end, whatever the end (finished, signalled,
error), and sends RUN_CONTROL STOP.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

from comms import access, keys
from comms.link import Arrival, Link, ZenohTransport
from comms.mavlink import mav
from comms.session import ZenohEndpoints, open_session
from picket import kinds, nodes, rng, runinfo
from picket.contracts import ScenarioSpec, WorldNode
from picket.proc import install_exit_handlers, usage
from picket.runinfo import RunInfo, write_json_atomic
from picket.scenarios.load import loads

#: s the world waits, after its STOP, for the nodes' liveliness tokens to go before it closes its
#: own session: a node must see the STOP before it sees the world's token go (else it would take
#: a normal end for the world's death, exit EXIT_WORLD_LOST and fail the run)
STOP_GRACE = 2.0

EXIT_OK, EXIT_ERROR, EXIT_STARTUP = 0, 1, 3
REASON_FINISHED, REASON_INTERRUPTED, REASON_ERROR = 0, 1, 2
#: bytes of disk held per node of the run for results/world.json (runinfo.reserve); it is ~0.6 KiB
#: a node (7 nodes: 4.4 KiB)
RESULT_RESERVE = 4 * 1024


#: s between the world's progress files (runinfo.write_progress)
PROGRESS_EVERY = 1.0

def _lock_step(world: WorldNode, link: Link, sc: ScenarioSpec, run_dir: Path, timing: dict[str, Any],
               take: Callable[[Arrival], bool], after_obs: Callable[[], None]) -> None:
    """The lock-step until ``world.done()``: per tick the arrivals between ticks (paced by
    ``runtime.real_time`` when it is > 0), the observations out, ``after_obs()`` (kills, fault
    acknowledgements), the commands in until ``runtime.command_deadline``, one integration.
    Counts ``timing["ticks"]``, sets ``timing["loop_s"]``, writes progress.json at tick 0 (the
    launcher's sign that the run started) and about once a second after."""
    t_loop = time.monotonic()
    pace = sc.runtime.real_time
    total = int(round(sc.duration / sc.dt)) if getattr(sc, "duration", None) else None
    next_progress = t_loop
    while not world.done():
        if (now := time.monotonic()) >= next_progress:
            runinfo.write_progress(run_dir, world.core.tick, total, world.core.tick * sc.dt, now - t_loop)
            next_progress = now + PROGRESS_EVERY
        if pace > 0:  # paced: tick t starts no earlier than t·dt·real_time after the first
            due = t_loop + timing["ticks"] * sc.dt * pace
            while (left := due - time.monotonic()) > 0:
                a = link.recv(left)
                if a is not None:
                    take(a)
        while (a := link.recv(0.0)) is not None:  # injections that came between ticks
            take(a)
        for key, msgs in world.observations():
            link.send(key, msgs)
        after_obs()
        pending = world.expected() - set(world.lost)
        cmd_deadline = time.monotonic() + sc.runtime.command_deadline
        while pending:
            left = cmd_deadline - time.monotonic()
            if left <= 0:
                break
            a = link.recv(left)
            if a is not None:
                take(a)
                pending = world.expected() - set(world.lost)
        world.integrate(pending)
        timing["ticks"] += 1
    timing["loop_s"] = time.monotonic() - t_loop


def _await_ready(want: set[str], link: Link, transport: ZenohTransport, run_id: str, timeout: float,
                 fault_key: str, world: WorldNode, send_acks: Callable[[], None],
                 note_alive: Callable[[Arrival], None]) -> bool:
    """Start-up: wait until every node in ``want`` is on standby (HEARTBEAT) and its observation
    key is matched by the world's publisher (tick 0 is the first frame on it, and must not go out
    before the route to its subscriber is known). An injection that comes meanwhile is queued for
    tick 0 and acknowledged. False (and one line on stderr) after ``timeout`` s."""
    ready: set[str] = set()
    unmatched = {keys.obs(run_id, n): n for n in want}
    deadline = time.monotonic() + timeout
    while ready != want or unmatched:
        unmatched = {k: n for k, n in unmatched.items() if not transport.matched(k)}
        if ready == want and not unmatched:
            break
        left = deadline - time.monotonic()
        if left <= 0:
            print(f"world: nodes not ready after {timeout} s: {sorted(want - ready)}; not reachable on "
                  f"their observation key: {sorted(unmatched.values())}", file=sys.stderr)
            return False
        a = link.recv(min(left, 0.5 if ready != want else 0.005))
        if a is None:
            continue
        note_alive(a)
        if a.key == fault_key:  # an injection before tick 0: applied at tick 0
            world.on_fault_event(a.delivered)
            send_acks()
        for m in a.delivered:
            if m.get_type() == "HEARTBEAT" and m.system_status == mav.MAV_STATE_STANDBY:
                ready.add(a.sender)
    return True


class _Trajectory:
    """results/trajectory.json streamed to a part file (a JSON list, one tick a line; renamed at the
    end by :func:`_write_results`): the world keeps nothing per tick in memory. Each row is one
    write, so on a full disk the file ends with a whole row. Called with each tick's row, a JSON
    object whatever the kind's world node gives (``WorldNode.on_record``), written with sorted keys."""

    def __init__(self, run_dir: Path):
        self.part = run_dir / runinfo.RESULTS / ".trajectory.json.part"
        self.fd = os.open(self.part, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_APPEND, 0o644)
        runinfo.append_whole(self.fd, b"[")
        self.rows = 0

    def __call__(self, row: dict[str, Any]) -> None:
        runinfo.append_whole(self.fd, (("\n" if self.rows == 0 else ",\n") + json.dumps(row, sort_keys=True)).encode())
        self.rows += 1


class _Arrivals:
    """What the world does with each arrival, and the frames it sends after a tick's observations."""

    def __init__(self, world: WorldNode, link: Link, run_id: str):
        self.world, self.link, self.run_id = world, link, run_id
        self.fault_key = keys.fault(run_id)
        self.started = False  # node losses count from tick 0 on
        self.alive: set[str] = set()  # the nodes whose liveliness token is up, as far as the world has seen

    def note_alive(self, a: Arrival) -> None:
        if a.alive is not None and a.sender != nodes.WORLD:
            (self.alive.add if a.alive else self.alive.discard)(a.sender)

    def take(self, a: Arrival) -> bool:
        """One arrival during a tick: a command (True if it answered the tick), an injection, or a
        node's liveliness change (a robot whose token goes is lost: see FaultApplier.on_node_lost)."""
        if a.alive is not None:
            self.note_alive(a)
            if self.started:
                (self.world.on_node_back if a.alive else self.world.on_node_lost)(a.sender, time.time())
            return False
        if a.key == self.fault_key:
            self.world.on_fault_event(a.delivered)
            self.send_acks()
            return False
        return self.world.on_command(a.sender, a.delivered)

    def send_acks(self) -> None:
        if self.world.fault_acks:
            self.link.send(keys.fault_ack(self.run_id), self.world.fault_acks)
            self.world.fault_acks = []

    def after_obs(self) -> None:
        """Kill requests to the launcher (it ends those processes) and fault acknowledgements."""
        w = self.world
        for node in w.kill_requests:
            self.link.send(keys.ctl(self.run_id), [mav.MAVLink_node_status_message(
                w.core.tick, w.sysid_of[node], mav.PICKET_NODE_KILLED)])
        w.kill_requests.clear()
        self.send_acks()


def _open_link(info: RunInfo, run_dir: Path, table: dict[int, str]) -> tuple[Any, ZenohTransport, Link]:
    """The world's Zenoh session, transport and link: commands and injections in, every node's
    liveliness watched, its own token declared."""
    ep = ZenohEndpoints.from_dict(info.endpoints)
    session = open_session(ep, **access.credentials(info, run_dir, nodes.WORLD))
    transport = ZenohTransport(session)
    link = Link(transport, nodes.WORLD, nodes.WORLD_SYSID, table, signing_key=info.key(run_dir))
    link.subscribe(keys.cmd_all(info.run_id))
    link.subscribe(keys.fault(info.run_id))
    transport.declare_alive(keys.alive(info.run_id, nodes.WORLD))
    link.watch_alive(keys.alive_all(info.run_id))
    return session, transport, link


def run(run_dir: Path) -> int:
    install_exit_handlers()
    info = RunInfo.read(run_dir)
    sc = loads((run_dir / runinfo.SCENARIO).read_text())
    table = nodes.sysid_table(sc.n_robots, len(sc.intruders))
    k = kinds.of(sc)
    tel = kinds.telemetry_class(k)(info.run_id, "world", run_dir / runinfo.PARTS / "world.rrd",
                                   info.grpc_url, info.telemetry and sc.telemetry.enabled)
    events = _EventLog(run_dir / runinfo.EVENTS)
    runinfo.reserve(runinfo.reserve_path(run_dir / runinfo.RESULTS, "world"), RESULT_RESERVE * len(table),
                    required=False)
    node_tel = tel if tel.enabled else None  # a node skips its telemetry work without one
    # built before any Zenoh session: a node that fails to build ends the process at once
    world = kinds.world_class(k)(sc, info.run_id, events.emit, node_tel)
    session, transport, link = _open_link(info, run_dir, table)
    world.on_record = traj = _Trajectory(run_dir)
    arr = _Arrivals(world, link, info.run_id)
    status, reason, code = "error", REASON_ERROR, EXIT_ERROR
    timing: dict[str, Any] = {"startup_s": None, "loop_s": None, "ticks": 0}
    try:
        t_start = time.monotonic()
        want = set(world.robots) | set(world.intruders)
        if not _await_ready(want, link, transport, info.run_id, sc.runtime.startup_timeout, arr.fault_key,
                            world, arr.send_acks, arr.note_alive):
            status, code = "startup_failed", EXIT_STARTUP
            return code
        timing["startup_s"] = time.monotonic() - t_start
        arr.started = True
        events.emit({"type": "run_start", "tick": 0, "run_id": info.run_id, "seed": sc.seed, "nodes": sorted(want)})
        timing["cpu_start_s"] = usage()["cpu_s"]  # CPU of the start-up (imports, sessions, handshake)
        _lock_step(world, link, sc, run_dir, timing, arr.take, arr.after_obs)
        status, reason, code = "finished", REASON_FINISHED, EXIT_OK
        return code
    except SystemExit as e:
        status, reason = "interrupted", REASON_INTERRUPTED
        code = int(e.code) if isinstance(e.code, int) else EXIT_ERROR
        return code
    except Exception as e:
        status = _failed(e, world.core.tick)
        return code
    finally:
        try:
            link.send(keys.ctl(info.run_id),
                      [mav.MAVLink_run_control_message(world.core.tick, mav.PICKET_RUN_STOP, reason)])
        except Exception:
            pass
        try:
            _finish(run_dir, world, events, link, traj, arr, {"status": status, "exit_code": code, "timing": timing})
        finally:
            events.close()
            tel.close()
            transport.close()
            session.close()


def _finish(run_dir: Path, world: WorldNode, events: _EventLog, link: Link, traj: _Trajectory, arr: _Arrivals,
            verdict: dict[str, Any]) -> None:
    """The run's end: the link table logged, run_end in events.jsonl, results/world.json and the
    trajectory written, then up to STOP_GRACE s for the nodes to end."""
    world.log_link_table()
    try:
        events.emit({"type": "run_end", "tick": world.core.tick, "status": verdict["status"]})
    except OSError:  # a full disk: the file ends with the last whole event
        pass
    _write_results(run_dir, {**world.result(), **verdict, "trajectory_digest": world.trajectory_digest(),
                             "events_written": events.n, "link": link.report(), "usage": usage(),
                             "draws": rng.drawn()}, traj.fd, traj.part)
    _await_stopped(link, arr.alive, arr.note_alive)


class _EventLog:
    """events.jsonl: one write(2) per whole line on an O_APPEND descriptor (runinfo.append_whole),
    so a reader, a kill -9 at any moment or a full disk never leaves half an event; ``n`` events
    written; fsynced at ``close``."""

    def __init__(self, path: Path) -> None:
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        self.n = 0

    def emit(self, ev: dict[str, Any]) -> None:
        runinfo.append_whole(self.fd, (json.dumps(ev, sort_keys=True) + "\n").encode())
        self.n += 1

    def close(self) -> None:
        try:
            os.fsync(self.fd)
        finally:
            os.close(self.fd)


def _failed(e: Exception, tick: int) -> str:
    """The world's status after the error ``e`` ended its run at ``tick``: ``disk_full`` (said in
    one line) or ``error`` (with the traceback)."""
    if isinstance(e, OSError) and e.errno in runinfo.DISK_FULL:
        print(f"world: the disk is full ({e.strerror}): the run stops at tick {tick}; "
              f"{runinfo.EVENTS} is whole up to there", file=sys.stderr)
        return "disk_full"
    traceback.print_exc()
    return "error"


def _write_results(run_dir: Path, res: dict[str, Any], traj: int, traj_part: Path) -> None:
    """results/world.json into the space reserved for it at start, then the streamed trajectory
    (``traj``: its descriptor) closed and renamed: a list of the whole rows written, also after a
    full disk cut it short. A failure says so in one line (the part file is then removed)."""
    runinfo.release(runinfo.reserve_path(run_dir / runinfo.RESULTS, "world"))
    try:
        write_json_atomic(run_dir / runinfo.RESULTS / "world.json", res)
    except OSError as e:
        print(f"world: cannot write results/world.json: {e.strerror}", file=sys.stderr)
    try:
        runinfo.append_whole(traj, b"\n]\n")
        os.fsync(traj)
        os.replace(traj_part, run_dir / runinfo.RESULTS / "trajectory.json")
    except OSError as e:
        print(f"world: cannot finish results/trajectory.json: {e.strerror}", file=sys.stderr)
        traj_part.unlink(missing_ok=True)
    finally:
        os.close(traj)


def _await_stopped(link: Link, alive: set[str], note_alive: Callable[[Arrival], None]) -> None:
    """Wait up to STOP_GRACE s for every node whose token is up to end (its token goes)."""
    deadline = time.monotonic() + STOP_GRACE
    try:
        while alive and (left := deadline - time.monotonic()) > 0:
            a = link.recv(left)
            if a is not None:
                note_alive(a)
    except BaseException:  # a second signal: close now
        pass


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m world", description="Run the picket world process.")
    ap.add_argument("--run-dir", required=True, type=Path)
    a = ap.parse_args(argv)
    return run(a.run_dir)
