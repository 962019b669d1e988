"""The intruder node: its observation in, its policy's velocity out. Transport-agnostic."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from agents.intruders import IntruderContext, IntruderObs, PolicyGuard, make_policy
from agents.peers import NoPeers
from comms import keys
from comms.mavlink import mav
from picket import nodes
from picket.scenarios.intercept import Scenario


class IntruderNode(NoPeers):
    def __init__(self, sc: Scenario, run_id: str, index: int, telemetry: Any = None):
        self.sc = sc
        self.run_id = run_id
        self.j = index
        self.name = nodes.intruder(index)
        spec = sc.intruders[index - 1]
        self.spec = spec
        self.ctx = IntruderContext(index=index, seed=sc.seed, curve=sc.build_curve(), v_i=spec.v_max,
                                   v_r=sc.robots.v_max, eps=sc.robots.eps, k=sc.robots.k, dt=sc.dt,
                                   params=dict(spec.params), ring=sc.ring() if sc.siege else None,
                                   m1=sc.m1 if sc.siege else 0, eta=sc.robots.eta, d_r=sc.robots.d_r)
        self.policy = make_policy(spec.policy, self.ctx, spec.plugin, spec.plugin_class)
        self.tel = telemetry
        if telemetry is not None:
            telemetry.intruder_static()
        self.tick = -1
        self.guard = PolicyGuard(spec.v_max)
        self._last_target: np.ndarray | None = None

    def subscriptions(self) -> list[tuple[str, bool]]:
        return [(keys.obs(self.run_id, self.name), False), (keys.ctl(self.run_id), False)]

    def on_obs(self, msgs: list[Any]) -> list[tuple[str, list[Any]]]:
        n = self.sc.robots.n
        rc = np.zeros(n)
        rxy = np.zeros((n, 2))
        pos = np.asarray(self.spec.start, float) if isinstance(self.spec.start, tuple) else np.zeros(2)
        visible = False
        t = 0.0
        for m in msgs:
            typ = m.get_type()
            if typ == "PICKET_TICK":
                self.tick = m.tick
                t = m.time_us * 1e-6
                visible = bool(m.flags & 1)
            elif typ == "INTRUDER_SIGHTING" and m.intruder == self.j:
                pos = np.asarray([m.x, m.y], float)
            elif typ == "ROBOT_TRUTH" and 1 <= m.index <= n:
                rc[m.index - 1] = m.c
                rxy[m.index - 1] = (m.x, m.y)
        obs = IntruderObs(self.tick, t, pos, rc, rxy, visible)
        vx, vy = self.guard.velocity(lambda: self.policy.act(obs))
        self._log(pos, (vx, vy))
        return [(keys.cmd(self.run_id, self.name), [mav.MAVLink_velocity_cmd_message(self.tick, vx, vy)])]

    def _log(self, pos: np.ndarray, vel: tuple[float, float]) -> None:
        """Its decision into the recording: the velocity, the point its policy heads for (a
        policy's ``target`` attribute, if it has one) and a line whenever that point moves."""
        if self.tel is None:
            return
        self.tel.set_tick(self.tick, self.sc.dt)
        tgt = getattr(self.policy, "target", None)
        tgt = None if tgt is None else np.asarray(tgt, float).reshape(2)
        note = None
        if tgt is not None and (self._last_target is None or float(np.hypot(*(tgt - self._last_target))) > 0.25):
            note = f"({self.spec.policy}) heads for ({tgt[0]:.2f}, {tgt[1]:.2f})"
            self._last_target = tgt
        self.tel.intruder_decision(pos, vel, tgt, note)

    def zero_command(self) -> list[Any]:
        """The "stop" command of the current tick: zero velocity."""
        return [mav.MAVLink_velocity_cmd_message(max(0, int(self.tick or 0)), 0.0, 0.0)]

    def result(self) -> dict[str, Any]:
        return {"node": self.name, "policy": self.spec.policy, **self.guard.report(), "last_tick": self.tick}


if TYPE_CHECKING:  # mypy checks it against what the shells use of it (picket/contracts.py)
    from picket import contracts

    _conforms: type[contracts.AgentNode] = IntruderNode
