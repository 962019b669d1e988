"""The obstacle-navigation robot node (Ch. 8–10): transport-agnostic, like agents/intercept/robot.py.

Roles:

- **leader** (robot 1 under ``pesa`` / ``mpesa``) and **alone** (every robot under ``trap``): at a
  switching point it asks the world for a range scan (UNICYCLE_CMD flag REQUEST_SCAN, standing
  still), waits the sojourn time, plans one segment from that one scan (agents/nav/laws.py), and
  drives it blind (turn in place, then straight); at its end it scans again.
- **follower** (robots 2…n): it never scans. Its path is its own start followed by its
  predecessor's path; the predecessor sends that path down the chain as CHAIN_WAYPOINT frames
  (index, position, the heading and length of the segment into it, and the index it last
  reached). The follower heads for its next path point only once the predecessor has reached the
  point after it and stands at least ``min_separation`` from it (8.12–8.13 / 9.17–9.18: head at
  the predecessor, travel at most its last displacement), so it drives only where the leader has
  driven, at least one segment behind.

A broken chain: with no frame from its predecessor for ``chain_timeout`` s the follower stops
where it is and holds (``chain_lost``); when frames come back it re-joins from the path points it
missed (the window of the last ``WINDOW`` points is resent every tick). If the world reports its
predecessor killed, the follower becomes the leader of the rest of the chain (``promoted``): it
scans and plans, and the stopped teammate is an obstacle its sensor sees.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from agents.nav.laws import RULES, NavParams, Step, make_safe, turn_then_drive
from agents.nav.registry import NAV_LAWS
from agents.nav.vff import VffParams
from agents.peers import PeerInbox
from comms import keys
from comms.mavlink import mav
from picket import nodes
from picket.obstacles import hit_points
from picket.scenarios.nav import LEADER_LAWS, NavScenario

ROLE_LEADER, ROLE_FOLLOWER, ROLE_ALONE = 0, 1, 2
ROLE_NAMES = {ROLE_LEADER: "leader", ROLE_FOLLOWER: "follower", ROLE_ALONE: "alone"}
#: path points resent down the chain every tick (a follower re-joins after an outage this long)
WINDOW = 16
REACHED_TOL = 1e-6  # m


class NavRobotNode(PeerInbox):
    def __init__(self, sc: NavScenario, run_id: str, index: int, telemetry: Any = None):
        self.sc = sc
        self.run_id = run_id
        self.i = index
        self.name = nodes.robot(index)
        self.n = sc.n_robots
        self.tel = telemetry
        r = sc.robots
        self.law = r.law
        self.params = NavParams(eps=r.eps, R=sc.sensor.R, r_body=r.r_body, gap_factor=r.gap_factor,
                                margin=r.margin, alpha_height=4.0 if r.law == "trap" else 2.0,
                                pesa_points=r.pesa_points, trap_I=r.trap_I)
        self.goal = np.asarray(sc.goals()[index - 1], float)
        self.neighbours = [j for j in range(1, self.n + 1) if j != index]
        self.dead: set[int] = set()
        self._init_inbox()
        self.tick = -1
        x0, y0, th0 = r.start[index - 1]
        self.pose = (float(x0), float(y0), float(th0))
        if r.law not in LEADER_LAWS:
            self.role = ROLE_ALONE
        else:
            self.role = ROLE_LEADER if index == 1 else ROLE_FOLLOWER
        self.pred = index - 1 if self.role == ROLE_FOLLOWER else 0
        # the path: index -> (x, y); 0 is the robot's start
        self.path: dict[int, tuple[float, float]] = {0: (self.pose[0], self.pose[1])}
        self.seg_in: dict[int, tuple[float, float]] = {0: (0.0, 0.0)}  # heading, length into the point
        self.reached = 0
        self.target_idx: int | None = None
        self.pred_reached = -1  # in this robot's path index
        self.pred_heard: int | None = None  # tick of the predecessor's last delivered frame
        self.pred_xy: tuple[float, float] | None = None  # its last reported position
        #: a follower does not head for a path point its predecessor stands closer to than this
        self.min_sep = r.min_separation if r.min_separation >= 0 else 2.0 * r.r_body + 0.05
        self.state = "scan" if self.role != ROLE_FOLLOWER else "follow"
        self.hold_left = 0
        self.side = 0
        self.steps = 0
        self.scans_got = 0
        self.law_evals = 0
        self.step_log: list[dict[str, Any]] = []
        self.rays: dict[int, float] = {}
        self.ray_tick = -1
        self.chain_lost_ticks = 0
        self.chain_events: list[tuple[int, str]] = []
        self._lost = False
        self.promoted_at: int | None = None
        self.adjusted = 0
        self.finished: str | None = None
        self.goal_step = False  # the current segment ends at the goal
        if r.law == "vff":  # Ch. 11: a scan every sojourn interval, the source/sink field between
            self.vff = VffParams(eps=r.eps, r=max(r.r_body, 1e-3), n_particles=r.n_particles, k_goal=r.k_goal,
                                 psi_rule=r.psi_rule, psi0=r.psi0)
            self.period = max(1, int(math.ceil(r.sojourn / sc.dt - 1e-9)))
            self.vff_cmd = (0.0, 0.0)  # heading (rad), speed (m/s)
            self.outside_11_12 = 0
            self.min_dmin = math.inf

    # ---- the interface of agents/process.py and the engine
    @property
    def xy(self) -> tuple[float, float]:
        return (self.pose[0], self.pose[1])

    def on_obs(self, msgs: list[Any]) -> list[tuple[str, list[Any]]]:
        for m in msgs:
            t = m.get_type()
            if t == "PICKET_TICK":
                self.tick = int(m.tick)
            elif t == "ROBOT_OBS":
                if all(math.isfinite(v) for v in (m.x, m.y, m.theta)):
                    self.pose = (float(m.x), float(m.y), float(m.theta))
            elif t == "RANGE_SCAN" and m.n_rays == self.sc.sensor.n_rays:
                if m.tick != self.ray_tick:
                    self.rays, self.ray_tick = {}, int(m.tick)
                for k, v in enumerate(m.ranges):
                    if m.first_ray + k < m.n_rays:
                        self.rays[m.first_ray + k] = float(v)
            elif t == "NODE_STATUS" and m.status != mav.PICKET_NODE_ALIVE and 2 <= m.node <= self.n + 1:
                self.dead.add(m.node - 1)
            elif t == "NODE_STATUS" and 2 <= m.node <= self.n + 1:  # back (restarted)
                self.dead.discard(m.node - 1)
        self._advance_inbox()
        if self.role == ROLE_FOLLOWER and self.pred in self.dead:
            self._promote()
        out: list[Any] = [mav.MAVLink_neighbour_state_message(self.tick, self.i, mav.PICKET_NODE_ALIVE, 0.0,
                                                              self.pose[0], self.pose[1], self.pose[2], 0.0)]
        if self.role != ROLE_ALONE:  # the chain: my path, down to my successor
            last = max(self.path)
            for k in range(max(0, last - WINDOW + 1), last + 1):
                if k in self.path:
                    h, L = self.seg_in.get(k, (0.0, 0.0))
                    out.append(mav.MAVLink_chain_waypoint_message(
                        self.tick, self.i, k, self.path[k][0], self.path[k][1], h, L, self.reached, self.role))
        return [(self.state_key(), out)]

    # ---- PeerInbox hooks
    def _known_peer(self, j: int) -> bool:
        return j in self.neighbours

    def _accept(self, j: int, m: Any) -> bool:
        t = m.get_type()
        if t == "NEIGHBOUR_STATE":
            return m.index == j
        if t == "CHAIN_WAYPOINT":
            return m.sender == j
        return False

    def _take(self, j: int, m: Any) -> None:
        if j != self.pred or self.role != ROLE_FOLLOWER:
            return
        self.pred_heard = self.tick
        if m.get_type() == "NEIGHBOUR_STATE":
            if math.isfinite(m.x) and math.isfinite(m.y):
                self.pred_xy = (float(m.x), float(m.y))
            return
        if m.get_type() != "CHAIN_WAYPOINT":
            return
        if not (math.isfinite(m.x) and math.isfinite(m.y)):
            return
        k = int(m.step) + 1  # the predecessor's path index k-1 is my index k
        if k > self.reached:  # never rewrite what I have driven
            new = (float(m.x), float(m.y))
            if self.path.get(k) != new and self.tel is not None:
                self.tel.set_tick(self.tick, self.sc.dt)
                self.tel.nav_chain(self.i, self.pred, new)
            self.path[k] = new
            self.seg_in[k] = (float(m.heading), float(m.length))
        self.pred_reached = max(self.pred_reached, int(m.reached) + 1)

    # ---- roles
    def _promote(self) -> None:
        """The predecessor is dead: lead the rest of the chain from here (scan and plan)."""
        self.role = ROLE_LEADER
        self.promoted_at = self.tick
        self.chain_events.append((self.tick, "promoted"))
        for k in [k for k in self.path if k > self.reached]:
            del self.path[k]
            self.seg_in.pop(k, None)
        self.target_idx = None
        self.state = "scan"

    def _scan_hits(self) -> np.ndarray | None:
        nr = self.sc.sensor.n_rays
        if self.ray_tick != self.tick or len(self.rays) < nr:
            return None
        r = np.array([self.rays[k] for k in range(nr)])
        r = np.where(r < 0, np.inf, r)
        return hit_points(self.xy, r, self.sc.sensor.angle0)

    def _plan(self, hits: np.ndarray) -> Step:
        self.law_evals += 1
        st, self.side = NAV_LAWS.get(self.law)(np.asarray(self.xy), self.goal, hits, self.params, self.side)
        if self.sc.robots.safety == "clearance":
            st2 = make_safe(st, np.asarray(self.xy), hits, self.params)
            if st2.adjusted:
                self.adjusted += 1
            st = st2
        return st

    # ---- decide
    def _vff_decide(self) -> tuple[float, float, int]:
        """Ch. 11: plan at each scan (every ``period`` ticks), track the heading and speed between."""
        vff_step = NAV_LAWS.get("vff")
        r, dt = self.sc.robots, self.sc.dt
        if self.finished:
            return 0.0, 0.0, 0
        hits = self._scan_hits()
        if hits is not None:
            self.scans_got += 1
            self.law_evals += 1
            st = vff_step(np.asarray(self.xy), hits, self.vff, self.goal)
            self.outside_11_12 += int(st.outside_11_12)
            self.min_dmin = min(self.min_dmin, st.d_min)
            T = self.period * dt
            self.vff_cmd = (st.heading, min(r.v, st.length / T))
            self.steps += 1
            if self.tel is not None:
                self.tel.set_tick(self.tick, dt)
                self.tel.vff_step(self.xy, hits, st)
        if r.k_goal > 0 and math.hypot(self.goal[0] - self.pose[0], self.goal[1] - self.pose[1]) <= r.goal_tol:
            self.finished = "goal"
            return 0.0, 0.0, 0
        flags = mav.PICKET_CMD_REQUEST_SCAN if self.tick % self.period == 0 else 0
        th, u = self.vff_cmd
        err = (th - self.pose[2] + math.pi) % (2 * math.pi) - math.pi
        w = max(-r.omega_max, min(r.omega_max, err / dt))
        v = u * max(0.0, math.cos(err))
        return v, w, flags

    def decide(self) -> list[tuple[str, list[Any]]]:
        v, w, flags = 0.0, 0.0, 0
        dt = self.sc.dt
        r = self.sc.robots
        if self.law == "vff":
            v, w, flags = self._vff_decide()
            cmd = mav.MAVLink_unicycle_cmd_message(self.tick, float(v), float(w), flags)
            return [(keys.cmd(self.run_id, self.name), [cmd])]
        if self.role == ROLE_FOLLOWER:
            v, w = self._follow()
        elif self.state == "scan":
            flags = mav.PICKET_CMD_REQUEST_SCAN
            self.state = "scan_wait"
        elif self.state == "scan_wait":
            hits = self._scan_hits()
            if hits is not None:
                self.scans_got += 1
                st = self._plan(hits)
                self.steps += 1
                self._log_step(st, hits)
                if st.rule == "hold" or st.length <= 0.0 or self.steps > r.max_steps:
                    self.state, self.finished = "stuck", ("no safe step" if st.rule == "hold" else
                                                          "max_steps" if self.steps > r.max_steps else "zero step")
                else:
                    k = self.reached + 1
                    self.path[k] = st.target
                    self.seg_in[k] = (st.heading, st.length)
                    for kk in [kk for kk in self.path if kk > k]:
                        del self.path[kk]
                    self.target_idx = k
                    self.goal_step = st.rule == "goal"
                    self.hold_left = max(0, int(math.ceil(r.sojourn / dt - 1e-9)) - 1)
                    self.state = "sojourn" if self.hold_left > 0 else "drive"
        elif self.state == "sojourn":
            self.hold_left -= 1
            if self.hold_left <= 0:
                self.state = "drive"
        if self.state == "drive" and self.role != ROLE_FOLLOWER:
            assert self.target_idx is not None  # set with the step that led to "drive"
            tgt = self.path[self.target_idx]
            if math.hypot(tgt[0] - self.pose[0], tgt[1] - self.pose[1]) <= REACHED_TOL:
                self.reached = self.target_idx
                self.target_idx = None
                if self.goal_step:
                    self.state, self.finished = "done", "goal"
                else:  # a switching point: scan now (standing still)
                    flags = mav.PICKET_CMD_REQUEST_SCAN
                    self.state = "scan_wait"
            else:
                v, w = turn_then_drive(self.pose, tgt, r.v, r.omega_max, dt)
        cmd = mav.MAVLink_unicycle_cmd_message(self.tick, float(v), float(w), flags)
        return [(keys.cmd(self.run_id, self.name), [cmd])]

    def _follow(self) -> tuple[float, float]:
        r = self.sc.robots
        timeout = int(math.ceil(r.chain_timeout / self.sc.dt))
        silent = self.pred_heard is None or self.tick - self.pred_heard > timeout
        if silent and self.tick > timeout:
            if not self._lost:
                self._lost = True
                self.chain_events.append((self.tick, "chain_lost"))
            self.chain_lost_ticks += 1
            return 0.0, 0.0  # hold where I am
        if self._lost and not silent:
            self._lost = False
            self.chain_events.append((self.tick, "chain_rejoined"))
        if self.target_idx is not None:
            tgt = self.path[self.target_idx]
            if math.hypot(tgt[0] - self.pose[0], tgt[1] - self.pose[1]) <= REACHED_TOL:
                self.reached = self.target_idx
                self.target_idx = None
        if self.target_idx is None:
            nxt = self.reached + 1
            if nxt in self.path and self.pred_reached > nxt and self.pred_xy is not None and math.hypot(
                    self.path[nxt][0] - self.pred_xy[0], self.path[nxt][1] - self.pred_xy[1]) >= self.min_sep:
                self.target_idx = nxt
        if self.target_idx is None:
            return 0.0, 0.0
        return turn_then_drive(self.pose, self.path[self.target_idx], r.v, r.omega_max, self.sc.dt)

    def _log_step(self, st: Step, hits: np.ndarray) -> None:
        info = {k: v for k, v in st.info.items() if isinstance(v, (int, float, str))}
        self.step_log.append({"step": self.steps, "tick": self.tick, "rule": st.rule,
                              "x": round(self.pose[0], 9), "y": round(self.pose[1], 9),
                              "heading": round(st.heading, 9), "length": round(st.length, 9),
                              "target": [round(st.target[0], 9), round(st.target[1], 9)],
                              "adjusted": st.adjusted, **{k: (round(v, 9) if isinstance(v, float) else v)
                                                          for k, v in info.items()}})
        if self.tel is not None:
            self.tel.set_tick(self.tick, self.sc.dt)
            self.tel.nav_step(self.xy, hits, st)

    def zero_command(self) -> list[Any]:
        """The "stop" command of the current tick: zero speed and turn rate."""
        return [mav.MAVLink_unicycle_cmd_message(max(0, int(self.tick or 0)), 0.0, 0.0, 0)]

    def result(self) -> dict[str, Any]:
        return {"node": self.name, "role": ROLE_NAMES[self.role], "steps": self.steps, "scans": self.scans_got,
                "law_evaluations": self.law_evals, "reached": self.reached, "path_points": len(self.path),
                "adjusted_steps": self.adjusted, "finished": self.finished, "state": self.state,
                "chain_lost_ticks": self.chain_lost_ticks, "chain_events": [list(e) for e in self.chain_events],
                "promoted_at": self.promoted_at, "step_log": self.step_log,
                "rule_counts": {k: sum(1 for s in self.step_log if s["rule"] == k) for k in RULES},
                **({"outside_11_12": self.outside_11_12,
                    "min_d_min": None if not math.isfinite(self.min_dmin) else round(self.min_dmin, 9)}
                   if self.law == "vff" else {})}


if TYPE_CHECKING:  # mypy checks it against what the shells use of it (picket/contracts.py)
    from picket import contracts

    _conforms: type[contracts.RobotNode] = NavRobotNode
