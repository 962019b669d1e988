"""An example plug-in adversary: feint at one point of S, strike at another.

A plug-in is a class with ``__init__(self, ctx)`` and ``act(self, obs) -> (vx, vy)``;
see docs/plugins.md for the full interface.
"""

import math


class Feint:
    def __init__(self, ctx):
        self.ctx = ctx
        p = ctx.params
        self.feint = ctx.curve.point(float(p.get("feint_s", 3.0)))
        self.strike = ctx.curve.point(float(p.get("strike_s", 17.0)))
        self.switch = float(p.get("switch_distance", 2.0))
        self.striking = False

    def act(self, obs):
        x, y = obs.position
        if not self.striking and math.dist((x, y), self.feint) < self.switch:
            self.striking = True
        tx, ty = self.strike if self.striking else self.feint
        if self.striking:  # aim a little past S so the run really crosses it
            ty -= 1.0
        dx, dy = tx - x, ty - y
        d = math.hypot(dx, dy) or 1.0
        v = self.ctx.v_i
        return (v * dx / d, v * dy / d)
