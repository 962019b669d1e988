"""The world's side of the fault timeline, shared by the world nodes: runtime injections, the
start and end of scenario faults, and kills, applied at the start of a tick."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from comms.faults import FaultTimeline, event_from_spec, spec_from_event, spec_to_dict
from comms.mavlink import mav
from picket import kinds, nodes
from picket.contracts import WorldCore


class _Probe:
    """A stand-in NEIGHBOUR_STATE for the world's own evaluation of the link model."""

    __slots__ = ("x", "y")
    _ID = mav.MAVLINK_MSG_ID_NEIGHBOUR_STATE

    def __init__(self, x: float, y: float):
        self.x, self.y = x, y

    def get_msgId(self) -> int:
        return self._ID


class FaultApplier:
    """Mix-in. The node provides ``sc``, ``faults`` (FaultTimeline), ``robots``, ``table``,
    ``sysid_of``, ``emit``, ``core.tick``, ``missing_commands`` and ``_text(msg, level)``; it gets ``pending``,
    ``killed``, ``kill_requests`` from :meth:`_init_faults`. For :meth:`_comms_view`: ``pairs``
    (ordered robot-name pairs), ``link_view`` and ``tel``."""

    #: set by the shell to take each tick's trajectory row (a kind without one never calls it)
    on_record: Callable[[dict[str, Any]], None] | None = None
    #: the node's own
    core: WorldCore
    missing_commands: dict[str, int]

    def _init_world(self, sc: Any, run_id: str, emit: Any, telemetry: Any, n: int, m: int) -> None:
        """The set-up the kind-registered world nodes share: names and system ids of n robots and m
        intruders, the fault timeline with the kind's base faults (picket/kinds.py), every ordered
        pair of robots for the comms graph."""
        self.sc, self.run_id, self.emit, self.tel = sc, run_id, emit, telemetry
        self.robots = [nodes.robot(i) for i in range(1, n + 1)]
        self.intruders = [nodes.intruder(j) for j in range(1, m + 1)]
        self.table = nodes.sysid_table(n, m)
        self.sysid_of = {v: k for k, v in self.table.items()}
        self.faults = FaultTimeline(sc.seed, sc.dt, kinds.base_faults(sc))
        self._init_faults()
        self.pairs = [(a, b) for a in self.robots for b in self.robots if a != b]
        self.link_view: dict[str, dict[str, int]] = {}  # "rj->ri" -> state -> ticks (recorded runs)

    def _init_faults(self) -> None:
        self.pending: list[tuple[Any, int]] = []  # runtime injections (spec, request id), applied at the next tick
        self.fault_acks: list[Any] = []  # FAULT_ACK frames for the process shell to send
        self.answered: dict[int, Any] = {}  # request id -> its FAULT_ACK (a resent request gets it again)
        self.kill_requests: list[str] = []  # for the process shell: end these processes
        self.killed: dict[str, int] = {}
        self.lost: dict[str, int] = {}  # robots whose process died (liveliness token gone): tick
        self.lost_wall: dict[str, float] = {}  # ... and when the world learnt it (Unix time, s)
        self._lost_new: list[str] = []
        self._back_new: list[str] = []
        self.rejoined: list[dict[str, Any]] = []  # restarted robots: node, tick lost, tick back

    def on_node_lost(self, node: str, wall: float) -> bool:
        """A robot's process is gone (its Zenoh liveliness token disappeared). From now on
        its command is not awaited; from the next tick on it is failed, like a killed robot: it
        stays where it is, a static body, and every teammate gets NODE_STATUS KILLED for it (IGD
        re-plans without it by Alg. 7.2; Ch. 10–11 robots see it as an obstacle). ``wall``: Unix
        time of the detection (the only non-deterministic field of the event, which itself only
        happens when a process really dies). Returns False for an unknown or already failed node."""
        if node in self._back_new:  # back and gone again before the next tick: it stays lost
            self._back_new.remove(node)
            return False
        if node not in self.robots or node in self.killed or node in self.lost:
            return False
        t = self.core.tick
        self.lost[node] = t
        self.lost_wall[node] = wall
        self._lost_new.append(node)
        self.emit({"type": "node_lost", "tick": t, "node": node, "cause": "liveliness", "wall_time": wall})
        self._text(f"tick {t}: {node} lost (its process died)", "ERROR")
        return True

    def on_fault_event(self, msgs: list[Any]) -> None:
        """FAULT_EVENT frames from ``picket fault``: queued, applied at the start of the next tick
        (acknowledged then, naming that tick); a bad one is rejected and acknowledged at once. A
        request id seen before (the CLI resends until it hears back) gets its answer again."""
        for m in msgs:
            if m.get_type() != "FAULT_EVENT":
                continue
            req = int(getattr(m, "request", 0) or 0)
            if req and req in self.answered:
                self.fault_acks.append(self.answered[req])
                continue
            if req and any(r == req for _, r in self.pending):
                continue
            try:
                spec = spec_from_event(m, 0, self.sc.dt, self.table)
                if spec.kind == "kill" and spec.node not in self.robots:
                    raise ValueError(f"kill: no robot {spec.node or '?'!r} (robots are {', '.join(self.robots)})")
                if spec.kind == "kill" and (spec.node in self.killed or spec.node in self.lost
                                            or any(p.kind == "kill" and p.node == spec.node for p, _ in self.pending)):
                    raise ValueError(f"kill: {spec.node} is already dead")
            except Exception as e:  # a bad injection is an event, never a crash
                reason = str(e)
                self.emit({"type": "fault_rejected", "tick": self.core.tick, "reason": reason, "request": req})
                self._ack(req, self.core.tick, False, reason)
                continue
            self.pending.append((spec, req))

    def _ack(self, req: int, tick: int, applied: bool, reason: str = "") -> None:
        if not req:
            return
        msg = mav.MAVLink_fault_ack_message(req, int(tick), int(applied), reason.encode()[:80])
        self.answered[req] = msg
        self.fault_acks.append(msg)

    def _apply_faults(self, t: int, failed: np.ndarray) -> list[Any]:
        """Apply tick t's injections and kills (``failed`` marks killed robots); return the frames
        every robot must get this tick (FAULT_EVENT of new injections, NODE_STATUS of the killed)."""
        dt = self.sc.dt
        frames: list[Any] = []
        for spec, req in self.pending:
            dur = None if spec.end is None else spec.end - spec.start
            spec = dataclasses.replace(spec, start=t * dt, end=None if dur is None else t * dt + dur)
            self.faults.add(spec)
            frames.append(event_from_spec(spec, t, dt, self.sysid_of))
            self._ack(req, t, True)
            self.emit({"type": "fault_injected", "tick": t, "fault": spec_to_dict(spec)})
            self._text(f"tick {t}: runtime fault {spec.kind} {spec_to_dict(spec)}", "WARN")
        self.pending = []
        for spec in self.faults.scanned():
            if spec.source == "runtime" or spec.kind == "kill":
                continue
            if spec.start_tick(dt) == t:
                self.emit({"type": "fault_start", "tick": t, "fault": spec_to_dict(spec)})
                self._text(f"tick {t}: fault {spec.kind} starts", "WARN")
            if spec.end_tick(dt) == t:
                self.emit({"type": "fault_end", "tick": t, "fault": spec_to_dict(spec)})
                self._text(f"tick {t}: fault {spec.kind} ends", "INFO")
        for node in self.faults.kills_at(t):
            if node in self.killed or node not in self.robots:
                continue
            failed[self.robots.index(node)] = True
            self.killed[node] = t
            self.kill_requests.append(node)
            self.emit({"type": "node_killed", "tick": t, "node": node})
            self._text(f"tick {t}: {node} killed", "WARN")
        for node in self._lost_new:
            failed[self.robots.index(node)] = True
        self._lost_new = []
        for node in self._back_new:
            failed[self.robots.index(node)] = False
            t_lost = self.lost.pop(node)
            self.rejoined.append({"node": node, "lost_tick": t_lost, "tick": t})
            self.emit({"type": "node_rejoined", "tick": t, "node": node, "lost_tick": t_lost})
            frames.append(mav.MAVLink_node_status_message(t, self.sysid_of[node], mav.PICKET_NODE_ALIVE))
        self._back_new = []
        for node in [*self.killed, *self.lost]:
            frames.append(mav.MAVLink_node_status_message(t, self.sysid_of[node], mav.PICKET_NODE_KILLED))
        return frames

    def on_node_back(self, node: str, wall: float) -> bool:
        """A lost robot's process is back (restarted by the launcher; its liveliness token is there
        again). From the next tick on it is alive where it stood, gets observations again and its
        command is awaited; teammates get NODE_STATUS ALIVE for it once."""
        if node not in self.lost or node in self._back_new:
            return False
        self._back_new.append(node)
        self._text(f"tick {self.core.tick}: {node} is back (restarted)", "WARN")
        return True

    def fault_summary(self) -> dict[str, Any]:
        """The world result's fault part, common to the world nodes: commands missed per node, the
        killed robots (tick), the fault timeline, and the link view (ticks per state per link)."""
        return {"missing_commands": self.missing_commands, "killed": self.killed, "lost": self.lost,
                "lost_wall_time": self.lost_wall, "rejoined": self.rejoined,
                "faults": [spec_to_dict(f) for f in self.faults.specs],
                "link_view": dict(sorted(self.link_view.items()))}

    def _text(self, msg: str, level: str) -> None:
        if getattr(self, "tel", None) is not None:
            self.tel.text("events", msg, level)

    def _comms_view(self, xy: np.ndarray, failed: np.ndarray) -> None:
        """Evaluate the link model for every pair in ``self.pairs`` this tick (what the receivers
        decide for a frame with ordinal 0: same pure timeline, same positions), count it in
        ``self.link_view``, and draw the comms graph. ``xy``: (n, 2) robot positions, m;
        ``failed``: (n,) killed robots."""
        t = self.core.tick
        state: dict[tuple[int, int], str] = {}
        for a, b in self.pairs:
            ia, ib = self.robots.index(a), self.robots.index(b)
            if failed[ia] or failed[ib]:
                s = "dead"
            else:
                v = self.faults.verdict(a, b, _Probe(float(xy[ia, 0]), float(xy[ia, 1])), 0, t,
                                        (float(xy[ib, 0]), float(xy[ib, 1])))
                s = v.reason if not v.deliver else ("delayed" if v.delay else "up")
            state[(ia, ib)] = s
            d = self.link_view.setdefault(f"{a}->{b}", {})
            d[s] = d.get(s, 0) + 1
        if self.tel is not None:
            counts: dict[str, int] = {}
            for link_state in state.values():
                counts[link_state] = counts.get(link_state, 0) + 1
            self.tel.link_states(counts)
            segs, states = [], []
            for (ia, ib), s in state.items():
                if ia < ib:  # one segment per pair, coloured by the worse direction
                    back = state[(ib, ia)]
                    if s == back == "range" and not getattr(self, "draw_out_of_range", True):
                        continue  # IGD: pairs out of comm range are no link at all
                    segs.append(np.asarray([xy[ia], xy[ib]]))
                    states.append(s if s != "up" else back)
            self.tel.comms(segs, states, self.faults.jams_at(t))
