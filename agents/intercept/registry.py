"""The control laws of the intercepting kind by name (Ch. 3-6): ``fn(inp, curve_or_ring, dt) ->
LawOutput``; the names are the scenario's ``robots.law``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from agents.intercept import laws, siege
from agents.intruders import POLICIES
from picket.registry import Registry
from picket.scenarios.intercept import check_names as check_scenario_names
from picket.siege import LAW_NAMES

LAWS: Registry[Callable[..., laws.LawOutput]] = Registry("control law")
LAWS.add("eps_general", lambda inp, curve, dt: laws.eps_general(inp, curve))
LAWS.add("eps_simplified", lambda inp, curve, dt: laws.eps_simplified(inp, curve))
LAWS.add("k_general", lambda inp, curve, dt: laws.k_general(inp, curve))
LAWS.add("k_simplified", lambda inp, curve, dt: laws.k_simplified(inp, curve))
LAWS.add("balanced", lambda inp, curve, dt: laws.balanced(inp, curve, dt))
LAWS.add("cell_guard", laws.cell_guard)
# the siege ring (Ch. 5-6): fn(inp: SiegeInput, ring: picket.siege.Ring, dt)
LAWS.add("siege_simplified", lambda inp, ring, dt: siege.siege_simplified(inp, ring))
LAWS.add("siege_general", lambda inp, ring, dt: siege.siege_general(inp, ring))
#: Laws of the siege ring, whose input is a SiegeInput.
SIEGE_LAWS = LAW_NAMES
#: Laws that keep the cell each robot had at t0 (the robot node fixes it at the first sighting).
NEEDS_CELL = {"cell_guard"}


def check_names(sc: Any) -> None:
    """The scenario's law and intruder policies are registered (ConfigError naming the field)."""
    check_scenario_names(sc, LAWS.names(), POLICIES.names())
