"""Comms fault models, on the link between sender and receiver.

A scenario declares a timeline (``[[faults]]``, each with ``start``/``end`` in seconds and its own
parameters); runtime injections (``picket fault RUN_ID ...``) add entries to the same timeline at
the tick the world applies them. :class:`FaultTimeline` turns the timeline into one fault model:

    verdict(sender, receiver, msg, ordinal, tick, rx_pos) -> Verdict

a pure function of (seed, sender, receiver, message, tick) and of the two positions at that tick
(the sender's is in its NEIGHBOUR_STATE frame, the receiver's is its own observation of the same
tick). The same seed gives the same losses, whatever the timing.

Kinds (registered by name in ``FAULT_KINDS``):

======== ============================================================================
drop     Bernoulli dropout with probability ``p``, on ``links`` (or every link)
burst    Gilbert-Elliott: two states, P(good->bad) = ``p_gb``, P(bad->good) = ``p_bg``,
         loss ``loss_good`` / ``loss_bad`` in each; one chain per directed link
latency  delay of ``ticks`` + uniform{0..``jitter``} ticks
jam      a disk (``center``, ``radius``, moving at ``velocity``): no robot inside can send or
         receive
partition named ``groups`` of nodes that cannot hear each other
range    a link exists only within ``radius``
kill     the node's process is ended (handled by the world and the launcher, not the link)
======== ============================================================================

When several faults cut a frame, the first in the order kill/range/jam/partition/drop/burst
names it in the counters.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, get_args

from comms.link import DELIVER, Verdict
from comms.mavlink import mav
from picket import rng
from picket.config import to_dict
from picket.faultspec import FaultKind, FaultSpec
from picket.registry import Registry

#: the PICKET_FAULT_KIND code of each fault kind (the dialect's enum follows FaultKind's order)
KIND_CODE = {k: i for i, k in enumerate(get_args(FaultKind))}

FAULT_KINDS: Registry[str] = Registry("fault model")
for _k in get_args(FaultKind):
    FAULT_KINDS.add(_k, _k)


def _dist(a: tuple[float, float] | None, b: tuple[float, float] | None) -> float:
    if a is None or b is None:
        return math.inf
    return math.hypot(a[0] - b[0], a[1] - b[1])


class FaultTimeline:
    """The whole fault timeline of a run as one pure fault model."""

    name = "timeline"

    def __init__(self, seed: int, dt: float, specs: tuple[FaultSpec, ...] | list[FaultSpec] = ()):
        self.seed = int(seed)
        self.dt = float(dt)
        self.specs: list[FaultSpec] = []
        self._ge: dict[tuple[int, str, str], tuple[int, bool]] = {}  # (spec, s, r) -> (tick, bad)
        #: the batches of a replayed radio trace (source "trace": thousands), looked up, not
        #: scanned: (sender, receiver, tick of the batch); every other entry is in _rest, with
        #: its index in specs
        self._trace: set[tuple[str, str, int]] = set()
        self._rest: list[tuple[int, FaultSpec]] = []
        for spec in specs:
            self.add(spec)

    def add(self, spec: FaultSpec) -> None:
        if spec.source == "trace":
            a, b = spec.links[0].split("->", 1)
            for t in range(spec.start_tick(self.dt), int(spec.end_tick(self.dt))):
                self._trace.add((a.strip(), b.strip(), t))
        else:
            self._rest.append((len(self.specs), spec))
        self.specs.append(spec)

    def scanned(self) -> list[FaultSpec]:
        """The entries but a replayed radio trace's (whose starts and ends the world does not
        announce: they are already in the events of the run it came from)."""
        return [spec for _, spec in self._rest]

    def batch_lost(self, sender: str, receiver: str, tick: int) -> bool:
        """Whether the whole batch ``sender`` sent at ``tick`` is lost to ``receiver`` (a replayed
        radio trace: what a real radio lost is a batch, relayed frames of older ticks and all)."""
        return (sender, receiver, tick) in self._trace

    # ---- the pure pieces
    def _ge_bad(self, idx: int, spec: FaultSpec, sender: str, receiver: str, tick: int) -> bool:
        """State of the Gilbert-Elliott chain of (spec, link) at ``tick``: starts good at the
        spec's start tick and steps once a tick with draws from (seed, spec, link, tick) only."""
        key = (idx, sender, receiver)
        t0 = spec.start_tick(self.dt)
        t, bad = self._ge.get(key, (t0, False))
        if t > tick:
            t, bad = t0, False
        while t < tick:
            u = rng.uniform(self.seed, "ge", idx, sender, receiver, t)
            bad = (u < spec.p_gb) if not bad else (u >= spec.p_bg)
            t += 1
        self._ge[key] = (t, bad)
        return bad

    def link_state(self, sender: str, receiver: str, tick: int, tx_pos: tuple[float, float] | None,
                   rx_pos: tuple[float, float] | None) -> str:
        """The cut that applies to the link as a whole at ``tick`` (range, jam, partition), or ""."""
        for _, spec in self._rest:
            if not spec.active(tick, self.dt):
                continue
            if spec.kind == "range" and _dist(tx_pos, rx_pos) > spec.radius:
                return "range"
        for _, spec in self._rest:
            if spec.kind == "jam" and spec.active(tick, self.dt):
                c = spec.jam_center(tick, self.dt)
                if _dist(tx_pos, c) <= spec.radius or _dist(rx_pos, c) <= spec.radius:
                    return "jam"
        for _, spec in self._rest:
            if spec.kind == "partition" and spec.active(tick, self.dt) and \
                    spec.group_of(sender) != spec.group_of(receiver):
                return "partition"
        return ""

    def verdict(self, sender: str, receiver: str, msg: Any, ordinal: int, tick: int,
                rx_pos: tuple[float, float] | None = None,
                tx_pos: tuple[float, float] | None = None) -> Verdict:
        """``tx_pos``: the sender's position (the link layer passes the one its batch carries);
        without it, the message's own x, y."""
        if tick < 0 or not self._rest:  # start-up handshake, or no fault at all: never faulted
            return DELIVER
        if tx_pos is None and hasattr(msg, "x") and hasattr(msg, "y"):
            tx_pos = (float(msg.x), float(msg.y))
        cut = self.link_state(sender, receiver, tick, tx_pos, rx_pos)
        if cut:
            return Verdict(False, 0, cut)
        mid = msg.get_msgId() if hasattr(msg, "get_msgId") else int(msg)
        delay = 0
        for idx, spec in self._rest:
            if not spec.active(tick, self.dt) or not spec.on_link(sender, receiver):
                continue
            # a draw that cannot change the verdict (p = 0 or 1, no jitter) is not made, so that
            # the seed is reported to drive only the draws that matter (picket.rng.drawn)
            if spec.kind == "drop":
                if spec.p >= 1.0 or (spec.p > 0.0 and rng.uniform(
                        self.seed, "drop", idx, sender, receiver, mid, ordinal, tick) < spec.p):
                    return Verdict(False, 0, "drop")
            elif spec.kind == "burst":
                bad = self._ge_bad(idx, spec, sender, receiver, tick)
                loss = spec.loss_bad if bad else spec.loss_good
                if loss >= 1.0 or (loss > 0.0 and
                                   rng.uniform(self.seed, "ge-loss", idx, sender, receiver, mid, ordinal, tick) < loss):
                    return Verdict(False, 0, "burst")
            elif spec.kind == "latency":
                u = rng.uniform(self.seed, "latency", idx, sender, receiver, mid, ordinal, tick) if spec.jitter else 0.0
                delay = max(delay, spec.ticks + int(u * (spec.jitter + 1)))
        return Verdict(True, delay) if delay else DELIVER

    def kills_at(self, tick: int) -> list[str]:
        return [s.node for s in self.specs if s.kind == "kill" and s.start_tick(self.dt) == tick]

    def jams_at(self, tick: int) -> list[tuple[tuple[float, float], float]]:
        return [(s.jam_center(tick, self.dt), s.radius) for s in self.specs
                if s.kind == "jam" and s.active(tick, self.dt)]


