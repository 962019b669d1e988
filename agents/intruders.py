"""Intruder policies, registered by name. Pure decision logic: no Zenoh, no simulator.

A policy is a class with ``__init__(self, ctx: IntruderContext)`` and
``act(self, obs: IntruderObs) -> (vx, vy)`` in m/s; the world clips the speed to V_I (eq. 3.1).
The plug-in interface (a Python file and class named in the scenario) is the same; see
docs/plugins.md.
"""

from __future__ import annotations

import importlib.util
import math
import sys
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from picket import rng
from picket.contracts import Policy
from picket.geometry import Curve, threat
from picket.registry import Registry
from picket.siege import Mode, Ring, ring_threat


@dataclass(frozen=True)
class IntruderContext:
    """What an intruder knows of the game. Units: m, m/s, s."""

    index: int  # 1-based
    seed: int
    curve: Curve
    v_i: float  # its own speed bound V_I
    v_r: float  # the robots' speed bound V_R
    eps: float
    k: int
    dt: float
    params: dict[str, Any] = field(default_factory=dict)
    #: the siege ring of Ch. 5–6 (picket.siege.Ring), None on an open S; with the team's split m1
    #: (robots 1..m1 on S1), its η mode (one of picket.siege.ETA_MODES) and D_R of (6.7), m
    ring: Ring | None = None
    m1: int = 0
    eta: Mode = "thesis"
    d_r: float = 0.0


@dataclass(frozen=True)
class ThreatPoint:
    """The most dangerous point of S for the team now: its arc length ``s`` (m), its position
    ``xy`` (2,) m, and the value ``w`` (m) of the sup there (> ε: the condition fails)."""

    s: float
    xy: np.ndarray
    w: float


def threat_point(ctx: IntruderContext, obs: IntruderObs, step: float = 0.02) -> ThreatPoint:
    """The arg-sup point P* of (3.7) (k = 1) or (4.9) (k >= 2) — on the siege ring, of (5.10):
    sup over P ∈ S of β(t, P) − α(x_I, P)·V_R/V_I, from the robots and the intruder as they are now.
    The optimal dash of Thm 3.1's proof runs at it once, at t0; the prober every tick. ``step``: the
    sampling of S (m); the robots' midpoints and the ends of S are always included."""
    w, s = threat(ctx.curve, obs.robots_c, obs.position, ctx.v_r / ctx.v_i, ctx.k, step)
    return ThreatPoint(float(s), ctx.curve.point(s), float(w))


def siege_threat_point(ctx: IntruderContext, obs: IntruderObs, others: np.ndarray | None = None,
                       step: float = 0.02) -> ThreatPoint:
    """On the siege ring: the arg-sup of (5.10)/(6.14) with the team's η over every intruder's
    position (``others`` (m−1, 2) m, the other intruders, if the plug-in knows them), each half
    guarded by its own robots — the point the team's condition (5.22) is worst at. Raises
    ValueError on an open S."""
    if ctx.ring is None:
        raise ValueError("siege_threat_point needs the siege ring (curve.kind = \"circle\")")
    x = np.asarray(obs.position, float).reshape(1, 2)
    if others is not None and len(others):
        x = np.concatenate([x, np.asarray(others, float).reshape(-1, 2)])
    d_r = ctx.d_r or 2.0 * ctx.ring.radius
    w, s = ring_threat(ctx.ring, obs.robots_c, ctx.m1, x, ctx.v_r / ctx.v_i, ctx.eta, d_r, step)
    return ThreatPoint(float(s), ctx.curve.point(s), float(w))


@dataclass(frozen=True)
class IntruderObs:
    """One tick of observation: its own position (2,), the robots' arc lengths (n,) and planar
    positions (n, 2) (the adversary knows the robots), and whether the robots see it (t >= t0)."""

    tick: int
    t: float
    position: np.ndarray
    robots_c: np.ndarray
    robots_xy: np.ndarray
    visible: bool


POLICIES: Registry[type] = Registry("intruder policy")


def _towards(p: np.ndarray, target: np.ndarray, v: float) -> tuple[float, float]:
    d = np.asarray(target, float) - p
    n = float(np.hypot(*d))
    if n < 1e-12:
        return (0.0, 0.0)
    return (float(d[0] / n * v), float(d[1] / n * v))


