"""Scenario files: TOML -> frozen dataclasses, validated, resolved.

A scenario is *resolved* before a run: random starts are drawn from the seed, ``unit = "dm"`` is
converted to metres, and the result (concrete numbers only) is written to the run directory and
handed to every process. See docs/scenarios.md for the file format.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from picket import rng
from picket.config import ConfigError, load, to_dict
from picket.siege import Mode as EtaMode
from picket.faultspec import FaultSpec
from picket.geometry import Arc, Circle, ConvexPolygon, Curve, Disk, Polyline


#: Laws defined for k = 1 only (robots.k must be 1).
K1_LAWS = frozenset({"eps_general", "eps_simplified", "cell_guard", "balanced"})
#: Laws that need V_I >= V_R (Assumptions 3.1 / 4.2).
NEEDS_FAST_INTRUDER = frozenset({"eps_simplified", "k_simplified", "siege_simplified"})


def _pos(path: str, v: float, what: str = "must be > 0") -> None:
    if not v > 0:
        raise ConfigError(path, f"{what}, not {v!r}")


@dataclass(frozen=True)
class CurveSpec:
    """The boundary segment S. Angles in degrees."""

    kind: Literal["segment", "polyline", "arc", "circle"]
    points: tuple[tuple[float, float], ...] = ()
    center: tuple[float, float] = (0.0, 0.0)
    radius: float = 0.0
    theta0_deg: float = 0.0
    theta1_deg: float = 0.0

    def __post_init__(self) -> None:
        if self.kind == "segment" and len(self.points) != 2:
            raise ConfigError("points", "a segment needs exactly 2 points")
        if self.kind == "polyline" and len(self.points) < 2:
            raise ConfigError("points", "a polyline needs at least 2 points")
        if self.kind in ("arc", "circle"):
            _pos("radius", self.radius)
        if self.kind == "arc" and not 0 < abs(self.theta1_deg - self.theta0_deg) <= 360:
            raise ConfigError("theta1_deg", "the arc must span (0, 360] degrees")
        try:
            self.build()
        except ValueError as e:
            raise ConfigError("points", str(e)) from None

    def build(self) -> Curve:
        if self.kind in ("segment", "polyline"):
            return Polyline(tuple(tuple(p) for p in self.points))
        if self.kind == "arc":
            return Arc(tuple(self.center), self.radius, math.radians(self.theta0_deg),
                       math.radians(self.theta1_deg))
        return Circle(tuple(self.center), self.radius, math.radians(self.theta0_deg))

    def scaled(self, f: float) -> "CurveSpec":
        return dataclasses.replace(self, points=tuple((a * f, b * f) for a, b in self.points),
                                   center=(self.center[0] * f, self.center[1] * f),
                                   radius=self.radius * f)


@dataclass(frozen=True)
class RegionSpec:
    """The region R the intruder lives in (convex). It may leave only through S."""

    kind: Literal["polygon", "disk"]
    vertices: tuple[tuple[float, float], ...] = ()
    center: tuple[float, float] = (0.0, 0.0)
    radius: float = 0.0

    def __post_init__(self) -> None:
        if self.kind == "disk":
            _pos("radius", self.radius)
        try:
            self.build()
        except ValueError as e:
            raise ConfigError("vertices", str(e)) from None

    def build(self) -> ConvexPolygon | Disk:
        if self.kind == "polygon":
            return ConvexPolygon(tuple(tuple(p) for p in self.vertices))
        return Disk(tuple(self.center), self.radius)

    def scaled(self, f: float) -> "RegionSpec":
        return dataclasses.replace(self, vertices=tuple((a * f, b * f) for a, b in self.vertices),
                                   center=(self.center[0] * f, self.center[1] * f),
                                   radius=self.radius * f)


@dataclass(frozen=True)
class RobotsSpec:
    """The team on S. ``start``: arc lengths (m, in order), or "even" or "random"."""

    n: int
    v_max: float
    eps: float
    law: str = "eps_simplified"
    k: int = 1
    start: tuple[float, ...] | Literal["even", "random"] = "even"
    sup_step: float = 0.02
    # the siege ring (curve.kind = "circle", Ch. 5-6)
    m1: int = 0  # robots 1..m1 on S1 (P1 -> P2), the others on S2; 0: n // 2
    eta: EtaMode = "thesis"  # the intruders' distance: (6.9), Σα/2m, or min_k α_k (picket.siege.ETA_MODES)
    d_r: float = 0.0  # D_R of (6.7), m; 0: the ring's diameter
    s2_sign: Literal["physical", "literal"] = "physical"  # how (5.21)/(6.27) is read (agents/laws/siege.py)

    def __post_init__(self) -> None:
        if self.n < 2:
            raise ConfigError("n", f"must be >= 2, not {self.n}")
        if self.n > 200:
            raise ConfigError("n", f"must be <= 200 (MAVLink system ids), not {self.n}")
        _pos("v_max", self.v_max)
        _pos("eps", self.eps)
        _pos("sup_step", self.sup_step)
        if self.k < 1:
            raise ConfigError("k", f"must be >= 1, not {self.k}")
        if not self.k < self.n / 2:
            raise ConfigError("k", f"must be < n/2 (Thm 4.1: 1 <= k < n/2), not k={self.k} with n={self.n}")
        if isinstance(self.start, tuple):
            if len(self.start) != self.n:
                raise ConfigError("start", f"must list n={self.n} arc lengths, not {len(self.start)}")
            if any(b < a for a, b in zip(self.start, self.start[1:])):
                raise ConfigError("start", "robots out of order: arc lengths must be non-decreasing along S")


@dataclass(frozen=True)
class IntruderSpec:
    """One intruder process. ``start``: [x, y] in m, or "random" (uniform in R, ``min_clearance``
    from S). ``policy``: a registered name, or "plugin" with ``plugin`` (file) and ``plugin_class``."""

    policy: str
    v_max: float
    start: tuple[float, float] | Literal["random"] = "random"
    min_clearance: float = 1.0
    params: dict[str, Any] = field(default_factory=dict)
    plugin: str = ""
    plugin_class: str = ""

    def __post_init__(self) -> None:
        _pos("v_max", self.v_max)
        if self.policy == "plugin":
            if not self.plugin:
                raise ConfigError("plugin", "policy 'plugin' needs plugin = \"path/to/file.py\"")
            if not self.plugin_class:
                raise ConfigError("plugin_class", "policy 'plugin' needs plugin_class")


@dataclass(frozen=True)
class SensingSpec:
    """t0 (s): when the intruders become visible to the robots (Thm 3.1)."""

    t0: float = 0.0

    def __post_init__(self) -> None:
        if self.t0 < 0:
            raise ConfigError("t0", f"must be >= 0, not {self.t0}")


@dataclass(frozen=True)
class RuntimeSpec:
    """Deadlines (s) of the lock-step protocol."""

    command_deadline: float = 5.0
    neighbour_deadline: float = 5.0
    startup_timeout: float = 60.0
    stop_when_done: bool = True
    real_time: float = 0.0  # > 0: pace the ticks, wall s per simulated s (1 = real time); 0: flat out
    signing: bool = True  # MAVLink 2 signing of every frame with a per-run key (issue #8)
    #: the run's own router admits only the run's nodes (Zenoh usrpwd with per-node passwords
    #: from the run key) and lets each publish only on its own keys (access control; issue #19)
    auth: bool = True
    #: a robot process that dies mid-run: "continue" (the world marks it failed and the run goes
    #: on), "fail" (the run ends, failed), "restart" (a new process re-joins the run)
    on_robot_crash: str = "continue"
    max_restarts: int = 3  # per robot, with on_robot_crash = "restart"
    #: Zenoh session lease (s) of every process of the run: a node silent this long is gone (its
    #: liveliness token with it). Raise it when many processes share few cores (docs/performance.md).
    lease: float = 1.0

    def __post_init__(self) -> None:
        _pos("command_deadline", self.command_deadline)
        _pos("neighbour_deadline", self.neighbour_deadline)
        _pos("startup_timeout", self.startup_timeout)
        if self.real_time < 0:
            raise ConfigError("real_time", f"must be >= 0 (0: as fast as possible), not {self.real_time}")
        if self.on_robot_crash not in ("continue", "fail", "restart"):
            raise ConfigError("on_robot_crash",
                              f"must be continue, fail or restart, not {self.on_robot_crash!r}")
        if not 0.1 <= self.lease <= 600:
            raise ConfigError("lease", f"must be in [0.1, 600] s, not {self.lease}")
        if self.max_restarts < 0:
            raise ConfigError("max_restarts", f"must be >= 0, not {self.max_restarts}")


@dataclass(frozen=True)
class TelemetrySpec:
    enabled: bool = True
    w_step: float = 0.02  # sampling step (m) of the world's W evaluation


@dataclass(frozen=True)
class Scenario:
    name: str
    curve: CurveSpec
    region: RegionSpec
    robots: RobotsSpec
    intruders: tuple[IntruderSpec, ...]
    description: str = ""
    seed: int = 0
    dt: float = 0.05
    duration: float = 20.0
    unit: Literal["m", "dm"] = "m"
    sensing: SensingSpec = SensingSpec()
    runtime: RuntimeSpec = RuntimeSpec()
    telemetry: TelemetrySpec = TelemetrySpec()
    faults: tuple[FaultSpec, ...] = ()
    kind: Literal["intercept"] = "intercept"

    def __post_init__(self) -> None:
        _pos("dt", self.dt)
        _pos("duration", self.duration)
        if not self.intruders:
            raise ConfigError("intruders", "at least one [[intruders]] is needed")
        if len(self.intruders) > 40:
            raise ConfigError("intruders", "at most 40 intruders")

    # ---- derived
    def build_curve(self) -> Curve:
        return self.curve.build()

    @property
    def siege(self) -> bool:
        """The siege ring of Ch. 5-6 (S a full circle)."""
        return self.curve.kind == "circle"

    def ring(self) -> Any:
        from picket.siege import Ring

        return Ring(tuple(self.curve.center), self.curve.radius, math.radians(self.curve.theta0_deg))

    @property
    def m1(self) -> int:
        return self.robots.m1 or self.robots.n // 2

    def build_region(self) -> ConvexPolygon | Disk:
        return self.region.build()

    @property
    def ticks(self) -> int:
        return int(round(self.duration / self.dt))


#: A scenario name starts every run id, directory and file of its runs: letters, digits, ``_``
#: and ``-``, at most 40.
NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_\-]{0,39}$")
#: Seeds are 0 .. 2^32 - 1 (at most 10 digits in a run id).
SEED_MAX = 2**32 - 1


def check_seed(seed: Any, field: str = "seed") -> int:
    """``seed`` as an int in 0..SEED_MAX, or ConfigError naming ``field``."""
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= SEED_MAX:
        raise ConfigError(field, f"a seed is an integer in 0..{SEED_MAX} (2^32 - 1), not {seed!r}")
    return seed


def check_common(sc: Any) -> None:
    """Checks every kind's scenario shares: its name, seed and at least one tick."""
    if not isinstance(sc.name, str) or not NAME_RE.match(sc.name):
        raise ConfigError("name", f"a scenario name is 1-40 letters, digits, '_' or '-' (it names "
                                  f"the run's directory), not {sc.name!r}")
    check_seed(sc.seed)
    if sc.duration < sc.dt:
        raise ConfigError("duration", f"{sc.duration} s is shorter than one tick (dt = {sc.dt} s)")


