"""Obstacle-navigation scenarios (thesis Ch. 8–10): ``kind = "nav"`` in the scenario file.

    kind = "nav"
    name = "pesa_one"
    dt = 0.05             # s, one tick; the world checks clearance `substeps` times a tick
    duration = 60.0
    unit = "m"            # "dm": every length and speed in the file is in decimetres
    [sensor]
    R = 3.0               # sensing radius
    n_rays = 180          # rays evenly spaced over 2π, taken only when a robot asks (a switching point)
    [robots]
    law = "pesa"          # pesa (Ch. 8) | mpesa (Ch. 9): leader + followers; trap (Ch. 10): each alone
    n = 5
    start = [[x, y, θ], ...]   # or leave out: a line behind the first, `spacing` apart, facing the goal
    v = 0.5               # m/s (constant, 10.1)
    omega_max = 2.0       # rad/s (9.2)
    eps = 1.0             # ε, the minimum allowed distance (m)
    mu0 = 0.05            # μ0 as a fraction of ε (Table 8.1: 5 %)
    safety = "off"        # "clearance": the safety extension (agents/nav/laws.py make_safe)
    goal = [x, y]         # where the team goes (Ch. 8-9), the target (Ch. 10)
    [[obstacles]]
    kind = "circle"       # circle (centre, radius) | ellipse (centre, axes, angle) | polygon (vertices)
    [field]               # seeded random obstacles (added to [[obstacles]])
    n = 6

A run ends when every live robot is at its goal, or at ``duration``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from picket import rng
from picket.config import ConfigError, load
from picket.faultspec import FaultSpec
from picket.geometry import pair
from picket.obstacles import CircleObs, EllipseObs, Obstacle, PolygonObs, gap_between
from picket.scenarios.common import RuntimeSpec, TelemetrySpec, check_fault_nodes, positive

LAWS = ("pesa", "mpesa", "trap", "vff")
LEADER_LAWS = ("pesa", "mpesa")


def _pos(path: str, v: float) -> None:
    positive(path, v, finite=True)


def _nonneg(path: str, v: float) -> None:
    if not (isinstance(v, (int, float)) and v >= 0 and math.isfinite(v)):
        raise ConfigError(path, f"must be >= 0, not {v!r}")


@dataclass(frozen=True)
class SensorSpec:
    R: float = 3.0
    n_rays: int = 180
    noise: float = 0.0  # std (m) of a seeded Gaussian range error
    angle0: float = 0.0

    def __post_init__(self) -> None:
        _pos("R", self.R)
        if not 8 <= self.n_rays <= 3600:
            raise ConfigError("n_rays", f"must be in 8..3600, not {self.n_rays}")
        _nonneg("noise", self.noise)


@dataclass(frozen=True)
class ObstacleSpec:
    kind: Literal["circle", "ellipse", "polygon"] = "circle"
    centre: tuple[float, float] = (0.0, 0.0)
    radius: float = 1.0
    axes: tuple[float, float] = (1.0, 0.5)
    angle: float = 0.0  # rad
    vertices: tuple[tuple[float, float], ...] = ()
    # motion (Ch. 11; world/nav/obstacle_motion.py): all zero is a static obstacle
    velocity: tuple[float, float] = (0.0, 0.0)  # m/s
    omega: float = 0.0  # rad/s, about its centre
    deform: float = 0.0  # relative amplitude of the size's oscillation
    deform_period: float = 0.0  # s
    turn_every: float = 0.0  # s; > 0: a new seeded heading (same speed) this often

    @property
    def moving(self) -> bool:
        return bool(self.velocity[0] or self.velocity[1] or self.omega or (self.deform and self.deform_period))

    def __post_init__(self) -> None:
        if len(self.velocity) != 2 or not all(math.isfinite(v) for v in self.velocity):
            raise ConfigError("velocity", "must be [vx, vy] (m/s)")
        if not (math.isfinite(self.omega) and math.isfinite(self.deform)):
            raise ConfigError("omega", "must be finite")
        if not 0.0 <= self.deform < 1.0:
            raise ConfigError("deform", f"must be in [0, 1), not {self.deform}")
        _nonneg("deform_period", self.deform_period)
        _nonneg("turn_every", self.turn_every)
        if self.kind == "circle":
            _pos("radius", self.radius)
        elif self.kind == "ellipse":
            if len(self.axes) != 2:
                raise ConfigError("axes", "must be [a, b] (semi-axes)")
            _pos("axes", min(self.axes))
        else:
            if len(self.vertices) < 3:
                raise ConfigError("vertices", "a polygon needs at least 3 vertices [[x, y], ...]")
            v = np.asarray(self.vertices, float)
            e = np.roll(v, -1, axis=0) - v
            cr = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
            if not (np.all(cr >= -1e-12) or np.all(cr <= 1e-12)) or abs(float(np.sum(cr))) < 1e-12:
                raise ConfigError("vertices", "the polygon must be convex, with non-zero area")

    def build(self) -> Obstacle:
        if self.kind == "circle":
            return CircleObs(float(self.centre[0]), float(self.centre[1]), float(self.radius))
        if self.kind == "ellipse":
            return EllipseObs(float(self.centre[0]), float(self.centre[1]), float(self.axes[0]),
                              float(self.axes[1]), float(self.angle))
        return PolygonObs(tuple((float(x), float(y)) for x, y in self.vertices))

    def scaled(self, f: float) -> ObstacleSpec:
        return dataclasses.replace(self, centre=(self.centre[0] * f, self.centre[1] * f), radius=self.radius * f,
                                   axes=(self.axes[0] * f, self.axes[1] * f),
                                   vertices=tuple((x * f, y * f) for x, y in self.vertices),
                                   velocity=(self.velocity[0] * f, self.velocity[1] * f))


@dataclass(frozen=True)
class FieldSpec:
    """Seeded random convex obstacles in ``bounds`` ([[x0, y0], [x1, y1]]): sizes (bounding radius)
    uniform in [r_min, r_max], kinds drawn from ``kinds``, at least ``min_gap`` (m) apart (so the gap
    condition can hold), none within ``keep_clear`` of a robot's start or goal."""

    n: int = 0
    bounds: tuple[tuple[float, float], tuple[float, float]] = ((0.0, -5.0), (20.0, 5.0))
    r_min: float = 0.5
    r_max: float = 1.5
    kinds: tuple[str, ...] = ("circle", "ellipse", "polygon")
    min_gap: float = 3.0
    keep_clear: float = 2.0
    tries: int = 2000
    # motion (Ch. 11): every obstacle moves at speed_fraction × the robots' v in a seeded direction,
    # turns at a seeded rate in [−omega_max, omega_max], deforms by `deform` over `deform_period` s,
    # and takes a new heading every `turn_every` s (0: never)
    speed_fraction: float = 0.0
    omega_max: float = 0.0
    deform: float = 0.0
    deform_period: float = 4.0
    turn_every: float = 0.0
    keep_11_2: bool = True  # scale each obstacle's turning and deforming down so |v_o| <= |v_robot| holds

    def __post_init__(self) -> None:
        _nonneg("speed_fraction", self.speed_fraction)
        _nonneg("omega_max", self.omega_max)
        if not 0.0 <= self.deform < 1.0:
            raise ConfigError("deform", f"must be in [0, 1), not {self.deform}")
        if self.n < 0:
            raise ConfigError("n", f"must be >= 0, not {self.n}")
        _pos("r_min", self.r_min)
        if self.r_max < self.r_min:
            raise ConfigError("r_max", "must be >= r_min")
        for k in self.kinds:
            if k not in ("circle", "ellipse", "polygon"):
                raise ConfigError("kinds", f"unknown obstacle kind {k!r}; choose circle, ellipse, polygon")
        _nonneg("min_gap", self.min_gap)
        _nonneg("keep_clear", self.keep_clear)