def _past(curve: Curve, s: float, p: np.ndarray, extra: float = 1.0) -> np.ndarray:
    """A point a little beyond F(s) on the line from p, so that a dash really crosses S."""
    q = curve.point(s)
    d = q - p
    n = float(np.hypot(*d))
    return q if n < 1e-12 else q + d / n * extra


@POLICIES.register("dash")
class OptimalDash:
    """The optimal intruder of the proof of Thm 3.1 (and 4.1): at the first tick it is visible
    (t0) it takes the arg-sup point P* of (3.7)/(4.9) and runs straight to it at V_I."""

    def __init__(self, ctx: IntruderContext):
        self.ctx = ctx
        self.target: np.ndarray | None = None
        self.step = float(ctx.params.get("sup_step", 0.01))

    def act(self, obs: IntruderObs) -> tuple[float, float]:
        if self.target is None:
            if not obs.visible:
                return (0.0, 0.0)
            self.target = _past(self.ctx.curve, threat_point(self.ctx, obs, self.step).s, obs.position)
        return _towards(obs.position, self.target, self.ctx.v_i)


@POLICIES.register("prober")
class GreedyProber:
    """Re-targets the currently most dangerous point (arg-sup of W, eq. 3.9/4.11) every tick."""

    def __init__(self, ctx: IntruderContext):
        self.ctx = ctx
        self.step = float(ctx.params.get("sup_step", 0.02))
        self.target: np.ndarray | None = None

    def act(self, obs: IntruderObs) -> tuple[float, float]:
        if not obs.visible:
            return (0.0, 0.0)
        s = threat_point(self.ctx, obs, self.step).s
        self.target = _past(self.ctx.curve, s, obs.position)
        return _towards(obs.position, self.target, self.ctx.v_i)


@POLICIES.register("random_walk")
class RandomWalk:
    """A correlated random walk at V_I: the heading turns by a N(0, sigma·sqrt(dt)) angle each tick,
    drawn from (seed, intruder, tick) only. It starts heading at the nearest point of S.
    params: sigma (rad/sqrt(s), default 1.0)."""

    def __init__(self, ctx: IntruderContext):
        self.ctx = ctx
        self.sigma = float(ctx.params.get("sigma", 1.0))
        self.heading: float | None = None

    def act(self, obs: IntruderObs) -> tuple[float, float]:
        if self.heading is None:
            q = self.ctx.curve.point(self.ctx.curve.project(obs.position))
            d = q - obs.position
            self.heading = math.atan2(d[1], d[0])
        g = rng.generator(self.ctx.seed, "random_walk", self.ctx.index, obs.tick)
        self.heading += float(g.normal(0.0, self.sigma * math.sqrt(self.ctx.dt)))
        v = self.ctx.v_i
        return (v * math.cos(self.heading), v * math.sin(self.heading))


@POLICIES.register("waypoints")
class Waypoints:
    """Scripted: visits params.points ([[x, y], ...], m) in turn at params.speed (default V_I),
    then keeps its last heading."""

    def __init__(self, ctx: IntruderContext):
        pts = ctx.params.get("points")
        if not pts:
            raise ValueError("waypoints policy needs params.points")
        self.points = [np.asarray(p, float) for p in pts]
        self.speed = float(ctx.params.get("speed", ctx.v_i))
        self.i = 0
        self.ctx = ctx
        self.last = (0.0, 0.0)
        self.target: np.ndarray | None = None

    def act(self, obs: IntruderObs) -> tuple[float, float]:
        reach = self.speed * self.ctx.dt + 1e-9  # a waypoint within one step is reached
        while self.i < len(self.points) and float(np.hypot(*(self.points[self.i] - obs.position))) <= reach:
            self.i += 1
        if self.i >= len(self.points):
            return self.last
        self.target = self.points[self.i]
        self.last = _towards(obs.position, self.points[self.i], self.speed)
        return self.last