def parse(data: dict[str, Any], base_dir: Path | None = None) -> Any:
    """Build and check a scenario from a TOML dict. Raises ConfigError naming the field.
    Another ``kind`` (picket/kinds.py: "igd", "nav") is parsed by that kind's module."""
    from picket import kinds

    k = kinds.of(data) if isinstance(data, dict) else None
    if isinstance(data, dict) and data.get("kind") not in (None, "intercept") and k is None:
        raise ConfigError("kind", f"unknown scenario kind {data.get('kind')!r}; choose one of "
                                  f"{['intercept'] + kinds.KINDS.names()}")
    if k is not None:
        import importlib

        sc = importlib.import_module(k.scenario).parse(data)
    else:
        sc = load(Scenario, data)
    check_common(sc)
    check(sc, base_dir)
    return sc


def read(path: str | Path) -> Scenario:
    from picket.config import read_text, read_toml

    p = Path(path)
    if p.suffix == ".json":  # a scenario table as JSON (what `picket sweep` writes)
        try:
            data = json.loads(read_text(p, "scenario"))
        except (ValueError, RecursionError) as e:
            raise ConfigError("scenario", f"JSON syntax error: {e}") from None
        return parse(data, p.parent)
    return parse(read_toml(p, "scenario"), p.parent)


