"""The obstacle-navigation world node (Ch. 8–10): the lock-step protocol of world/intercept/node.py around
:class:`world.nav.sim.NavWorldCore`.

Each tick every live robot gets PICKET_TICK, ROBOT_OBS (pose), the RANGE_SCAN blocks of the
scan it asked for at the previous tick (if any), and the fault frames; it answers UNICYCLE_CMD
(v, ω, flags; REQUEST_SCAN asks for a scan at the end of this tick).
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable
from collections.abc import Set as AbstractSet
from typing import TYPE_CHECKING, Any

import numpy as np

from comms import keys
from comms.mavlink import mav
from picket import nodes
from picket.scenarios.nav import NavScenario, field_gap_ok
from world.fault_apply import FaultApplier
from world.kinematics import impossible
from world.nav.sim import NavWorldCore

RAYS_PER_BLOCK = 32


class NavWorldNode(FaultApplier):
    def __init__(self, sc: NavScenario, run_id: str, emit: Callable[[dict[str, Any]], None],
                 telemetry: Any = None):
        self.core: NavWorldCore = NavWorldCore(sc)
        self.n = self.core.n
        self._init_world(sc, run_id, emit, telemetry, self.n, 0)
        self.draw_out_of_range = True
        self._cmd = np.zeros((self.n, 2))
        self._scan_req: set[int] = set()
        self._got: set[str] = set()
        self.missing_commands: dict[str, int] = {}
        self.bad_commands = 0
        self.impossible_commands: dict[str, int] = {}
        self._digest = hashlib.sha256()
        self.trajectory: list[Any] = []
        self._step_of = {i: 0 for i in range(self.n)}
        if self.tel is not None:
            self.tel.set_tick(0, sc.dt)
            self.tel.nav_static(self.core)

    def observations(self) -> list[tuple[str, list[Any]]]:
        core = self.core
        t = core.tick
        frames = self._apply_faults(t, core.failed)
        if self.tel is not None:
            self._comms_view(core.xy, core.failed)
        tus = int(round(t * self.sc.dt * 1e6))
        out = []
        nr = self.sc.sensor.n_rays
        for i in range(self.n):
            if core.failed[i]:
                continue
            x, y, th = core.pose[i]
            msgs = [mav.MAVLink_robot_obs_message(t, i + 1, mav.PICKET_NODE_ALIVE, 0.0, float(x), float(y),
                                                  float(th), 0.0)]
            sc_ = core.pending_scans.pop(i, None)
            if sc_ is not None:
                ranges, a0 = sc_
                r = np.where(np.isfinite(ranges), ranges, -1.0)
                da = 2.0 * math.pi / nr
                for k in range(0, nr, RAYS_PER_BLOCK):
                    blk = [float(v) for v in r[k:k + RAYS_PER_BLOCK]]
                    blk += [-1.0] * (RAYS_PER_BLOCK - len(blk))
                    msgs.append(mav.MAVLink_range_scan_message(t, k, nr, float(a0), float(da), blk))
            head = mav.MAVLink_picket_tick_message(t, tus, len(msgs) + len(frames), 0)
            out.append((keys.obs(self.run_id, self.robots[i]), [head] + msgs + frames))
        self._cmd[:] = 0.0
        self._scan_req = set()
        self._got = set()
        return out

    def expected(self) -> set[str]:
        return {self.robots[i] for i in range(self.n) if not self.core.failed[i]} - self._got

    def on_command(self, sender: str, msgs: list[Any]) -> bool:
        t = self.core.tick
        took = False
        if not nodes.is_robot(sender):
            return False
        i = nodes.index_of(sender) - 1
        if not 0 <= i < self.n:
            return False
        for m in msgs:
            if getattr(m, "tick", -1) != t or m.get_type() != "UNICYCLE_CMD":
                continue
            if not (math.isfinite(m.v) and math.isfinite(m.omega)):
                self.bad_commands += 1
                continue
            r = self.sc.robots
            if impossible(m.v, r.v) or impossible(m.omega, r.omega_max):  # counted, dropped: 0 this tick
                self.impossible_commands[sender] = self.impossible_commands.get(sender, 0) + 1
                self._cmd[i] = (0.0, 0.0)
                took = True
                continue
            self._cmd[i] = (m.v, m.omega)
            if m.flags & mav.PICKET_CMD_REQUEST_SCAN:
                self._scan_req.add(i)
                self._step_of[i] += 1
            took = True
        if took:
            self._got.add(sender)
        return took

    def integrate(self, missing: AbstractSet[str]) -> list[dict[str, Any]]:
        t = self.core.tick
        events: list[dict[str, Any]] = [{"type": "command_missing", "tick": t, "node": n} for n in sorted(missing)]
        for n in missing:
            self.missing_commands[n] = self.missing_commands.get(n, 0) + 1
        events += self.core.step(self._cmd, self._scan_req, {i: self._step_of[i] for i in self._scan_req})
        if self.core.moving:
            self._digest.update(repr((self.core.tick, self.core.pose.round(12).tolist(),
                                      [st.centre.round(12).tolist() for st in self.core.field.states])).encode())
        else:
            self._digest.update(repr((self.core.tick, self.core.pose.round(12).tolist())).encode())
        for ev in events:
            self.emit(ev)
        if self.tel is not None:
            self.tel.set_tick(self.core.tick, self.sc.dt)
            self.tel.nav_world(self.core)
            for ev in events:
                level = ("WARN" if ev["type"] in ("collision", "robot_contact")
                         else "DEBUG" if ev["type"] == "scan" else "INFO")
                self.tel.text("events", f"tick {ev['tick']}: {ev}", level)
        return events

    def done(self) -> bool:
        return self.core.done()

    def result(self) -> dict[str, Any]:
        core = self.core
        core.close_segments()
        sc = self.sc
        e = sc.energy
        robots = []
        for i, tr in enumerate(core.truth):
            T = tr.arrived_at if tr.arrived_at is not None else core.time
            base = int(math.floor(T / e.baseline_period + 1e-9))
            on_s = tr.scans * max(sc.robots.sojourn, sc.dt)
            mc = core.min_clear[i]
            robots.append({
                "robot": i + 1, "arrived_at": tr.arrived_at, "collisions": tr.collisions, "scans": tr.scans,
                "baseline_samples": base, "mission_s": round(T, 9),
                "sensing_energy_J": round(e.c_s0 * on_s + e.c_s1 * tr.scans, 9),
                "baseline_sensing_energy_J": round(e.c_s0 * T + e.c_s1 * base, 9),
                "motion_energy_J": round(e.c_m0 * tr.moving_s + e.c_m1 * tr.path_length, 9),
                "moving_s": round(tr.moving_s, 9),
                "total_energy_J": round(e.c_s0 * on_s + e.c_s1 * tr.scans + e.c_m0 * tr.moving_s
                                        + e.c_m1 * tr.path_length, 9),
                "min_clearance": (round(float(mc.min()), 9) if len(mc) and np.isfinite(mc.min()) else None),
                "min_clearance_per_obstacle": [round(float(c), 9) if np.isfinite(c) else None for c in mc],
                "path_length": round(tr.path_length, 9),
                "final": [round(float(v), 9) for v in core.pose[i]],
                "goal_distance": round(float(np.hypot(*(core.pose[i, :2] - core.goals[i]))), 9),
                "segments": tr.segments})
        goal = [i for i in core.goal_robots if not core.failed[i]]
        return {"kind": "nav", "ticks": core.tick, "sim_time": core.time, "law": sc.robots.law,
                "eps": sc.robots.eps, "mu0": sc.mu0, "safety": sc.robots.safety,
                "collisions": sum(tr.collisions for tr in core.truth),
                "reached_goal": (bool(goal) and all(core.truth[i].arrived_at is not None for i in goal))
                if core.goal_robots else None,
                "min_clearance": (round(float(core.min_clear.min()), 9)
                                  if core.m and np.isfinite(core.min_clear.min()) else None),
                "min_robot_separation": None if not math.isfinite(core.min_sep) else round(core.min_sep, 9),
                "robot_contacts": core.robot_contacts,
                "gap_condition": field_gap_ok(sc), "n_obstacles": core.m,
                "clearance_t0": round(core.clearance_t0, 9) if math.isfinite(core.clearance_t0) else None,
                "moving": core.moving, "merges": core.field.merges, "obstacles_final": len(core.field.groups()),
                "obstacle_speed_ratio_max": round(core.speed_ratio, 9),
                "assumption_11_2": core.speed_ratio <= 1.0 + 1e-9,
                "obstacles": [_ob_dict(o) for o in sc.obstacles], "robots": robots,
                "bad_commands": self.bad_commands,
                "impossible_commands": self.impossible_commands,
                **self.fault_summary()}

    def trajectory_digest(self) -> str:
        return self._digest.hexdigest()

    def log_link_table(self) -> None:
        pass


def _ob_dict(o: Any) -> dict[str, Any]:
    d: dict[str, Any] = {"kind": o.kind, "centre": list(o.centre)}
    if o.kind == "circle":
        d["radius"] = o.radius
    elif o.kind == "ellipse":
        d.update(axes=list(o.axes), angle=o.angle)
    else:
        d["vertices"] = [list(v) for v in o.vertices]
    if o.moving:
        d.update(velocity=list(o.velocity), omega=o.omega, deform=o.deform, deform_period=o.deform_period,
                 turn_every=o.turn_every)
    return d


if TYPE_CHECKING:  # mypy checks it against what the shells use of it (picket/contracts.py)
    from picket import contracts

    _conforms: type[contracts.WorldNode] = NavWorldNode
