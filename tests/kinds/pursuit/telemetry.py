"""The pursuit kind's Rerun stream: the robots and the target on one map."""

from __future__ import annotations

import numpy as np

from comms.telemetry.blueprint import Layout, View
from comms.telemetry.core import BLUE, RED, TelemetryCore


class PursuitTelemetry(TelemetryCore):
    def pursuit_static(self, n: int) -> None:
        if self.rec is not None:
            self.send_views(Layout((View("map", "Pursuit", "/world"),), (View("text", "Events", "/events"),)))

    def pursuit_world(self, robots: np.ndarray, target: np.ndarray) -> None:
        self.points("world/robots", robots, colors=[BLUE])
        self.points("world/target", np.asarray(target).reshape(1, 2), colors=[RED])
