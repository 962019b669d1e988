"""What every robot node does with its teammates' frames: the tick bookkeeping of arrivals.

A frame of a tick the robot has not reached yet is kept until it has; the arrival of a teammate's
batch of the current tick (whatever the fault model let through) is what the robot waits for.

Invariant: a robot's state at its decision is a function of the *set* of batches it has, not of
the order they came in. Batches are held as they come and used (``_take``) in sender order when
the robot settles, just before it decides (:meth:`PeerInbox.settle`). Processes receive in
arrival order, which is timing; the in-process engine (launch_scripts/run/engine.py) in sender order.
A rule with ties, such as "the newest record of a teammate's cell wins", then gives the same
answer in both.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from comms import keys
from picket import nodes


class NoPeers:
    """An agent that keeps no teammate's state (an intruder): it subscribes to no ``nbr`` key, so
    no peer frame reaches it."""

    neighbours: tuple[int, ...] = ()

    def on_peer(self, sender: str, tick: int, msgs: list[Any]) -> None:
        return None

    def on_delayed(self, sender: str, m: Any) -> None:
        return None

    def settle(self) -> None:
        return None


class PeerInbox:
    """Mix-in. The node provides ``run_id``, ``name``, ``i`` (its robot index), ``tick``,
    ``neighbours``, ``dead``, ``_known_peer(j)``, ``_accept(j, m)`` (is this frame j's own?) and
    ``_take(j, m)`` (use it)."""

    run_id: str
    name: str
    i: int
    tick: int
    neighbours: list[int]
    dead: set[int]

    if TYPE_CHECKING:  # the node's own
        def _known_peer(self, j: int) -> bool: ...
        def _accept(self, j: int, m: Any) -> bool: ...
        def _take(self, j: int, m: Any) -> None: ...

    def subscriptions(self) -> list[tuple[str, bool]]:
        """(key expression, faulty): its observation, the run's control key, and each neighbour's
        state key (faulty: the link's fault model applies)."""
        subs = [(keys.obs(self.run_id, self.name), False), (keys.ctl(self.run_id), False)]
        return subs + [(keys.nbr_idx(self.run_id, j), True) for j in self.neighbours]

    def state_key(self) -> str:
        return keys.nbr_idx(self.run_id, self.i)

    def _init_inbox(self) -> None:
        self._arrivals: dict[int, set[int]] = {}  # tick -> neighbours whose batch of that tick arrived
        self._future: dict[int, list[tuple[int, Any]]] = {}
        self._held: list[tuple[int, Any]] = []  # (sender, frame) received, not yet used (settle)
        self._closed = -1  # a real radio: the last tick decided; later frames of it are lost
        self.radio_late: list[list[Any]] = []  # [sender, tick] of batches that came after the decision

    def close_tick(self) -> tuple[list[str], list[str]]:
        """On a real radio plane (docs/radio.md), once the robot has decided at its tick: (the
        live neighbours, those of them whose batch of the tick did not arrive in time, which are
        lost); a frame of this tick or earlier that comes later is never used. So the run is a
        function of this trace, and the trace replays it (``--replay-faults``)."""
        got = self._arrivals.get(self.tick, set())
        self._closed = self.tick
        live = [j for j in self.neighbours if j not in self.dead]
        return [nodes.robot(j) for j in live], [nodes.robot(j) for j in live if j not in got]

    def settle(self) -> None:
        """Use the frames received so far, in sender order (each sender's in the order it sent
        them). The shells call it once the robot has waited for its neighbours, before decide."""
        held, self._held = self._held, []
        for j, m in sorted(held, key=lambda x: x[0]):  # stable: a sender's frames keep their order
            self._take(j, m)

    def _advance_inbox(self) -> None:
        """Call when a new tick begins: use what came after the last decision (late, on the shared
        plane) and the frames that were early for it, drop old arrivals."""
        self._held.extend(self._future.pop(self.tick, []))
        self.settle()
        self._future = {t: v for t, v in self._future.items() if t > self.tick}
        self._arrivals = {t: v for t, v in self._arrivals.items() if t >= self.tick}

    def on_peer(self, sender: str, tick: int, delivered: list[Any], arrived: bool = True) -> None:
        """A teammate's batch arrived (``delivered``: what the fault model let through)."""
        j = nodes.index_of(sender)
        if not self._known_peer(j):
            return
        if 0 <= tick <= self._closed:  # the batch of a tick already decided, on a real radio: lost
            self.radio_late.append([sender, int(tick)])  # (close_tick), and late
            return
        for m in delivered:
            if not hasattr(m, "tick") or not self._accept(j, m):
                continue  # start-up heartbeats; frames that are not the sender's own
            if m.tick > self.tick:
                self._future.setdefault(int(m.tick), []).append((j, m))
            else:
                self._held.append((j, m))
        if arrived and tick >= self.tick:
            self._arrivals.setdefault(int(tick), set()).add(j)

    def on_delayed(self, sender: str, m: Any) -> None:
        """A frame released by a latency fault (an old value)."""
        j = nodes.index_of(sender)
        if self._known_peer(j) and hasattr(m, "tick") and self._accept(j, m):
            self._held.append((j, m))

    def waiting_for(self) -> set[str]:
        got = self._arrivals.get(self.tick, set())
        return {nodes.robot(j) for j in self.neighbours if j not in got and j not in self.dead}