@dataclass(frozen=True)
class NavRobotsSpec:
    law: Literal["pesa", "mpesa", "trap", "vff"] = "pesa"
    n: int = 5
    start: tuple[tuple[float, float, float], ...] = ()
    spacing: float = 0.5
    v: float = 0.5
    omega_max: float = 2.0
    r_body: float = 0.0
    eps: float = 1.0
    mu0: float = 0.05
    sojourn: float = 0.05
    safety: Literal["off", "clearance"] = "off"
    margin: float = 0.0
    gap_factor: float = 1.0
    goal: tuple[float, float] = (10.0, 0.0)
    goal_tol: float = 0.02
    trap_radius: float = 0.0
    chain_timeout: float = 1.0
    min_separation: float = -1.0  # m; -1: 2·r_body + 5 cm
    max_steps: int = 200
    goals: tuple[tuple[float, float], ...] = ()  # one goal per robot (overrides goal)
    # Ch. 11 (law = "vff", agents/nav/vff.py)
    k_goal: float = 0.0  # the goal-attraction term's weight (ours); 0 reproduces the thesis
    n_particles: int = 10  # virtual sink particles per passable gap (11.5)
    psi_rule: Literal["step", "bound", "half", "literal"] = "step"  # how (11.16) bounds the move
    psi0: float = 1.0  # ψ of (11.9), length³ per sojourn interval in the file's unit (thesis: 1 dm³)
    # readings the thesis leaves open (agents/nav/laws.py PESA_POINTS, TRAP_I; docs/nav.md)
    pesa_points: Literal["extreme", "nearest"] = "extreme"  # (8.2): p1, p2
    trap_I: Literal["length", "quarter"] = "length"  # I_{1j''} of (10.12)-(10.13)
    sense_robots: bool = False  # live teammates are moving obstacles to the sensor

    def __post_init__(self) -> None:
        if not 1 <= self.n <= 64:
            raise ConfigError("n", f"must be in 1..64, not {self.n}")
        for f in ("v", "omega_max", "eps", "sojourn", "spacing", "goal_tol", "chain_timeout", "gap_factor"):
            _pos(f, getattr(self, f))
        for f in ("r_body", "mu0", "margin", "trap_radius"):
            _nonneg(f, getattr(self, f))
        if self.start and len(self.start) != self.n:
            raise ConfigError("start", f"must list {self.n} poses [x, y, θ], not {len(self.start)}")
        if any(len(s) != 3 for s in self.start):
            raise ConfigError("start", "each pose is [x, y, θ] (m, m, rad)")
        if len(self.goal) != 2:
            raise ConfigError("goal", "must be [x, y]")
        if self.goals and len(self.goals) != self.n:
            raise ConfigError("goals", f"must list {self.n} goals [x, y], not {len(self.goals)}")
        if not 1 <= self.n_particles <= 1000:
            raise ConfigError("n_particles", f"must be in 1..1000, not {self.n_particles}")
        _nonneg("k_goal", self.k_goal)
        _pos("psi0", self.psi0)