def spec_from_event(m: Any, tick: int, dt: float, nodes_by_sysid: dict[int, str]) -> FaultSpec:
    """A FAULT_EVENT frame (runtime injection) as a timeline entry starting at ``tick``."""
    kind = {v: k for k, v in KIND_CODE.items()}.get(int(m.kind))
    if kind is None:
        raise ValueError(f"unknown fault kind {m.kind}")
    start = tick * dt
    end = None if m.duration == 0 else (tick + int(m.duration)) * dt
    kw: dict[str, Any] = {"kind": kind, "start": start, "end": end, "source": "runtime"}
    if kind == "drop":
        kw["p"] = float(m.p)
    elif kind == "burst":
        kw.update(p_gb=float(m.p_gb), p_bg=float(m.p_bg), loss_good=float(m.loss_good), loss_bad=float(m.loss_bad))
    elif kind == "jam":
        kw.update(center=(float(m.x), float(m.y)), radius=float(m.radius))
    elif kind == "range":
        kw["radius"] = float(m.radius)
    elif kind == "latency":
        kw.update(ticks=int(m.ticks), jitter=int(m.jitter))
    elif kind == "kill":
        kw["node"] = nodes_by_sysid.get(int(m.target), "")
    elif kind == "partition":
        groups: dict[int, list[str]] = {}
        for sysid, g in enumerate(m.groups):
            if g and sysid in nodes_by_sysid:
                groups.setdefault(int(g) - 1, []).append(nodes_by_sysid[sysid])
        kw["groups"] = tuple(tuple(v) for _, v in sorted(groups.items()))
    return FaultSpec(**kw)


def spec_to_dict(s: FaultSpec) -> dict[str, Any]:
    """The entry as a ``[[faults]]`` table: the kind, start, and what differs from the defaults."""
    d = to_dict(s)
    base = {f.name: to_dict(f.default) for f in dataclasses.fields(FaultSpec)
            if f.default is not dataclasses.MISSING}
    return {k: v for k, v in d.items() if k in ("kind", "start") or v != base.get(k)}


def event_from_spec(spec: FaultSpec, tick: int, dt: float, sysid_of: dict[str, int], request: int = 0) -> Any:
    """The FAULT_EVENT frame that carries a timeline entry (inverse of :func:`spec_from_event`);
    ``request``: the id its FAULT_ACK names (runtime injection)."""
    groups = [0] * 64
    for k, g in enumerate(spec.groups):
        for n in g:
            if n in sysid_of and sysid_of[n] < 64:
                groups[sysid_of[n]] = k + 1
    dur = 0 if spec.end is None else max(1, int(round((spec.end - spec.start) / dt)))
    return mav.MAVLink_fault_event_message(
        tick, KIND_CODE[spec.kind], sysid_of.get(spec.node, 0), float(spec.center[0]), float(spec.center[1]),
        float(spec.radius), float(spec.p), dur, int(spec.ticks), int(spec.jitter), groups, int(request),
        float(spec.p_gb), float(spec.p_bg), float(spec.loss_good), float(spec.loss_bad))
