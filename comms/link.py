"""The link layer: send and receive MAVLink batches over a transport, with per-link sequence
numbers, per-link counters and a fault model between sender and receiver.

Transports
    ``ZenohTransport`` (real sessions between processes) and ``MemoryTransport`` (one process, used
    by the in-process engine and unit tests). Both carry opaque byte batches on key expressions.

Per-link accounting (receiver side, per (sender, receiver) pair)
    ``sent``      frames the sender emitted on the streams this receiver hears, from the MAVLink
                  sequence numbers (arrivals + gaps);
    ``delivered`` frames handed to the node;
    ``dropped``   frames cut by the fault model, by fault name;
    ``lost``      frames lost in transport (sequence gaps);
    ``delayed``   frames held back by a latency fault (released later, then counted delivered).
    Invariant: sent == delivered + sum(dropped) + lost + in_flight. Start-up heartbeats (frames
    with no tick) are counted apart (``handshake``): how many there are depends on timing.

Fault model
    Anything with ``verdict(sender, receiver, msg, ordinal, tick, rx_pos) -> Verdict``. It must be a
    pure function of the seed it was built with and those arguments (see comms/faults.py): the
    message (its id, and the sender's position it carries), the tick, and the receiver's own
    position at that tick. A frame of a tick the receiver has not reached yet (its observation of
    that tick has not arrived) is *deferred* until ``advance(tick, position)``, so the verdict never
    depends on which arrived first.
"""

from __future__ import annotations

import heapq
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from comms import keys
from comms import mavlink as M


@dataclass(frozen=True)
class Verdict:
    deliver: bool = True
    delay: int = 0  # ticks
    reason: str = ""  # fault name when not delivered


DELIVER = Verdict()


class FaultModel(Protocol):
    def verdict(self, sender: str, receiver: str, msg: Any, ordinal: int, tick: int,
                rx_pos: tuple[float, float] | None = None,
                tx_pos: tuple[float, float] | None = None) -> Verdict: ...


class NoFaults:
    """The perfect channel."""

    name = "none"

    def verdict(self, sender: str, receiver: str, msg: Any, ordinal: int, tick: int,
                rx_pos: tuple[float, float] | None = None,
                tx_pos: tuple[float, float] | None = None) -> Verdict:
        return DELIVER


@dataclass
class LinkCounters:
    sent: int = 0
    delivered: int = 0
    lost: int = 0
    delayed: int = 0
    handshake: int = 0  # start-up heartbeats (tick < 0), not part of the link statistics
    dropped: dict[str, int] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"sent": self.sent, "delivered": self.delivered, "lost": self.lost,
                "delayed": self.delayed, "dropped": dict(self.dropped),
                "dropped_total": sum(self.dropped.values()), "handshake": self.handshake}


# --------------------------------------------------------------------------- transports


class Transport(Protocol):
    def publish(self, key: str, payload: bytes) -> None: ...
    def subscribe(self, keyexpr: str, callback: Callable[[str, bytes], None]) -> Any: ...
    def close(self) -> None: ...


