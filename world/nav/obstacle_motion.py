"""Moving, rotating, deforming and merging obstacles (thesis Ch. 11): pure, no Zenoh, no Rerun.

Each obstacle (an :class:`picket.scenarios.nav.ObstacleSpec`) moves with its ``velocity`` (m/s),
turns by ``omega`` (rad/s) about its centre, and deforms: its radius / semi-axes / vertex radii are
scaled by 1 + deform·sin(2π t / deform_period). With ``turn_every`` > 0 it takes a new heading
(same speed) every turn_every s, drawn from (seed, obstacle, k) only. Obstacles bounce off the
walls of the arena. Two obstacles that touch **merge** (Remark 11.1): from then on they are one
obstacle — one group that translates rigidly with the mean of the members' velocities, the members'
own turning and deforming frozen at that moment.

(11.2) |v_o| <= |v_robot|: :func:`boundary_speed` bounds the speed of any boundary point of an
obstacle, |v| + |ω|·ρ + |dρ/dt| with ρ the bounding radius; the world records the largest ratio to
the robot's top speed seen in a run (a run above 1 is outside Theorem 11.1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from picket import rng
from picket.obstacles import CircleObs, EllipseObs, Obstacle, PolygonObs, gap_between


@dataclass
class ObsState:
    spec: Any  # ObstacleSpec (the shape at t = 0, its motion parameters)
    centre: np.ndarray  # (2,) m
    vel: np.ndarray  # (2,) m/s
    angle: float  # rad, turned so far
    omega: float
    deform: float
    period: float
    frozen_scale: float | None = None  # the deformation scale when it merged
    group: int = 0
    v0: np.ndarray | None = None  # polygon: counter-clockwise vertices about the centre (m)
    rho0: float = 0.0  # bounding radius at scale 1 (m)

    def scale(self, t: float) -> float:
        if self.frozen_scale is not None:
            return self.frozen_scale
        if self.deform == 0.0 or self.period <= 0.0:
            return 1.0
        return 1.0 + self.deform * math.sin(2.0 * math.pi * t / self.period)


def init_states(specs: list[Any]) -> list[ObsState]:
    out = []
    for j, s in enumerate(specs):
        c = np.asarray(s.centre if s.kind != "polygon" else PolygonObs(tuple(map(tuple, s.vertices))).centre, float)
        v0: np.ndarray | None = None
        if s.kind == "polygon":
            v0 = np.asarray(PolygonObs(tuple(map(tuple, s.vertices))).vertices, float) - c
            rho0 = float(np.max(np.hypot(v0[:, 0], v0[:, 1])))
        else:
            rho0 = float(s.radius if s.kind == "circle" else max(s.axes))
        out.append(ObsState(s, c, np.asarray(s.velocity, float), 0.0, float(s.omega), float(s.deform),
                            float(s.deform_period), None, j, v0, rho0))
    return out


def shape_at(st: ObsState, t: float, dt_ahead: float = 0.0) -> Obstacle:
    """The obstacle's geometry at time t + dt_ahead (moving on with its current velocity and turn
    rate for dt_ahead s)."""
    s = st.spec
    c = st.centre + st.vel * dt_ahead
    ang = st.angle + (st.omega if st.frozen_scale is None else 0.0) * dt_ahead
    k = st.scale(t + dt_ahead)
    if s.kind == "circle":
        return CircleObs(float(c[0]), float(c[1]), float(s.radius * k))
    if s.kind == "ellipse":
        return EllipseObs(float(c[0]), float(c[1]), float(s.axes[0] * k), float(s.axes[1] * k), float(s.angle + ang))
    ca, sa = math.cos(ang), math.sin(ang)
    assert st.v0 is not None  # a polygon's vertices about its centre (init_states)
    return PolygonObs.ccw((st.v0 * k) @ np.array([[ca, sa], [-sa, ca]]) + c)


def bounding_radius(st: ObsState, t: float) -> float:
    """About the obstacle's centre (m): an upper bound for every shape."""
    return st.rho0 * st.scale(t)


def boundary_speed(st: ObsState, t: float) -> float:
    """An upper bound on the speed of any boundary point (m/s): |v| + |ω|·ρ + |dρ/dt|."""
    rho = bounding_radius(st, t)
    sp = float(np.hypot(*st.vel))
    if st.frozen_scale is None:
        sp += abs(st.omega) * rho
        if st.deform and st.period > 0:
            rho0 = rho / max(st.scale(t), 1e-12)
            sp += rho0 * abs(st.deform) * 2 * math.pi / st.period * abs(math.cos(2 * math.pi * t / st.period))
    return sp


