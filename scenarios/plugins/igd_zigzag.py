"""An IGD intruder plug-in (docs/plugins.md): enter where the nearest robot is farthest, then
zig-zag across the corridor towards ∂L2, turning away from the nearest robot every half metre."""

import numpy as np


class Zigzag:
    def __init__(self, ctx):
        self.ctx = ctx  # corridor, kind, v, seed, index, dt
        self.heading = 1.0
        self.last_turn_y = 0.0

    def entry(self, robots_xy):
        c = self.ctx.corridor
        xs = np.linspace(0.0, c.width, 101)
        d = [np.min(np.hypot(robots_xy[:, 0] - x, robots_xy[:, 1])) for x in xs]
        return (float(xs[int(np.argmax(d))]), 0.0)

    def act(self, obs):
        if obs.xy[1] - self.last_turn_y >= 0.5:  # every 0.5 m of progress: away from the nearest robot
            near = obs.robots_xy[int(np.argmin(np.hypot(*(obs.robots_xy - obs.xy).T)))]
            self.heading = 1.0 if obs.xy[0] >= near[0] else -1.0
            self.last_turn_y = obs.xy[1]
        v = self.ctx.v
        return (self.heading * v * 0.6, v * 0.8)