def check(sc: Scenario, base_dir: Path | None = None, law_names: list[str] | None = None,
          policy_names: list[str] | None = None) -> None:
    """Cross-field checks (the single-field ones run in each dataclass)."""
    kind = getattr(sc, "kind", "intercept")
    if kind == "igd":
        _check_fault_nodes(sc, sc.n_robots)
        for j, it in enumerate(sc.intruders):
            if it.policy == "plugin":
                _check_plugin_file(f"intruders[{j}].plugin", it.plugin, base_dir)
        return
    if kind != "intercept":
        from picket import kinds

        import importlib

        importlib.import_module(kinds.KINDS.get(kind).scenario).check(sc, base_dir)
        return
    curve = sc.build_curve()
    L = curve.length
    r = sc.robots
    from picket.siege import LAW_NAMES as SIEGE_LAWS

    if curve.closed:
        _check_siege(sc)
    elif r.law in SIEGE_LAWS:
        raise ConfigError("robots.law", f"{r.law} is a siege-ring law: it needs curve.kind = \"circle\"")
    if isinstance(r.start, tuple) and (r.start[0] < 0 or r.start[-1] > L + 1e-9):
        raise ConfigError("robots.start", f"arc lengths must lie in [0, L={L:.6g}]")
    if law_names is not None and r.law not in law_names:
        raise ConfigError("robots.law", f"unknown law {r.law!r}; choose one of {sorted(law_names)}")
    if r.law in K1_LAWS and r.k != 1:
        raise ConfigError("robots.law", f"{r.law} is the k = 1 law; use k_general or k_simplified for k = {r.k}")
    region = sc.build_region()
    for j, it in enumerate(sc.intruders):
        path = f"intruders[{j}]"
        if policy_names is not None and it.policy != "plugin" and it.policy not in policy_names:
            raise ConfigError(f"{path}.policy", f"unknown policy {it.policy!r}; choose one of "
                              f"{sorted(policy_names + ['plugin'])}")
        if r.law in NEEDS_FAST_INTRUDER and it.v_max < r.v_max:
            raise ConfigError(f"{path}.v_max", f"law {r.law} needs V_I >= V_R (Assumption 3.1/4.2), "
                              f"got V_I={it.v_max} < V_R={r.v_max}")
        if isinstance(it.start, tuple) and not region.contains(np.asarray(it.start)):
            raise ConfigError(f"{path}.start", f"{list(it.start)} is outside the region R")
        if isinstance(it.start, tuple) and _on_curve(curve, it.start):
            raise ConfigError(f"{path}.start", f"{list(it.start)} is on S: an intruder starts inside R, "
                                               "off the boundary it is to cross")
        if it.policy == "plugin":
            _check_plugin_file(f"{path}.plugin", it.plugin, base_dir)
        if it.policy == "waypoints" and not it.params.get("points"):
            raise ConfigError(f"{path}.params.points", "the waypoints policy needs params.points")
    _check_fault_nodes(sc, r.n)