@dataclass
class Field:
    """The obstacles of a run and their groups (merged obstacles are one group)."""

    states: list[ObsState]
    arena: tuple[tuple[float, float], tuple[float, float]] | None
    seed: int
    turn_every: list[float] = field(default_factory=list)
    merges: list[dict[str, Any]] = field(default_factory=list)

    def groups(self) -> dict[int, list[int]]:
        g: dict[int, list[int]] = {}
        for j, st in enumerate(self.states):
            g.setdefault(st.group, []).append(j)
        return g

    def shapes(self, t: float, dt_ahead: float = 0.0) -> list[Obstacle]:
        return [shape_at(st, t, dt_ahead) for st in self.states]

    def advance(self, t: float, dt: float, tick: int) -> list[dict[str, Any]]:
        """Move everything by dt (from time t); then bounce, merge and turn. Returns events."""
        events: list[dict[str, Any]] = []
        for st in self.states:
            st.centre = st.centre + st.vel * dt
            if st.frozen_scale is None:
                st.angle += st.omega * dt
        t1 = t + dt
        groups = self.groups()
        # walls: reflect a group's velocity when its bounding box leaves the arena, heading out
        if self.arena is not None:
            (x0, y0), (x1, y1) = self.arena
            for mem in groups.values():
                lo = np.min([self.states[j].centre - bounding_radius(self.states[j], t1) for j in mem], axis=0)
                hi = np.max([self.states[j].centre + bounding_radius(self.states[j], t1) for j in mem], axis=0)
                v = self.states[mem[0]].vel.copy()
                if (lo[0] < x0 and v[0] < 0) or (hi[0] > x1 and v[0] > 0):
                    v[0] = -v[0]
                if (lo[1] < y0 and v[1] < 0) or (hi[1] > y1 and v[1] > 0):
                    v[1] = -v[1]
                for j in mem:
                    self.states[j].vel = v.copy()
        # merges: two groups whose members touch become one
        shapes = self.shapes(t1)
        changed = True
        while changed:
            changed = False
            groups = self.groups()
            gids = sorted(groups)
            for a in range(len(gids)):
                for b in range(a + 1, len(gids)):
                    ga, gb = groups[gids[a]], groups[gids[b]]
                    if any(_touch(shapes[i], shapes[j], bounding_radius(self.states[i], t1),
                                  bounding_radius(self.states[j], t1)) for i in ga for j in gb):
                        self._merge(ga, gb, t1)
                        events.append({"type": "merge", "tick": tick + 1, "obstacles": sorted(ga + gb),
                                       "group": min(ga + gb)})
                        self.merges.append(events[-1])
                        changed = True
                        break
                if changed:
                    break
        # seeded turns (same speed, new heading), per group, from its lowest index
        for mem in self.groups().values():
            te = min(self.turn_every[j] for j in mem) if self.turn_every else 0.0
            if te > 0 and tick + 1 > 0:
                k_now, k_prev = int(math.floor(t1 / te + 1e-9)), int(math.floor(t / te + 1e-9))
                if k_now != k_prev:
                    sp = float(np.hypot(*self.states[mem[0]].vel))
                    head = 2 * math.pi * rng.uniform(self.seed, "nav.obstacle_turn", min(mem), k_now)
                    for j in mem:
                        self.states[j].vel = sp * np.array([math.cos(head), math.sin(head)])
        return events

    def _merge(self, ga: list[int], gb: list[int], t: float) -> None:
        mem = ga + gb
        v = np.mean([self.states[j].vel for j in mem], axis=0)
        g = min(self.states[j].group for j in mem)
        for j in mem:
            st = self.states[j]
            if st.frozen_scale is None:
                st.frozen_scale = st.scale(t)
            st.group = g
            st.vel = v.copy()


def _touch(a: Obstacle, b: Obstacle, ra: float, rb: float) -> bool:
    """Do a and b touch or overlap? (bounding radii ra, rb about their centres, for a quick no)."""
    ca, cb = np.asarray(a.centre), np.asarray(b.centre)
    if float(np.hypot(*(ca - cb))) > ra + rb:
        return False
    n = 30 * len(a.vertices) if isinstance(a, PolygonObs) else 180  # 30 points an edge, 180 round a curve
    return gap_between(a, b, n) <= 0.0


def make_field(specs: list[Any], arena: Any, seed: int) -> Field:
    return Field(init_states(specs), arena, seed, [float(s.turn_every) for s in specs])

