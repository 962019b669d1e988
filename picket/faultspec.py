"""The fault timeline entry of a scenario (``[[faults]]``): pure data, checked on load.

The fault models that act on these entries are in comms/faults.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from picket.config import ConfigError

FaultKind = Literal["drop", "burst", "latency", "jam", "partition", "range", "kill"]

#: The order in which cuts are attributed (kill and latency are not cuts of the link model).
CUT_ORDER = ("range", "jam", "partition", "drop", "burst")


@dataclass(frozen=True)
class FaultSpec:
    """One entry of the fault timeline. Times in s, lengths in m, velocities in m/s."""

    kind: FaultKind
    start: float = 0.0
    end: float | None = None  # None: to the end of the run
    p: float = 0.0
    links: tuple[str, ...] = ()  # "r1->r2" (one way) or "r1-r2" (both ways); empty: all links
    p_gb: float = 0.0
    p_bg: float = 1.0
    loss_good: float = 0.0
    loss_bad: float = 1.0
    ticks: int = 0
    jitter: int = 0
    center: tuple[float, float] = (0.0, 0.0)
    radius: float = 0.0
    velocity: tuple[float, float] = (0.0, 0.0)
    groups: tuple[tuple[str, ...], ...] = ()
    node: str = ""
    #: "trace": one batch lost on a real radio plane, replayed (a drop, p = 1, of one directed
    #: link for one tick; it cuts the whole batch the sender sent at that tick: comms/faults.py)
    source: Literal["scenario", "runtime", "replay", "trace"] = "scenario"

    def __post_init__(self) -> None:
        if self.source == "trace" and not (self.kind == "drop" and self.p >= 1.0 and len(self.links) == 1
                                           and "->" in self.links[0] and self.end is not None):
            raise ConfigError("source", "a trace entry is a drop with p = 1 of one directed link, with an end")
        if self.start < 0:
            raise ConfigError("start", f"must be >= 0, not {self.start}")
        if self.end is not None and self.end <= self.start:
            raise ConfigError("end", f"must be > start ({self.start}), not {self.end}")
        for name in ("p", "p_gb", "p_bg", "loss_good", "loss_bad"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ConfigError(name, f"must be a probability in [0, 1], not {v}")
        if self.kind in ("jam", "range") and not self.radius > 0:
            raise ConfigError("radius", f"a {self.kind} fault needs radius > 0, not {self.radius}")
        if self.kind == "latency" and (self.ticks < 0 or self.jitter < 0 or self.ticks + self.jitter == 0):
            raise ConfigError("ticks", "a latency fault needs ticks >= 0, jitter >= 0, not both 0")
        if self.kind == "partition":
            if len(self.groups) < 2:
                raise ConfigError("groups", "a partition needs at least two groups")
            seen: set[str] = set()
            for g in self.groups:
                for n in g:
                    if n in seen:
                        raise ConfigError("groups", f"node {n!r} is in two groups")
                    seen.add(n)
        if self.kind == "kill" and not self.node:
            raise ConfigError("node", "a kill fault needs node = \"r<i>\"")
        for ln in self.links:
            if "->" not in ln and "-" not in ln:
                raise ConfigError("links", f"a link is \"r1->r2\" or \"r1-r2\", not {ln!r}")

    def start_tick(self, dt: float) -> int:
        return int(math.ceil(self.start / dt - 1e-9))

    def end_tick(self, dt: float) -> float:
        return math.inf if self.end is None else int(math.ceil(self.end / dt - 1e-9))

    def active(self, tick: int, dt: float) -> bool:
        return self.start_tick(dt) <= tick < self.end_tick(dt)

    def jam_center(self, tick: int, dt: float) -> tuple[float, float]:
        """Centre of a (moving) jam disk at ``tick``."""
        el = tick * dt - self.start
        return (self.center[0] + self.velocity[0] * el, self.center[1] + self.velocity[1] * el)

    def on_link(self, sender: str, receiver: str) -> bool:
        if not self.links:
            return True
        for ln in self.links:
            if "->" in ln:
                a, b = ln.split("->", 1)
                if (a.strip(), b.strip()) == (sender, receiver):
                    return True
            else:
                a, b = ln.split("-", 1)
                if {a.strip(), b.strip()} == {sender, receiver}:
                    return True
        return False

    def group_of(self, node: str) -> int:
        for k, g in enumerate(self.groups):
            if node in g:
                return k
        return -1  # every node not listed forms one more group


