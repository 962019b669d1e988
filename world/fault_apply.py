"""The world's side of the fault timeline, shared by the world nodes: runtime injections, the
start and end of scenario faults, and kills, applied at the start of a tick."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from comms.faults import event_from_spec, spec_from_event, spec_to_dict
from comms.mavlink import mav


class FaultApplier:
    """Mix-in. The node provides ``sc``, ``faults`` (FaultTimeline), ``robots``, ``table``,
    ``sysid_of``, ``emit``, ``core.tick``, and ``_text(msg, level)``; it gets ``pending``,
    ``killed``, ``kill_requests`` from :meth:`_init_faults`."""

    def _init_faults(self) -> None:
        self.pending: list[Any] = []  # runtime injections, applied at the next tick
        self.kill_requests: list[str] = []  # for the process shell: end these processes
        self.killed: dict[str, int] = {}

    def on_fault_event(self, msgs: list[Any]) -> None:
        """FAULT_EVENT frames from ``picket fault``: queued, applied at the start of the next tick."""
        for m in msgs:
            if m.get_type() != "FAULT_EVENT":
                continue
            try:
                spec = spec_from_event(m, 0, self.sc.dt, self.table)
            except Exception as e:  # a bad injection is an event, never a crash
                self.emit({"type": "fault_rejected", "tick": self.core.tick, "reason": str(e)})
                continue
            if spec.kind == "kill" and spec.node not in self.robots:
                self.emit({"type": "fault_rejected", "tick": self.core.tick, "reason": "kill: no such robot"})
                continue
            self.pending.append(spec)

    def _apply_faults(self, t: int, failed: np.ndarray) -> list[Any]:
        """Apply tick t's injections and kills (``failed`` marks killed robots); return the frames
        every robot must get this tick (FAULT_EVENT of new injections, NODE_STATUS of the killed)."""
        dt = self.sc.dt
        frames: list[Any] = []
        for spec in self.pending:
            dur = None if spec.end is None else spec.end - spec.start
            spec = dataclasses.replace(spec, start=t * dt, end=None if dur is None else t * dt + dur)
            self.faults.add(spec)
            frames.append(event_from_spec(spec, t, dt, self.sysid_of))
            self.emit({"type": "fault_injected", "tick": t, "fault": spec_to_dict(spec)})
            self._text(f"tick {t}: runtime fault {spec.kind} {spec_to_dict(spec)}", "WARN")
        self.pending = []
        for spec in self.faults.specs:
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
        for node in self.killed:
            frames.append(mav.MAVLink_node_status_message(t, self.sysid_of[node], mav.PICKET_NODE_KILLED))
        return frames

    def _text(self, msg: str, level: str) -> None:
        if getattr(self, "tel", None) is not None:
            self.tel.text("events", msg, level)