def _on_curve(curve: Curve, p: tuple[float, ...], tol: float = 1e-9) -> bool:
    """Whether the point ``p`` (m) lies on S (within ``tol`` m)."""
    q = np.asarray(p, float)
    return float(np.hypot(*(curve.point(curve.project(q)) - q))) <= tol


def _check_plugin_file(field: str, plugin: str, base_dir: Path | None) -> None:
    """A plug-in file must exist (relative paths: to the scenario's directory)."""
    pp = Path(plugin)
    if not pp.is_absolute() and base_dir is not None:
        pp = base_dir / pp
    if not pp.is_file():
        raise ConfigError(field, f"plug-in file not found: {plugin}")


def _check_siege(sc: Scenario) -> None:
    """The siege ring: a circle S around the disk R, two groups, a siege law (Ch. 5-6)."""
    from picket.siege import LAW_NAMES as SIEGE_LAWS

    r, cv, rg = sc.robots, sc.curve, sc.region
    if r.law not in SIEGE_LAWS:
        raise ConfigError("robots.law", f"the siege ring needs one of {sorted(SIEGE_LAWS)}, not {r.law!r}")
    if r.k != 1:
        raise ConfigError("robots.k", "the siege ring is ε-intercepting (k = 1)")
    if rg.kind != "disk" or tuple(rg.center) != tuple(cv.center) or rg.radius != cv.radius:
        raise ConfigError("region", "the siege ring's region is the disk inside S: kind = \"disk\" with "
                          "the curve's center and radius")
    if not 1 <= sc.m1 < r.n:
        raise ConfigError("robots.m1", f"must be in [1, n-1] (robots on S1), not {sc.m1}")
    if r.d_r < 0:
        raise ConfigError("robots.d_r", f"must be >= 0 (0: the diameter), not {r.d_r}")
    L = math.pi * cv.radius
    if isinstance(r.start, tuple):
        if not all(0 <= v <= L + 1e-9 for v in r.start[:sc.m1]) or \
                not all(L - 1e-9 <= v <= 2 * L + 1e-9 for v in r.start[sc.m1:]):
            raise ConfigError("robots.start", f"robots 1..{sc.m1} need s in [0, L={L:.6g}] (S1), the others "
                              f"[L, 2L={2 * L:.6g}] (S2)")