@dataclass(frozen=True)
class EnergySpec:
    """Sensing (10.21) p_s = c_s0 + c_s1·f_s: c_s0 (W) while the sensor is on, c_s1 (J per sample);
    the thesis gives no coefficients, ours are illustrative. The baseline samples every
    ``baseline_period`` s all mission long (Pioneer 3-DX: 100 ms).
    Motion (not in the thesis) p_m = c_m0 + c_m1·|v| (W) while a command is non-zero, the linear
    speed model of Mei et al., "A case study of mobile robot's energy consumption and conservation
    techniques", ICAR 2005 (Pioneer 3-DX); c_m0 = 0.29 W and c_m1 = 7.4 W·s/m are that model's
    figures as we recall them, not checked against the paper here: illustrative. So
    E_m = c_m0·t_moving + c_m1·path_length (J)."""

    c_s0: float = 0.5
    c_s1: float = 0.05
    baseline_period: float = 0.1
    c_m0: float = 0.29
    c_m1: float = 7.4

    def __post_init__(self) -> None:
        for f in ("c_s0", "c_s1", "c_m0", "c_m1"):
            _nonneg(f, getattr(self, f))
        _pos("baseline_period", self.baseline_period)


@dataclass(frozen=True)
class NavScenario:
    name: str
    kind: Literal["nav"] = "nav"
    description: str = ""
    seed: int = 0
    dt: float = 0.05
    duration: float = 60.0
    unit: Literal["m", "dm"] = "m"
    substeps: int = 10
    sensor: SensorSpec = SensorSpec()
    robots: NavRobotsSpec = NavRobotsSpec()
    obstacles: tuple[ObstacleSpec, ...] = ()
    field: FieldSpec = FieldSpec()
    energy: EnergySpec = EnergySpec()
    runtime: RuntimeSpec = RuntimeSpec()
    telemetry: TelemetrySpec = TelemetrySpec()
    faults: tuple[FaultSpec, ...] = ()
    arena: tuple[tuple[float, float], ...] = ()  # [[x0, y0], [x1, y1]]: walls moving obstacles bounce off
    resolved: bool = False

    def __post_init__(self) -> None:
        _pos("dt", self.dt)
        _pos("duration", self.duration)
        if not 1 <= self.substeps <= 1000:
            raise ConfigError("substeps", f"must be in 1..1000, not {self.substeps}")
        if self.arena and (len(self.arena) != 2 or not all(self.arena[0][k] < self.arena[1][k] for k in (0, 1))):
            raise ConfigError("arena", "must be [[x0, y0], [x1, y1]] with x0 < x1, y0 < y1")

    @property
    def n_robots(self) -> int:
        return self.robots.n

    @property
    def intruders(self) -> tuple[()]:
        return ()

    @property
    def ticks(self) -> int:
        return int(round(self.duration / self.dt))

    @property
    def mu0(self) -> float:
        """μ0 in metres."""
        return self.robots.mu0 * self.robots.eps

    def build_obstacles(self) -> list[Obstacle]:
        return [o.build() for o in self.obstacles]

    def goals(self) -> list[tuple[float, float]]:
        """Each robot's goal: the team's goal (Ch. 8–9), or for ``trap`` with trap_radius > 0 evenly
        spaced points on the circle round the target, given out by the robots' start bearing."""
        g = self.robots.goal
        n = self.n_robots
        if self.robots.goals:
            return [pair(x) for x in self.robots.goals]
        if self.robots.law != "trap" or self.robots.trap_radius <= 0 or n == 1:
            return [pair(g)] * n
        bear = [math.atan2(s[1] - g[1], s[0] - g[0]) for s in self.robots.start]
        order = sorted(range(n), key=lambda i: (bear[i], i))
        base = bear[order[0]]
        out: list[tuple[float, float]] = [pair(g)] * n
        for k, i in enumerate(order):
            a = base + 2 * math.pi * k / n
            out[i] = (g[0] + self.robots.trap_radius * math.cos(a), g[1] + self.robots.trap_radius * math.sin(a))
        return out


