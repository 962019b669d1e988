"""Scenario kinds by name: what a ``kind = "..."`` scenario file is, and which nodes run it.

The intercepting / siege scenarios of Ch. 3–6 (``kind = "intercept"``, the default) live in
picket/scenario.py; every other kind registers here its scenario module (``parse``, ``resolve``,
``check`` and the dataclass), its world node, its robot node, its intruder node (if any), the
fault models every robot's link starts with, and the section of summary.json its results go in.
Node classes are named as ``"module:Class"`` and imported only when a run needs them.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any, Callable

from picket.registry import Registry


@dataclass(frozen=True)
class Kind:
    name: str
    scenario: str  # module with parse(data), resolve(sc, seed, base_dir), check(sc, base_dir)
    cls: str  # the scenario dataclass in that module
    world: str
    robot: str
    intruder: str | None
    summary_keys: tuple[str, ...]  # world result keys copied into summary.json[name]
    base_faults: Callable[[Any], tuple] | None = None


KINDS: Registry[Kind] = Registry("scenario kind")


def add(kind: Kind) -> None:
    KINDS.add(kind.name, kind)


def load_obj(path: str) -> Any:
    mod, _, attr = path.partition(":")
    return getattr(importlib.import_module(mod), attr)


def preload() -> None:
    """Import every registered kind's scenario module and nodes (a warm worker does it once:
    launch_scripts/zygote.py)."""
    for name in KINDS.names():
        k = KINDS.get(name)
        importlib.import_module(k.scenario)
        for obj in (k.world, k.robot, k.intruder):
            if obj:
                load_obj(obj)


def of(sc_or_data: Any) -> Kind | None:
    """The registered kind of a scenario (or its TOML/JSON dict); None for intercept."""
    k = sc_or_data.get("kind") if isinstance(sc_or_data, dict) else getattr(sc_or_data, "kind", "intercept")
    if not isinstance(k, (str, type(None))):
        from picket.config import ConfigError

        raise ConfigError("kind", f"must be a string, not {type(k).__name__}")
    if k in (None, "intercept") or k not in KINDS:
        return None
    return KINDS.get(k)


def name_of(sc: Any) -> str:
    """The kind's name of a scenario: a registered kind's, or "intercept"."""
    k = of(sc)
    return "intercept" if k is None else k.name


def n_robots(sc: Any) -> int:
    return sc.n_robots if of(sc) is not None else sc.robots.n


def base_faults(sc: Any) -> tuple:
    """The fault models every robot's link starts with: the kind's own (e.g. IGD's comms range)
    and then the scenario's timeline."""
    k = of(sc)
    own = k.base_faults(sc) if k is not None and k.base_faults is not None else ()
    return tuple(own) + tuple(sc.faults)


def summary_section(sc: Any, world_result: dict[str, Any]) -> tuple[str, dict[str, Any]] | None:
    k = of(sc)
    if k is None:
        return None
    return k.name, {key: world_result.get(key) for key in k.summary_keys}


def _igd_faults(sc: Any) -> tuple:
    from picket.igd_scenario import comm_range

    return (comm_range(sc),)


add(Kind("igd", "picket.igd_scenario", "IgdScenario", "world.igd_node:IgdWorldNode",
         "agents.igd.robot:IgdRobotNode", "agents.igd.intruder:IgdIntruderNode",
         ("intruders", "detected", "periods", "mean_epochs_per_period", "scans", "cells", "epoch_s", "epochs_ended",
          "co_locations"),
         _igd_faults))
add(Kind("nav", "picket.nav_scenario", "NavScenario", "world.nav_node:NavWorldNode",
         "agents.nav.robot:NavRobotNode", None,
         ("law", "eps", "mu0", "safety", "collisions", "reached_goal", "min_clearance", "min_robot_separation", "robot_contacts",
          "gap_condition", "n_obstacles", "obstacles", "robots", "bad_commands", "moving", "merges",
          "obstacles_final", "obstacle_speed_ratio_max", "assumption_11_2", "clearance_t0")))
