"""Control laws by name. Each entry: ``fn(inp: InterceptInput, curve, dt) -> LawOutput``."""

from __future__ import annotations

from picket.registry import Registry

from agents.laws import intercept, siege
from picket.siege import LAW_NAMES

LAWS: Registry = Registry("control law")
LAWS.add("eps_general", lambda inp, curve, dt: intercept.eps_general(inp, curve))
LAWS.add("eps_simplified", lambda inp, curve, dt: intercept.eps_simplified(inp, curve))
LAWS.add("k_general", lambda inp, curve, dt: intercept.k_general(inp, curve))
LAWS.add("k_simplified", lambda inp, curve, dt: intercept.k_simplified(inp, curve))
LAWS.add("balanced", lambda inp, curve, dt: intercept.balanced(inp, curve, dt))
LAWS.add("cell_guard", intercept.cell_guard)
# the siege ring (Ch. 5-6): fn(inp: SiegeInput, ring: picket.siege.Ring, dt)
LAWS.add("siege_simplified", lambda inp, ring, dt: siege.siege_simplified(inp, ring))
LAWS.add("siege_general", lambda inp, ring, dt: siege.siege_general(inp, ring))
#: Laws of the siege ring, whose input is a SiegeInput.
SIEGE_LAWS = LAW_NAMES
#: Laws that keep the cell each robot had at t0 (the robot node fixes it at the first sighting).
NEEDS_CELL = {"cell_guard"}

# obstacle navigation (Ch. 8-11), agents/nav/robot.py
from agents.laws import nav as _nav  # noqa: E402
from agents.laws import vff as _vff  # noqa: E402

#: Planners of a switching step by name. Ch. 8-10: fn(robot, goal, hits, NavParams, side) ->
#: (Step, side); Ch. 11: fn(robot, hits, VffParams, goal) -> VffStep. The names are the
#: scenario's ``robots.law`` (picket.nav_scenario.LAWS; a test keeps them equal).
NAV_LAWS: Registry = Registry("navigation law")
for _name in ("pesa", "mpesa", "trap"):
    NAV_LAWS.add(_name, (lambda law: lambda robot, goal, hits, p, side: _nav.plan(law, robot, goal, hits, p, side))(_name))
NAV_LAWS.add("vff", _vff.vff_step)
