"""The obstacle world of Ch. 8–10 (the truth): unicycle robots among static convex obstacles, the
range sensor on request, continuous clearance and collision checks. Pure: no Zenoh, no Rerun.

Per tick, each robot's command (v m/s, ω rad/s) is integrated exactly (eq. 7.2) over ``substeps``
sub-steps; after every sub-step the signed clearance of every robot to every obstacle is taken
(so a segment that dips into an obstacle between ticks is caught), and the running minima kept:
overall, per obstacle, and per *segment* — the stretch between two scans of that robot, i.e. one
switching step (Table 8.1's "minimum distance in each step"). A robot collides when its clearance
is <= its body radius; a robot killed by a fault stops and is, from then on, a static disk of
radius max(r_body, 0.05 m) that the other robots' sensors see (Ch. 10: "the others considered
it a static obstacle").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from picket import rng
from picket.obstacles import CircleObs, Obstacle, clearances, scan
from picket.scenarios.nav import LEADER_LAWS, NavScenario
from world.kinematics import unicycle_step
from world.nav.obstacle_motion import boundary_speed, make_field

#: body radius of a stopped robot as others' sensors see it (pointwise robots: 5 cm)
DEAD_BODY = 0.05


@dataclass
class Segment:
    """One switching step of one robot, as the world measured it."""

    step: int
    start_tick: int
    start: tuple[float, float]
    min_clear: np.ndarray  # (m,) per obstacle, m

    def as_dict(self, end_tick: int, end: tuple[float, float]) -> dict[str, Any]:
        mc = [round(float(c), 9) for c in self.min_clear]
        return {"step": self.step, "start_tick": self.start_tick, "end_tick": end_tick,
                "start": [round(self.start[0], 9), round(self.start[1], 9)],
                "end": [round(end[0], 9), round(end[1], 9)],
                "min_clearance": min(mc) if mc else None,
                "obstacle": int(np.argmin(self.min_clear)) if mc else None, "per_obstacle": mc}


@dataclass
class RobotTruth:
    scans: int = 0
    segments: list[dict[str, Any]] = field(default_factory=list)
    seg: Segment | None = None
    collided: set[int] = field(default_factory=set)  # obstacles in contact now
    collisions: int = 0
    arrived_at: float | None = None
    path_length: float = 0.0
    moving_s: float = 0.0  # s with a non-zero command (v or ω): the motion power's time base


class NavWorldCore:
    def __init__(self, sc: NavScenario):
        self.sc = sc
        r = sc.robots
        self.n = sc.n_robots
        self.field = make_field(list(sc.obstacles), tuple(map(tuple, sc.arena)) if sc.arena else None, sc.seed)
        self.moving = any(o.moving for o in sc.obstacles)
        self.obstacles: list[Obstacle] = self.field.shapes(0.0)
        self.m = len(self.obstacles)
        self.tick = 0
        self.speed_ratio = self._speed_ratio()  # (11.2): the largest boundary speed / the robots' v
        self.pose = np.asarray(r.start, float).reshape(self.n, 3)
        self.goals = np.asarray(sc.goals(), float)
        self.failed = np.zeros(self.n, bool)
        self.tick = 0
        self.truth = [RobotTruth() for _ in range(self.n)]
        self.min_clear = np.full((self.n, self.m), np.inf)
        self.now_clear = clearances(self.pose[:, :2], self.obstacles) if self.m else np.zeros((self.n, 0))
        #: the smallest clearance of any robot at t0 (m; inf without obstacles): a start inside the
        #: ε-band is outside every claim of Ch. 8–11, which presuppose a start at least ε away
        self.clearance_t0 = float(self.now_clear.min()) if self.now_clear.size else math.inf
        self.min_sep = math.inf  # closest approach of two robots (m), stopped ones included
        self.robot_contacts = 0  # bodies touching (radius r_body; a stopped robot max(r_body, 5 cm))
        self.touching: set[tuple[int, int]] = set()
        self.pending_scans: dict[int, tuple[np.ndarray, float]] = {}  # robot -> (ranges, angle0)
        #: whose arrival ends the run: the leader (Ch. 8-9), every robot (Ch. 10)
        self.goal_robots = [0] if r.law in LEADER_LAWS else list(range(self.n))
        if r.law == "vff" and r.k_goal == 0:
            self.goal_robots = []  # the thesis's field has no goal: the run lasts `duration`
        self.idle = np.zeros(self.n, int)  # consecutive ticks commanded (0, 0)
        self._check_contact([])

    @property
    def time(self) -> float:
        return self.tick * self.sc.dt

    @property
    def xy(self) -> np.ndarray:
        return self.pose[:, :2]

    def _speed_ratio(self) -> float:
        if not self.moving:
            return 0.0
        return max(boundary_speed(st, self.time) for st in self.field.states) / self.sc.robots.v

    def sensed(self, i: int) -> list[Obstacle]:
        """What robot i's sensor sees: the obstacles, the stopped (killed) teammates, and with
        ``sense_robots`` the live ones too (moving obstacles, Ch. 11)."""
        r = self.sc.robots
        others = [CircleObs(float(self.pose[k, 0]), float(self.pose[k, 1]), max(r.r_body, DEAD_BODY))
                  for k in range(self.n) if k != i and (self.failed[k] or r.sense_robots)]
        return self.obstacles + others

    def take_scan(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Robot i's range scan now: ranges (n_rays,) m (inf: nothing within R) and the hit ids."""
        s = self.sc.sensor
        ranges, who = scan(self.pose[i, :2], self.sensed(i), s.R, s.n_rays, s.angle0)
        if s.noise > 0:
            g = rng.generator(self.sc.seed, "nav.noise", i + 1, self.tick)
            ranges = np.where(np.isfinite(ranges), np.clip(ranges + g.normal(0, s.noise, len(ranges)), 0.0, s.R),
                              ranges)
        return ranges, who

    def _check_contact(self, events: list[dict[str, Any]]) -> None:
        rb = self.sc.robots.r_body
        for i in range(self.n):
            tr = self.truth[i]
            now = {j for j in range(self.m) if self.now_clear[i, j] <= rb}
            for j in sorted(now - tr.collided):
                tr.collisions += 1
                events.append({"type": "collision", "tick": self.tick, "robot": i + 1, "obstacle": j,
                               "x": round(float(self.pose[i, 0]), 9), "y": round(float(self.pose[i, 1]), 9),
                               "clearance": round(float(self.now_clear[i, j]), 9)})
            tr.collided = now

    def step(self, cmds: np.ndarray, scan_req: set[int], steps: dict[int, int]) -> list[dict[str, Any]]:
        """Advance one tick. cmds (n, 2): (v m/s, ω rad/s) per robot (killed robots are held);
        scan_req: robots (0-based) whose scan is taken at the end of this tick (delivered with the
        next observation); steps: their switching-step numbers (for the segment records)."""
        sc, r = self.sc, self.sc.robots
        events: list[dict[str, Any]] = []
        ns = sc.substeps
        h = sc.dt / ns
        traj = np.empty((ns, self.n, 2))
        for i in range(self.n):
            st = tuple(self.pose[i])
            v, w = (0.0, 0.0) if self.failed[i] else (float(cmds[i, 0]), float(cmds[i, 1]))
            self.idle[i] = self.idle[i] + 1 if v == 0.0 and w == 0.0 else 0
            if v != 0.0 or w != 0.0:
                self.truth[i].moving_s += sc.dt
            for k in range(ns):
                nxt = unicycle_step(st, (v, w), h, r.v, r.omega_max)
                self.truth[i].path_length += math.hypot(nxt[0] - st[0], nxt[1] - st[1])
                st = nxt
                traj[k, i] = st[:2]
            self.pose[i] = st
        if self.m:
            if self.moving:  # the obstacles where they are at each sub-step
                t0 = self.time
                c = np.stack([clearances(traj[k], self.field.shapes(t0, (k + 1) * h)) for k in range(ns)])
            else:
                c = clearances(traj.reshape(-1, 2), self.obstacles).reshape(ns, self.n, self.m)
            low = c.min(axis=0)
            self.min_clear = np.minimum(self.min_clear, low)
            for i in range(self.n):
                seg = self.truth[i].seg
                if seg is not None:
                    seg.min_clear = np.minimum(seg.min_clear, low[i])
            self.now_clear = c[-1]
        if self.n > 1:  # robot to robot, the stopped ones included (at their place)
            d = np.hypot(traj[:, :, None, 0] - traj[:, None, :, 0], traj[:, :, None, 1] - traj[:, None, :, 1])
            iu = np.triu_indices(self.n, 1)
            low_pair = d[:, iu[0], iu[1]].min(axis=0)
            self.min_sep = min(self.min_sep, float(low_pair.min()))
            rad = np.where(self.failed, max(r.r_body, DEAD_BODY), r.r_body)
            for k, (a, b) in enumerate(zip(*iu)):
                touch = low_pair[k] <= rad[a] + rad[b] and (rad[a] + rad[b]) > 0
                key = (int(a), int(b))
                if touch and key not in self.touching:
                    self.robot_contacts += 1
                    events.append({"type": "robot_contact", "tick": self.tick + 1, "robots": [int(a) + 1, int(b) + 1],
                                   "distance": round(float(low_pair[k]), 9)})
                if touch:
                    self.touching.add(key)
                else:
                    self.touching.discard(key)
        if self.moving:
            events += self.field.advance(self.time, sc.dt, self.tick)
            self.obstacles = self.field.shapes(self.time + sc.dt)
            self.speed_ratio = max(self.speed_ratio, self._speed_ratio())
        self.tick += 1
        self._check_contact(events)
        for i in sorted(scan_req):
            if self.failed[i]:
                continue
            tr = self.truth[i]
            here = (float(self.pose[i, 0]), float(self.pose[i, 1]))
            if tr.seg is not None:
                tr.segments.append(tr.seg.as_dict(self.tick, here))
            ranges, who = self.take_scan(i)
            self.pending_scans[i] = (ranges, sc.sensor.angle0)
            tr.scans += 1
            tr.seg = Segment(steps.get(i, tr.scans), self.tick, here, np.full(self.m, np.inf))
            events.append({"type": "scan", "tick": self.tick, "robot": i + 1, "x": round(here[0], 9),
                           "y": round(here[1], 9), "hits": int(np.isfinite(ranges).sum()),
                           "step": steps.get(i, tr.scans)})
        for i in range(self.n):
            tr = self.truth[i]
            if tr.arrived_at is None and not self.failed[i] and i in self.goal_robots and \
                    math.hypot(*(self.pose[i, :2] - self.goals[i])) <= r.goal_tol + 1e-9:
                tr.arrived_at = self.time
                events.append({"type": "arrived", "tick": self.tick, "robot": i + 1, "time": round(self.time, 9)})
        return events

    def close_segments(self) -> None:
        """At the end of the run: the open segments are recorded too."""
        for i, tr in enumerate(self.truth):
            if tr.seg is not None:
                tr.segments.append(tr.seg.as_dict(self.tick, (float(self.pose[i, 0]), float(self.pose[i, 1]))))
                tr.seg = None

    #: ticks every live robot must have stood still, after the goal robots arrived, to end the run
    SETTLE_TICKS = 10

    def done(self) -> bool:
        """At ``duration``; or (``stop_when_done``) once the goal robots (the leader in Ch. 8–9, every
        robot in Ch. 10) have arrived and every live robot has stood still for SETTLE_TICKS ticks
        (the followers have closed up behind the leader)."""
        if self.tick >= self.sc.ticks:
            return True
        if not self.sc.runtime.stop_when_done:
            return False
        live = [i for i in range(self.n) if not self.failed[i]]
        goal = [i for i in self.goal_robots if not self.failed[i]]
        return bool(goal) and all(self.truth[i].arrived_at is not None for i in goal) and \
            all(self.idle[i] >= self.SETTLE_TICKS for i in live)
