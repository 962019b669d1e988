"""The re-targeting prober as a plug-in: every tick it runs at the arg-sup point of (3.7)/(4.9)
(on the siege ring, (5.10)) from where the robots are now, through the helper the plug-in
interface offers (agents.intruders.threat_point; docs/plugins.md). It moves exactly as the
built-in ``prober`` does (tests/sweep/test_falsify.py checks the digests)."""

import math

from agents.intruders import threat_point


class Retarget:
    def __init__(self, ctx):
        self.ctx = ctx
        self.step = float(ctx.params.get("sup_step", 0.02))

    def act(self, obs):
        if not obs.visible:
            return (0.0, 0.0)
        p = threat_point(self.ctx, obs, self.step)
        # aim 1 m past the point, along the line from here, so that the run really crosses S
        dx, dy = p.xy[0] - obs.position[0], p.xy[1] - obs.position[1]
        d = math.hypot(dx, dy)
        if d < 1e-12:
            return (0.0, 0.0)
        tx, ty = p.xy[0] + dx / d, p.xy[1] + dy / d
        dx, dy = tx - obs.position[0], ty - obs.position[1]
        n = math.hypot(dx, dy)
        return (dx / n * self.ctx.v_i, dy / n * self.ctx.v_i)
