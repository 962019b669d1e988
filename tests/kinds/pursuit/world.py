"""The pursuit world: a pure step of the truth, and the node that ticks it for a shell."""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from comms import keys
from comms.mavlink import mav
from picket import nodes
from world.fault_apply import FaultApplier
from world.kinematics import impossible


@dataclass(frozen=True)
class PursuitState:
    tick: int
    robots: np.ndarray  # (n, 2) m
    target: np.ndarray  # (2,) m


def step(st: PursuitState, vel: np.ndarray, target_v: np.ndarray, dt: float) -> PursuitState:
    """Single integrators: x ← x + v·dt for every robot ((n, 2) m/s) and the target."""
    return replace(st, tick=st.tick + 1, robots=st.robots + vel * dt, target=st.target + target_v * dt)


class PursuitWorld(FaultApplier):
    def __init__(self, sc: Any, run_id: str, emit: Callable[[dict[str, Any]], None], telemetry: Any = None):
        self.state = PursuitState(0, np.asarray(sc.robots.start, float), np.asarray(sc.target.start, float))
        n = sc.n_robots
        self._init_world(sc, run_id, emit, telemetry, n, 0)
        self._vel = np.zeros((n, 2))
        self._got: set[str] = set()
        self.missing_commands: dict[str, int] = {}
        self.impossible_commands: dict[str, int] = {}
        self.captured_at: int | None = None
        self.min_distance = self._distance()
        self._digest = hashlib.sha256()
        if self.tel is not None:
            self.tel.set_tick(0, sc.dt)
            self.tel.pursuit_static(n)

    @property
    def core(self) -> PursuitState:
        """What the shells read (``core.tick``): the state itself."""
        return self.state

    def _distance(self) -> float:
        return float(np.min(np.hypot(*(self.state.robots - self.state.target).T)))

    def observations(self) -> list[tuple[str, list[Any]]]:
        t = self.state.tick
        failed = np.asarray([r in self.killed or r in self.lost for r in self.robots])
        frames = self._apply_faults(t, failed)
        tus = int(round(t * self.sc.dt * 1e6))
        tx, ty = map(float, self.state.target)
        out = []
        for i, (x, y) in enumerate(self.state.robots):
            if failed[i]:
                continue
            out.append((keys.obs(self.run_id, self.robots[i]), [
                mav.MAVLink_picket_tick_message(t, tus, 3 + len(frames), 0),
                mav.MAVLink_robot_obs_message(t, i + 1, mav.PICKET_NODE_ALIVE, 0.0, float(x), float(y), 0.0, 0.0),
                mav.MAVLink_intruder_sighting_message(t, 1, mav.PICKET_NODE_ALIVE, tx, ty, 0.0, 0.0)] + frames))
        self._vel[:] = 0.0
        self._got = set()
        return out

    def expected(self) -> set[str]:
        return {r for r in self.robots if r not in self.killed and r not in self.lost} - self._got

    def on_command(self, sender: str, msgs: list[Any]) -> bool:
        for m in msgs:
            if m.get_type() == "VELOCITY_CMD" and m.tick == self.state.tick and math.isfinite(m.vx + m.vy):
                i = nodes.index_of(sender) - 1
                if impossible(math.hypot(m.vx, m.vy), self.sc.robots.v):
                    self.impossible_commands[sender] = self.impossible_commands.get(sender, 0) + 1
                else:
                    self._vel[i] = (m.vx, m.vy)
                self._got.add(sender)
                return True
        return False

    def integrate(self, missing: set[str]) -> None:
        for n in sorted(missing):
            self.missing_commands[n] = self.missing_commands.get(n, 0) + 1
        self.state = step(self.state, self._vel, np.asarray(self.sc.target.velocity, float), self.sc.dt)
        self._digest.update(repr((self.state.tick, self.state.robots.round(12).tolist())).encode())
        self.min_distance = min(self.min_distance, self._distance())
        if self.captured_at is None and self.min_distance <= self.sc.capture_radius:
            self.captured_at = self.state.tick
            self.emit({"type": "capture", "tick": self.state.tick})
            if self.tel is not None:
                self.tel.text("events", f"tick {self.state.tick}: captured")
        if self.tel is not None:
            self.tel.set_tick(self.state.tick, self.sc.dt)
            self.tel.pursuit_world(self.state.robots, self.state.target)

    def done(self) -> bool:
        return self.captured_at is not None or self.state.tick * self.sc.dt >= self.sc.duration - 1e-9

    def result(self) -> dict[str, Any]:
        return {"kind": "pursuit", "ticks": self.state.tick, "sim_time": self.state.tick * self.sc.dt,
                "captured": self.captured_at is not None,
                "capture_time": None if self.captured_at is None else self.captured_at * self.sc.dt,
                "min_distance": round(self.min_distance, 9), "missing_commands": self.missing_commands,
                "impossible_commands": self.impossible_commands, **self.fault_summary()}

    def trajectory_digest(self) -> str:
        return self._digest.hexdigest()

    def log_link_table(self) -> None:
        pass