class ZenohTransport:
    """Zenoh pub/sub. Publishers are declared once per key (reliable, blocking congestion
    control: the lock-step must not lose frames to congestion), real-time priority, and not
    ``express``: Zenoh may put several samples of one process in one link write (the world's N
    observations of a tick). Measured against ``express=True`` on the null-protocol floor and on
    picket at N = 10 (docs/performance.md): the world's CPU per tick about halves, the tick
    rate is within the noise or better."""

    #: Zenoh's express flag of every publisher (see the class docstring)
    EXPRESS = False

    def __init__(self, session: Any, best_effort: bool = False):
        """``best_effort``: the radio plane over UDP (comms/planes.py): publishers best-effort, so
        a lost packet is a lost batch, not a delay. Still not ``express``: on loopback, express
        best-effort frames were lost inside Zenoh (docs/radio.md)."""
        import zenoh  # noqa: PLC0415 - only the shells need Zenoh, not the in-process engine

        self._z = zenoh
        self.session = session
        self._best_effort = best_effort
        self._pubs: dict[str, Any] = {}
        self._drop_pubs: dict[str, Any] = {}
        self._subs: list[Any] = []
        self._tokens: list[Any] = []

    def publish(self, key: str, payload: bytes) -> None:
        self._publisher(self._pubs, key, self._z.CongestionControl.BLOCK).put(payload)

    def publish_droppable(self, key: str, payload: bytes) -> None:
        """Publish with DROP congestion control: a congested link drops the sample instead of
        blocking the publisher. For the start-up heartbeats only, which are repeated until the
        world starts (with 100 nodes starting on 2 cores, BLOCK heartbeats every 50 ms left 18
        robots never ready after 300 s; docs/performance.md)."""
        self._publisher(self._drop_pubs, key, self._z.CongestionControl.DROP).put(payload)

    def _publisher(self, pubs: dict[str, Any], key: str, cc: Any) -> Any:
        """The publisher of ``key`` in ``pubs``, declared on first use."""
        pub = pubs.get(key)
        if pub is None:
            z = self._z
            best = {"reliability": z.Reliability.BEST_EFFORT} if self._best_effort else {}
            pub = pubs[key] = self.session.declare_publisher(
                key, congestion_control=cc, priority=z.Priority.REAL_TIME, express=self.EXPRESS, **best)
        return pub

    def matched(self, key: str) -> bool:
        """Whether this session's publisher of ``key`` (declared now if need be) knows a matching
        subscriber (Zenoh's matching status: the router has told it of one). The world waits for
        this on every node's observation key before its first tick, rather than assuming that a
        node ready to start can already be reached on it."""
        return bool(self._publisher(self._pubs, key, self._z.CongestionControl.BLOCK).matching_status.matching)

    def subscribe(self, keyexpr: str, callback: Callable[[str, bytes], None]) -> Any:
        def _cb(sample: Any) -> None:
            try:
                callback(str(sample.key_expr), sample.payload.to_bytes())
            except Exception:  # a callback must never kill the network thread
                pass

        sub = self.session.declare_subscriber(keyexpr, _cb)
        self._subs.append(sub)
        return sub

    def declare_alive(self, key: str) -> None:
        """Hold a Zenoh liveliness token on ``key`` until close (or until this process dies: the
        router drops it when the TCP link closes, or after the session lease if the process hangs)."""
        self._tokens.append(self.session.liveliness().declare_token(key))

    def watch_alive(self, keyexpr: str, callback: Callable[[str, bool], None]) -> None:
        """``callback(key, alive)`` for every liveliness token on ``keyexpr``: the ones already
        there (alive) and every later appearance or disappearance."""
        z = self._z

        def _cb(sample: Any) -> None:
            try:
                callback(str(sample.key_expr), sample.kind == z.SampleKind.PUT)
            except Exception:
                pass

        self._subs.append(self.session.liveliness().declare_subscriber(keyexpr, _cb, history=True))

    def close(self) -> None:
        """Undeclare tokens, subscribers (callback ones must go before the session closes) and
        publishers."""
        for h in [*self._tokens, *self._subs, *self._pubs.values(), *self._drop_pubs.values()]:
            try:
                h.undeclare()
            except Exception:
                pass
        self._tokens.clear()
        self._subs.clear()
        self._pubs.clear()
        self._drop_pubs.clear()


def keyexpr_matches(expr: str, key: str) -> bool:
    """Zenoh-style matching for ``*`` (one chunk) and ``**`` (any chunks)."""
    e, k = expr.split("/"), key.split("/")

    def rec(i: int, j: int) -> bool:
        if i == len(e):
            return j == len(k)
        if e[i] == "**":
            return any(rec(i + 1, jj) for jj in range(j, len(k) + 1))
        if j == len(k):
            return False
        return (e[i] == "*" or e[i] == k[j]) and rec(i + 1, j + 1)

    return rec(0, 0)


class MemoryBus:
    """An in-process bus shared by several ``MemoryTransport``s. Delivery is synchronous."""

    def __init__(self) -> None:
        self._subs: list[tuple[str, Callable[[str, bytes], None]]] = []
        self._route: dict[str, list[Callable[[str, bytes], None]]] = {}

    def publish(self, key: str, payload: bytes) -> None:
        cbs = self._route.get(key)
        if cbs is None:
            cbs = self._route[key] = [cb for expr, cb in self._subs if keyexpr_matches(expr, key)]
        for cb in cbs:
            cb(key, payload)

    def subscribe(self, expr: str, cb: Callable[[str, bytes], None]) -> None:
        self._subs.append((expr, cb))
        self._route.clear()


