"""The pursuit scenario (``kind = "pursuit"``). Lengths in m, speeds in m/s, times in s."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal

from picket.config import ConfigError, load
from picket.faultspec import FaultSpec
from picket.scenarios.common import RuntimeSpec, TelemetrySpec, check_fault_nodes, positive


@dataclass(frozen=True)
class PursuersSpec:
    start: tuple[tuple[float, float], ...] = ((0.0, 0.0),)
    v: float = 1.0

    def __post_init__(self) -> None:
        positive("v", self.v)
        if not self.start:
            raise ConfigError("start", "at least one robot")


@dataclass(frozen=True)
class TargetSpec:
    start: tuple[float, float] = (5.0, 5.0)
    velocity: tuple[float, float] = (0.5, 0.0)


@dataclass(frozen=True)
class PursuitScenario:
    name: str
    kind: Literal["pursuit"] = "pursuit"
    seed: int = 0
    dt: float = 0.05
    duration: float = 10.0
    capture_radius: float = 0.2
    robots: PursuersSpec = PursuersSpec()
    target: TargetSpec = TargetSpec()
    runtime: RuntimeSpec = RuntimeSpec()
    telemetry: TelemetrySpec = TelemetrySpec()
    faults: tuple[FaultSpec, ...] = ()
    intruders: tuple[str, ...] = ()  # none: the target is the world's, not a process

    def __post_init__(self) -> None:
        positive("dt", self.dt)
        positive("capture_radius", self.capture_radius)

    @property
    def n_robots(self) -> int:
        return len(self.robots.start)


def parse(data: dict[str, Any]) -> PursuitScenario:
    return load(PursuitScenario, data)


def check(sc: PursuitScenario, base_dir: Any = None) -> None:
    check_fault_nodes(sc, sc.n_robots)


def resolve(sc: PursuitScenario, seed: int | None = None, base_dir: Any = None) -> PursuitScenario:
    return sc if seed is None else dataclasses.replace(sc, seed=int(seed))