def _check_fault_nodes(sc: Any, n: int) -> None:
    names = {f"r{i}" for i in range(1, n + 1)}
    for j, f in enumerate(sc.faults):
        path = f"faults[{j}]"
        if f.kind == "kill" and f.node not in names:
            raise ConfigError(f"{path}.node", f"no robot {f.node!r} (robots are r1..r{n})")
        for g in f.groups:
            for nd in g:
                if nd not in names:
                    raise ConfigError(f"{path}.groups", f"no robot {nd!r} (robots are r1..r{n})")
        for ln in f.links:
            for nd in ln.replace("->", "-").split("-"):
                if nd.strip() not in names:
                    raise ConfigError(f"{path}.links", f"no robot {nd.strip()!r} in link {ln!r}")


def _random_in_region(region: Any, curve: Curve, g: np.random.Generator, clearance: float) -> tuple[float, float]:
    if isinstance(region, Disk):
        lo = np.asarray(region.center) - region.radius
        hi = np.asarray(region.center) + region.radius
    else:
        v = np.asarray(region.vertices, float)
        lo, hi = v.min(axis=0), v.max(axis=0)
    s = np.linspace(0, curve.length, 400)
    pts = curve.point(s)
    for _ in range(100000):
        p = lo + g.random(2) * (hi - lo)
        if region.contains(p) and float(np.min(np.hypot(*(pts - p).T))) >= clearance:
            return (float(p[0]), float(p[1]))
    raise ConfigError("intruders.start", "no random start found with the given min_clearance")


