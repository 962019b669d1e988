"""The switchboard: every scenario kind by name, and the one place that names each kind's parts.

A kind (``kind = "..."`` in a scenario file; ``intercept`` when absent) registers here:
- its scenario module (``picket/scenarios/<kind>.py``: ``parse(data)``, ``check(sc, base_dir)``,
  ``resolve(sc, seed, base_dir)``) and dataclass, whose instances have ``name``, ``seed``, ``dt``,
  ``duration``, ``n_robots``, ``intruders``, ``faults``, ``runtime`` and ``telemetry``;
- its world node and its robot and intruder nodes (``"module:Class"``, imported only when a run
  needs them; the Protocols are in picket/contracts.py);
- the checks of its names against the agents' registries (``"module:function"``, run by
  ``picket validate`` and before every run);
- the fault models every robot's link starts with (e.g. IGD's comms range: ``"module:function"``);
- the fields of summary.json its world's result gives: under ``summary_section``, or at the top
  level when that is None;
- its outcomes (launch_scripts/outcomes/<kind>.py): sweep columns and metrics, report, figures,
  ``picket run``'s last line and what ``picket falsify`` searches.

Nothing outside a kind's own folders asks which kind a scenario is: it asks its Kind.
"""

from __future__ import annotations

import importlib
import os
from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING, Any

from picket.config import ConfigError
from picket.registry import Registry

if TYPE_CHECKING:  # the accessors' types only: the kinds' classes meet them structurally
    from picket.contracts import AgentNode, RobotNode, TelemetryStream, WorldNode

#: the kind of a scenario file without ``kind = ...``
DEFAULT = "intercept"
#: modules (comma-separated) that register kinds from outside picket, each calling :func:`add`
#: when imported; imported once, when this module is, in every process of a run (they inherit it)
PLUGIN_ENV = "PICKET_KINDS"


@dataclass(frozen=True)
class Kind:
    name: str
    scenario: str  # module with parse(data), check(sc, base_dir), resolve(sc, seed, base_dir)
    cls: str  # the scenario dataclass in that module
    world: str  # "module:Class" of its world node
    robot: str  # "module:Class" of its robot node
    intruder: str | None  # "module:Class" of its intruder node; None: a kind without intruders
    outcomes: str  # "module:obj": what the launch layer shows of its runs (launch_scripts/outcomes/)
    telemetry: str  # "module:Class" of its processes' Rerun stream (comms/telemetry/<kind>.py)
    summary_keys: tuple[str, ...]  # world result keys copied into summary.json
    summary_section: str | None = None  # the summary.json key they go under; None: the top level
    names_check: str | None = None  # "module:function(sc)": names checked against the registries
    base_faults: str | None = None  # "module:function(sc)": the fault models every robot's link starts with


KINDS: Registry[Kind] = Registry("scenario kind")


def add(kind: Kind) -> None:
    KINDS.add(kind.name, kind)


def load_obj(path: str) -> Any:
    mod, _, attr = path.partition(":")
    return getattr(importlib.import_module(mod), attr)


def module(k: Kind) -> ModuleType:
    return importlib.import_module(k.scenario)


def scenario_class(k: Kind) -> type:
    return getattr(module(k), k.cls)


def world_class(k: Kind) -> type[WorldNode]:
    """The kind's world node (built as ``cls(sc, run_id, emit, telemetry=None)``)."""
    return load_obj(k.world)


def robot_class(k: Kind) -> type[RobotNode]:
    """The kind's robot node (built as ``cls(sc, run_id, index, telemetry=None)``)."""
    return load_obj(k.robot)


def intruder_class(k: Kind) -> type[AgentNode]:
    """The kind's intruder node; ValueError for a kind without intruders."""
    if k.intruder is None:
        raise ValueError(f"a {k.name} scenario has no intruder nodes")
    return load_obj(k.intruder)


def telemetry_class(k: Kind) -> type[TelemetryStream]:
    """The Rerun stream of the kind's processes (comms/telemetry/<kind>.py)."""
    return load_obj(k.telemetry)


