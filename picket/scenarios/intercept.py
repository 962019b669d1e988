"""Scenarios of the intercepting kind (Ch. 3-6, ``kind = "intercept"``, the default): TOML ->
frozen dataclasses, validated, resolved.

A scenario is *resolved* before a run: random starts are drawn from the seed, ``unit = "dm"`` is
converted to metres, and the result (concrete numbers only) is written to the run directory and
handed to every process. See docs/scenarios.md for the file format.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from picket import rng
from picket.config import ConfigError, load
from picket.faultspec import FaultSpec
from picket.geometry import Arc, Circle, ConvexPolygon, Curve, Disk, Polyline, pair
from picket.scenarios.common import RuntimeSpec, TelemetrySpec, check_fault_nodes, check_plugin_file, positive
from picket.siege import LAW_NAMES as SIEGE_LAWS
from picket.siege import Mode as EtaMode
from picket.siege import Ring

#: Laws defined for k = 1 only (robots.k must be 1).
K1_LAWS = frozenset({"eps_general", "eps_simplified", "cell_guard", "balanced"})
#: Laws that need V_I >= V_R (Assumptions 3.1 / 4.2).
NEEDS_FAST_INTRUDER = frozenset({"eps_simplified", "k_simplified", "siege_simplified"})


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
            positive("radius", self.radius)
        if self.kind == "arc" and not 0 < abs(self.theta1_deg - self.theta0_deg) <= 360:
            raise ConfigError("theta1_deg", "the arc must span (0, 360] degrees")
        try:
            self.build()
        except ValueError as e:
            raise ConfigError("points", str(e)) from None

    def build(self) -> Curve:
        if self.kind in ("segment", "polyline"):
            return Polyline(tuple(pair(p) for p in self.points))
        if self.kind == "arc":
            return Arc(pair(self.center), self.radius, math.radians(self.theta0_deg),
                       math.radians(self.theta1_deg))
        return Circle(pair(self.center), self.radius, math.radians(self.theta0_deg))

    def scaled(self, f: float) -> CurveSpec:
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
            positive("radius", self.radius)
        try:
            self.build()
        except ValueError as e:
            raise ConfigError("vertices", str(e)) from None

    def build(self) -> ConvexPolygon | Disk:
        if self.kind == "polygon":
            return ConvexPolygon(tuple(pair(p) for p in self.vertices))
        return Disk(pair(self.center), self.radius)

    def scaled(self, f: float) -> RegionSpec:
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
    s2_sign: Literal["physical", "literal"] = "physical"  # how (5.21)/(6.27) is read (agents/intercept/siege.py)

    def __post_init__(self) -> None:
        if self.n < 2:
            raise ConfigError("n", f"must be >= 2, not {self.n}")
        if self.n > 200:
            raise ConfigError("n", f"must be <= 200 (MAVLink system ids), not {self.n}")
        positive("v_max", self.v_max)
        positive("eps", self.eps)
        positive("sup_step", self.sup_step)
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
        positive("v_max", self.v_max)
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
        positive("dt", self.dt)
        positive("duration", self.duration)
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

    def ring(self) -> Ring:
        return Ring(pair(self.curve.center), self.curve.radius, math.radians(self.curve.theta0_deg))

    @property
    def n_robots(self) -> int:
        return self.robots.n

    @property
    def m1(self) -> int:
        return self.robots.m1 or self.robots.n // 2

    def build_region(self) -> ConvexPolygon | Disk:
        return self.region.build()

    @property
    def ticks(self) -> int:
        return int(round(self.duration / self.dt))


def parse(data: dict[str, Any]) -> Scenario:
    return load(Scenario, data)


def check_names(sc: Scenario, law_names: list[str], policy_names: list[str]) -> None:
    """The law's and the intruders' policies' names against the agents' registries."""
    if sc.robots.law not in law_names:
        raise ConfigError("robots.law", f"unknown law {sc.robots.law!r}; choose one of {sorted(law_names)}")
    for j, it in enumerate(sc.intruders):
        if it.policy != "plugin" and it.policy not in policy_names:
            raise ConfigError(f"intruders[{j}].policy", f"unknown policy {it.policy!r}; choose one of "
                              f"{sorted(policy_names + ['plugin'])}")


def check(sc: Scenario, base_dir: Path | None = None) -> None:
    """Cross-field checks (the single-field ones run in each dataclass)."""
    curve = sc.build_curve()
    L = curve.length
    r = sc.robots
    if curve.closed:
        _check_siege(sc)
    elif r.law in SIEGE_LAWS:
        raise ConfigError("robots.law", f"{r.law} is a siege-ring law: it needs curve.kind = \"circle\"")
    if isinstance(r.start, tuple) and (r.start[0] < 0 or r.start[-1] > L + 1e-9):
        raise ConfigError("robots.start", f"arc lengths must lie in [0, L={L:.6g}]")
    if r.law in K1_LAWS and r.k != 1:
        raise ConfigError("robots.law", f"{r.law} is the k = 1 law; use k_general or k_simplified for k = {r.k}")
    region = sc.build_region()
    for j, it in enumerate(sc.intruders):
        path = f"intruders[{j}]"
        if r.law in NEEDS_FAST_INTRUDER and it.v_max < r.v_max:
            raise ConfigError(f"{path}.v_max", f"law {r.law} needs V_I >= V_R (Assumption 3.1/4.2), "
                              f"got V_I={it.v_max} < V_R={r.v_max}")
        if isinstance(it.start, tuple) and not region.contains(np.asarray(it.start)):
            raise ConfigError(f"{path}.start", f"{list(it.start)} is outside the region R")
        if isinstance(it.start, tuple) and _on_curve(curve, it.start):
            raise ConfigError(f"{path}.start", f"{list(it.start)} is on S: an intruder starts inside R, "
                                               "off the boundary it is to cross")
        if it.policy == "plugin":
            check_plugin_file(f"{path}.plugin", it.plugin, base_dir)
        if it.policy == "waypoints" and not it.params.get("points"):
            raise ConfigError(f"{path}.params.points", "the waypoints policy needs params.points")
    check_fault_nodes(sc, r.n)


def _on_curve(curve: Curve, p: tuple[float, ...], tol: float = 1e-9) -> bool:
    """Whether the point ``p`` (m) lies on S (within ``tol`` m)."""
    q = np.asarray(p, float)
    return float(np.hypot(*(curve.point(curve.project(q)) - q))) <= tol


def _check_siege(sc: Scenario) -> None:
    """The siege ring: a circle S around the disk R, two groups, a siege law (Ch. 5-6)."""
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


def _random_in_region(region: ConvexPolygon | Disk, curve: Curve, g: np.random.Generator,
                      clearance: float) -> tuple[float, float]:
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


def resolve(sc: Scenario, seed: int | None = None, base_dir: Path | None = None) -> Scenario:
    """Concrete numbers only: metres, drawn starts, absolute plug-in paths, the run's seed."""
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


if TYPE_CHECKING:  # mypy checks it against what the shells use of it (picket/contracts.py)
    from picket import contracts

    _conforms: type[contracts.ScenarioSpec] = Scenario