def resolve(sc: Any, seed: int | None = None, base_dir: Path | None = None) -> Any:
    """Concrete numbers only: metres, drawn starts, absolute plug-in paths, the run's seed."""
    from picket import kinds

    k = kinds.of(sc)
    if k is not None:
        import importlib

        return importlib.import_module(k.scenario).resolve(sc, seed, base_dir)
    if seed is not None:
        sc = dataclasses.replace(sc, seed=int(seed))
    if sc.unit == "dm":
        f = 0.1
        r = sc.robots
        sc = dataclasses.replace(
            sc, unit="m", curve=sc.curve.scaled(f), region=sc.region.scaled(f),
            robots=dataclasses.replace(r, v_max=r.v_max * f, eps=r.eps * f, sup_step=r.sup_step * f,
                                       start=tuple(x * f for x in r.start) if isinstance(r.start, tuple) else r.start),
            intruders=tuple(dataclasses.replace(
                it, v_max=it.v_max * f, min_clearance=it.min_clearance * f,
                start=(it.start[0] * f, it.start[1] * f) if isinstance(it.start, tuple) else it.start)
                for it in sc.intruders),
            telemetry=dataclasses.replace(sc.telemetry, w_step=sc.telemetry.w_step * f),
            faults=tuple(dataclasses.replace(
                fs, center=(fs.center[0] * f, fs.center[1] * f), radius=fs.radius * f,
                velocity=(fs.velocity[0] * f, fs.velocity[1] * f)) for fs in sc.faults))
    curve = sc.build_curve()
    L = curve.length
    r = sc.robots
    if sc.siege and not isinstance(r.start, tuple):  # per half: S1 = [0, L], S2 = [L, 2L]
        hl, m1 = L / 2.0, sc.m1
        if r.start == "even":
            start = tuple([(i + 0.5) * hl / m1 for i in range(m1)] +
                          [hl + (i + 0.5) * hl / (r.n - m1) for i in range(r.n - m1)])
        else:
            g = rng.generator(sc.seed, "robots.start")
            start = tuple(float(x) for x in np.concatenate([np.sort(g.uniform(0.0, hl, m1)),
                                                             np.sort(g.uniform(hl, 2 * hl, r.n - m1))]))
    elif r.start == "even":
        start = tuple((i + 0.5) * L / r.n for i in range(r.n))
    elif r.start == "random":
        g = rng.generator(sc.seed, "robots.start")
        start = tuple(float(x) for x in np.sort(g.uniform(0.0, L, r.n)))
    else:
        start = r.start
    region = sc.build_region()
    its = []
    for j, it in enumerate(sc.intruders):
        st = it.start
        if st == "random":
            st = _random_in_region(region, curve, rng.generator(sc.seed, "intruder.start", j + 1),
                                   it.min_clearance)
        plug = it.plugin
        if plug and base_dir is not None and not Path(plug).is_absolute():
            plug = str((base_dir / plug).resolve())
        its.append(dataclasses.replace(it, start=st, plugin=plug))
    return dataclasses.replace(sc, robots=dataclasses.replace(r, start=start), intruders=tuple(its))


def dumps(sc: Scenario) -> str:
    return json.dumps(to_dict(sc), indent=2, sort_keys=True)


def loads(s: str) -> Any:
    d = json.loads(s)
    from picket import kinds

    k = kinds.of(d)
    if k is not None:
        return load(kinds.load_obj(f"{k.scenario}:{k.cls}"), d)
    return load(Scenario, d)
