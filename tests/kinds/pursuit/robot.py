"""The pursuer: a pure law (head for the target at full speed) in a thin node."""

from __future__ import annotations

import math
from typing import Any

from agents.peers import NoPeers
from comms import keys
from comms.mavlink import mav
from picket import nodes


def pursue(me: tuple[float, float], target: tuple[float, float], v: float) -> tuple[float, float]:
    """Pure pursuit: velocity (m/s) of length ``v`` from ``me`` towards ``target`` (0 on it)."""
    dx, dy = target[0] - me[0], target[1] - me[1]
    d = math.hypot(dx, dy)
    return (0.0, 0.0) if d < 1e-12 else (v * dx / d, v * dy / d)


class PursuitRobot(NoPeers):
    def __init__(self, sc: Any, run_id: str, index: int, telemetry: Any = None):
        self.sc, self.run_id, self.i, self.tel = sc, run_id, index, telemetry
        self.name = nodes.robot(index)
        self.tick = -1
        self.me = self.target = (0.0, 0.0)

    def subscriptions(self) -> list[tuple[str, bool]]:
        return [(keys.obs(self.run_id, self.name), False), (keys.ctl(self.run_id), False)]

    def on_obs(self, msgs: list[Any]) -> list[tuple[str, list[Any]]]:
        for m in msgs:
            if m.get_type() == "PICKET_TICK":
                self.tick = m.tick
            elif m.get_type() == "ROBOT_OBS":
                self.me = (m.x, m.y)
            elif m.get_type() == "INTRUDER_SIGHTING":
                self.target = (m.x, m.y)
        return []

    def state_key(self) -> str:
        return keys.nbr_idx(self.run_id, self.i)

    def waiting_for(self) -> set[str]:
        return set()

    def decide(self) -> list[tuple[str, list[Any]]]:
        vx, vy = pursue(self.me, self.target, self.sc.robots.v)
        return [(keys.cmd(self.run_id, self.name), [mav.MAVLink_velocity_cmd_message(self.tick, vx, vy)])]

    def zero_command(self) -> list[Any]:
        return [mav.MAVLink_velocity_cmd_message(max(0, self.tick), 0.0, 0.0)]

    def result(self) -> dict[str, Any]:
        return {"node": self.name, "last_tick": self.tick}
