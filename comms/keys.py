"""The key-expression scheme. Everything of one run lives under ``picket/<run_id>/``.

================================================  ===========================================
key                                               what
================================================  ===========================================
``picket/<run>/obs/<node>``                       world -> node: observation batch of a tick
``picket/<run>/cmd/<node>``                       node -> world: command batch of a tick
``picket/<run>/nbr/idx/<i>``                      robot i -> its index neighbours (Ch. 3-6, 8-9)
``picket/<run>/ctl``                              world/launcher -> all: run control
``picket/<run>/fault``                            CLI -> world: runtime fault injection
``picket/<run>/fault_ack``                        world -> CLI: FAULT_ACK (applied at tick, or rejected)
``picket/<run>/alive/<node>``                     liveliness token of every process
================================================  ===========================================

A robot subscribes only to the keys of its neighbours: ``nbr/idx/<j>`` for each ``|j - i| <= k``.
Nobody subscribes to ``nbr/**``, so the messages per tick grow with the neighbourhood, not with
the square of the swarm. (IGD's and the navigation kinds' robots learn of each other from the
world's observations, which carry what their comms links let through.)
Who may publish where (:func:`owner`, checked by every receiver in comms/link.py): ``obs/*`` and
``ctl`` only the world, ``cmd/<n>`` and ``alive/<n>`` only node n,
``nbr/idx/<i>`` only robot i, ``fault`` only the operator (``picket fault``), ``fault_ack`` only the world.
Node names are ``world``, ``r<i>`` (robots, 1-based) and ``x<j>`` (intruders, 1-based).
"""

from __future__ import annotations

import functools
import re

from picket import nodes

_RUN_RE = re.compile(r"^[A-Za-z0-9_\-]{1,96}$")


def check_run_id(run_id: str) -> str:
    if not _RUN_RE.match(run_id):
        raise ValueError(f"run id must match {_RUN_RE.pattern}: {run_id!r}")
    return run_id


def root(run_id: str) -> str:
    return f"picket/{check_run_id(run_id)}"


def obs(run_id: str, node: str) -> str:
    return f"{root(run_id)}/obs/{node}"


def cmd(run_id: str, node: str) -> str:
    return f"{root(run_id)}/cmd/{node}"


def cmd_all(run_id: str) -> str:
    return f"{root(run_id)}/cmd/*"


def nbr_idx(run_id: str, index: int) -> str:
    return f"{root(run_id)}/nbr/idx/{int(index)}"


def ctl(run_id: str) -> str:
    return f"{root(run_id)}/ctl"


def fault(run_id: str) -> str:
    return f"{root(run_id)}/fault"


def fault_ack(run_id: str) -> str:
    return f"{root(run_id)}/fault_ack"


def alive(run_id: str, node: str) -> str:
    return f"{root(run_id)}/alive/{node}"


def alive_all(run_id: str) -> str:
    return f"{root(run_id)}/alive/*"


def on_radio(key: str) -> bool:
    """Whether ``key`` (a key or key expression of the scheme) is robot-to-robot traffic, the
    radio plane's with ``runtime.radio`` "separate" or "mesh" (comms/planes.py): ``nbr/...``. Pure."""
    p = key.split("/")
    return len(p) > 2 and p[0] == "picket" and p[2] == "nbr"


@functools.lru_cache(maxsize=4096)
def owner(key: str) -> str | None:
    """The node allowed to publish on ``key`` (a concrete key of the scheme above), or None when
    the key is not one of ours. Pure; e.g. ``owner("picket/run1/nbr/idx/3") == "r3"``. Cached:
    asked for every batch received (bounded, so hostile keys cannot grow it)."""
    p = key.split("/")
    if len(p) < 3 or p[0] != "picket":
        return None
    kind, rest = p[2], p[3:]
    if kind in ("obs", "ctl", "fault_ack"):
        return "world"
    if kind == "fault":
        return "operator"
    if kind in ("cmd", "alive") and len(rest) == 1:
        return rest[0]
    if kind == "nbr" and len(rest) == 2 and rest[0] == "idx" and rest[1].isdigit():
        return nodes.robot(int(rest[1]))
    return ""  # a key under the run we do not know: nobody owns it


def origins(key: str, sender: str, names: list[str] | tuple[str, ...]) -> list[str]:
    """Keys of the run of ``key`` that ``sender`` publishes on, among ``names`` (the run's node
    names): where a frame of ``sender`` refused on ``key`` could have come from (a relay). The
    world's are every node's ``obs`` plus ``ctl`` and ``fault_ack``; a node's are its ``cmd`` and
    its ``nbr/idx`` (robots). Pure."""
    p = key.split("/")
    if len(p) < 3 or p[0] != "picket":
        return []
    run = p[1]
    if sender == "world":
        return [obs(run, n) for n in names if n not in (nodes.WORLD, nodes.OPERATOR)] + [ctl(run), fault_ack(run)]
    if sender == "operator":
        return [fault(run)]
    out = [cmd(run, sender)]
    if nodes.is_robot(sender):
        out.append(nbr_idx(run, nodes.index_of(sender)))
    return out
