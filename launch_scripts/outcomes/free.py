"""A field that ``picket falsify`` searches over, mapped to the unit box: what a kind's
``Outcomes.free`` gives for the fields it maps itself (e.g. starts on S:
launch_scripts/outcomes/intercept.py), and what launch_scripts/falsify/problem.py makes of any other
numeric field."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Free:
    """One field searched over: ``dim`` unit-box coordinates decoded into its value."""

    path: str
    dim: int
    decode: Callable[[np.ndarray], Any]
    encode: Callable[[Any], np.ndarray]


def box(lo: np.ndarray, hi: np.ndarray) -> tuple[Callable[[np.ndarray], Any], Callable[[Any], np.ndarray]]:
    def dec(u: np.ndarray) -> Any:
        v = lo + np.clip(u, 0, 1) * (hi - lo)
        return float(v[0]) if len(v) == 1 else [float(x) for x in v]

    def enc(v: Any) -> np.ndarray:
        a = np.atleast_1d(np.asarray(v, float))
        return np.clip((a - lo) / np.where(hi > lo, hi - lo, 1.0), 0, 1)

    return dec, enc
