"""The planners of the navigation kind by name (Ch. 8-11): the scenario's ``robots.law``
(picket.scenarios.nav.LAWS; a test keeps them equal).

Ch. 8-10: fn(robot, goal, hits, NavParams, side) -> (Step, side); Ch. 11: fn(robot, hits,
VffParams, goal) -> VffStep."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from agents.nav import laws, vff
from picket.registry import Registry

NAV_LAWS: Registry[Callable[..., Any]] = Registry("navigation law")  # plan (Step, side) or vff_step
for _name in ("pesa", "mpesa", "trap"):
    NAV_LAWS.add(_name, (lambda law: lambda robot, goal, hits, p, side: laws.plan(law, robot, goal, hits, p, side))(
        _name))
NAV_LAWS.add("vff", vff.vff_step)
