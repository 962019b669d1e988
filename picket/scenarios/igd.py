"""IGD scenarios (thesis Ch. 7, ``shared/spec/igd.md``): ``kind = "igd"`` in the scenario file.

    kind = "igd"
    name = "igd_k0"
    seed = 1
    dt = 0.05              # s, the world's fine step (detection is checked on it)
    duration = 120.0       # s, the mission
    [corridor]
    R = 1.0                # sensing radius; cells of side √2·R (Assumption 7.1)
    k = 0                  # 0: one 3×3 block; k >= 1: 2k blocks (eq. 7.3)
    [robots]
    policy = "igd"         # igd | sweep (the standard sweeping baseline)
    v = 1.0                # m/s, constant speed (eq. 7.5)
    deployment = "formation"   # formation (diagonal, Prop. 7.1) | poisson (7.1.1)
    mu4 = "age"            # age | distance (the literal eq. 7.16)
    outsiders = "yield"    # yield | reach | cell | ignore: teammates outside the component (docs/igd.md)
    lam = 0.5              # Poisson intrusion rate per m² per s
    [[intruders]]
    kind = "crosser"       # crosser | hider
    policy = "least_risk"  # least_risk (eq. 7.16) | random_entry
    v = 2.0

Every length is in metres; the decision epoch (T-step) is a consensus round of ``relay_ticks``
ticks (the shared data of the epoch's first tick relayed across the component) followed by the
time of one diagonal move, √2·a / v, so every move ends within its epoch.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from picket import rng
from picket.config import ConfigError, load
from picket.corridor import Corridor
from picket.faultspec import FaultSpec
from picket.scenarios.common import RuntimeSpec, TelemetrySpec, check_fault_nodes, check_plugin_file, positive


@dataclass(frozen=True)
class CorridorSpec:
    R: float = 1.0
    k: int = 0

    def __post_init__(self) -> None:
        positive("R", self.R)
        if not 0 <= self.k <= 8:
            raise ConfigError("k", f"must be in 0..8, not {self.k}")

    def build(self) -> Corridor:
        return Corridor(self.R, self.k)


#: How a robot treats the teammates outside its component, as far as it knows them (agents/igd/
#: outside.py, docs/igd.md): "yield" — of two robots that do not play together the higher id keeps
#: the lower one's reach (its cell and king moves) free, the lower one keeps the other's cell free;
#: "reach" — every robot keeps every outsider's reach free; "cell" — only its cell; "ignore" — not
#: at all.
Outsiders = Literal["yield", "reach", "cell", "ignore"]


@dataclass(frozen=True)
class IgdRobotsSpec:
    """``n`` = 0 means eq. 7.4: 3 robots for k = 0, 6k for k >= 1."""

    policy: Literal["igd", "sweep"] = "igd"
    n: int = 0
    v: float = 1.0
    deployment: Literal["formation", "poisson"] = "formation"
    mu4: Literal["age", "distance"] = "age"
    lam: float = 0.5
    w1: float = 0.5
    w2: float = 1.0
    w3: float = 1.0
    w4: float = 10.0
    link_timeout_epochs: int = 2
    absent_timeout_epochs: int = 4
    exhaustive_limit: int = 4
    relay_ticks: int = -1  # the consensus round at each epoch's start (ticks); -1: n − 2 (IGD), 0 (sweep)
    #: ticks added to every epoch, through its consensus round (never shorter than 0 ticks): the
    #: epoch timing the thesis does not pin, for robustness studies
    epoch_shift: int = 0
    #: which move wins a tie of payoffs: the lowest move index, or the highest (not pinned either)
    tie_break: Literal["low", "high"] = "low"
    #: the teammates outside a robot's component, from their last-known cells (μ1, μ4's distance)
    outsiders: Outsiders = "yield"
    start: tuple[int, ...] = ()  # explicit start cells (overrides deployment)

    def __post_init__(self) -> None:
        if self.n < 0:
            raise ConfigError("n", f"must be >= 0, not {self.n}")
        positive("v", self.v)
        positive("lam", self.lam)
        if not 0 < self.w1 < 1:
            raise ConfigError("w1", f"must be in (0, 1) (thesis: w1 ∈ (0,1)), not {self.w1}")
        if self.link_timeout_epochs < 1 or self.absent_timeout_epochs < 1:
            raise ConfigError("link_timeout_epochs", "timeouts must be >= 1 epoch")
        if self.relay_ticks < -1:
            raise ConfigError("relay_ticks", f"must be >= 0 (or -1: automatic), not {self.relay_ticks}")
        if abs(self.epoch_shift) > 1000:
            raise ConfigError("epoch_shift", f"must be within ±1000 ticks, not {self.epoch_shift}")


@dataclass(frozen=True)
class IgdIntruderSpec:
    """An intruder process. It appears at a time uniform in [appear_min, appear_max] (s; default
    the whole mission), from the seed. ``deadline`` (s, hider): found only if detected within it
    (0: one sweep period, :attr:`IgdScenario.sweep_period`, the same for both methods).

    ``policy``: ``least_risk`` (eq. 7.16/7.19), ``random_entry`` (uniform from the seed),
    ``scripted`` (enter at ``waypoints[0]``, visit the waypoints in order at v, then a crosser
    heads for ∂L2, a hider stays), or ``plugin`` (class ``plugin_class`` of the Python file
    ``plugin``, relative to the scenario file; see docs/plugins.md)."""

    kind: Literal["crosser", "hider"] = "crosser"
    policy: Literal["least_risk", "random_entry", "scripted", "plugin"] = "least_risk"
    v: float = 2.0
    appear_min: float = 0.0
    appear_max: float = -1.0  # -1: the mission's end minus the crossing time
    creep: bool = False
    deadline: float = 0.0
    waypoints: tuple[tuple[float, float], ...] = ()
    plugin: str = ""
    plugin_class: str = ""
    # resolved
    appear: float = -1.0

    def __post_init__(self) -> None:
        positive("v", self.v)
        if self.deadline < 0:
            raise ConfigError("deadline", f"must be >= 0 s (0: one sweep period), not {self.deadline!r}")
        if self.appear_min < 0:
            raise ConfigError("appear_min", f"must be >= 0 s, not {self.appear_min!r}")
        if self.policy == "scripted" and not self.waypoints:
            raise ConfigError("waypoints", "policy 'scripted' needs waypoints = [[x, y], ...] (m)")
        if self.policy == "plugin" and not (self.plugin and self.plugin_class):
            raise ConfigError("plugin", "policy 'plugin' needs plugin = \"file.py\" and plugin_class")


@dataclass(frozen=True)
class IgdScenario:
    name: str
    kind: Literal["igd"] = "igd"
    description: str = ""
    seed: int = 0
    dt: float = 0.05
    duration: float = 120.0
    corridor: CorridorSpec = CorridorSpec()
    robots: IgdRobotsSpec = IgdRobotsSpec()
    intruders: tuple[IgdIntruderSpec, ...] = (IgdIntruderSpec(),)
    runtime: RuntimeSpec = RuntimeSpec()
    telemetry: TelemetrySpec = TelemetrySpec()
    faults: tuple[FaultSpec, ...] = ()

    def __post_init__(self) -> None:
        positive("dt", self.dt)
        positive("duration", self.duration)
        if not self.intruders:
            raise ConfigError("intruders", "at least one [[intruders]] is needed")
        c = self.corridor.build()
        n = self.n_robots
        if n > c.n_cells:
            raise ConfigError("robots.n", f"{n} robots do not fit in {c.n_cells} cells")
        if n > 64:  # LINK_STATE's up_mask and TEAM_CELLS' arrays hold 64 robots
            raise ConfigError("robots.n", f"must be <= 64 (the IGD frames hold 64 robots), not {n}")
        if self.robots.start and len(self.robots.start) != n:
            raise ConfigError("robots.start", f"must list {n} cells, not {len(self.robots.start)}")
        if self.robots.start and (len(set(self.robots.start)) != n or
                                  not all(0 <= s < c.n_cells for s in self.robots.start)):
            raise ConfigError("robots.start", "cells must be distinct and inside the corridor")
        if self.robots.policy == "sweep" and n % 3:
            raise ConfigError("robots.n", "the sweeping baseline needs 3 robots a line (one per row)")
        if self.epoch_ticks < 1:
            raise ConfigError("dt", "dt must be shorter than one decision epoch")
        for j, it in enumerate(self.intruders):
            for w in it.waypoints:
                if not (0.0 <= w[0] <= c.width and 0.0 <= w[1] <= c.height):
                    raise ConfigError(f"intruders[{j}].waypoints", f"{list(w)} is outside the corridor "
                                      f"[0, {c.width:.6g}] x [0, {c.height:.6g}] m")

    @property
    def n_robots(self) -> int:
        return self.robots.n or self.corridor.build().default_robots()

    @property
    def move_ticks(self) -> int:
        """Ticks of one diagonal move (√2·a at speed v)."""
        c = self.corridor.build()
        return int(math.ceil(math.sqrt(2.0) * c.a / self.robots.v / self.dt - 1e-9))

    @property
    def relay_ticks(self) -> int:
        """The consensus round at the start of each epoch: ticks in which the shared data of the
        epoch's first tick is relayed across a component (a chain of n robots needs n − 2)."""
        if self.robots.relay_ticks >= 0:
            auto = self.robots.relay_ticks
        else:
            auto = 0 if self.robots.policy == "sweep" else max(0, self.n_robots - 2)
        return max(0, auto + self.robots.epoch_shift)

    @property
    def epoch_ticks(self) -> int:
        """Ticks of one decision epoch: the consensus round, then one diagonal move."""
        return self.relay_ticks + self.move_ticks

    @property
    def epoch(self) -> float:
        """The T-step (s): the consensus round plus one diagonal move at speed v."""
        return self.epoch_ticks * self.dt

    @property
    def ticks(self) -> int:
        return int(round(self.duration / self.dt))

    @property
    def sweep_cols(self) -> int:
        """Columns of one line of the standard sweeping baseline: the corridor's columns shared by
        its n // 3 lines (3 robots, one per row, a line)."""
        return self.corridor.build().cols // max(1, self.n_robots // 3)

    @property
    def sweep_epochs(self) -> int:
        """Epochs of one boustrophedon sweep there and back: 2·(columns per line − 1)."""
        return max(1, 2 * (self.sweep_cols - 1))

    @property
    def sweep_period(self) -> float:
        """One sweep period (s), the hiders' default deadline, for either method: the baseline's
        sweep there and back at one diagonal move an epoch (the baseline has no consensus round) —
        4 · 40 ticks · 0.05 s = 8.0 s at R = 1, v = 1, dt = 0.05, for k = 0 and k = 1. Not the
        playing method's epoch, which once made it 8.2 s (k = 0) and 8.8 s (k = 1) for IGD."""
        return self.sweep_epochs * self.move_ticks * self.dt

    def deadline(self, j: int) -> float:
        """Intruder j's (0-based) deadline (s): its own ``deadline``, else one sweep period."""
        return self.intruders[j].deadline or self.sweep_period


