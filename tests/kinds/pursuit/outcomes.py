"""What a sweep, a report and `picket run` show of pursuit runs."""

from __future__ import annotations

from typing import Any

from launch_scripts.outcomes import Outcomes
from launch_scripts.outcomes.metric import Metric, flag, num

COLUMNS = ("captured", "capture_time", "min_distance")


def row(s: dict[str, Any]) -> dict[str, Any]:
    p = s["pursuit"]
    return {"captured": p["captured"], "capture_time": "" if p["capture_time"] is None else p["capture_time"],
            "min_distance": p["min_distance"]}


OUTCOMES = Outcomes(
    COLUMNS, row,
    metrics=(Metric("capture_rate", "capture rate", "rate", lambda r: flag(r["captured"]), +1, headline=True),
             Metric("capture_time", "mean capture time", "mean", lambda r: num(r["capture_time"]), -1, unit="s")),
    shown=("capture_rate", "capture_time"),
    figures=(("capture_rate", "capture_rate.png", "capture rate (fraction of runs)", "capture rate"),),
    brief=lambda s: f"captured: {(s.get('pursuit') or {}).get('captured')}")
