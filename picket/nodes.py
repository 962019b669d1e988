"""Node names and MAVLink system ids of a run (a pure function of the scenario).

``world`` is system 1, robot i is 1 + i, intruder j is 1 + n + j.
"""

from __future__ import annotations

WORLD = "world"
WORLD_SYSID = 1
#: ``picket fault`` (runtime injections) sends as this system.
OPERATOR = "operator"
OPERATOR_SYSID = 250


def robot(i: int) -> str:
    return f"r{int(i)}"


def intruder(j: int) -> str:
    return f"x{int(j)}"


def is_robot(node: str) -> bool:
    return node[:1] == "r" and node[1:].isdigit()


def is_intruder(node: str) -> bool:
    return node[:1] == "x" and node[1:].isdigit()


def sysid_table(n_robots: int, n_intruders: int) -> dict[int, str]:
    t = {WORLD_SYSID: WORLD}
    for i in range(1, n_robots + 1):
        t[1 + i] = robot(i)
    for j in range(1, n_intruders + 1):
        t[1 + n_robots + j] = intruder(j)
    if max(t) >= OPERATOR_SYSID:
        raise ValueError("too many nodes for MAVLink system ids (max 248)")
    t[OPERATOR_SYSID] = OPERATOR
    return t


def sysid_of(table: dict[int, str], node: str) -> int:
    for k, v in table.items():
        if v == node:
            return k
    raise KeyError(node)


def index_of(node: str) -> int:
    return int(node[1:])