def parse(data: dict[str, Any]) -> NavScenario:
    return load(NavScenario, data)


def check(sc: NavScenario, base_dir: Path | None = None) -> None:
    check_fault_nodes(sc, sc.n_robots)


def _scale(sc: NavScenario, f: float) -> NavScenario:
    r = sc.robots
    robots = dataclasses.replace(
        r, start=tuple((x * f, y * f, th) for x, y, th in r.start), spacing=r.spacing * f, v=r.v * f,
        r_body=r.r_body * f, eps=r.eps * f, margin=r.margin * f, goal=(r.goal[0] * f, r.goal[1] * f),
        goal_tol=r.goal_tol * f, trap_radius=r.trap_radius * f,
        goals=tuple((x * f, y * f) for x, y in r.goals), k_goal=r.k_goal * f, psi0=r.psi0 * f ** 3)
    fl = sc.field
    field = dataclasses.replace(fl, bounds=((fl.bounds[0][0] * f, fl.bounds[0][1] * f),
                                            (fl.bounds[1][0] * f, fl.bounds[1][1] * f)),
                                r_min=fl.r_min * f, r_max=fl.r_max * f, min_gap=fl.min_gap * f,
                                keep_clear=fl.keep_clear * f)
    sensor = dataclasses.replace(sc.sensor, R=sc.sensor.R * f, noise=sc.sensor.noise * f)
    return dataclasses.replace(sc, unit="m", robots=robots, field=field, sensor=sensor,
                               obstacles=tuple(o.scaled(f) for o in sc.obstacles),
                               arena=tuple((x * f, y * f) for x, y in sc.arena))


