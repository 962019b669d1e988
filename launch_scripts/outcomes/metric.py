"""A sweep's metric: one outcome of a kind over the rows of a results table, and the helpers the
kinds' metrics are written with (launch_scripts/outcomes/<kind>.py)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal


def num(v: Any) -> float | None:
    if v in ("", None):
        return None
    try:
        return float(v)
    except ValueError:
        return None


def flag(v: Any) -> bool | None:
    return None if v in ("", None) else str(v) == "True"


def when(cond: Callable[[dict[str, Any]], bool],
         value: Callable[[dict[str, Any]], Any]) -> Callable[[dict[str, Any]], Any]:
    return lambda r: value(r) if cond(r) else None


@dataclass(frozen=True)
class Metric:
    """One outcome of a kind. ``of(row)``: a bool (a rate's per-run verdict), a number (a mean),
    or None where the row does not count (e.g. no crossing). ``better``: +1 when higher is better,
    −1 lower, 0 neither; ``headline``: the kind's headline; ``verdict``: a theorem-check verdict
    (reported against dt)."""

    name: str
    label: str
    kind: Literal["rate", "mean"]
    of: Callable[[dict[str, Any]], Any]
    better: int = 0
    headline: bool = False
    verdict: bool = False
    unit: str = ""