class MemoryTransport:
    def __init__(self, bus: MemoryBus):
        self.bus = bus

    def publish(self, key: str, payload: bytes) -> None:
        self.bus.publish(key, payload)

    def subscribe(self, keyexpr: str, callback: Callable[[str, bytes], None]) -> Any:
        self.bus.subscribe(keyexpr, callback)

    def close(self) -> None:
        pass


# --------------------------------------------------------------------------- the link


@dataclass
class Arrival:
    """One received batch after the fault model: who sent it, on which key, and what got through."""

    key: str
    sender: str
    tick: int  # tick of the first frame
    delivered: list[Any]
    dropped: int
    held: int  # frames held back by latency
    alive: bool | None = None  # a liveliness change of ``sender`` (no frames), else None


class Link:
    """A node's link layer.

    ``sysids`` maps MAVLink system ids to node names; frames from an unknown system id are
    counted (``unknown_sender``) and dropped. With ``signing_key`` (32 bytes, the run's key) every
    frame sent is signed (MAVLink 2, one stream per key) with the secret of the key it is published
    on (:func:`comms.mavlink.key_secret`), and every frame received must be signed with the secret
    of the key it arrived on: unsigned, forged, replayed and relayed (``wrong_key``: genuine, but
    signed for another key) frames are counted per claimed sender and dropped.

    Publisher check (the run's router enforces the same with its ACL, comms/access.py; this one
    holds with an external router too): a batch is
    accepted only on a key its sender owns (:func:`comms.keys.owner`): the world's observations
    and control, ``cmd/<n>`` and ``nbr/.../<n>`` of node n, ``fault`` of the operator. A batch on
    someone else's key is counted (``wrong_key``) and dropped. The fault model acts only on the streams
    marked ``faulty=True`` at subscription (robot-to-robot links); world/node traffic is the
    simulator's own plumbing and is never faulted.
    """

    def __init__(self, transport: Transport, node: str, sysid: int, sysids: dict[int, str],
                 fault_model: FaultModel | None = None, signing_key: bytes | None = None,
                 decode_memo: dict[bytes, Any] | None = None):
        self.transport = transport
        self.node = node
        self.sysid = sysid
        self.sysids = dict(sysids)
        self.fault_model: FaultModel = fault_model or NoFaults()
        self._batch_lost = getattr(self.fault_model, "batch_lost", None)  # comms/faults.py: a radio trace
        self._signing_key = signing_key
        self._clock = M.SigningClock()
        self._encoders: dict[str, M.Encoder] = {}
        names = tuple(self.sysids.values())
        self._decoder = M.Decoder(  # decode_memo: see M.Decoder; signed frames are bound to their key
            signing_key, decode_memo, bound=True,
            origins=lambda key, sysid: keys.origins(key, self.sysids.get(sysid, ""), names))
        #: (key, payload, faulty) of each arrival; payload None: a liveliness change (alive in the third)
        self._inbox: queue.SimpleQueue[tuple[str, bytes | None, bool]] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self.links: dict[str, LinkCounters] = {}  # sender -> counters (this node receiving)
        self.published: dict[str, int] = {}  # key -> frames published by this node
        self.batches_sent = 0  # Zenoh puts (one batch of frames each)
        self.bytes_sent = 0
        self._last_seq: dict[tuple[int, int, str], int] = {}
        self._held: list[tuple[int, int, str, str, Any]] = []  # (release_tick, order, key, sender, msg)
        self._held_n = 0
        self._deferred: list[tuple[str, str, int, list[Any]]] = []
        self.tick = -1  # the receiver's current tick (set by advance)
        self.position: tuple[float, float] | None = None  # the receiver's own position at self.tick
        self.unknown_sender = 0
        self.wrong_key: dict[str, int] = {}  # claimed sender -> batches on a key it does not own

    # ---- sending
    def send(self, key: str, msgs: list[Any], droppable: bool = False) -> None:
        """Encode ``msgs`` as one batch and publish it on ``key``. ``droppable``: the transport may
        drop it under congestion rather than block (start-up heartbeats)."""
        enc = self._encoders.get(key)
        if enc is None:
            signing = None
            if self._signing_key is not None:
                signing = M.new_signing(M.key_secret(self._signing_key, key), len(self._encoders))
            enc = self._encoders[key] = M.Encoder(self.sysid, 1, signing=signing, clock=self._clock)
        payload = enc.batch(msgs)
        self.published[key] = self.published.get(key, 0) + len(msgs)
        self.batches_sent += 1
        self.bytes_sent += len(payload)
        pub_drop = getattr(self.transport, "publish_droppable", None) if droppable else None
        (pub_drop or self.transport.publish)(key, payload)

    # ---- receiving
    def subscribe(self, keyexpr: str, faulty: bool = False) -> None:
        def cb(key: str, payload: bytes) -> None:
            self._inbox.put((key, payload, faulty))

        self.transport.subscribe(keyexpr, cb)

    def watch_alive(self, keyexpr: str) -> None:
        """Report liveliness changes of the run's nodes on ``keyexpr`` (``alive/<node>`` keys) as
        arrivals with ``alive`` set, in order with the frames. Needs a transport with liveliness."""
        def cb(key: str, alive: bool) -> None:
            self._inbox.put((key, None, alive))

        self.transport.watch_alive(keyexpr, cb)  # type: ignore[attr-defined]  # not every Transport has liveliness

    @property
    def decode_stats(self) -> M.DecodeStats:
        return self._decoder.stats

    def counters(self, sender: str) -> LinkCounters:
        c = self.links.get(sender)
        if c is None:
            c = self.links[sender] = LinkCounters()
        return c

    def recv(self, timeout: float | None) -> Arrival | None:
        """Wait up to ``timeout`` s for one batch; decode it and apply the fault model.

        Returns None on timeout. Malformed batches are counted and skipped (the wait goes on).
        """
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            try:
                if deadline is None:
                    key, payload, faulty = self._inbox.get()
                else:
                    remaining = deadline - time.monotonic()
                    if remaining > 0:
                        key, payload, faulty = self._inbox.get(timeout=remaining)
                    else:  # past the deadline: still take what is already queued
                        key, payload, faulty = self._inbox.get_nowait()
            except queue.Empty:
                return None
            arr = self._process(key, payload, faulty)
            if arr is not None:
                return arr

    def _process(self, key: str, payload: bytes | None, faulty: bool) -> Arrival | None:
        if payload is None:  # a liveliness change; ``faulty`` carries alive
            node = key.rsplit("/", 1)[-1]
            if node not in self.sysids.values():
                return None
            return Arrival(key, node, -1, [], 0, 0, alive=bool(faulty))
        msgs = self._decoder.decode(payload, key)
        if not msgs:
            return None
        sysid = msgs[0].get_srcSystem()
        sender = self.sysids.get(sysid)
        if sender is None or (len(msgs) > 1 and any(m.get_srcSystem() != sysid for m in msgs)):
            self.unknown_sender += 1
            return None
        owner = keys.owner(key)
        if owner is not None and owner != sender:
            self.refuse(sender)
            return None
        c = self.counters(sender)
        sk = (sysid, msgs[0].get_srcComponent(), key)
        last = self._last_seq.get(sk)
        first = msgs[0].get_seq()
        gap = 0 if last is None else (first - last - 1) % 256
        tick0 = int(getattr(msgs[0], "tick", -1))
        if tick0 < 0:  # start-up handshake (heartbeats): counted apart, their number is timing, and
            # so are their losses (they may be dropped under congestion): the loss count of a
            # stream starts at its first ticked frame
            c.handshake += len(msgs)
            self._last_seq.pop(sk, None)
            return Arrival(key, sender, tick0, list(msgs), 0, 0)
        self._last_seq[sk] = msgs[-1].get_seq()
        c.lost += gap
        c.sent += gap + len(msgs)
        if faulty and tick0 > self.tick:
            self._deferred.append((key, sender, tick0, msgs))
            return None
        return self._judge(key, sender, tick0, msgs, faulty)

    def advance(self, tick: int, position: tuple[float, float] | None) -> list[Arrival]:
        """The receiver reached ``tick`` at ``position``: judge the deferred frames of ticks up to it."""
        self.tick, self.position = int(tick), position
        ready = [d for d in self._deferred if d[2] <= self.tick]
        self._deferred = [d for d in self._deferred if d[2] > self.tick]
        return [self._judge(key, sender, t, msgs, True) for key, sender, t, msgs in ready]

    def _judge(self, key: str, sender: str, tick0: int, msgs: list[Any], faulty: bool) -> Arrival:
        c = self.counters(sender)
        delivered: list[Any] = []
        dropped = held = 0
        ordinals: dict[int, int] = {}
        # the sender's position, as its batch carries it (NEIGHBOUR_STATE), applies to every frame
        tx = next(((float(m.x), float(m.y)) for m in msgs if m.get_type() == "NEIGHBOUR_STATE"), None) \
            if faulty else None
        if faulty and self._batch_lost is not None and self._batch_lost(sender, self.node, tick0):
            c.dropped["trace"] = c.dropped.get("trace", 0) + len(msgs)  # a replayed radio loss
            return Arrival(key, sender, tick0, [], len(msgs), 0)
        for m in msgs:
            mid = m.get_msgId()
            tick = int(getattr(m, "tick", tick0))  # heartbeats carry no tick
            o = ordinals.get(mid, 0)
            ordinals[mid] = o + 1
            v = self.fault_model.verdict(sender, self.node, m, o, tick, self.position, tx) if faulty else DELIVER
            if not v.deliver:
                dropped += 1
                c.dropped[v.reason or "fault"] = c.dropped.get(v.reason or "fault", 0) + 1
            elif v.delay > 0:
                held += 1
                c.delayed += 1
                self._held_n += 1
                heapq.heappush(self._held, (tick + v.delay, self._held_n, key, sender, m))
            else:
                c.delivered += 1
                delivered.append(m)
        return Arrival(key, sender, tick0, delivered, dropped, held)

    def release(self, tick: int) -> list[tuple[str, str, Any]]:
        """Frames held by latency whose release tick is <= ``tick``: (key, sender, msg), in order."""
        out = []
        while self._held and self._held[0][0] <= tick:
            _, _, key, sender, m = heapq.heappop(self._held)
            self.counters(sender).delivered += 1
            out.append((key, sender, m))
        return out

    def in_flight(self) -> int:
        return len(self._held)

    def report(self) -> dict[str, Any]:
        """Counters for summary.json: per incoming link, what this node published, decode stats."""
        st = self._decoder.stats
        return {
            "links_in": {s: c.as_dict() for s, c in sorted(self.links.items())},
            "published": dict(sorted(self.published.items())),
            "batches_sent": self.batches_sent, "bytes_sent": self.bytes_sent,
            "in_flight": self.in_flight(),
            "decode": {"frames_ok": st.frames_ok, "bad_frames": st.bad_frames,
                       "unknown_ids": st.unknown_ids, "oversize": st.oversize,
                       "bad_values": st.bad_values, "by_reason": dict(st.by_reason),
                       "unknown_sender": self.unknown_sender},
            "security": self.security(),
        }

    def refuse(self, sender: str) -> None:
        """Count a batch of ``sender`` refused as ``wrong_key``: on a key ``sender`` does not own, or
        naming another destination (an observation of another robot)."""
        self.wrong_key[sender] = self.wrong_key.get(sender, 0) + 1

    def security(self) -> dict[str, Any]:
        """Frames refused for authenticity, by claimed sender (node name, or ``sysid:<n>`` for a
        system outside the run) and reason: unsigned, bad_signature, replay, wrong_key."""
        st = self._decoder.stats
        out: dict[str, dict[str, int]] = {}
        for sysid, d in st.auth_rejected.items():
            name = self.sysids.get(sysid, f"sysid:{sysid}")
            for r, n in d.items():
                out.setdefault(name, {})[r] = out.setdefault(name, {}).get(r, 0) + n
        for name, n in self.wrong_key.items():
            d = out.setdefault(name, {})
            d[M.AUTH_WRONG_KEY] = d.get(M.AUTH_WRONG_KEY, 0) + n
        return {"signed": self._decoder.signed, "rejected": dict(sorted(out.items())),
                "rejected_total": sum(sum(d.values()) for d in out.values())}
