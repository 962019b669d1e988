"""How a node reacts to one arrival: shared by the process shell and the in-process engine."""

from __future__ import annotations

from typing import Any

from comms.faults import spec_from_event
from comms.link import Arrival, Link
from picket import nodes


class Stop(Exception):
    """RUN_CONTROL STOP received."""

    def __init__(self, reason: int):
        self.reason = reason


class WorldLost(Exception):
    """The world's liveliness token disappeared: the world process is gone."""


def _addressed_to(name: str, msgs: list[Any]) -> bool:
    """Whether an observation batch is robot ``name``'s own: every ROBOT_OBS in it names that robot
    (an intruder's observation names no robot). Pure."""
    i = nodes.index_of(name) if nodes.is_robot(name) else None
    return all(m.index == i for m in msgs if m.get_type() == "ROBOT_OBS")


def dispatch(node: Any, link: Link, arr: Arrival) -> bool:
    """Feed ``arr`` to ``node``; send what it answers. Returns True when it was the node's
    observation (a new tick began). Raises :class:`Stop` on RUN_CONTROL STOP and
    :class:`WorldLost` when the world's liveliness token goes."""
    if arr.alive is not None:
        if arr.sender == "world" and not arr.alive:
            raise WorldLost()
        return False
    key = arr.key
    if key.endswith(f"/obs/{node.name}"):
        if not _addressed_to(node.name, arr.delivered):
            link.refuse(arr.sender)
            return False
        add = getattr(link.fault_model, "add", None)
        for m in arr.delivered:  # runtime fault injections, effective from this tick
            if m.get_type() == "FAULT_EVENT" and add is not None:
                add(spec_from_event(m, int(m.tick), node.sc.dt, link.sysids))
        for k, msgs in node.on_obs(arr.delivered):
            link.send(k, msgs)
        for a in link.advance(node.tick, getattr(node, "xy", None)):
            node.on_peer(a.sender, a.tick, a.delivered)
        for _key, sender, m in link.release(node.tick):
            node.on_delayed(sender, m)
        return True
    if "/nbr/" in key:
        node.on_peer(arr.sender, arr.tick, arr.delivered)
        return False
    if key.endswith("/ctl"):
        for m in arr.delivered:
            if m.get_type() == "RUN_CONTROL" and m.command == 1:
                raise Stop(m.reason)
    return False