def random_field(fl: FieldSpec, seed: int, keep: list[tuple[float, float]], existing: list[Obstacle],
                 v_robot: float = 1.0) -> list[ObstacleSpec]:
    """``fl.n`` random convex obstacles, a pure function of the seed (rejection sampling); moving
    at speed_fraction × v_robot when the field says so."""
    g = rng.generator(seed, "nav.field")
    (x0, y0), (x1, y1) = fl.bounds
    out: list[ObstacleSpec] = []
    built: list[Obstacle] = list(existing)
    for _ in range(fl.tries):
        if len(out) >= fl.n:
            break
        kind = fl.kinds[int(g.integers(len(fl.kinds)))]
        size = float(g.uniform(fl.r_min, fl.r_max))
        c = (float(g.uniform(x0, x1)), float(g.uniform(y0, y1)))
        ang = float(g.uniform(0, math.pi))
        if kind == "circle":
            spec = ObstacleSpec("circle", c, radius=size)
        elif kind == "ellipse":
            spec = ObstacleSpec("ellipse", c, axes=(size, size * float(g.uniform(0.35, 0.9))), angle=ang)
        else:
            k = int(g.integers(3, 7))
            a = np.sort(g.uniform(0, 2 * math.pi, k))
            if np.max(np.diff(np.r_[a, a[0] + 2 * math.pi])) >= math.pi:  # keep the centre inside
                a = ang + 2 * math.pi * np.arange(k) / k
            spec = ObstacleSpec("polygon", c, vertices=tuple((c[0] + size * math.cos(t), c[1] + size * math.sin(t))
                                                             for t in a))
        ob = spec.build()
        if any(float(ob.distance(np.array([p]))[0]) < fl.keep_clear for p in keep):
            continue
        if any(gap_between(ob, o, 360) < fl.min_gap for o in built):
            continue
        if fl.speed_fraction > 0 or fl.omega_max > 0 or fl.deform > 0:
            head = float(g.uniform(0, 2 * math.pi))
            sp = fl.speed_fraction * v_robot
            om = float(g.uniform(-fl.omega_max, fl.omega_max)) if kind != "circle" else 0.0
            de = fl.deform
            rho = ob.bounding_radius()
            extra = abs(om) * rho * (1 + de) + (rho * de * 2 * math.pi / fl.deform_period if de else 0.0)
            if fl.keep_11_2 and sp + extra > v_robot and extra > 0:  # (11.2) for every boundary point
                slow = max(0.0, v_robot - sp) / extra
                om, de = om * slow, de * slow
            spec = dataclasses.replace(spec, velocity=(sp * math.cos(head), sp * math.sin(head)), omega=om,
                                       deform=de, deform_period=fl.deform_period if de else 0.0,
                                       turn_every=fl.turn_every)
        out.append(spec)
        built.append(ob)
    return out


def resolve(sc: NavScenario, seed: int | None = None, base_dir: Path | None = None) -> NavScenario:
    """Metres, the start poses (a line behind the first robot, facing the goal, when not given),
    and the seeded random field appended to the obstacles."""
    if sc.resolved:
        return sc if seed is None else dataclasses.replace(sc, seed=int(seed))
    if seed is not None:
        sc = dataclasses.replace(sc, seed=int(seed))
    if sc.unit == "dm":
        sc = _scale(sc, 0.1)
    r = sc.robots
    if not r.start:
        s0 = (0.0, 0.0)
        th = math.atan2(r.goal[1] - s0[1], r.goal[0] - s0[0])
        start = tuple((s0[0] - k * r.spacing * math.cos(th), s0[1] - k * r.spacing * math.sin(th), th)
                      for k in range(r.n))
        sc = dataclasses.replace(sc, robots=dataclasses.replace(r, start=start))
    obs = list(sc.obstacles)
    if sc.field.n:
        keep = [(s[0], s[1]) for s in sc.robots.start] + [pair(sc.robots.goal)] + [pair(x) for x in sc.robots.goals]
        obs += random_field(sc.field, sc.seed, keep, [o.build() for o in obs], sc.robots.v)
    sc = dataclasses.replace(sc, obstacles=tuple(obs), resolved=True)
    built = sc.build_obstacles()
    for i, s in enumerate(sc.robots.start):
        for j, ob in enumerate(built):
            if float(ob.distance(np.array([s[:2]]))[0]) <= sc.robots.r_body:
                raise ConfigError(f"robots.start[{i}]", f"starts inside (or touching) obstacle {j}")
    return sc


def field_gap_ok(sc: NavScenario) -> bool:
    """The gap condition of (9.10) over the whole field: every two obstacles at least
    2(r_body + ε) apart (the thesis's claims assume it)."""
    obs = sc.build_obstacles()
    need = 2.0 * (sc.robots.r_body + sc.robots.eps)
    return all(gap_between(a, b, 360) >= need for k, a in enumerate(obs) for b in obs[k + 1:])


if TYPE_CHECKING:  # mypy checks it against what the shells use of it (picket/contracts.py)
    from picket import contracts

    _conforms: type[contracts.ScenarioSpec] = NavScenario