def pair_targets(curve: Curve, robots_c: np.ndarray, samples: int = 720) -> tuple[float, float]:
    """The two far-apart points a coordinated pair threatens at once (the siege ring, closed S):
    the diametrically opposite points (s, s + |S|/2) where the team is thinnest — the largest
    min over the two of the distance along S to the closest robot. A pure function of the robots'
    positions, so the two intruders, who see the same robots at t0, agree without talking.
    Returns the two arc lengths; on an open S, its two ends."""
    if not curve.closed:
        return 0.0, curve.length
    L = curve.length
    s = np.linspace(0.0, L / 2.0, samples, endpoint=False)
    d = np.abs(np.concatenate([s, s + L / 2.0])[:, None] - np.asarray(robots_c, float)[None, :])
    d = np.minimum(d, L - d).min(axis=1)
    j = int(np.argmax(np.minimum(d[:samples], d[samples:])))
    return float(s[j]), float(s[j] + L / 2.0)


@POLICIES.register("pair")
class CoordinatedPair:
    """One of a coordinated pair (params.role 0 or 1): at t0 both take the pair of opposite points
    of :func:`pair_targets` from the robots they see, and each dashes at V_I to its own point
    (role 0 the first, role 1 the second) — two far-apart threats at once."""

    def __init__(self, ctx: IntruderContext):
        self.ctx = ctx
        self.role = int(ctx.params.get("role", (ctx.index - 1) % 2))
        if self.role not in (0, 1):
            raise ValueError("pair policy: params.role must be 0 or 1")
        self.target: np.ndarray | None = None

    def act(self, obs: IntruderObs) -> tuple[float, float]:
        if self.target is None:
            if not obs.visible:
                return (0.0, 0.0)
            s = pair_targets(self.ctx.curve, obs.robots_c)[self.role]
            self.target = _past(self.ctx.curve, s, obs.position)
        return _towards(obs.position, self.target, self.ctx.v_i)


def load_plugin(path: str, cls_name: str) -> type:
    """Load class ``cls_name`` from the Python file ``path`` (the plug-in policy)."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"plug-in file not found: {path}")
    name = f"picket_plugin_{abs(hash(str(p.resolve())))}"
    spec = importlib.util.spec_from_file_location(name, p)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot load plug-in {path}")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    cls = getattr(mod, cls_name, None)
    if cls is None:
        raise AttributeError(f"plug-in {path} has no class {cls_name!r}")
    if not callable(getattr(cls, "act", None)):
        raise TypeError(f"plug-in class {cls_name!r} has no act(obs) method")
    return cls


class PolicyGuard:
    """What an intruder's policy answered, made safe to send: a call that raises or answers a
    non-finite velocity stands the intruder still (``errors``), and a speed above ``v_max`` (m/s)
    is scaled down to it (``saturated``; a plug-in's 1e39 m/s once crashed the float32 pack).
    ``ticks`` counts the calls, so ``errors / ticks`` is the policy's error rate."""

    def __init__(self, v_max: float):
        self.v_max = float(v_max)
        self.errors = self.saturated = self.ticks = 0

    def velocity(self, act: Callable[[], Any]) -> tuple[float, float]:
        """``act()``'s velocity (vx, vy) in m/s, guarded; the first error's traceback goes to stderr."""
        self.ticks += 1
        try:
            v = act()
            vx, vy = float(v[0]), float(v[1])
            if not (math.isfinite(vx) and math.isfinite(vy)):
                raise ValueError(f"non-finite velocity ({vx}, {vy})")
        except Exception:  # a broken plug-in must not stall the lock-step: it stands still
            self.errors += 1
            if self.errors == 1:
                traceback.print_exc()
            return 0.0, 0.0
        sp = math.hypot(vx, vy)
        if sp > self.v_max:
            self.saturated += 1
            k = self.v_max / sp
            vx, vy = vx * k, vy * k
        return vx, vy

    def report(self) -> dict[str, int]:
        return {"policy_errors": self.errors, "policy_calls": self.ticks, "velocity_saturated": self.saturated}


def make_policy(name: str, ctx: IntruderContext, plugin_path: str = "", plugin_class: str = "") -> Policy:
    if name == "plugin":
        return load_plugin(plugin_path, plugin_class)(ctx)
    return POLICIES.get(name)(ctx)