def outcomes(k: Kind) -> Any:
    """What the launch layer shows of the kind's runs (its ``Outcomes``, launch_scripts/outcomes/;
    picket does not look inside)."""
    return load_obj(k.outcomes)


def preload() -> None:
    """Import every registered kind's scenario module and nodes (a warm worker does it once:
    launch_scripts/run/zygote.py)."""
    for name in KINDS.names():
        k = KINDS.get(name)
        module(k)
        for obj in (k.world, k.robot, k.intruder, k.names_check, k.base_faults, k.telemetry):
            if obj:
                load_obj(obj)


def of(sc_or_data: Any) -> Kind:
    """The kind of a scenario (or of its TOML/JSON table). ConfigError for an unknown kind."""
    k = sc_or_data.get("kind", DEFAULT) if isinstance(sc_or_data, dict) else getattr(sc_or_data, "kind", DEFAULT)
    if not isinstance(k, str):
        raise ConfigError("kind", f"must be a string, not {type(k).__name__}")
    if k not in KINDS:
        raise ConfigError("kind", f"unknown scenario kind {k!r}; choose one of {KINDS.names()}")
    return KINDS.get(k)


def name_of(sc: Any) -> str:
    return of(sc).name


def check_names(sc: Any) -> None:
    """The kind's names (laws, policies) checked against the agents' registries; ConfigError."""
    k = of(sc)
    if k.names_check:
        load_obj(k.names_check)(sc)


def base_faults(sc: Any) -> tuple[Any, ...]:
    """The fault models every robot's link starts with: the kind's own (e.g. IGD's comms range)
    and then the scenario's timeline."""
    k = of(sc)
    own = load_obj(k.base_faults)(sc) if k.base_faults is not None else ()
    return tuple(own) + tuple(sc.faults)


def summary_fields(sc: Any, world_result: dict[str, Any]) -> dict[str, Any]:
    """The fields of summary.json the kind's world result gives (see :class:`Kind`)."""
    k = of(sc)
    got = {key: world_result.get(key) for key in k.summary_keys}
    return got if k.summary_section is None else {k.summary_section: got}


add(Kind(
    name="intercept", scenario="picket.scenarios.intercept", cls="Scenario",
    world="world.intercept.node:WorldNode", robot="agents.intercept.robot:RobotNode",
    intruder="agents.intercept.intruder:IntruderNode", outcomes="launch_scripts.outcomes.intercept:OUTCOMES",
    telemetry="comms.telemetry.intercept:InterceptTelemetry",
    summary_keys=("crossings", "escapes", "intercepted", "not_crossed", "condition_t0", "W", "W_rose"),
    names_check="agents.intercept.registry:check_names"))
add(Kind(
    name="igd", scenario="picket.scenarios.igd", cls="IgdScenario",
    world="world.igd.node:IgdWorldNode", robot="agents.igd.robot:IgdRobotNode",
    intruder="agents.igd.intruder:IgdIntruderNode", outcomes="launch_scripts.outcomes.igd:OUTCOMES",
    telemetry="comms.telemetry.igd:IgdTelemetry",
    summary_keys=("intruders", "detected", "escapes", "intercepted", "periods", "mean_epochs_per_period", "scans",
                  "cells", "epoch_s", "epochs_ended", "co_locations"),
    summary_section="igd", base_faults="picket.scenarios.igd:base_faults"))
add(Kind(
    name="nav", scenario="picket.scenarios.nav", cls="NavScenario",
    world="world.nav.node:NavWorldNode", robot="agents.nav.robot:NavRobotNode",
    intruder=None, outcomes="launch_scripts.outcomes.nav:OUTCOMES",
    telemetry="comms.telemetry.nav:NavTelemetry",
    summary_keys=("law", "eps", "mu0", "safety", "collisions", "reached_goal", "min_clearance",
                  "min_robot_separation", "robot_contacts", "gap_condition", "n_obstacles", "obstacles", "robots",
                  "bad_commands", "moving", "merges", "obstacles_final", "obstacle_speed_ratio_max",
                  "assumption_11_2", "clearance_t0"),
    summary_section="nav"))
for _mod in filter(None, (m.strip() for m in os.environ.get(PLUGIN_ENV, "").split(","))):
    importlib.import_module(_mod)