def parse(data: dict[str, Any]) -> IgdScenario:
    return load(IgdScenario, data)


def check(sc: IgdScenario, base_dir: Path | None = None) -> None:
    check_fault_nodes(sc, sc.n_robots)
    for j, it in enumerate(sc.intruders):
        if it.policy == "plugin":
            check_plugin_file(f"intruders[{j}].plugin", it.plugin, base_dir)


def resolve(sc: IgdScenario, seed: int | None = None, base_dir: Path | None = None) -> IgdScenario:
    """Draw the intruders' appearance times and (poisson deployment) the start cells; plug-in
    paths made absolute (relative to ``base_dir``, the scenario's directory)."""
    if seed is not None:
        sc = dataclasses.replace(sc, seed=int(seed))
    c = sc.corridor.build()
    n = sc.n_robots
    robots = sc.robots
    if not robots.start:
        if robots.deployment == "formation" or robots.policy == "sweep":
            if robots.policy == "sweep":  # one line per block, in the block's first column
                start = [c.cell(r, 3 * b) for b in range(n // 3) for r in range(3)]
            else:
                start = c.formation(n)
        else:  # a 2-D Poisson drop: n distinct cells drawn uniformly (the seed only)
            g = rng.generator(sc.seed, "igd.deploy")
            start = [int(x) for x in g.choice(c.n_cells, n, replace=False)]
        robots = dataclasses.replace(robots, n=n, start=tuple(start))
    its = []
    for j, it in enumerate(sc.intruders):
        lo, hi = appear_window(sc, it)
        u = rng.uniform(sc.seed, "igd.appear", j + 1)
        plug = it.plugin
        if plug and base_dir is not None and not os.path.isabs(plug):
            plug = os.path.abspath(os.path.join(str(base_dir), plug))
        its.append(dataclasses.replace(it, appear=lo + u * (hi - lo), plugin=plug))
    return dataclasses.replace(sc, robots=robots, intruders=tuple(its))


def appear_window(sc: IgdScenario, it: IgdIntruderSpec) -> tuple[float, float]:
    """[lo, hi) (s) of an intruder's appearance time, uniform from the seed: ``appear_min`` to
    ``appear_max``, by default to the mission's end less one crossing of the corridor and one epoch."""
    cross = sc.corridor.build().height / it.v
    hi = it.appear_max if it.appear_max >= 0 else max(it.appear_min, sc.duration - cross - sc.epoch)
    return it.appear_min, hi


def comm_range(sc: IgdScenario) -> FaultSpec:
    """The communication model of igd.md: robots talk only when their sensing disks intersect
    (distance <= 2R; diagonal neighbours, exactly 2R apart, can)."""
    return FaultSpec("range", radius=2.0 * sc.corridor.R * (1 + 1e-9))


def base_faults(sc: IgdScenario) -> tuple[FaultSpec, ...]:
    """The fault models every robot's link starts with (picket/kinds.py): the comms range."""
    return (comm_range(sc),)


if TYPE_CHECKING:  # mypy checks it against what the shells use of it (picket/contracts.py)
    from picket import contracts

    _conforms: type[contracts.ScenarioSpec] = IgdScenario
